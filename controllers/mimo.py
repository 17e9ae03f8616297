"""The MIMO grasping controller of the paper (Chen & Ciocarlie 2018, eq. 2-4).

    c(t) = F u(t) + Kp e(t) + Ki * integral_0^t e dt,      e = u - y

* ``u = [q_des (4), tau_des (4)]``: the joint angles of the initial touch and reference joint
  torques chosen from the maximum motor torques; ``y = [q, tau]`` measured through the SEAs.
* ``F = [I 0]`` feeds the desired joint angles forward. On this gripper joint angle and motor
  angle differ by the linear joint map (``SeaModel.pulley_angle``), so the feed-forward is the
  motor position that holds ``q_des`` with a relaxed spring: ``pulley_angle(F u)``. That is the
  paper's "simple linear conversion"; every other term is eq. 2 literally.
* ``Kp`` (4x8, all entries non-zero) and ``Ki = [K 0]`` have the symmetric structure of eq. 3-4,
  every gain a baseline ``b1..b6`` times a weight ``w1..w4`` (:func:`gain_matrices`). The torque
  half of ``Ki`` is zero: the angles are regulated exactly, the torques only proportionally, and
  the steady-state torques are whatever balances the unknown object.

Practical additions, all standard and documented in ``docs/experiments.md``: the reference
torques ramp from the torques measured at touch to ``tau_des`` over ``ramp_time`` (so the first
command equals the last one sent); the integrator stops integrating any row whose command is
held at a limit (position or slew) in the direction it would push (anti-windup); and, given the
tendons' compliance, the fed-back joint angles are the pulley readings less the tendons' stretch
under the measured torques. The encoders sit on the SEA pulleys, at the actuator end of the
tendons: under tension the reading runs ahead of the joint, and an angle integral regulating the
reading would wind the squeeze back down to the touch torque.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .base import HandController, Proprioception
from .checks import four
from .errors import ConfigError
from .sea import SeaModel
from .vocabulary import PROXIMAL

PAPER_BASELINES: tuple[float, ...] = (0.2, 0.5, 4.0, 8.0, 1.0, 1.0)
"""b1..b6 as published for the paper's hardware (its units, not ours)."""
PAPER_WEIGHTS: tuple[float, ...] = (1.0, 0.3, 1.0, 0.5)
"""w1..w4 as published; kept unchanged on this gripper."""

# Baselines scaled to this gripper's SI units (see docs/experiments.md, "Gains"):
# angle baselines b1, b2 [motor rad / joint rad], torque baselines b3, b4 [motor rad / (N*m)],
# integral baselines b5, b6 [motor rad / (joint rad * s)]. The paper's ratios b2/b1 = 2.5,
# b4/b3 = 2 and b5 = b6 are kept; one scale factor per physical dimension.
DEFAULT_BASELINES: tuple[float, ...] = (0.5, 1.25, 0.2, 0.4, 5.0, 5.0)


