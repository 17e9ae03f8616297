"""The gripper's vocabulary, defined once: names, enums, request fields with their ranges and
defaults, and the typed requests (standard library only).

The supervisor, the sequencer, the wire protocol (``seagrip.clients.protocol``), ``info`` and the
docs all take their names and limits from here, so a field accepted on the wire is accepted by the
controllers, with the same message when it is not. Units are SI (rad, N*m, s).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, ClassVar

from .errors import RequestRejected

JOINT_NAMES: tuple[str, str, str, str] = ("p1", "d1", "p2", "d2")
"""Every vector over joints or actuators is ordered ``[p1, d1, p2, d2]``."""
N_JOINTS = 4
PROXIMAL = (0, 2)
DISTAL = (1, 3)


class Phase(StrEnum):
    """Hand-level phase of the supervisor (``state.phase`` on the wire)."""

    IDLE = "idle"
    APPROACH = "approach"
    SQUEEZE = "squeeze"
    HOLD = "hold"
    TRANSITION = "transition"
    RELEASE = "release"
    STOPPED = "stopped"
    FAULT = "fault"


HALTED_PHASES = (Phase.STOPPED, Phase.FAULT)
"""Phases in which the hand is halted: every motor stays at its measured angle (controller
``halted``) until ``clear_fault``. (Not :attr:`Phase.HOLD`, a grasp that holds an object.)"""


class Outcome(StrEnum):
    """``outcome`` of a ``grasp_done`` event."""

    HOLDING = "holding"
    FAILED = "failed"
    TIMEOUT = "timeout"
    ABORTED = "aborted"


class SeaMode(StrEnum):
    """The three SEA-level modes, per actuator."""

    MOTOR_POSITION = "motor_position"
    PULLEY_POSITION = "pulley_position"
    TORQUE = "torque"


class GraspType(StrEnum):
    FINGERTIP = "fingertip"
    ENVELOP = "envelop"


class Controller(StrEnum):
    """What drives the hand (``state.controller``): the two grasp controllers, streamed SEA
    setpoints, the open pose, the halt after an e-stop or a fault (every motor kept at its
    measured angle), or the commands the servos already held when the daemon started (a grasp
    adopted across a restart)."""

    MIMO = "mimo"
    TORQUE_RATIO = "torque_ratio"
    SEA = "sea"
    OPEN = "open"
    HALTED = "hold"  # the wire value of protocol v1 (the halt of stopped and fault)
    ADOPTED = "adopted"


GRASP_CONTROLLERS = (Controller.MIMO, Controller.TORQUE_RATIO)
"""The built-in squeeze controllers; a grasp may also name a plugin controller
(:data:`CONTROLLER_NAME`, registered by another package: ``seagrip.controllers.registry``)."""
RESERVED_CONTROLLER_NAMES = frozenset(
    {c.value for c in Controller} | {"ftr", "ua", "transition", "torque"}
)
"""Names no plugin may take: every ``state.controller`` value and the scenario label kinds."""
CONTROLLER_NAME = re.compile(r"[a-z][a-z0-9_]{0,63}")
"""A plugin controller's name: lowercase letters, digits and ``_``, a letter first, <= 64."""


def plugin_name_problem(name: object) -> str | None:
    """Why ``name`` cannot be a plugin controller's name, or ``None`` when it can."""
    if not isinstance(name, str) or CONTROLLER_NAME.fullmatch(name) is None:
        return f"{shown(name)} is not a controller name ([a-z][a-z0-9_]*, at most 64 characters)"
    if name in RESERVED_CONTROLLER_NAMES:
        return f"{name!r} is a built-in name"
    return None


class Verb(StrEnum):
    """Requests the supervisor accepts (on the wire, queryables ``seagrip/<id>/cmd/<verb>``)."""

    GRASP = "grasp"
    TRANSITION = "transition"
    RELEASE = "release"
    STOP = "stop"
    SEA = "sea"
    CLEAR_FAULT = "clear_fault"
    MOVE = "move"
    RESET = "reset"


