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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, NamedTuple

import mujoco
import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES, ResetRequest
from seagrip.sim.scene import (
    MAX_TIMESTEP,
    OBJECT_BODY,
    SceneSpec,
    build_model,
    build_xml,
    open_pose_motor,
    scene_from_options,
)

from .base import ActuatorSpec, Driver, DriverStatus, HardwareDescription, Reading
from .errors import DriverConfigError

HEALTHY = DriverStatus(ok=True)


class Contact(NamedTuple):
    """A ground-truth contact (evaluation only)."""

    geom1: str
    geom2: str
    position: np.ndarray  # [m] world frame
    normal_force: float  # [N]


class SimEvaluator:
    """Ground truth of a simulated scene, for scoring experiments. Never for controllers."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self._m, self._d = model, data
        self._joint_qpos = [model.joint(name).qposadr[0] for name in JOINT_NAMES]
        self._joint_dof = [model.joint(name).dofadr[0] for name in JOINT_NAMES]
        self._has_object = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY) >= 0
        if self._has_object:
            self._obj_qpos = [
                model.joint(n).qposadr[0] for n in ("object_x", "object_y", "object_yaw")
            ]
            self._obj_dof = [
                model.joint(n).dofadr[0] for n in ("object_x", "object_y", "object_yaw")
            ]

    @property
    def time(self) -> float:
        """[s] simulated time."""
        return float(self._d.time)

    def joint_angles(self) -> np.ndarray:
        """[rad] true joint angles ``[p1, d1, p2, d2]``."""
        return self._d.qpos[self._joint_qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        """[rad/s] true joint velocities."""
        return self._d.qvel[self._joint_dof].copy()

    def tendon_forces(self) -> np.ndarray:
        """[N] true tension of each SEA's tendon ``[p1, d1, p2, d2]`` (0 where slack or absent)."""
        out = np.zeros(4)
        for i, name in enumerate(JOINT_NAMES):
            tid = mujoco.mj_name2id(self._m, mujoco.mjtObj.mjOBJ_TENDON, f"tendon_{name}")
            if tid >= 0:
                out[i] = self._m.tendon_stiffness[tid] * max(0.0, float(self._d.ten_length[tid]))
        return out

    def object_pose(self) -> np.ndarray | None:
        """(x [m], y [m], yaw [rad]) of the object, or None without one."""
        if not self._has_object:
            return None
        x, y, yaw = self._d.qpos[self._obj_qpos]
        base = self._m.body(OBJECT_BODY).pos
        return np.array([base[0] + x, base[1] + y, yaw])

    def object_velocity(self) -> np.ndarray | None:
        """(vx [m/s], vy [m/s], yaw rate [rad/s]) of the object, or None."""
        if not self._has_object:
            return None
        return self._d.qvel[self._obj_dof].copy()

    def contacts(self) -> list[Contact]:
        """Active contacts with their normal forces."""
        out = []
        force = np.zeros(6)
        for k in range(self._d.ncon):
            c = self._d.contact[k]
            mujoco.mj_contactForce(self._m, self._d, k, force)
            out.append(
                Contact(
                    geom1=mujoco.mj_id2name(self._m, mujoco.mjtObj.mjOBJ_GEOM, c.geom1) or "",
                    geom2=mujoco.mj_id2name(self._m, mujoco.mjtObj.mjOBJ_GEOM, c.geom2) or "",
                    position=c.pos.copy(),
                    normal_force=float(force[0]),
                )
            )
        return out


