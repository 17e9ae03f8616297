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

from .antiwindup import clamp_with_antiwindup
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
    # eq. 2 exactly (the default; the label mimo-paper runs None whatever the scenario sets)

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
        q_des: Sequence[float],
        tau_des: Sequence[float],
        gains: MimoGains | None = None,
        tendon_compliance: float = 0.0,
    ):
        self.model = model
        self.gains = gains or MimoGains()
        servo = model.params.servo
        self.motor_min = servo.min_angle if self.gains.motor_min is None else self.gains.motor_min
        self.motor_max = servo.max_angle if self.gains.motor_max is None else self.gains.motor_max
        self.kp, self.ki = gain_matrices(self.gains.baselines, self.gains.weights)
        self._stacked = np.vstack([self.kp, self.ki])  # [Kp; Ki]: one product per tick
        # [rad per N*m] joint angle the tendon's stretch adds to the reading under joint torque
        self._stretch = tendon_stretch(model, tendon_compliance).tolist()
        self.q_des: list[float] = []  # [rad]
        self._ff: list[float] = []  # F u through the joint map [motor rad]
        self._set_angles(q_des)
        self.tau_des = four("tau_des", tau_des)  # [N*m]
        self._tau_start = list(self.tau_des)  # [N*m] the torque ramp runs from here ...
        self._tau_span = [0.0] * 4  # [N*m] ... by this much, over ramp_time
        self._elapsed = 0.0  # [s] since the ramp started
        self.error = [0.0] * 8  # last e = u - y (for logging and tests)
        self.integral = [0.0] * 4  # [motor rad] Ki * integral e, with its initial value
        self._last_cmd: list[float] | None = None
        self._hold_tau: list[float] | None = None  # [N*m] the torques held (hold())
        self._hold_gain = 0.0
        self._yield = self.gains.yield_band or None  # 0 and None: eq. 2 exactly
        self._motor_per_joint = (1.0 / model.joint_per_pulley).tolist()  # F u per joint rad
        self._kp_angle = self.kp[:, :4].T.tolist()  # [j][i]: column j of Kp's angle half

    @property
    def tau_ref(self) -> list[float]:
        """The torque half of ``u`` now [N*m] (ramping from touch to ``tau_des``)."""
        ramp = self.gains.ramp_time
        s = 1.0 if ramp <= 0 else min(self._elapsed / ramp, 1.0)
        return [a + s * (b - a) for a, b in zip(self._tau_start, self.tau_des, strict=True)]

    def corrected_angles(self, q: Sequence[float], tau: Sequence[float]) -> list[float]:
        """Joint angles [rad] read through the pulleys ``q`` under joint torques ``tau`` [N*m],
        less the stretch of the tendons: what the joints are at."""
        return [qi - k * ti for qi, k, ti in zip(q, self._stretch, tau, strict=True)]

    def set_reference(
        self, q_des: Sequence[float] | None = None, tau_des: Sequence[float] | None = None
    ) -> None:
        """New reference ``u``: joint angles [rad] at once, torques [N*m] ramped from now."""
        if q_des is not None:
            self._set_angles(q_des)
        if tau_des is not None:
            self._set_ramp(self.tau_ref, four("tau_des", tau_des))
            self._elapsed = 0.0

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        """Start at the touch: ramp from the measured torques; first command = ``motor_cmd``."""
        self._elapsed = 0.0
        self._set_ramp(four("sense.tau", sense.tau), self.tau_des)
        last_cmd = four("motor_cmd", motor_cmd)
        self._last_cmd = last_cmd
        kp_e = self._terms(sense.q, sense.tau)[:4]
        # initial condition of the integrator so that c(0) equals the last command sent
        self.integral = [c - (f + t) for c, f, t in zip(last_cmd, self._ff, kp_e, strict=True)]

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
        self._hold_tau = [float(t) for t in sense.tau]
        self._hold_gain = float(torque_gain)
        kp_e = self._terms(sense.q, sense.tau)[:4]
        self.integral = [
            c - (f + t) for c, f, t in zip(self._last_cmd, self._ff, kp_e, strict=True)
        ]

    def _hold_rates(self, tau: list[float]) -> list[float]:
        """[motor rad/s] the integral's rate in hold (:meth:`hold`), from :attr:`error`."""
        e = self.error
        anti = [0.0] * 8
        for i, j in ((0, 2), (1, 3)):
            half = 0.5 * (e[i] - e[j])
            anti[i], anti[j] = half, -half
        rate = self.ki.dot(anti).tolist()
        held = self._hold_tau
        for i, j in ((0, 2), (1, 3)):
            squeeze = 0.5 * ((held[i] - tau[i]) + (held[j] - tau[j])) * self._hold_gain
            rate[i] += squeeze
            rate[j] += squeeze
        return rate

    def _drag_reference(self, q: list[float]) -> None:
        """A yielding pose: each joint more than the band off its reference drags it along,
        and the integral takes back what the move of the reference adds to the command."""
        band = self._yield
        q_des, ff, integral = self.q_des, self._ff, self.integral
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

    def _set_angles(self, q_des: Sequence[float]) -> None:
        self.q_des = four("q_des", q_des)
        self._ff = self.model.pulley_angle(np.array(self.q_des)).tolist()

    def _set_ramp(self, tau_start: list[float], tau_des: list[float]) -> None:
        self._tau_start = tau_start
        self.tau_des = tau_des
        self._tau_span = [b - a for a, b in zip(tau_start, tau_des, strict=True)]

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        """Eq. 2 for one tick of ``dt`` [s], with the slew/position limits and anti-windup.
        :meth:`reset` first."""
        if self._last_cmd is None:
            raise ConfigError("sense", "MimoController.step before reset()")
        self._elapsed += dt
        if self._yield is not None and self._hold_tau is None:
            self._drag_reference(self.corrected_angles(sense.q, sense.tau))
        terms = self._terms(sense.q, sense.tau)
        if self._hold_tau is not None:
            terms[4:] = self._hold_rates(sense.tau)
        ff = self._ff
        base = [ff[0] + terms[0], ff[1] + terms[1], ff[2] + terms[2], ff[3] + terms[3]]
        increment = [terms[4] * dt, terms[5] * dt, terms[6] * dt, terms[7] * dt]
        self._last_cmd = cmd = clamp_with_antiwindup(
            base,
            increment,
            self.integral,
            self._last_cmd,
            self.gains.max_command_rate * dt,
            self.motor_min,
            self.motor_max,
        )
        return list(cmd)

    def _terms(self, q: list[float], tau: list[float]) -> list[float]:
        """``[Kp e ; Ki e]`` for the joint angles ``q`` [rad] and torques ``tau`` [N*m] (sets
        :attr:`error`): one matrix product (numpy's one call beats eight Python dot products)."""
        ramp = self.gains.ramp_time
        frac = 1.0 if ramp <= 0 else min(self._elapsed / ramp, 1.0)
        q0, q1, q2, q3 = q
        t0, t1, t2, t3 = tau
        k0, k1, k2, k3 = self._stretch  # tendon stretch: the true angle is below the reading
        d0, d1, d2, d3 = self.q_des
        s0, s1, s2, s3 = self._tau_start  # tau_ref = tau_start + frac * (tau_des - tau_start)
        r0, r1, r2, r3 = self._tau_span
        self.error = e = [
            d0 - (q0 - k0 * t0),
            d1 - (q1 - k1 * t1),
            d2 - (q2 - k2 * t2),
            d3 - (q3 - k3 * t3),
            s0 + frac * r0 - t0,
            s1 + frac * r1 - t1,
            s2 + frac * r2 - t2,
            s3 + frac * r3 - t3,
        ]
        return self._stacked.dot(e).tolist()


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
    "MimoController",
    "MimoGains",
    "gain_matrices",
    "tendon_stretch",
    "paper_gain_table",
]