class EventKind(StrEnum):
    """``kind`` of the events the supervisor emits."""

    PHASE = "phase"
    TOUCH = "touch"
    GRASP_DONE = "grasp_done"
    FAULT = "fault"
    FAULT_CLEARED = "fault_cleared"
    ESTOP = "estop"
    LEASE_EXPIRED = "lease_expired"
    LIMIT = "limit"
    REQUEST = "request"  # an accepted request, with its verb
    STARTED = "started"
    OBJECT_LOST = "object_lost"  # it was grasped and is no longer
    GRIP_LOST = "grip_lost"  # a hold's grip force fell below a share of where the grasp put it
    STALLED = "stalled"  # the fingers stopped short of where they were sent
    POSE_REACHED = "pose_reached"  # the open controller reached its pose (after release, move)
    RESET = "reset"  # the sim scene was set up again
    SLOW_LOOP = "slow_loop"  # the loop ran under its minimum rate for a window
    RECORDER_FAILED = "recorder_failed"  # the daemon's flight recorder could not write a file


class Code(StrEnum):
    """Why a request was refused (``error.code`` of a reply)."""

    MALFORMED = "malformed"  # payload is not msgpack, or not a map
    BAD_VERSION = "bad_version"  # "v" missing or not the protocol version
    UNKNOWN_VERB = "unknown_verb"
    UNKNOWN_FIELD = "unknown_field"
    MISSING_FIELD = "missing_field"
    BAD_TYPE = "bad_type"  # wrong type, NaN or inf
    OUT_OF_RANGE = "out_of_range"
    WRONG_PHASE = "wrong_phase"  # not allowed in the current phase
    FAULT = "fault"  # in fault; clear_fault first
    FAULT_PERSISTS = "fault_persists"  # clear_fault while the cause is still present
    BAD_KEY = "bad_key"  # selector with wildcards or an invalid id
    BUSY = "busy"  # request queue full
    TOO_LARGE = "too_large"  # request payload over the daemon's MAX_REQUEST_BYTES, not decoded
    SHUTTING_DOWN = "shutting_down"
    EXPIRED = "expired"  # it would be applied after its `expires` (plus the clock skew allowed)
    UNSUPPORTED = "unsupported"  # the driver cannot do this (reset on real hardware)
    # the client's and the CLI's own failures (the daemon never sends these)
    TRANSPORT = "transport"  # zenoh answered the query with an error
    NOT_CONNECTED = "not_connected"  # no daemon at the endpoint
    UNKNOWN_ID = "unknown_id"  # a daemon is there, not with this id
    TIMEOUT = "timeout"  # no reply, state or outcome in time
    USAGE = "usage"  # the command line is wrong
    NOT_HOLDING = "not_holding"  # a grasp or transition ended without holding
    STALLED = "stalled"  # a move or release stopped short of its pose (an object in the way)
    ERROR = "error"  # any other failure of a command
    CONTROLLER_ERROR = "controller_error"  # a plugin controller failed (to load, or to start)


# --- request fields -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Number:
    """A numeric request field: ``low`` to ``high`` [unit], ``low`` itself excluded if
    ``low_open``. :meth:`check` is the one validator of the field."""

    name: str
    low: float
    high: float
    unit: str
    default: float | None = None
    low_open: bool = False

    def check(self, value: Any, label: str | None = None) -> float:
        """``value`` as a float; raises :class:`RequestRejected` (``bad_type`` or
        ``out_of_range``) naming the field."""
        name = label or self.name
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise RequestRejected(
                Code.BAD_TYPE, f"{name}: expected a number, got {_type(value)}", name
            )
        value = float(value)
        if not math.isfinite(value):
            raise RequestRejected(Code.BAD_TYPE, f"{name}: must be finite, got {value}", name)
        if value < self.low or value > self.high or (self.low_open and value == self.low):
            raise RequestRejected(
                Code.OUT_OF_RANGE, f"{name}: {value:g} outside {self.interval}", name
            )
        return value

    @property
    def interval(self) -> str:
        """``(0, 1] N*m`` style text of the accepted range."""
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}] {self.unit}".strip()

    def describe(self) -> dict[str, Any]:
        """What ``info`` shows of this field."""
        return {
            "min": self.low,
            "max": self.high,
            "min_exclusive": self.low_open,
            "unit": self.unit,
            "default": self.default,
        }


def _type(value: Any) -> str:
    return "nil" if value is None else type(value).__name__


SHOWN = 60  # characters of a bad value that an error message repeats


def shown(value: Any) -> str:
    """``repr(value)``, cut to :data:`SHOWN` characters: a refusal never echoes a huge input."""
    text = repr(value)
    return text if len(text) <= SHOWN else f"{text[: SHOWN - 15]}... ({len(text)} chars)"


