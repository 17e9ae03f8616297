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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .base import Proprioception
from .checks import four
from .errors import ConfigError
from .params import DEFAULT_PARAMS, GripperParams
from .sea import SeaModel
from .vocabulary import JOINT_NAMES

TORQUE_LIMIT_FRACTION = (
    1.2  # [-] of the stall joint torque; > 1 lets controllers saturate the servo
)
JOINT_MARGIN = 0.05  # [rad] beyond the upper joint limit before flexion is refused
# Bad readings in a row before a fault. A reading is bad when the bus's retries did not give a
# valid answer within the tick (a dropped or corrupted packet), and with a few percent of those
# (a noisy cable) runs of 3 come every minute at 500 Hz, of 10 practically never; a tick on a
# bad reading holds the command, as the fault does, so the wait costs no safety: 20 ms at 500 Hz.
STALE_TICKS = 10


@dataclass(frozen=True)
class SafetyConfig:
    """The supervisor's safety settings (the daemon's ``[safety]`` table).

    lease_s: default validity of streamed SEA setpoints [s]; max_lease_s: the longest lease a
    request may ask for [s]; max_motor_speed: motor command slew limit [rad/s];
    torque_limit_fraction: joint torque cap as a fraction of the stall torque [-];
    joint_margin: beyond the upper joint limit before flexion is refused [rad]; stale_ticks: bad
    readings in a row that fault; open_speed: motor speed of the move to the open pose [rad/s];
    on_shutdown: what a daemon that stops leaves (one of :data:`ON_SHUTDOWN`: ``hold`` keeps
    the servos holding their last commands, so a restart adopts a held object; ``open`` opens
    the hand first, then turns torque off; ``torque_off`` turns torque off at once);
    adopt_torque: a (re)started supervisor whose servos hold a joint torque this far above what
    the extension spring needs takes it for a held object and keeps holding [N*m].
    """

    lease_s: float = 0.5
    max_lease_s: float = 5.0
    max_motor_speed: float = DEFAULT_PARAMS.servo.max_speed
    torque_limit_fraction: float = TORQUE_LIMIT_FRACTION
    joint_margin: float = JOINT_MARGIN
    stale_ticks: int = STALE_TICKS
    open_speed: float = 1.5
    on_shutdown: str = "hold"
    adopt_torque: float = 0.1
    clock_skew_s: float = 0.25  # [s] a request applied this long after its `expires` is refused

    def __post_init__(self) -> None:
        if self.on_shutdown not in ON_SHUTDOWN:
            raise ConfigError(
                "safety.on_shutdown",
                f"{self.on_shutdown!r}; choose one of {', '.join(map(repr, ON_SHUTDOWN))}",
            )
        torque = self.adopt_torque
        if isinstance(torque, bool) or not isinstance(torque, int | float):
            raise ConfigError("safety.adopt_torque", f"expected a number, got {torque!r}")
        if not 0.01 <= torque <= 1.0:
            raise ConfigError("safety.adopt_torque", f"{torque} outside [0.01, 1.0] N*m")


ON_SHUTDOWN = ("hold", "open", "torque_off")
"""``safety.on_shutdown`` choices (see :class:`SafetyConfig`)."""


_UNLIMITED = (False, False, False, False)
_new_tuple = tuple.__new__  # Limited._make without its Python-level call (every tick)


