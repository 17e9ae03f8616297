"""The open controller's pose: where the idle hand goes (the open pose, or a ``move``'s
pre-shape), how fast each motor gets there, and whether the joints arrived.

The motor setpoints (motor position mode) ramp toward the pose's motor commands at its rates;
once they are there, the joints are watched: ``pose_reached`` when every joint is within
:data:`POSE_TOLERANCE` of the angle the pose gives and still, ``stalled`` when one is not
:data:`POSE_SETTLE_S` after its command arrived (something blocks it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .base import Proprioception
from .hand_state import aperture, fingertips
from .params import GripperParams
from .sea_modes import SeaModes
from .vocabulary import JOINT_NAMES, EventKind, SeaMode

POSE_TOLERANCE = 0.01  # [rad] a joint this close to the pose's angle ...
POSE_STILL = 0.05  # [rad/s] ... and this slow is there; one still off ...
POSE_SETTLE_S = 1.0  # [s] ... this long after its command arrived is stalled


class OpenPose:
    """The pose the open controller holds. ``open_pose`` [rad]: motor commands of the open
    pose; ``open_speed`` [rad/s]: the motors' speed toward it."""

    def __init__(self, params: GripperParams, open_pose: Sequence[float], open_speed: float):
        self.params = params
        self.open_pose = list(open_pose)  # [rad]
        self.open_speed = open_speed  # [rad/s]
        self.go(None)

    def go(
        self,
        request: int | None,
        target: Sequence[float] | None = None,
        joints: Sequence[float] | None = None,
        rates: Sequence[float] | None = None,
    ) -> None:
        """Head for the open pose, or for ``target`` (motor commands [rad]) that give the joint
        angles ``joints`` [rad] at the motor ``rates`` [rad/s]; ``request``: the id the
        ``pose_reached`` or ``stalled`` event carries."""
        self.target = list(self.open_pose if target is None else target)  # [rad]
        self.joints = list(self.params.joint_lower if joints is None else joints)  # [rad]
        self.rates = [self.open_speed] * 4 if rates is None else list(rates)  # [rad/s]
        self.request = request
        self._settling = -1.0  # [s] since the commands arrived (-1: not yet)
        self._done = False

    @property
    def at_open(self) -> bool:
        """The pose is the open pose (not a pre-shape)."""
        return self.target == self.open_pose

    def ramp(
        self, modes: SeaModes, sense: Proprioception, dt: float
    ) -> tuple[str, dict[str, Any]] | None:
        """One tick of ``dt`` [s]: move ``modes``' setpoints toward the pose, or watch the
        joints arrive. Returns the event (kind, details) of the tick that decides, else None."""
        if self._done:
            return None
        current = modes.setpoints
        if current != self.target:
            step = [
                c + min(max(o - c, -r * dt), r * dt)
                for c, o, r in zip(current, self.target, self.rates, strict=True)
            ]
            modes.set_all([SeaMode.MOTOR_POSITION] * 4, step)
            return None
        self._settling = 0.0 if self._settling < 0 else self._settling + dt
        q = sense.q
        off = [
            n
            for n, qi, want in zip(JOINT_NAMES, q, self.joints, strict=True)
            if abs(qi - want) > POSE_TOLERANCE
        ]
        if not off and max(map(abs, sense.qd)) < POSE_STILL:
            self._done = True
            return EventKind.POSE_REACHED, {
                "aperture": aperture(self.params, fingertips(self.params, q))
            }
        if self._settling >= POSE_SETTLE_S:
            self._done = True
            return EventKind.STALLED, {"joints": off}
        return None