RATIO = Number("ratio", 0.0, 2.0, "", default=0.5, low_open=True)
"""Distal / proximal joint torque ratio [-] (torque ratio control, transitions, the underactuated
variant's pulley ratio; for an enveloping MIMO grasp the ratio of its reference torques)."""
TORQUE = Number("torque", 0.0, 1.0, "N*m", default=None, low_open=True)
"""Grasp torque [N*m]: the proximal squeeze torque (torque ratio) or MIMO's reference torque.
1 N*m is the joint torque of the default servo at stall; no default: the configured one."""
DISTAL_ANGLE = Number("distal_angle", 0.0, math.pi / 2, "rad", default=0.0)
"""Distal joint angle at touch [rad] (the paper's 0, 30 and 60 degrees)."""
LEASE = Number("lease", 0.01, 10.0, "s", default=None)
"""Validity of streamed SEA setpoints [s]; no default: the daemon's ``safety.lease_s``."""
SETPOINTS: Mapping[SeaMode, Number] = {
    SeaMode.MOTOR_POSITION: Number("setpoint", -3.2, 3.2, "rad"),
    SeaMode.PULLEY_POSITION: Number("setpoint", -3.2, 3.2, "rad"),
    SeaMode.TORQUE: Number("setpoint", -1.0, 1.0, "N*m"),  # joint torque
}
APERTURE = Number("aperture", 0.0, 0.3, "m")
"""Distance between the fingertip pads [m] (``move``: the pre-shape to reach)."""
SPEED = Number("speed", 0.0, 0.5, "m/s", default=0.05, low_open=True)
"""How fast the aperture changes during a ``move`` [m/s]."""
LOCATION = Number("location", 0.03, 0.2, "m")
"""Object centre from the palm face, on the centre line [m] (``reset``)."""
FRICTION = Number("friction", 0.05, 3.0, "")
"""Fingertip pad friction coefficient [-] (``reset``)."""
EXPIRES = Number("expires", 0.0, 1e11, "s", low_open=True)
"""When a request's sender stops waiting for its reply [s, UNIX time]: the daemon refuses
(``expired``) a request it would apply later than this plus its ``safety.clock_skew_s``."""
REQUEST_FIELDS: Mapping[str, Number] = {
    f.name: f for f in (RATIO, TORQUE, DISTAL_ANGLE, LEASE, APERTURE, SPEED, LOCATION, FRICTION)
}


def _choice(name: str, value: Any, choices: type[StrEnum] | tuple[StrEnum, ...]) -> str:
    if not isinstance(value, str):
        raise RequestRejected(Code.BAD_TYPE, f"{name}: expected a string, got {_type(value)}", name)
    names = [str(c) for c in choices]
    if value not in names:
        raise RequestRejected(
            Code.OUT_OF_RANGE, f"{name}: {shown(value)} is not one of {', '.join(names)}", name
        )
    return value


# --- typed requests -----------------------------------------------------------------------------
class Request:
    """A validated request. ``from_fields`` builds one from a decoded map (the wire's path)."""

    verb: ClassVar[Verb]
    fields: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_fields(cls, message: Mapping[str, Any]) -> Request:
        """Validate a map of fields (``v`` is ignored); unknown fields are refused."""
        for name in message:
            if not isinstance(name, str):
                raise RequestRejected(Code.BAD_TYPE, f"{cls.verb}: field names must be strings")
            if name != "v" and name not in cls.fields:
                allowed = ", ".join(cls.fields) or "none"
                label = name if len(name) <= SHOWN else shown(name)
                raise RequestRejected(
                    Code.UNKNOWN_FIELD,
                    f"{label}: unknown field for {cls.verb} (allowed: {allowed})",
                    name[:SHOWN],
                )
        return cls(**{k: v for k, v in message.items() if k != "v"})

    def to_fields(self) -> dict[str, Any]:
        """The request as a map of its fields (what the wire sends)."""
        return {name: _plain(getattr(self, name)) for name in self.fields}


def _plain(value: Any) -> Any:
    if isinstance(value, StrEnum):
        return str(value)
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


