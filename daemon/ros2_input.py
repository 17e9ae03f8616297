"""The ROS 2 face's input, checked as the wire's is: CDR requests decoded in the byte order their
encapsulation header names and refused (:class:`RequestRejected`, ``malformed``) when they are
not the service's message, and a GripperCommand goal's numbers checked like wire fields."""

from __future__ import annotations

import math
from typing import Any

import zenoh

from seagrip.clients.protocol import Code
from seagrip.controllers.errors import RequestRejected
from seagrip.controllers.vocabulary import TORQUE, Number

from . import ros2_types

POSITION = Number("command.position", -0.5, 0.5, "m")
"""The fingertip gap a goal may ask for [m] (the default hand opens to about 0.27 m)."""
ENCAPSULATIONS = {b"\x00\x00": False, b"\x00\x01": True}  # CDR_BE, CDR_LE: little endian?


def grasp_torque(max_effort: float) -> float | None:
    """``max_effort`` as a grasp torque [N*m]: clamped to (0, 1]; ``<= 0`` or not finite is
    ``None`` (the configured default)."""
    if not math.isfinite(max_effort) or max_effort <= 0:
        return None
    return min(float(max_effort), TORQUE.high)


def payload(query: zenoh.Query) -> bytes:
    return b"" if query.payload is None else query.payload.to_bytes()


def decode(data: bytes, type_name: str) -> Any:
    """The CDR request ``data`` as ``type_name``, in the byte order its encapsulation header
    names; :class:`RequestRejected` (``malformed``) for an unknown encapsulation, a body that
    does not decode, or one longer than its message (beyond CDR's alignment padding)."""
    short = type_name.rsplit("/", 1)[-1]
    little = ENCAPSULATIONS.get(data[:2])
    if len(data) < 4 or little is None:
        raise RequestRejected(
            Code.MALFORMED, f"payload: not CDR (encapsulation {data[:4].hex() or 'empty'})"
        )
    try:
        message = ros2_types.deserialize(data, type_name)
        size = len(ros2_types.typestore().serialize_cdr(message, type_name, little_endian=little))
    except Exception as exc:  # rosbags raises several unrelated types for bad bytes
        raise RequestRejected(
            Code.MALFORMED, f"payload: not a {short} ({type(exc).__name__})"
        ) from None
    if len(data) > size + 3:
        raise RequestRejected(
            Code.MALFORMED, f"payload: {len(data)} bytes, a {short} of these fields has {size}"
        )
    return message


def goal_position(value: Any) -> float:
    """A goal's ``command.position`` [m], checked like a wire field (:data:`POSITION`); a
    subnormal value is refused too: it is what a body in the other byte order than its header
    says reads as."""
    position = POSITION.check(float(value))
    if position != 0.0 and abs(position) < 1e-300:
        raise RequestRejected(
            Code.OUT_OF_RANGE,
            f"command.position: {position:g} m is subnormal: is the body's byte order the one "
            "its CDR header says?",
        )
    return position


__all__ = ["ENCAPSULATIONS", "POSITION", "decode", "goal_position", "grasp_torque", "payload"]
