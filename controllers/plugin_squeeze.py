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
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .base import HandController, Proprioception
from .errors import ConfigError, RequestRejected
from .params import GripperParams
from .registry import ControllerError, ControllerInfo, ControllerRegistry, default_registry
from .vocabulary import Code, Controller, GraspRequest


class PluginSqueeze:
    """The squeeze (and hold) of a grasp by plugin ``name``'s ``controller``.

    sense_of: returns this tick's :class:`Proprioception` (the sequencer's, built once a tick).
    """

    def __init__(
        self, name: str, controller: HandController, sense_of: Callable[[], Proprioception]
    ):
        self.name = name
        self.controller = controller
        self._sense_of = sense_of
        self.sea_modes: tuple[str, str, str, str] = (name,) * 4  # it drives the motors itself

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        """Hand over at the touch: ``sense`` there and the last motor command [rad]."""
        try:
            self.controller.reset(sense, np.array(motor_cmd, dtype=float))
        except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported as its own
            raise ControllerError(self.name, f"reset raised {_what(exc)}") from exc

    def step_floats(self, sensed: Sequence[list[float]], dt: float) -> list[float]:
        """One tick of ``dt`` [s]: the plugin's four motor commands [rad], checked.

        ``sensed`` (the sequencer's lists) is not used: the plugin gets the tick's
        :class:`Proprioception`."""
        try:
            command = self.controller.step(self._sense_of(), dt)
        except Exception as exc:  # noqa: BLE001 - the plugin's failure, reported as its own
            raise ControllerError(self.name, f"step raised {_what(exc)}") from exc
        return checked_command(self.name, command)


def checked_command(name: str, command: Any) -> list[float]:
    """``command`` as four finite floats [rad], else :class:`ControllerError` saying why."""
    try:
        values = np.asarray(command, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControllerError(name, f"step returned {_kind(command)}: {exc}") from None
    if values.shape != (4,):
        raise ControllerError(
            name, f"step returned shape {values.shape}, expected 4 motor commands [p1, d1, p2, d2]"
        )
    out = values.tolist()
    if not all(map(math.isfinite, out)):
        raise ControllerError(name, f"step returned a non-finite command {out}")
    return out


def plugin_squeeze(
    params: GripperParams,
    request: GraspRequest,
    tables: Mapping[str, Mapping[str, Any]],
    sense_of: Callable[[], Proprioception],
    joint_angles: bool = True,
    registry: ControllerRegistry | None = None,
) -> PluginSqueeze | None:
    """The squeeze of ``request``'s plugin controller, built now (when the grasp is asked
    for), or ``None`` for a built-in one. ``tables``: the ``[grasp.<name>]`` tables by name;
    ``joint_angles``: the hand measures its joint angles (not the underactuated variant).

    Raises :class:`RequestRejected` naming ``controller``: an unknown name (``out_of_range``),
    a hand without joint angles (``unsupported``), a plugin that fails to load or to build
    (``controller_error``)."""
    name = request.controller
    if isinstance(name, Controller):
        return None
    registry = registry or default_registry()
    registry.check_grasp(name)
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
    return PluginSqueeze(name, controller, sense_of)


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
