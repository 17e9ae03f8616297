"""Pick a driver by name. Backends are imported lazily, so ``sim`` never needs pyserial and
``hardware`` never needs mujoco."""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from typing import Any

from .base import Driver
from .errors import DriverConfigError

# name -> "module:factory"; the factory takes the driver's config section as keyword arguments.
DRIVERS: dict[str, str] = {
    "sim": "seagrip.drivers.mujoco.driver:make_sim_driver",
    "hardware": "seagrip.drivers.hardware:HardwareDriver",
    "hil": "seagrip.drivers.hil:HilDriver",
}


def make_driver(name: str, config: Mapping[str, Any] | None = None) -> Driver:
    """Build (not open) the driver registered as ``name`` with its config section.

    Every option is checked against the factory's signature first: an unknown key, or a value
    whose type does not match the option's default (a number, a flag, a name), is a
    :class:`DriverConfigError` naming ``<name>.<key>``."""
    if name not in DRIVERS:
        raise DriverConfigError(
            "driver", f"unknown driver {name!r}; choose one of {sorted(DRIVERS)}"
        )
    module_name, factory_name = DRIVERS[name].split(":")
    factory = getattr(importlib.import_module(module_name), factory_name)
    options = dict(config or {})
    accepted = inspect.signature(factory).parameters
    open_ended = any(p.kind is p.VAR_KEYWORD for p in accepted.values())
    for key, value in options.items():
        if key not in accepted:
            if open_ended:
                continue
            raise DriverConfigError(
                f"{name}.{key}", f"unknown {name} driver option; valid: {sorted(accepted)}"
            )
        _check_type(f"{name}.{key}", value, _kind_of(accepted[key]))
    return factory(**options)


def _kind_of(parameter: inspect.Parameter) -> Any:
    """An example value of the kind the option takes: its default, or for a ``None`` default
    the first plain type of its annotation (``int | None`` -> ``0``); None when unknown."""
    if parameter.default is not None and parameter.default is not inspect.Parameter.empty:
        return parameter.default
    annotation = parameter.annotation
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", "")
    kinds = set(str(text).replace(" ", "").split("|")) - {"None"}
    examples = {"bool": False, "int": 0, "float": 0.0, "str": ""}
    if len(kinds) == 1 and (kind := kinds.pop()) in examples:  # a plain "X | None" only
        return examples[kind]
    return None


def _check_type(field: str, value: Any, default: Any) -> None:
    """``value`` must be of the kind of ``default`` (``None``: anything)."""
    if value is None or default is None or default is inspect.Parameter.empty:
        return
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float):
        ok, kind = isinstance(value, int | float) and not isinstance(value, bool), "a number"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str | dict), "a string"
    else:
        return
    if not ok:
        raise DriverConfigError(field, f"expected {kind}, got {value!r}")
