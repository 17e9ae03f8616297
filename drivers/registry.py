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
    "sim": "seagrip.drivers.sim:make_sim_driver",
    "hardware": "seagrip.drivers.hardware:HardwareDriver",
    "hil": "seagrip.drivers.hil:make_hil_driver",
}


def make_driver(name: str, config: Mapping[str, Any] | None = None) -> Driver:
    """Build (not open) the driver registered as ``name`` with its config section."""
    if name not in DRIVERS:
        raise DriverConfigError(
            "driver", f"unknown driver {name!r}; choose one of {sorted(DRIVERS)}"
        )
    module_name, factory_name = DRIVERS[name].split(":")
    factory = getattr(importlib.import_module(module_name), factory_name)
    options = dict(config or {})
    accepted = inspect.signature(factory).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in accepted.values()):
        for key in options:
            if key not in accepted:
                raise DriverConfigError(
                    f"{name}.{key}", f"unknown {name} driver option; valid: {sorted(accepted)}"
                )
    return factory(**options)
