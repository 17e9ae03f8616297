"""A plugin controller in the grasp sequencer's squeeze stage.

The sequencer keeps approach, touch, settle and hold; from the touch on, a plugin's
:class:`~seagrip.controllers.base.HandController` computes the motor commands, through
:class:`PluginSqueeze`, which guards every call: an exception, or a command that is not four
finite motor angles [rad], raises :class:`~seagrip.controllers.registry.ControllerError` naming
the plugin. The supervisor turns that into a fault (code ``controller_error``): every motor held
where it is measured, so a held object stays held, and no traceback leaves the tick.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .base import HandController, Proprioception
from .errors import ConfigError, RequestRejected
from .params import GripperParams
from .registry import ControllerError, ControllerInfo, ControllerRegistry, default_registry
from .vocabulary import Code, Controller, GraspRequest


class PluginSqueeze:
    """The squeeze (and hold) of a grasp by plugin ``name``'s ``controller``."""

    def __init__(self, name: str, controller: HandController):
        self.name = name
        self.controller = controller
        self.sea_modes: tuple[str, str, str, str] = (name,) * 4  # it drives the motors itself

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        """Hand over at the touch: ``sense`` there and the last motor command [rad]."""
        try:
            self.controller.reset(sense, list(motor_cmd))
        except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported as its own
            raise ControllerError(self.name, f"reset raised {_what(exc)}") from exc

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        """One tick of ``dt`` [s]: the plugin's four motor commands [rad], checked. The plugin
        gets its own copy of the sensing: what it does to it changes nothing of the tick's."""
        own = _new_tuple(
            Proprioception,
            (sense.t, sense.motor[:], sense.pulley[:], sense.q[:], sense.qd[:], sense.tau[:]),
        )
        try:
            command = self.controller.step(own, dt)
        except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported as its own
            raise ControllerError(self.name, f"step raised {_what(exc)}") from exc
        return checked_command(self.name, command)


def checked_command(name: str, command: Any) -> list[float]:
    """``command`` as a new list of four finite floats [rad], else :class:`ControllerError`
    saying why."""
    if type(command) is list and len(command) == 4 and _all_floats(*command):
        out = command[:]  # the usual case: a copy, in case the plugin reuses its list
    elif type(command) is np.ndarray and command.dtype == _FLOAT and command.shape == _FOUR:
        out = command.tolist()
    else:
        try:
            values = np.asarray(command, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ControllerError(name, f"step returned {_kind(command)}: {exc}") from None
        if values.shape != _FOUR:
            raise ControllerError(
                name,
                f"step returned shape {values.shape}, expected 4 motor commands [p1, d1, p2, d2]",
            )
        out = values.tolist()
    total = out[0] + out[1] + out[2] + out[3]  # NaN when any is NaN or an infinity
    if total - total != 0.0 and not all(map(math.isfinite, out)):
        raise ControllerError(name, f"step returned a non-finite command {out}")
    return out


def _all_floats(a: Any, b: Any, c: Any, d: Any) -> bool:
    f = float
    return type(a) is f and type(b) is f and type(c) is f and type(d) is f


_FLOAT = np.dtype(float)
_FOUR = (4,)
_new_tuple = tuple.__new__


def plugin_squeeze(
    params: GripperParams,
    request: GraspRequest,
    tables: Mapping[str, Mapping[str, Any]],
    joint_angles: bool = True,
    registry: ControllerRegistry | None = None,
) -> PluginSqueeze | None:
    """The squeeze of ``request``'s plugin controller, built now (when the grasp is asked
    for), or ``None`` for a built-in one. ``tables``: the ``[grasp.<name>]`` tables by name;
    ``joint_angles``: the hand measures its joint angles (not the underactuated variant).

    Raises :class:`RequestRejected` naming ``torque`` when the request gives one, or naming
    ``controller``: an unknown name (``out_of_range``),
    a hand without joint angles (``unsupported``), a plugin that fails to load or to build
    (``controller_error``)."""
    name = request.controller
    if isinstance(name, Controller):
        return None
    registry = registry or default_registry()
    registry.check_grasp(name)
    if request.torque is not None:
        raise RequestRejected(
            Code.OUT_OF_RANGE,
            f"torque: {name!r} is a plugin controller: its settings are its [grasp.{name}] "
            "table, not the request's torque",
            "torque",
        )
    if not joint_angles:
        raise RequestRejected(
            Code.UNSUPPORTED,
            "controller: plugin controllers run on the SEA hand, not the underactuated variant",
            "controller",
        )
    try:
        controller = registry.create(name, params, tables.get(name, {}))
    except ControllerError as exc:
        raise RequestRejected(Code.CONTROLLER_ERROR, f"controller: {exc}", "controller") from None
    except Exception as exc:  # noqa: BLE001 - a ConfigError of its table, told as the grasp's
        raise RequestRejected(
            Code.CONTROLLER_ERROR, f"controller {name!r}: {exc}", "controller"
        ) from None
    return PluginSqueeze(name, controller)


def _what(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _kind(value: Any) -> str:
    return type(value).__name__


def check_plugin_tables(
    params: GripperParams,
    tables: Mapping[str, Mapping[str, Any]],
    required: Sequence[str] = (),
    registry: ControllerRegistry | None = None,
) -> None:
    """Build every plugin of ``required`` and every one with a table once, from its
    ``[grasp.<name>]`` table, and throw it away: a table its factory refuses is a
    :class:`ConfigError` naming ``grasp.<name>`` (and its key) before anything runs.

    A plugin of ``required`` that is not installed or fails to load is a ConfigError naming
    ``controller``; one that only a table names and that fails to load is skipped (it is listed
    broken, and a grasp with it is refused)."""
    registry = registry or default_registry()
    for name in dict.fromkeys([*required, *tables]):
        try:
            registry.load(name)
        except ControllerError as exc:
            if name in required:
                raise ConfigError("controller", str(exc)) from None
            continue
        try:
            registry.create(name, params, tables.get(name, {}))
        except ControllerError as exc:
            raise ConfigError(f"grasp.{name}", exc.reason) from None


def load_plugins(
    params: GripperParams,
    tables: Mapping[str, Mapping[str, Any]],
    registry: ControllerRegistry | None = None,
) -> list[ControllerInfo]:
    """Import every installed plugin now (a long-running process does this at start, so no
    import happens inside a control tick) and check the ``[grasp.<name>]`` tables
    (:func:`check_plugin_tables`). Returns the plugins that cannot be used, with why."""
    registry = registry or default_registry()
    registry.load_all()
    check_plugin_tables(params, tables, registry=registry)
    return registry.broken()