@dataclass(frozen=True)
class GraspRequest(Request):
    """Grasp what is between the fingers.

    type: ``fingertip`` | ``envelop``. controller: ``mimo`` | ``torque_ratio`` (the squeeze),
    or a plugin controller's name (:data:`CONTROLLER_NAME`; the supervisor checks that it is
    installed). ratio: distal / proximal torque ratio [-] (:data:`RATIO`). torque: grasp
    torque [N*m] (:data:`TORQUE`), ``None`` for the configured default. distal_angle: distal
    joint angle at touch [rad] (:data:`DISTAL_ANGLE`).
    """

    verb: ClassVar[Verb] = Verb.GRASP
    fields: ClassVar[tuple[str, ...]] = ("type", "controller", "ratio", "torque", "distal_angle")

    type: str = GraspType.FINGERTIP
    controller: str = Controller.MIMO
    ratio: float = RATIO.default  # type: ignore[assignment]
    torque: float | None = None
    distal_angle: float = DISTAL_ANGLE.default  # type: ignore[assignment]

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "type", GraspType(_choice("type", self.type, GraspType)))
        set_(self, "controller", _grasp_controller(self.controller))
        set_(self, "ratio", RATIO.check(self.ratio))
        if self.torque is not None:
            set_(self, "torque", TORQUE.check(self.torque))
        set_(self, "distal_angle", DISTAL_ANGLE.check(self.distal_angle))


def _grasp_controller(value: Any) -> Controller | str:
    """A built-in grasp controller as its :class:`Controller`, a plugin's name as the string."""
    if not isinstance(value, str):
        raise RequestRejected(
            Code.BAD_TYPE, f"controller: expected a string, got {_type(value)}", "controller"
        )
    if value in _GRASP_CONTROLLER_VALUES:
        return Controller(value)
    if plugin_name_problem(value) is not None:
        builtins = ", ".join(_GRASP_CONTROLLER_VALUES)
        raise RequestRejected(
            Code.OUT_OF_RANGE,
            f"controller: {shown(value)} is not one of {builtins} or a plugin controller's "
            "name ([a-z][a-z0-9_]*)",
            "controller",
        )
    return value


_GRASP_CONTROLLER_VALUES = tuple(c.value for c in GRASP_CONTROLLERS)


@dataclass(frozen=True)
class TransitionRequest(Request):
    """From ``hold``: joint torque control with distal = ``ratio`` x proximal (enveloping)."""

    verb: ClassVar[Verb] = Verb.TRANSITION
    fields: ClassVar[tuple[str, ...]] = ("ratio",)

    ratio: float = RATIO.default  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "ratio", RATIO.check(self.ratio))


@dataclass(frozen=True)
class ReleaseRequest(Request):
    """Open the hand (an unfinished grasp ends ``aborted``)."""

    verb: ClassVar[Verb] = Verb.RELEASE


@dataclass(frozen=True)
class StopRequest(Request):
    """E-stop: hold every motor where it is measured until ``clear_fault``."""

    verb: ClassVar[Verb] = Verb.STOP


@dataclass(frozen=True)
class ClearFaultRequest(Request):
    """Leave ``stopped`` or ``fault`` for ``idle`` (the cause must be gone)."""

    verb: ClassVar[Verb] = Verb.CLEAR_FAULT


@dataclass(frozen=True)
class SeaRequest(Request):
    """Stream SEA-level modes and setpoints, valid for ``lease`` [s].

    modes [4]: a :class:`SeaMode` value or ``None`` (keep); setpoints [4]: a number in the
    mode's units (motor or pulley rad, joint torque N*m) or ``None`` (keep); a setpoint needs
    its mode. lease: :data:`LEASE`, ``None`` for the daemon's default.
    """

    verb: ClassVar[Verb] = Verb.SEA
    fields: ClassVar[tuple[str, ...]] = ("modes", "setpoints", "lease")

    modes: tuple[str | None, ...] | None = None
    setpoints: tuple[float | None, ...] | None = None
    lease: float | None = None

    def __post_init__(self) -> None:
        if self.setpoints is None:
            raise RequestRejected(Code.MISSING_FIELD, "setpoints: required", "setpoints")
        setpoints = _four("setpoints", self.setpoints)
        modes = [None] * N_JOINTS if self.modes is None else _four("modes", self.modes)
        out_modes: list[SeaMode | None] = []
        out_setpoints: list[float | None] = []
        for name, mode, setpoint in zip(JOINT_NAMES, modes, setpoints, strict=True):
            if mode is not None:
                mode = SeaMode(_choice(f"modes[{name}]", mode, SeaMode))
            out_modes.append(mode)
            if setpoint is None:
                out_setpoints.append(None)
            elif mode is None:
                raise RequestRejected(
                    Code.MISSING_FIELD, f"modes[{name}]: a setpoint needs its mode", "modes"
                )
            else:
                out_setpoints.append(SETPOINTS[mode].check(setpoint, f"setpoints[{name}]"))
        object.__setattr__(self, "modes", tuple(out_modes))
        object.__setattr__(self, "setpoints", tuple(out_setpoints))
        if self.lease is not None:
            object.__setattr__(self, "lease", LEASE.check(self.lease))


