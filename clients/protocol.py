"""Wire protocol v1 of seagripd: key expressions, field names, encoding and request parsing.

This module is the ONE definition of the protocol (``docs/protocol.md`` documents it for other
languages). Names, codes, ranges and the request validators come from the domain vocabulary
(:mod:`seagrip.controllers.vocabulary`); this module adds the keys and the encoding. It imports
only the standard library, msgpack and that vocabulary, so the client, the daemon and any tool
share it without pulling in numpy, drivers or the simulator.

Every payload is a msgpack map carrying ``"v": 1``. Units are SI (rad, rad/s, N*m, s).
A bad request raises :class:`~seagrip.controllers.errors.RequestRejected` with a code from
:class:`Code` and a message naming the field.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from enum import StrEnum
from typing import Any

import msgpack

from seagrip.controllers.errors import RequestRejected
from seagrip.controllers.vocabulary import (
    EXPIRES,
    JOINT_NAMES,
    N_JOINTS,
    Code,
    EventKind,
    Outcome,
    Phase,
    Request,
    Verb,
    request_from_fields,
    shown,
)

__all__ = [
    "DEFAULT_ENDPOINT",
    "DEFAULT_ID",
    "JOINT_NAMES",
    "MAX_REQUEST_BYTES",
    "N_JOINTS",
    "VERSION",
    "Code",
    "EventKind",
    "F",
    "Key",
    "Outcome",
    "Phase",
    "Verb",
    "cmd_key",
    "decode",
    "encode",
    "error_reply",
    "expires_after",
    "key",
    "ok_reply",
    "parse_command",
    "parse_request",
    "valid_id",
]

VERSION = 1
DEFAULT_ID = "gripper"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where seagripd listens by default (loopback only) and where clients connect by default."""


# --- key expressions --------------------------------------------------------------------------
class Key(StrEnum):
    """Suffixes of the key expressions under ``seagrip/<id>/``."""

    STATE = "state"
    EVENT = "event"
    STATS = "stats"
    ALIVE = "alive"
    INFO = "info"
    CMD = "cmd"
    RECORDER = "recorder"  # the flight recorder (queryable)
    SCENE = "scene"  # the simulated scene (queryable, sim driver only)


def valid_id(gripper_id: str) -> bool:
    """A gripper id is one non-empty key chunk without wildcards or separators."""
    return (
        isinstance(gripper_id, str)
        and gripper_id != ""
        and not any(c in gripper_id for c in "/*$?#@ ")
    )


def key(gripper_id: str, suffix: Key | str) -> str:
    """``seagrip/<id>/<suffix>``."""
    if not valid_id(gripper_id):
        raise RequestRejected(Code.BAD_KEY, f"id: invalid gripper id {gripper_id!r}")
    return f"seagrip/{gripper_id}/{suffix}"


def cmd_key(gripper_id: str, verb: Verb | str) -> str:
    """``seagrip/<id>/cmd/<verb>``."""
    return key(gripper_id, f"{Key.CMD}/{verb}")


# --- field names (maps on the wire) -----------------------------------------------------------
class F(StrEnum):
    """Every field name used on the wire."""

    V = "v"
    # state
    SEQ = "seq"
    T = "t"
    PHASE = "phase"
    CONTROLLER = "controller"
    SEA_MODES = "sea_modes"
    Q = "q"
    QD = "qd"
    TAU = "tau"
    MOTOR = "motor"
    PULLEY = "pulley"
    CMD = "cmd"
    LIMITED = "limited"
    LEASE = "lease"
    FAULT = "fault"
    REQUEST = "request"
    APERTURE = "aperture"  # [m] between the fingertip pads
    FINGERTIPS = "fingertips"  # [[x, y], [x, y]] [m], palm frame
    GRIP_FORCE = "grip_force"  # [N] squeeze force estimate
    GRASPED = "grasped"  # the supervisor holds an object
    # event
    KIND = "kind"
    OUTCOME = "outcome"
    REASON = "reason"
    STAGE = "stage"
    JOINTS = "joints"
    # replies and errors
    OK = "ok"
    ERROR = "error"
    CODE = "code"
    MESSAGE = "message"
    APPLIED_SEQ = "applied_seq"
    ALREADY_OPEN = "already_open"
    # grasp request
    TYPE = "type"
    RATIO = "ratio"
    TORQUE = "torque"
    DISTAL_ANGLE = "distal_angle"
    # sea request
    MODES = "modes"
    SETPOINTS = "setpoints"
    # move and reset requests
    SPEED = "speed"
    OBJECT = "object"
    LOCATION = "location"
    FRICTION = "friction"
    EXPIRES = "expires"  # [s] UNIX time after which a request must not be applied
    # stats
    RATE_HZ = "rate_hz"
    MEASURED_RATE_HZ = "measured_rate_hz"
    PERIOD_US = "period_us"
    EXEC_US = "exec_us"
    LATENESS_US = "lateness_us"
    OVERRUNS = "overruns"
    MISSED = "missed"
    TICKS = "ticks"
    WINDOW_S = "window_s"
    REQUESTS = "requests"
    REJECTED = "rejected"
    DROPPED = "dropped"
    LOG_DROPPED = "log_dropped"  # log lines dropped because stderr was not read fast enough
    LOG_SUMMARISED = "log_summarised"  # refused requests counted in a summary line, not one each
    UPTIME_S = "uptime_s"