@dataclass(frozen=True)
class MimoGains:
    """Baselines ``b1..b6`` and weights ``w1..w4`` of eq. 3-4, plus the practical limits."""

    baselines: tuple[float, ...] = DEFAULT_BASELINES
    weights: tuple[float, ...] = PAPER_WEIGHTS
    ramp_time: float = 0.4  # [s] reference torques ramp from the touch torques to tau_des
    max_command_rate: float = 6.0  # [rad/s] slew limit of each motor command (servo speed)
    motor_min: float | None = None  # [rad] command limits (anti-windup bounds);
    motor_max: float | None = None  # [rad] None: the servo's limits from the parameter set
    yield_band: float | None = None  # [rad] the pose may yield (MimoController docstring):
    # a joint held off its reference by more than this drags the reference along; None or 0:
    # eq. 2 exactly (the grasp sequencer's default is YIELD_BAND; the label mimo-paper runs None)

    def __post_init__(self) -> None:
        _check_vector("mimo.baselines", self.baselines, 6)
        _check_vector("mimo.weights", self.weights, 4)
        if not (math.isfinite(self.ramp_time) and self.ramp_time >= 0):
            raise ConfigError("mimo.ramp_time", f"must be >= 0 s, got {self.ramp_time!r}")
        if not (math.isfinite(self.max_command_rate) and self.max_command_rate > 0):
            raise ConfigError("mimo.max_command_rate", "must be > 0 rad/s")
        if None not in (self.motor_min, self.motor_max) and not self.motor_min < self.motor_max:
            raise ConfigError("mimo.motor_min", "must be below mimo.motor_max")
        band = self.yield_band
        if band is not None and not (
            isinstance(band, int | float) and math.isfinite(band) and 0 <= band <= 1.0
        ):
            raise ConfigError("mimo.yield_band", f"must be in [0, 1] rad (0: off), got {band!r}")

    @classmethod
    def from_mapping(cls, section: dict, base: MimoGains | None = None) -> MimoGains:
        """From a config section ``{"b": [6], "w": [4], "ramp_time": s, ...}``; keys it
        leaves out keep their values in ``base`` (default: these defaults)."""
        known = {"b", "w", "ramp_time", "max_command_rate", "motor_min", "motor_max", "yield_band"}
        for key in section:
            if key not in known:
                raise ConfigError(f"mimo.{key}", f"unknown key; valid: {sorted(known)}")
        kwargs: dict = {}
        for key, name, n in (("b", "baselines", 6), ("w", "weights", 4)):
            if key in section:
                _check_vector(f"mimo.{key}", section[key], n)
                kwargs[name] = tuple(section[key])
        for key in ("ramp_time", "max_command_rate", "motor_min", "motor_max", "yield_band"):
            if key in section:
                value = section[key]
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ConfigError(f"mimo.{key}", f"must be a number, got {value!r}")
                kwargs[key] = value
        return replace(base, **kwargs) if base is not None else cls(**kwargs)


YIELD_BAND = 0.03
"""[rad] the grasp sequencer's MIMO yields its pose beyond this band (chosen on the
development set, fingertip grasps: 0.015, 0.02, 0.03 and 0.05 rad tried; 0.03 the best)."""


def _check_vector(field: str, values: object, n: int) -> None:
    if not isinstance(values, tuple | list) or len(values) != n:
        raise ConfigError(field, f"expected {n} numbers, got {values!r}")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{field}[{i}]", f"must be a finite number, got {v!r}")
        if v <= 0:
            raise ConfigError(f"{field}[{i}]", f"must be > 0 (eq. 3-4 has no zero gain), got {v}")


def tendon_stretch(model: SeaModel, compliance: float) -> np.ndarray:
    """[rad per N*m] of each joint ``[p1, d1, p2, d2]``: how far a tendon of ``compliance``
    [m/N] makes the joint angle inferred from the SEA pulley read above the true one, per N*m
    of joint torque. The encoder sits on the SEA pulley, at the actuator end of the tendon, so
    the joint end lags it by ``compliance * F``, ``F = tau / R_joint``."""
    if not (isinstance(compliance, int | float) and math.isfinite(compliance) and compliance >= 0):
        raise ConfigError("tendon_compliance", f"must be a number >= 0 m/N, got {compliance!r}")
    radii = np.array([model.params.joint(i).pulley_radius for i in range(4)])
    return compliance / radii**2