class SimDriver(Driver):
    """The four SEAs of the gripper in MuJoCo.

    ``scene``: what is on the table (default: the big cylinder at 120 mm, rubber pads);
    ``control_period`` [s]: physics time advanced per ``write()``; ``noise``: add seeded sensor
    noise (std 0.5 count) on top of the quantisation; ``seed``: noise seed.
    """

    name = "sim"

    def __init__(
        self,
        scene: SceneSpec | None = None,
        control_period: float = 0.002,
        seed: int | None = None,
        noise: bool = False,
        params: GripperParams = DEFAULT_PARAMS,
    ):
        super().__init__()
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

    def open_pose_motor(self) -> np.ndarray:
        """[rad] motor commands of the open pose: each tendon just slack at the open limit."""
        return open_pose_motor(self.params, self.scene)

    # --- I/O ----------------------------------------------------------------------------------
    def read(self) -> Reading:
        """:meth:`Driver.read`: the angles as float arrays (from :meth:`read_floats`)."""
        t, motor, pulley, status = self.read_floats()
        return Reading._make((t, np.array(motor), np.array(pulley), status))

    def read_floats(self) -> Reading:
        """:meth:`Driver.read_floats`: the angles as tuples of four floats, as measured (the
        open check inlined: this runs every tick)."""
        return self._read() if self._is_open else super().read()

    def write(self, motor_cmd: Sequence[float] | np.ndarray) -> None:
        """:meth:`Driver.write`: four motor position commands [rad], rejected (not clipped)
        outside the actuator limits. A float array of shape (4,) takes :meth:`write_floats`;
        anything else the base class's path, which raises its :class:`DriverError`."""
        if type(motor_cmd) is np.ndarray and motor_cmd.dtype is _FLOAT and motor_cmd.shape == (4,):
            self.write_floats(motor_cmd.tolist())
        else:
            super().write(motor_cmd)

    def write_floats(self, motor_cmd: list[float]) -> None:
        """:meth:`Driver.write_floats`: the checks on plain floats; anything but four in-range
        floats takes the base class's path, which raises its :class:`DriverError`."""
        if self._is_open and len(motor_cmd) == 4:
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
            from seagrip.sim.scenario import parse_object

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
        self._model = build_model(self.params, self.scene)
        self._model.opt.timestep = self.physics_timestep
        self._data = mujoco.MjData(self._model)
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
        self._range = (*low.tolist(), *high.tolist())  # [rad] accepted commands: 4 low, 4 high
        d.qpos[self._joint_qpos] = self.params.joint_lower
        open_motor = self.open_pose_motor()
        d.qpos[self._motor_qpos] = open_motor
        d.ctrl[:] = open_motor
        mujoco.mj_forward(m, d)
        self._evaluator = SimEvaluator(m, d)

    def _close(self) -> None:
        self._model = self._data = self._evaluator = None

    def _read(self) -> Reading:
        """Quantised (and optionally noisy) motor and pulley angles, as tuples of floats.

        Unrolled over the four SEAs on plain floats (a comprehension or a numpy call costs more
        than its arithmetic here)."""
        qpos, ten_length = self._qpos.tolist(), self._ten_length.tolist()
        ten_length.append(0.0)  # the slot of an SEA without a tendon
        a, b, c, e, ta, tb, tc, te = self._ids
        m0, m1, m2, m3 = qpos[a], qpos[b], qpos[c], qpos[e]
        s0, s1, s2, s3 = ten_length[ta], ten_length[tb], ten_length[tc], ten_length[te]
        r = self._pulley_radius  # [m]
        # pulley = motor - max(0, tendon length) / R_pulley (slack: no stretch; NaN propagates)
        p0 = m0 - (0.0 if s0 <= 0.0 else s0) / r
        p1 = m1 - (0.0 if s1 <= 0.0 else s1) / r
        p2 = m2 - (0.0 if s2 <= 0.0 else s2) / r
        p3 = m3 - (0.0 if s3 <= 0.0 else s3) / r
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

    def _write(self, motor_cmd: Sequence[float] | np.ndarray) -> None:
        """Rate-limit the servo command to its speed, then advance one control period."""
        c0, c1, c2, c3 = motor_cmd  # four floats (or numpy scalars: the same arithmetic)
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


_FLOAT = np.dtype(float)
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
            from seagrip.sim.scenario import parse_object

            scene = replace(scene_from_options(None, location, friction), obj=parse_object(object))
        else:
            scene = scene_from_options(object, location, friction)
    except ConfigError as exc:
        raise DriverConfigError(exc.field, exc.reason) from None
    return SimDriver(scene, control_period=control_period, seed=seed, noise=noise)
