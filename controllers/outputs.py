"""What the supervisor gives out: the state of each tick, its events, the tick's output and
the reply to a request (vectors ``[p1, d1, p2, d2]``, SI units)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from .hand_state import aperture, fingertips, grip_force
from .params import GripperParams


class SupervisorEvent(NamedTuple):
    """Something that happened at tick ``seq`` (time ``t`` [s]); ``request``: the id of the
    request it belongs to, if any."""

    t: float
    seq: int
    kind: str
    request: int | None
    details: Mapping[str, Any]


class GripperState(NamedTuple):
    """The state snapshot of one tick (vectors ``[p1, d1, p2, d2]``, SI units)."""

    seq: int  # tick counter
    t: float  # [s] time of the tick
    phase: str
    controller: str
    sea_modes: list[str]  # what drives each actuator
    q: list[float]  # [rad] joint angles
    qd: list[float]  # [rad/s] joint velocities
    tau: list[float]  # [N*m] joint torques
    motor: list[float]  # [rad] measured motor angles
    pulley: list[float]  # [rad] measured pulley angles
    cmd: list[float]  # [rad] the motor command of this tick
    limited: list[bool]  # a safety limit changed this actuator's command
    lease: float | None  # [s] left of the streamed setpoints' lease
    request: int | None  # the grasp in progress
    fault: dict[str, str] | None  # {"code", "message"} while in fault
    grasped: bool  # a grasp holds an object (phase hold or transition)


def gripper_fields(
    params: GripperParams, q: Sequence[float], tau: Sequence[float]
) -> dict[str, Any]:
    """The gripper-level fields that follow from a state's joint angles ``q`` [rad] and torques
    ``tau`` [N*m]:
    ``aperture`` [m] between the fingertip pads, ``fingertips`` [[x, y], [x, y]] [m] in the palm
    frame, ``grip_force`` [N] (see :func:`~seagrip.controllers.hand_state.grip_force`).
    Computed where they are published, not in the tick."""
    tips = fingertips(params, q)
    return {
        "aperture": aperture(params, tips),
        "fingertips": [list(tips[0]), list(tips[1])],
        "grip_force": grip_force(params, q, tau, tips),
    }


class TickOutput(NamedTuple):
    """What :meth:`Supervisor.step` returns: the motor command [rad] to write, the state and
    the events of the tick."""

    command: list[float]
    state: GripperState
    events: tuple[SupervisorEvent, ...]


class Reply(NamedTuple):
    """The answer to a request: ``ok`` with ``fields``, or refused with ``code`` and ``message``.
    The events an accepted request emits come out with the next tick's."""

    ok: bool
    fields: Mapping[str, Any]
    code: str | None = None
    message: str | None = None