@dataclass(frozen=True)
class MoveRequest(Request):
    """Pre-shape the open hand: move to ``aperture`` [m] between the fingertip pads at ``speed``
    [m/s] (in ``idle``; the supervisor clamps to what the fingers reach and says so)."""

    verb: ClassVar[Verb] = Verb.MOVE
    fields: ClassVar[tuple[str, ...]] = ("aperture", "speed")

    aperture: float | None = None
    speed: float = SPEED.default  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.aperture is None:
            raise RequestRejected(Code.MISSING_FIELD, "aperture: required", "aperture")
        object.__setattr__(self, "aperture", APERTURE.check(self.aperture))
        object.__setattr__(self, "speed", SPEED.check(self.speed))


OBJECT_FIELDS = ("name", "shape", "diameter", "size_x", "size_y", "sides", "mass", "yaw_deg")
"""Keys of a custom object, as in a scenario file's ``[[objects]]`` table."""


@dataclass(frozen=True)
class ResetRequest(Request):
    """Set the simulated scene up again (sim driver only).

    object: a paper object's name, ``"none"`` (an empty table), or a table of
    :data:`OBJECT_FIELDS` (a custom shape as in scenario files); ``None`` keeps the current one.
    location [m] (:data:`LOCATION`) and friction (:data:`FRICTION`): ``None`` keeps them.
    The sim checks the object's shape and sizes when it builds it.
    """

    verb: ClassVar[Verb] = Verb.RESET
    fields: ClassVar[tuple[str, ...]] = ("object", "location", "friction")

    object: str | Mapping[str, Any] | None = None
    location: float | None = None
    friction: float | None = None

    def __post_init__(self) -> None:
        obj = self.object
        if isinstance(obj, Mapping):
            for key, value in obj.items():
                if key not in OBJECT_FIELDS:
                    raise RequestRejected(
                        Code.UNKNOWN_FIELD,
                        f"object.{shown(key)}: unknown key (allowed: {', '.join(OBJECT_FIELDS)})",
                        "object",
                    )
                if not isinstance(value, str | int | float) or isinstance(value, bool):
                    raise RequestRejected(
                        Code.BAD_TYPE, f"object.{key}: expected a number or a string", "object"
                    )
            object.__setattr__(self, "object", dict(obj))
        elif obj is not None and not isinstance(obj, str):
            raise RequestRejected(
                Code.BAD_TYPE, f"object: expected a name or a table, got {_type(obj)}", "object"
            )
        if self.location is not None:
            object.__setattr__(self, "location", LOCATION.check(self.location))
        if self.friction is not None:
            object.__setattr__(self, "friction", FRICTION.check(self.friction))


def _four(name: str, value: Any) -> list:
    if not isinstance(value, list | tuple) or len(value) != N_JOINTS:
        raise RequestRejected(
            Code.BAD_TYPE, f"{name}: expected a list of {N_JOINTS} ([p1, d1, p2, d2])", name
        )
    return list(value)


REQUESTS: Mapping[str, type[Request]] = {
    cls.verb.value: cls
    for cls in (
        GraspRequest,
        TransitionRequest,
        ReleaseRequest,
        StopRequest,
        ClearFaultRequest,
        SeaRequest,
        MoveRequest,
        ResetRequest,
    )
}


def request_from_fields(verb: str, message: Mapping[str, Any]) -> Request:
    """The typed request of ``verb`` from a decoded map; raises :class:`RequestRejected`."""
    cls = REQUESTS.get(verb) if isinstance(verb, str) else None
    if cls is None:
        raise RequestRejected(
            Code.UNKNOWN_VERB, f"verb: {shown(verb)} is not one of {', '.join(REQUESTS)}"
        )
    return cls.from_fields(message)


def describe_requests() -> dict[str, Any]:
    """Every numeric request field's range and default (shown by ``info``)."""
    out: dict[str, Any] = {name: spec.describe() for name, spec in REQUEST_FIELDS.items()}
    out["setpoints"] = {str(mode): spec.describe() for mode, spec in SETPOINTS.items()}
    return out