# --- encoding ---------------------------------------------------------------------------------
def encode(message: Mapping[str, Any]) -> bytes:
    """msgpack bytes of ``message`` with ``"v": 1`` added."""
    return msgpack.packb({F.V.value: VERSION, **message}, use_bin_type=True)


MAX_REQUEST_BYTES = 64 * 1024
"""The largest request payload the daemon decodes; a larger one is refused (``too_large``)."""
REQUEST_LIMITS = {  # msgpack unpack limits for requests (no request field comes near them)
    "max_str_len": 4096,
    "max_bin_len": 4096,
    "max_array_len": 256,
    "max_map_len": 64,
    "max_ext_len": 0,
}


def decode(
    payload: bytes | bytearray | memoryview | None,
    *,
    allow_empty: bool = False,
    limits: Mapping[str, int] | None = None,
) -> dict:
    """Decode one wire map; raise :class:`RequestRejected` (``malformed``/``bad_version``).

    ``allow_empty``: an empty payload counts as an empty request ``{"v": 1}``.
    ``limits``: msgpack unpack limits (``max_str_len`` ...; :data:`REQUEST_LIMITS` for requests;
    none for the daemon's own maps, e.g. a recording's MCAP bin).
    """
    if payload is None or len(payload) == 0:
        if allow_empty:
            return {F.V.value: VERSION}
        raise RequestRejected(Code.MALFORMED, "payload: empty")
    try:
        message = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True, **(limits or {}))
    except Exception as exc:  # msgpack raises several unrelated types
        # msgpack's messages name sizes, never the input, but stay short (StackError: none)
        why = str(exc)[:200] or type(exc).__name__
        raise RequestRejected(Code.MALFORMED, f"payload: not msgpack ({why})") from None
    if not isinstance(message, dict):
        raise RequestRejected(
            Code.MALFORMED, f"payload: expected a map, got {type(message).__name__}"
        )
    version = message.get(F.V.value)
    if type(version) is not int or version != VERSION:  # true == 1 in Python: not a version
        raise RequestRejected(Code.BAD_VERSION, f"v: expected {VERSION}, got {shown(version)}")
    return message


def ok_reply(**fields: Any) -> dict[str, Any]:
    return {F.OK.value: True, **fields}


def error_reply(code: str, message: str) -> dict[str, Any]:
    return {F.OK.value: False, F.ERROR.value: {F.CODE.value: str(code), F.MESSAGE.value: message}}


def parse_command(
    verb: str, payload: bytes | bytearray | memoryview | None
) -> tuple[Request, float | None]:
    """Decode and validate one command payload: its typed request (an empty payload is an empty
    request) and its ``expires`` [s, UNIX time; None: never]. Raises :class:`RequestRejected`
    naming the field."""
    if verb not in Verb.__members__.values():
        request_from_fields(verb, {})  # raises unknown_verb before looking at the payload
    if payload is not None and len(payload) > MAX_REQUEST_BYTES:
        raise RequestRejected(
            Code.TOO_LARGE, f"payload: {len(payload)} bytes, more than {MAX_REQUEST_BYTES}"
        )
    message = decode(payload, allow_empty=True, limits=REQUEST_LIMITS)
    expires = message.pop(F.EXPIRES.value, None)
    if expires is not None:
        expires = EXPIRES.check(expires)
    return request_from_fields(verb, message), expires


def parse_request(verb: str, payload: bytes | bytearray | memoryview | None) -> Request:
    """The typed request of one command payload (:func:`parse_command` without ``expires``)."""
    return parse_command(verb, payload)[0]


def expires_after(timeout: float) -> float:
    """The ``expires`` of a request sent now whose sender waits ``timeout`` [s] for its reply:
    this host's UNIX time plus the timeout."""
    return time.time() + timeout