def gain_matrices(
    baselines: tuple[float, ...], weights: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """``(Kp, Ki)``, both 4x8, in the structure of paper eq. 3 and 4.

    Column ``j`` of the angle (and integral) half uses ``b1`` (``b5``) for a proximal joint and
    ``b2`` (``b6``) for a distal one; of the torque half ``b3``/``b4``. The weight is ``w1``
    (``w3`` in the torque half) on the diagonal, where output and input belong to the same joint,
    and ``w2`` (``w4``) elsewhere. The torque half of ``Ki`` is zero. Raises
    :class:`ConfigError` unless there are 6 baselines and 4 weights, all finite and > 0.
    """
    _check_vector("mimo.baselines", tuple(baselines), 6)
    _check_vector("mimo.weights", tuple(weights), 4)
    b1, b2, b3, b4, b5, b6 = baselines
    w1, w2, w3, w4 = weights
    kp = np.zeros((4, 8))
    ki = np.zeros((4, 8))
    for i in range(4):
        for j in range(4):
            own = i == j
            proximal = j in PROXIMAL
            kp[i, j] = (w1 if own else w2) * (b1 if proximal else b2)
            kp[i, 4 + j] = (w3 if own else w4) * (b3 if proximal else b4)
            ki[i, j] = (w1 if own else w2) * (b5 if proximal else b6)
    return kp, ki


class MimoController(HandController):
    """Eq. 2 in closed loop: holds the touch pose while raising the joint torques.

    ``q_des`` [rad] and ``tau_des`` [N*m] are the two halves of the reference ``u``.
    ``tendon_compliance`` [m/N]: the stretch of the tendons between SEA pulley and joint per
    newton; the joint angles fed back are the pulley readings less that stretch under the
    measured torques (:func:`tendon_stretch`; 0: the readings as they are).

    **A pose that yields** (``gains.yield_band``; None: eq. 2 exactly, the paper's MIMO). When
    the pose held admits no equilibrium (a touch outside the friction cone), the object slips
    and drags the joints away from ``q_des`` while the angle integral winds up against it. With
    a band, a joint that is held off its reference by more than the band drags the reference
    along, so that it stays within the band of the joint: the pose lets go only as far as the
    object moves it, and the integral gives back what it wound up against that motion
    (bumplessly: the command continues from the last one). Where the pose is feasible the
    errors stay inside the band and the controller is eq. 2.
    """

    def __init__(
        self,
        model: SeaModel,
        q_des: np.ndarray,
        tau_des: np.ndarray,
        gains: MimoGains | None = None,
        tendon_compliance: float = 0.0,
    ):
        self.model = model
        self.gains = gains or MimoGains()
        servo = model.params.servo
        self.motor_min = servo.min_angle if self.gains.motor_min is None else self.gains.motor_min
        self.motor_max = servo.max_angle if self.gains.motor_max is None else self.gains.motor_max
        self.kp, self.ki = gain_matrices(self.gains.baselines, self.gains.weights)
        self.q_des = four("q_des", q_des, copy=True)
        self.tau_des = four("tau_des", tau_des, copy=True)
        self._ff = model.pulley_angle(self.q_des)  # F u through the joint map [motor rad]
        # [rad per N*m] joint angle the tendon's stretch adds to the reading under joint torque
        self._stretch = tendon_stretch(model, tendon_compliance)
        self._stretch_l = self._stretch.tolist()
        self._tau_start = self.tau_des.copy()
        self._elapsed = 0.0
        self.error = np.zeros(8)  # last e = u - y (for logging and tests)
        self._stacked = np.vstack([self.kp, self.ki])  # [Kp; Ki]: one product per tick
        self._tau_span = np.zeros(4)
        # the per-tick arithmetic runs on these lists (four scalars: numpy's per-call overhead
        # would dominate); the arrays above are the public view
        self._ff_l = self._ff.tolist()
        self._q_des_l = self.q_des.tolist()
        self._tau_start_l = self._tau_start.tolist()
        self._tau_span_l = [0.0] * 4
        self._integral_l = [0.0] * 4
        self._last_cmd_l: list[float] | None = None
        self._hold_tau_l: list[float] | None = None  # [N*m] the torques held (hold())
        self._hold_gain = 0.0
        self._yield = self.gains.yield_band or None  # 0 and None: eq. 2 exactly
        self._motor_per_joint = (1.0 / model.joint_per_pulley).tolist()  # F u per joint rad
        self._kp_angle = self.kp[:, :4].T.tolist()  # [j][i]: column j of Kp's angle half

    @property
    def tau_ref(self) -> np.ndarray:
        """The torque half of ``u`` now [N*m] (ramping from touch to ``tau_des``)."""
        ramp = self.gains.ramp_time
        s = 1.0 if ramp <= 0 else min(self._elapsed / ramp, 1.0)
        return self._tau_start + s * (self.tau_des - self._tau_start)

    @property
    def integral(self) -> np.ndarray:
        """``Ki * integral e`` [motor rad], including the initial value set by :meth:`reset`."""
        return np.array(self._integral_l)

    def corrected_angles(self, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint angles [rad] read through the pulleys ``q`` under joint torques ``tau`` [N*m],
        less the stretch of the tendons: what the joints are at."""
        return np.asarray(q, dtype=float) - self._stretch * np.asarray(tau, dtype=float)

    def set_reference(self, q_des: np.ndarray | None = None, tau_des: np.ndarray | None = None):
        """New reference ``u``: joint angles [rad] at once, torques [N*m] ramped from now."""
        if q_des is not None:
            self.q_des = four("q_des", q_des, copy=True)
            self._ff = self.model.pulley_angle(self.q_des)
            self._ff_l = self._ff.tolist()
            self._q_des_l = self.q_des.tolist()
        if tau_des is not None:
            tau_des = four("tau_des", tau_des, copy=True)
            self._set_ramp(self.tau_ref, tau_des)
            self._elapsed = 0.0

    def hold(self, sense: Proprioception, torque_gain: float) -> None:
        """Hold the grasp as the squeeze left it (the sequencer's hold), bumplessly.

        The squeeze compressed pads and object past the touch pose, and an object can creep
        along the pads; an angle integral regulating every joint's angle trades the squeeze
        away for the pose (the grip decays to nothing over a minute). From now on the integral
        splits each mirror pair of joints (p1/p2, d1/d2): on their *difference*, which moves
        the object across the fingers, it keeps integrating the angle error about the pose
        held now (the stiffness that keeps the object in place); on their *sum*, the squeeze,
        it integrates the torque error about the torques measured now, ``torque_gain`` [motor
        rad per N*m*s]. Kp and the feed-forward stay as in eq. 2."""
        self.set_reference(q_des=self.corrected_angles(sense.q, sense.tau))
        self._hold_tau_l = [float(t) for t in sense.tau]
        self._hold_gain = float(torque_gain)
        e = self._error(sense)
        self._integral_l = (np.array(self._last_cmd_l) - (self._ff + self.kp @ e)).tolist()

    def _drag_reference(self, q: tuple[float, float, float, float]) -> None:
        """A yielding pose: each joint more than the band off its reference drags it along,
        and the integral takes back what the move of the reference adds to the command."""
        band = self._yield
        q_des, ff, integral = self._q_des_l, self._ff_l, self._integral_l
        moved = False
        for j in range(4):
            off = q_des[j] - q[j]
            if -band <= off <= band:
                continue
            shift = (q[j] + (band if off > 0 else -band)) - q_des[j]  # [rad] of the reference
            q_des[j] += shift
            ff[j] += self._motor_per_joint[j] * shift
            integral[j] -= self._motor_per_joint[j] * shift
            for i, gain in enumerate(self._kp_angle[j]):
                integral[i] -= gain * shift
            moved = True
        if moved:
            self.q_des = np.array(q_des)
            self._ff = np.array(ff)

    def _hold_increments(self, e: np.ndarray, tau: list[float]) -> list[float]:
        """[motor rad/s] the integral's rate in hold (:meth:`hold`)."""
        anti = np.empty(8)
        for i, j in ((0, 2), (1, 3)):
            half = 0.5 * (e[i] - e[j])
            anti[i], anti[j] = half, -half
        anti[4:] = 0.0
        rate = self.ki.dot(anti).tolist()
        held = self._hold_tau_l
        for i, j in ((0, 2), (1, 3)):
            squeeze = 0.5 * ((held[i] - tau[i]) + (held[j] - tau[j])) * self._hold_gain
            rate[i] += squeeze
            rate[j] += squeeze
        return rate

    def reset(self, sense: Proprioception, motor_cmd: np.ndarray) -> None:
        """Start at the touch: ramp from the measured torques; first command = ``motor_cmd``."""
        self._elapsed = 0.0
        self._set_ramp(four("sense.tau", sense.tau, copy=True), self.tau_des)
        last_cmd = four("motor_cmd", motor_cmd, copy=True)
        self._last_cmd_l = last_cmd.tolist()
        e = self._error(sense)
        # initial condition of the integrator so that c(0) equals the last command sent
        self._integral_l = (last_cmd - (self._ff + self.kp @ e)).tolist()

    def _set_ramp(self, tau_start: np.ndarray, tau_des: np.ndarray) -> None:
        self._tau_start = tau_start
        self.tau_des = tau_des
        self._tau_span = self.tau_des - self._tau_start
        self._tau_start_l = self._tau_start.tolist()
        self._tau_span_l = self._tau_span.tolist()

    def _error(self, sense: Proprioception) -> np.ndarray:
        e = self.error = np.empty(8)
        e[:4] = self.q_des - self.corrected_angles(sense.q, sense.tau)
        e[4:] = self.tau_ref - sense.tau
        return e

    def step(self, sense: Proprioception, dt: float) -> np.ndarray:
        """Eq. 2 for one tick, with the slew/position limits and anti-windup.

        One stacked matrix product ``[Kp; Ki] e`` in numpy, the rest on Python floats (numpy's
        per-call overhead dominates at this size, and this runs every tick of every trial)."""
        if self._last_cmd_l is None:
            self.reset(sense, sense.motor)
        return np.array(self._step(sense.q.tolist(), sense.tau.tolist(), dt))

    def step_floats(self, sensed: Sequence[list[float]], dt: float) -> list[float]:
        """:meth:`step` on lists of floats, ``sensed`` as in :attr:`ProprioceptionFilter.lists`
        ``(motor, pulley, q, qd, tau)``; returns the motor commands [rad] as a new list.
        :meth:`reset` first."""
        if self._last_cmd_l is None:
            raise ConfigError("sense", "MimoController.step_floats before reset()")
        return list(self._step(sensed[2], sensed[4], dt))

    def _step(self, q: list[float], tau: list[float], dt: float) -> list[float]:
        """One tick on the joint angles ``q`` [rad] and torques ``tau`` [N*m]."""
        self._elapsed += dt
        ramp = self.gains.ramp_time
        frac = 1.0 if ramp <= 0 else min(self._elapsed / ramp, 1.0)
        q0, q1, q2, q3 = q
        t0, t1, t2, t3 = tau
        k0, k1, k2, k3 = self._stretch_l  # tendon stretch: the true angle is below the reading
        q0 -= k0 * t0
        q1 -= k1 * t1
        q2 -= k2 * t2
        q3 -= k3 * t3
        if self._yield is not None and self._hold_tau_l is None:
            self._drag_reference((q0, q1, q2, q3))
        d0, d1, d2, d3 = self._q_des_l
        s0, s1, s2, s3 = self._tau_start_l  # tau_ref = tau_start + frac * (tau_des - tau_start)
        r0, r1, r2, r3 = self._tau_span_l
        e = self.error = np.array(
            [
                d0 - q0,
                d1 - q1,
                d2 - q2,
                d3 - q3,
                s0 + frac * r0 - t0,
                s1 + frac * r1 - t1,
                s2 + frac * r2 - t2,
                s3 + frac * r3 - t3,
            ]
        )
        # [Kp e ; Ki e]; ndarray.dot reaches the same BLAS gemv as ``@`` (the same values, as
        # tests/test_tick_arithmetic.py checks) at half the call overhead
        terms = self._stacked.dot(e).tolist()
        if self._hold_tau_l is not None:
            terms[4:] = self._hold_increments(e, tau)
        last = self._last_cmd_l
        integral = self._integral_l
        ff = self._ff_l
        max_step = self.gains.max_command_rate * dt
        motor_min, motor_max = self.motor_min, self.motor_max
        cmd = [0.0] * 4
        # plain comparisons, not min()/max(): the same values at a fraction of the cost
        for i in range(4):
            base = ff[i] + terms[i]
            increment = terms[4 + i] * dt
            previous = last[i]
            low = previous - max_step
            if motor_min > low:
                low = motor_min
            high = previous + max_step
            if motor_max < high:
                high = motor_max
            held = integral[i]
            wanted = base + held + increment
            # anti-windup: a row already held at a bound does not integrate further out of it
            if not ((wanted > high and increment > 0) or (wanted < low and increment < 0)):
                integral[i] = held = held + increment
            c = base + held
            if low > c:
                c = low
            cmd[i] = high if high < c else c
        self._last_cmd_l = cmd
        return cmd


def paper_gain_table(baselines: tuple[float, ...], weights: tuple[float, ...]) -> str:
    """Human-readable Kp and Ki (for docs and ``seagrip info``)."""
    kp, ki = gain_matrices(baselines, weights)
    rows = ["Kp:"] + ["  " + " ".join(f"{v:7.3f}" for v in r) for r in kp]
    rows += ["Ki:"] + ["  " + " ".join(f"{v:7.3f}" for v in r) for r in ki]
    return "\n".join(rows)


__all__ = [
    "DEFAULT_BASELINES",
    "PAPER_BASELINES",
    "PAPER_WEIGHTS",
    "YIELD_BAND",
    "MimoController",
    "MimoGains",
    "gain_matrices",
    "tendon_stretch",
    "paper_gain_table",
]
