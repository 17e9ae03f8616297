"""The MuJoCo simulation behind the driver interface.

``read()`` reports only what the real sensors measure: the servo's own position sensor (4096
counts/rev) and the 14-bit pulley encoder, optionally with seeded noise of a fraction of a count.
The pulley is massless in the model, so its angle follows from the tendon length:
``theta_pulley = theta_motor - max(0, L) / R_pulley``, ``L = R_pulley*theta_motor - sum R_j*q_j``
(spring unloaded when the tendon is slack). Ground truth is available only through
:attr:`SimDriver.evaluator`, for scoring.

Lock-step: every ``write()`` advances the physics by exactly ``control_period``, in equal steps
of at most 2 ms. The servo's
position command is rate-limited to its speed limit, as the real servo's profile does.

The sensing and actuation path can carry the bench's imperfections (:class:`Imperfections`, all
off by default): encoder zero offsets (in the reading, and in the command, which goes through the
same wrong zero), a servo deadband and gear backlash on the position set-point, and commands that
reach the servo some ticks late. The tendon's stretch is physics (:class:`SceneSpec`'s
``cable_compliance``); its effect on the reading is that the pulley encoder sees the spring's
deflection only, ``theta_pulley = theta_motor - share * max(0, L) / R_pulley`` with ``share`` the
spring's part of the tendon's stretch, so the joint angle inferred from it is off by the cable's
stretch.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES, ResetRequest

from ..base import ActuatorSpec, Driver, DriverStatus, HardwareDescription, Reading
from ..errors import DriverConfigError
from .evaluator import SimEvaluator
from .model_cache import scene_model_and_data
from .objects import parse_object
from .scene import (
    MAX_TIMESTEP,
    OBJECT_BODY,
    SceneSpec,
    build_xml,
    scene_from_options,
    scene_open_pose,
    spring_share,
)

HEALTHY = DriverStatus(ok=True)


@dataclass(frozen=True)
class Imperfections:
    """The imperfections of the sensing and actuation path of the simulated gripper.

    ``motor_zero`` and ``pulley_zero`` [rad]: per SEA ``[p1, d1, p2, d2]``, the residual error of
    the calibrated zero of the servo's position sensor and of the pulley encoder: a reading is
    ``true + zero``, and a motor command ``c`` puts the servo at ``c - motor_zero`` (the same
    wrong zero converts it). ``deadband`` [rad]: the servo ignores a goal closer than this to
    the goal it is following. ``backlash`` [rad]: the play of the servo's gears between its
    set-point and its output shaft: a play operator of this width, so a reversal of the command
    moves the shaft only after it has taken up the play. ``latency_ticks``: a command reaches the
    servo this many ``write()`` calls late (bus transfer and the servo's update cycle).
    """

    motor_zero: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    pulley_zero: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    deadband: float = 0.0
    backlash: float = 0.0
    latency_ticks: int = 0

    def __post_init__(self) -> None:
        for name in ("motor_zero", "pulley_zero"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or len(values) != 4:
                raise DriverConfigError(name, f"must be a tuple of 4 angles, got {values!r}")
            for i, v in enumerate(values):
                if not _finite_number(v) or abs(v) > 0.5:
                    raise DriverConfigError(f"{name}[{i}]", f"must be within +-0.5 rad, got {v!r}")
        for name in ("deadband", "backlash"):
            v = getattr(self, name)
            if not _finite_number(v) or not 0.0 <= v <= 0.2:
                raise DriverConfigError(name, f"must be within [0, 0.2] rad, got {v!r}")
        n = self.latency_ticks
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 10:
            raise DriverConfigError("latency_ticks", f"must be an integer in [0, 10], got {n!r}")

    @property
    def ideal(self) -> bool:
        """No imperfection at all."""
        return self == _IDEAL


def _finite_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


_IDEAL = Imperfections()


class SimDriver(Driver):
    """The four SEAs of the gripper in MuJoCo.

    ``scene``: what is on the table (default: the big cylinder at 120 mm, rubber pads);
    ``control_period`` [s]: physics time advanced per ``write()``; ``noise``: add seeded sensor
    noise (std 0.5 count) on top of the quantisation; ``seed``: noise seed; ``imperfections``:
    of the sensing and actuation path (default none).
    """

    name = "sim"

    def __init__(
        self,
        scene: SceneSpec | None = None,
        control_period: float = 0.002,
        seed: int | None = None,
        noise: bool = False,
        params: GripperParams = DEFAULT_PARAMS,
        imperfections: Imperfections | None = None,
    ):
        super().__init__()
        if imperfections is not None and not isinstance(imperfections, Imperfections):
            raise DriverConfigError(
                "imperfections", f"expected Imperfections, got {imperfections!r}"
            )
        self.imperfections = imperfections or _IDEAL
        if not isinstance(control_period, int | float) or not (0.0005 <= control_period <= 0.05):
            raise DriverConfigError(
                "control_period", f"must be within [0.0005, 0.05] s, got {control_period!r}"
            )
        self.params = params
        self.scene = scene or SceneSpec()
        self.control_period = float(control_period)
        self._nstep = math.ceil(control_period / MAX_TIMESTEP - 1e-9)
        self.physics_timestep = control_period / self._nstep  # [s]
        self._noise = bool(noise)
        if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
            raise DriverConfigError("seed", f"expected an integer, got {seed!r}")
        self._rng = np.random.default_rng(seed)
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self._evaluator: SimEvaluator | None = None
        servo, sea = params.servo, params.sea
        motor_count = 2 * math.pi / servo.counts_per_rev  # [rad]
        pulley_count = 2 * math.pi / sea.encoder_counts_per_rev  # [rad]
        # per motor count [1/rad], a motor count [rad], the same for the pulley encoder
        self._quanta = (1.0 / motor_count, motor_count, 1.0 / pulley_count, pulley_count)
        self._noise_std = (0.5 * motor_count, 0.5 * pulley_count)  # [rad] half a count
        self._servo_step = servo.max_speed * self.control_period  # [rad] slew per write
        self._pulley_radius = sea.pulley_radius  # [m]
        self._description = HardwareDescription(
            driver=self.name,
            actuators=tuple(
                ActuatorSpec(
                    name=n,
                    motor_counts_per_rev=servo.counts_per_rev,
                    pulley_counts_per_rev=sea.encoder_counts_per_rev,
                    motor_min=servo.min_angle,
                    motor_max=servo.max_angle,
                )
                for n in JOINT_NAMES
            ),
            details={
                "variant": self.scene.variant,
                "object": None if self.scene.obj is None else self.scene.obj.name,
                "control_period_s": self.control_period,
                "physics_timestep_s": self.physics_timestep,
                "noise": self._noise,
                "imperfections": not self.imperfections.ideal,
            },
        )

    @property
    def description(self) -> HardwareDescription:
        return self._description

    @property
    def evaluator(self) -> SimEvaluator:
        """Ground truth for scoring (object pose, contacts, true joint angles)."""
        self._require_open()
        return self._evaluator  # type: ignore[return-value]

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The compiled model (for rendering and inspection)."""
        self._require_open()
        return self._model  # type: ignore[return-value]

    @property
    def mj_data(self) -> mujoco.MjData:
        self._require_open()
        return self._data  # type: ignore[return-value]

    def open_pose_motor(self) -> list[float]:
        """[rad] motor commands of the open pose: each tendon just slack at the open limit."""
        return scene_open_pose(self.params, self.scene).tolist()

    # --- I/O ----------------------------------------------------------------------------------
    def read(self) -> Reading:
        """:meth:`Driver.read` (the open check inlined: this runs every tick)."""
        return self._read() if self._is_open else super().read()

    def write(self, motor_cmd: Sequence[float]) -> None:
        """:meth:`Driver.write`: four in-range floats go straight to the servo model (this runs
        every tick); anything else takes the base class's checks, which raise its
        :class:`DriverError`."""
        if self._is_open and type(motor_cmd) is list and len(motor_cmd) == 4:
            c0, c1, c2, c3 = motor_cmd
            lo0, lo1, lo2, lo3, hi0, hi1, hi2, hi3 = self._range
            if lo0 <= c0 <= hi0 and lo1 <= c1 <= hi1 and lo2 <= c2 <= hi2 and lo3 <= c3 <= hi3:
                self._write(motor_cmd)  # (every comparison is False for NaN)
                return
        super().write(motor_cmd)

    def reset_scene(self, request: ResetRequest, *, keep_hand: bool) -> None:
        """Set the scene up again from ``request`` (what it leaves ``None`` stays): the model is
        rebuilt with the fingers open, the object at its place, at rest. With ``keep_hand``
        only ``object = "none"`` is possible: the object is taken out of the hand (moved 1 m
        away), the fingers are not touched."""
        self._require_open()
        if keep_hand:
            if request.object != "none":
                raise DriverConfigError("object", "only 'none' while the hand is kept")
            self._take_object_away()
            return
        obj = self.scene.obj
        if isinstance(request.object, str):
            obj = scene_from_options(request.object).obj
        elif request.object is not None:
            obj = parse_object(request.object, "object")
        scene = replace(
            self.scene,
            obj=obj,
            location=self.scene.location if request.location is None else request.location,
            friction=self.scene.friction if request.friction is None else request.friction,
        )
        self.scene = scene
        self._open()

    def scene_description(self) -> dict[str, Any]:
        """The scene as it is now: ``mjcf`` (the model's XML), ``qpos`` (every joint's position)
        and ``time`` [s] (the simulated time): enough to rebuild the model and draw it."""
        self._require_open()
        d = self._data
        return {"mjcf": build_xml(self.params, self.scene), "qpos": d.qpos.tolist(), "time": d.time}

    def _take_object_away(self) -> None:
        m, d = self._model, self._data
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        if body < 0:
            return
        start, count = m.body_jntadr[body], m.body_jntnum[body]
        for j in range(start, start + count):  # slide x, slide y, hinge z
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and m.jnt_axis[j][1] > 0.5:
                d.qpos[m.jnt_qposadr[j]] += 1.0  # [m] out along y, away from the palm
            d.qvel[m.jnt_dofadr[j]] = 0.0
        mujoco.mj_forward(m, d)

    # --- backend hooks ------------------------------------------------------------------------
    def _open(self) -> None:
        self._model, self._data = scene_model_and_data(self.params, self.scene)
        self._model.opt.timestep = self.physics_timestep
        m, d = self._model, self._data
        self._motor_qpos = [m.joint(f"motor_{n}").qposadr[0].item() for n in JOINT_NAMES]
        self._joint_qpos = [m.joint(n).qposadr[0].item() for n in JOINT_NAMES]
        tendon_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"tendon_{n}") for n in JOINT_NAMES
        ]
        # each SEA's tendon; the UA variant's distal SEAs drive none and read the extra slot,
        # a tendon length of 0 (no stretch: the pulley follows the motor)
        self._tendon_slot = [t if t >= 0 else m.ntendon for t in tendon_ids]
        # views into MjData (its buffers never move): the per-tick reads and writes
        self._qpos, self._ten_length, self._ctrl = d.qpos, d.ten_length, d.ctrl
        self._ids = (*self._motor_qpos, *self._tendon_slot)  # the per-tick read's indices
        low, high = self.motor_limits
        self._range = (*low, *high)  # [rad] accepted commands: 4 low, 4 high
        d.qpos[self._joint_qpos] = self.params.joint_lower
        imp = self.imperfections
        # the open pose as commanded, where the servo's wrong zero puts it
        open_motor = scene_open_pose(self.params, self.scene) - np.array(imp.motor_zero)
        d.qpos[self._motor_qpos] = open_motor
        d.ctrl[:] = open_motor
        mujoco.mj_forward(m, d)
        self._evaluator = SimEvaluator(m, d)
        # per SEA: the spring's share of the tendon stretch, the sensor zero errors [rad]
        self._share = tuple(spring_share(self.params, self.scene, i) for i in range(4))
        self._zeros = (*imp.motor_zero, *imp.pulley_zero)
        # the ideal paths are the plain arithmetic above (bit for bit what they always were)
        self._imperfect_read = any(self._zeros) or self.scene.cable_compliance > 0
        self._imperfect_write = any(imp.motor_zero) or (
            imp.deadband > 0 or imp.backlash > 0 or imp.latency_ticks > 0
        )
        # the servo's state: the goal it follows (after the deadband), its profile set-point
        # and its output shaft's set-point (after the play), in the servo's true frame
        self._goal = open_motor.tolist()
        self._setpoint = open_motor.tolist()
        self._shaft = open_motor.tolist()
        # commands on their way to the servo (it holds the open pose until the first arrives)
        self._in_flight: deque[list[float]] = deque([self.open_pose_motor()] * imp.latency_ticks)

    def _close(self) -> None:
        self._model = self._data = self._evaluator = None

    def _read(self) -> Reading:
        """Quantised (and optionally noisy) motor and pulley angles.

        Unrolled over the four SEAs on plain floats (a comprehension or a numpy call costs more
        than its arithmetic here)."""
        qpos, ten_length = self._qpos.tolist(), self._ten_length.tolist()
        ten_length.append(0.0)  # the slot of an SEA without a tendon
        a, b, c, e, ta, tb, tc, te = self._ids
        m0, m1, m2, m3 = qpos[a], qpos[b], qpos[c], qpos[e]
        s0, s1, s2, s3 = ten_length[ta], ten_length[tb], ten_length[tc], ten_length[te]
        r = self._pulley_radius  # [m]
        if not self._imperfect_read:
            # pulley = motor - max(0, tendon length) / R_pulley (slack: no stretch; NaN stays)
            p0 = m0 - (0.0 if s0 <= 0.0 else s0) / r
            p1 = m1 - (0.0 if s1 <= 0.0 else s1) / r
            p2 = m2 - (0.0 if s2 <= 0.0 else s2) / r
            p3 = m3 - (0.0 if s3 <= 0.0 else s3) / r
        else:  # the spring takes its share of the tendon's stretch; the zeros are off
            g0, g1, g2, g3 = self._share
            z0, z1, z2, z3, y0, y1, y2, y3 = self._zeros
            p0 = m0 - (0.0 if s0 <= 0.0 else s0 * g0) / r + y0
            p1 = m1 - (0.0 if s1 <= 0.0 else s1 * g1) / r + y1
            p2 = m2 - (0.0 if s2 <= 0.0 else s2 * g2) / r + y2
            p3 = m3 - (0.0 if s3 <= 0.0 else s3 * g3) / r + y3
            m0, m1, m2, m3 = m0 + z0, m1 + z1, m2 + z2, m3 + z3
        if self._noise:  # std 0.5 count: one draw of 8 normals, motor then pulley
            n = self._rng.standard_normal(8).tolist()
            sm, sp = self._noise_std
            m0, m1, m2, m3 = m0 + sm * n[0], m1 + sm * n[1], m2 + sm * n[2], m3 + sm * n[3]
            p0, p1, p2, p3 = p0 + sp * n[4], p1 + sp * n[5], p2 + sp * n[6], p3 + sp * n[7]
        # whole counts, half to even as np.rint (see _ROUND; NaN and inf stay what they are)
        mk, mq, pk, pq = self._quanta
        motor = (
            (m0 * mk + _ROUND - _ROUND) * mq,
            (m1 * mk + _ROUND - _ROUND) * mq,
            (m2 * mk + _ROUND - _ROUND) * mq,
            (m3 * mk + _ROUND - _ROUND) * mq,
        )
        pulley = (
            (p0 * pk + _ROUND - _ROUND) * pq,
            (p1 * pk + _ROUND - _ROUND) * pq,
            (p2 * pk + _ROUND - _ROUND) * pq,
            (p3 * pk + _ROUND - _ROUND) * pq,
        )
        # tuple.__new__: Reading._make without its Python-level call and length check
        return _new_tuple(Reading, (self._data.time, motor, pulley, HEALTHY))

    def _write(self, motor_cmd: list[float]) -> None:
        """Rate-limit the servo command to its speed, then advance one control period."""
        if self._imperfect_write:
            self._write_imperfect(motor_cmd)
            return
        c0, c1, c2, c3 = motor_cmd
        p0, p1, p2, p3 = self._ctrl.tolist()
        s = self._servo_step  # [rad] per control period
        # min(max(cmd, previous - s), previous + s), unrolled on floats
        if c0 < p0 - s:
            c0 = p0 - s
        if c1 < p1 - s:
            c1 = p1 - s
        if c2 < p2 - s:
            c2 = p2 - s
        if c3 < p3 - s:
            c3 = p3 - s
        ctrl = self._ctrl
        ctrl[0] = p0 + s if p0 + s < c0 else c0
        ctrl[1] = p1 + s if p1 + s < c1 else c1
        ctrl[2] = p2 + s if p2 + s < c2 else c2
        ctrl[3] = p3 + s if p3 + s < c3 else c3
        if self._nstep == 1:
            mujoco.mj_step(self._model, self._data)
        else:
            mujoco.mj_step(self._model, self._data, self._nstep)

    def _write_imperfect(self, motor_cmd: list[float]) -> None:
        """:meth:`_write` through the imperfect path: the command arrives ``latency_ticks``
        late, is converted with the servo's wrong zero, passes the deadband, the speed limit and
        the gears' play, then the physics advances one control period."""
        imp = self.imperfections
        cmd = list(motor_cmd)
        if imp.latency_ticks:
            self._in_flight.append(cmd)
            cmd = self._in_flight.popleft()
        s, band, half = self._servo_step, imp.deadband, 0.5 * imp.backlash
        zero, goal, setpoint, shaft = imp.motor_zero, self._goal, self._setpoint, self._shaft
        for i in (0, 1, 2, 3):
            target = cmd[i] - zero[i]
            g = goal[i]
            if target - g > band or g - target > band:  # within the deadband: the old goal
                g = goal[i] = target
            x = setpoint[i]  # the profile: at most s per period toward the goal
            x = setpoint[i] = x - s if g < x - s else (x + s if g > x + s else g)
            y = shaft[i]  # the output shaft moves once the set-point has taken up the play
            shaft[i] = x - half if y < x - half else (x + half if y > x + half else y)
        ctrl = self._ctrl
        ctrl[0], ctrl[1], ctrl[2], ctrl[3] = shaft
        if self._nstep == 1:
            mujoco.mj_step(self._model, self._data)
        else:
            mujoco.mj_step(self._model, self._data, self._nstep)


_new_tuple = tuple.__new__


_ROUND = 1.5 * 2.0**52
"""``x + _ROUND - _ROUND`` is ``x`` rounded to an integer, half to even (IEEE round-to-nearest:
above 2**52 the doubles are the integers), the same value as ``np.rint(x)`` for
``|x| < 2**51`` (a count here is below 2**15), without a function call per value."""


def make_sim_driver(
    object: str | dict | None = "big_cylinder",  # noqa: A002 - config key
    location: float | None = None,
    friction: float | None = None,
    control_period: float = 0.002,
    seed: int | None = None,
    noise: bool = False,
) -> SimDriver:
    """The registry's ``sim`` factory: the object by name (``"none"`` or ``""``: empty table) or
    as a table like a scenario file's ``[[objects]]`` (``name``, ``shape``, sizes), its location
    [m] and the pad friction, then the driver options of :class:`SimDriver`."""
    try:
        if isinstance(object, dict):
            scene = replace(scene_from_options(None, location, friction), obj=parse_object(object))
        else:
            scene = scene_from_options(object, location, friction)
    except ConfigError as exc:
        raise DriverConfigError(exc.field, exc.reason) from None
    return SimDriver(scene, control_period=control_period, seed=seed, noise=noise)
