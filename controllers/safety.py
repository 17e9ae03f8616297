"""The safety envelope applied to every motor command, every tick.

Limits, in order:

1. **slew**: a command moves at most ``max_motor_speed * dt`` from the previous one (skipped when
   the daemon is freezing motion after an e-stop or a fault: the hold command is the measured
   motor angle, where the servo already is);
2. **joint limits**: a joint flexed beyond its upper limit (plus ``joint_margin``) gets no more
   flexion than last tick;
3. **torque**: the spring deflection implied by the command is capped so that the joint torque
   stays below ``torque_limit_fraction`` of the SEA's stall torque;
4. **motor range**: the command is clipped into the actuator's accepted range.

The result says which actuators were limited, so the daemon can publish it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .base import Proprioception
from .params import DEFAULT_PARAMS, GripperParams
from .sea import SeaModel
from .vocabulary import JOINT_NAMES

TORQUE_LIMIT_FRACTION = (
    1.2  # [-] of the stall joint torque; > 1 lets controllers saturate the servo
)
JOINT_MARGIN = 0.05  # [rad] beyond the upper joint limit before flexion is refused


@dataclass(frozen=True)
class SafetyConfig:
    """The supervisor's safety settings (the daemon's ``[safety]`` table).

    lease_s: default validity of streamed SEA setpoints [s]; max_lease_s: the longest lease a
    request may ask for [s]; max_motor_speed: motor command slew limit [rad/s];
    torque_limit_fraction: joint torque cap as a fraction of the stall torque [-];
    joint_margin: beyond the upper joint limit before flexion is refused [rad]; stale_ticks: bad
    readings in a row that fault; open_speed: motor speed of the move to the open pose [rad/s].
    """

    lease_s: float = 0.5
    max_lease_s: float = 5.0
    max_motor_speed: float = DEFAULT_PARAMS.servo.max_speed
    torque_limit_fraction: float = TORQUE_LIMIT_FRACTION
    joint_margin: float = JOINT_MARGIN
    stale_ticks: int = 3
    open_speed: float = 1.5


class Limited(NamedTuple):
    cmd: np.ndarray  # [rad] safe motor commands
    limited: np.ndarray  # bool [4]: this actuator's command was changed by a limit
    reasons: tuple[str, ...]  # e.g. ("torque:d1",) for the tick that limited


class SafetyLimits:
    """Joint, torque and motor-command limits.

    motor_min/motor_max: actuator command range [rad]; max_motor_speed [rad/s] (default: the
    servo's speed); torque_limit_fraction [-]; joint_margin [rad]. The daemon and the experiment
    runner apply the same limits.
    """

    def __init__(
        self,
        params: GripperParams,
        model: SeaModel,
        motor_min: np.ndarray,
        motor_max: np.ndarray,
        *,
        max_motor_speed: float | None = None,
        torque_limit_fraction: float = TORQUE_LIMIT_FRACTION,
        joint_margin: float = JOINT_MARGIN,
    ):
        self.model = model
        self.motor_min = np.asarray(motor_min, dtype=float)
        self.motor_max = np.asarray(motor_max, dtype=float)
        self.max_motor_speed = (
            params.servo.max_speed if max_motor_speed is None else max_motor_speed
        )  # [rad/s]
        self.tau_max = torque_limit_fraction * np.asarray(params.max_joint_torque)  # [N*m]
        self.joint_upper = np.asarray(params.joint_upper) + joint_margin  # [rad]
        self.max_deflection = self.tau_max / model.torque_per_deflection  # [rad]
        self._joint_upper = self.joint_upper.tolist()
        self._max_deflection = self.max_deflection.tolist()
        self._motor_min = self.motor_min.tolist()
        self._motor_max = self.motor_max.tolist()

    def apply(
        self,
        cmd: np.ndarray,
        sense: Proprioception,
        last_cmd: np.ndarray,
        dt: float,
        *,
        slew: bool = True,
    ) -> Limited:
        """Limit ``cmd`` [rad] given the measured state and the previous command."""
        # Four scalars: plain floats are several times cheaper than a dozen numpy calls.
        wanted = np.asarray(cmd, dtype=float).tolist()
        last = np.asarray(last_cmd, dtype=float).tolist()
        q, motor, pulley = sense.q.tolist(), sense.motor.tolist(), sense.pulley.tolist()
        step = self.max_motor_speed * dt
        out = [0.0] * 4
        limited = [False] * 4
        reasons: list[str] = []
        for i in range(4):
            c = wanted[i]
            if not math.isfinite(c):
                c = last[i]
                reasons.append(f"non_finite:{JOINT_NAMES[i]}")
            if slew:
                bounded = min(max(c, last[i] - step), last[i] + step)
                if bounded != c:
                    c = bounded
                    reasons.append(f"slew:{JOINT_NAMES[i]}")
            if q[i] > self._joint_upper[i]:
                blocked = min(c, max(last[i], motor[i]))
                if blocked != c:
                    c = blocked
                    reasons.append(f"joint:{JOINT_NAMES[i]}")
            cap = pulley[i] + self._max_deflection[i]
            if c > cap:
                c = cap
                reasons.append(f"torque:{JOINT_NAMES[i]}")
            ranged = min(max(c, self._motor_min[i]), self._motor_max[i])
            if ranged != c:
                c = ranged
                reasons.append(f"range:{JOINT_NAMES[i]}")
            out[i] = c
            limited[i] = not (abs(c - wanted[i]) <= 1e-12)
        return Limited(np.array(out), np.array(limited), tuple(reasons))