class Limited(NamedTuple):
    """The safe motor commands of one tick and what changed them."""

    cmd: list[float]  # [rad] safe motor commands (a new list)
    limited: Sequence[bool]  # per actuator: a limit changed its command (read-only)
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
        motor_min: Sequence[float],
        motor_max: Sequence[float],
        *,
        max_motor_speed: float | None = None,
        torque_limit_fraction: float = TORQUE_LIMIT_FRACTION,
        joint_margin: float = JOINT_MARGIN,
    ):
        self.model = model
        self.motor_min = four("motor_min", motor_min)  # [rad]
        self.motor_max = four("motor_max", motor_max)  # [rad]
        self.max_motor_speed = (
            params.servo.max_speed if max_motor_speed is None else max_motor_speed
        )  # [rad/s]
        tau_max = torque_limit_fraction * np.asarray(params.max_joint_torque)
        self.tau_max = tau_max.tolist()  # [N*m]
        self.joint_upper = [q + joint_margin for q in params.joint_upper]  # [rad]
        self.max_deflection = (tau_max / model.torque_per_deflection).tolist()  # [rad]
        self._bounds = (  # the four lists in one tuple, for the tick's fast path
            *self.max_deflection,
            *self.motor_min,
            *self.motor_max,
            *self.joint_upper,
        )

    def clip(self, cmd: Sequence[float]) -> list[float]:
        """``cmd`` [rad] clipped into the actuators' range, as a new list."""
        return [
            lo if c < lo else (hi if c > hi else float(c))
            for c, lo, hi in zip(cmd, self.motor_min, self.motor_max, strict=True)
        ]

    def limit(
        self,
        wanted: list[float],
        sense: Proprioception,
        last: list[float],
        dt: float,
        slew: bool = True,
    ) -> Limited:
        """The wanted commands [rad] through the limits, given the measured state ``sense``,
        the previous commands [rad] and the tick ``dt`` [s]."""
        step = self.max_motor_speed * dt
        # the common tick: every command inside every limit, returned unchanged (one pass of
        # comparisons on unpacked floats; any NaN compares False and takes the full path)
        w0, w1, w2, w3 = wanted
        l0, l1, l2, l3 = last
        p0, p1, p2, p3 = pulley = sense.pulley
        q = sense.q
        d0, d1, d2, d3, lo0, lo1, lo2, lo3, hi0, hi1, hi2, hi3, u0, u1, u2, u3 = self._bounds
        in_slew = not slew or (
            l0 - step <= w0 <= l0 + step
            and l1 - step <= w1 <= l1 + step
            and l2 - step <= w2 <= l2 + step
            and l3 - step <= w3 <= l3 + step
        )
        in_torque = w0 <= p0 + d0 and w1 <= p1 + d1 and w2 <= p2 + d2 and w3 <= p3 + d3
        in_range = lo0 <= w0 <= hi0 and lo1 <= w1 <= hi1 and lo2 <= w2 <= hi2 and lo3 <= w3 <= hi3
        joints_in = q[0] <= u0 and q[1] <= u1 and q[2] <= u2 and q[3] <= u3
        if in_slew and in_torque and in_range and joints_in:
            return _new_tuple(Limited, ([w0, w1, w2, w3], _UNLIMITED, ()))
        motor = sense.motor
        out = [0.0] * 4
        limited = [False] * 4
        reasons: list[str] = []
        for i in range(4):
            c = self._limit_one(
                i, wanted[i], q[i], motor[i], pulley[i], last[i], step, slew, reasons
            )
            out[i] = c
            limited[i] = not (abs(c - wanted[i]) <= 1e-12)
        return Limited(out, limited, tuple(reasons))

    def _limit_one(
        self,
        i: int,
        c: float,
        q: float,
        motor: float,
        pulley: float,
        previous: float,
        step: float,
        slew: bool,
        reasons: list[str],
    ) -> float:
        """Actuator ``i``'s command ``c`` [rad] through the limits, in order; appends the
        reasons. (Conditional expressions, not min()/max(): the same values, cheaper.)"""
        if not math.isfinite(c):
            c = previous
            reasons.append(f"non_finite:{JOINT_NAMES[i]}")
        if slew:
            low, high = previous - step, previous + step
            bounded = low if low > c else c  # min(max(c, low), high)
            bounded = high if high < bounded else bounded
            if bounded != c:
                c = bounded
                reasons.append(f"slew:{JOINT_NAMES[i]}")
        if q > self.joint_upper[i]:
            blocked = min(c, motor if motor > previous else previous)
            if blocked != c:
                c = blocked
                reasons.append(f"joint:{JOINT_NAMES[i]}")
        cap = pulley + self.max_deflection[i]
        if c > cap:
            c = cap
            reasons.append(f"torque:{JOINT_NAMES[i]}")
        low, high = self.motor_min[i], self.motor_max[i]
        ranged = low if low > c else c
        ranged = high if high < ranged else ranged
        if ranged != c:
            c = ranged
            reasons.append(f"range:{JOINT_NAMES[i]}")
        return c
