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
from typing import NamedTuple

import mujoco
import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES
from seagrip.sim.scene import (
    MAX_TIMESTEP,
    OBJECT_BODY,
    SceneSpec,
    build_model,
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
        self._rng = np.random.default_rng(seed)
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self._evaluator: SimEvaluator | None = None
        servo, sea = params.servo, params.sea
        self._motor_quantum = 2 * math.pi / servo.counts_per_rev
        self._pulley_quantum = 2 * math.pi / sea.encoder_counts_per_rev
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

    # --- backend hooks ------------------------------------------------------------------------
    def _open(self) -> None:
        self._model = build_model(self.params, self.scene)
        self._model.opt.timestep = self.physics_timestep
        self._data = mujoco.MjData(self._model)
        m, d = self._model, self._data
        self._motor_qpos = np.array([m.joint(f"motor_{n}").qposadr[0] for n in JOINT_NAMES])
        self._joint_qpos = np.array([m.joint(n).qposadr[0] for n in JOINT_NAMES])
        tendon_ids = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"tendon_{n}") for n in JOINT_NAMES]
        )
        self._has_tendon = (tendon_ids >= 0).astype(float)  # the UA distal SEAs drive nothing
        self._tendon_index = np.maximum(tendon_ids, 0)
        d.qpos[self._joint_qpos] = self.params.joint_lower
        open_motor = self.open_pose_motor()
        d.qpos[self._motor_qpos] = open_motor
        d.ctrl[:] = open_motor
        mujoco.mj_forward(m, d)
        self._evaluator = SimEvaluator(m, d)

    def _close(self) -> None:
        self._model = self._data = self._evaluator = None

    def _read(self) -> Reading:
        d = self._data
        motor = d.qpos[self._motor_qpos]
        stretch = np.maximum(0.0, d.ten_length[self._tendon_index]) * self._has_tendon
        pulley = motor - stretch / self.params.sea.pulley_radius
        motor = self._sense(motor, self._motor_quantum)
        pulley = self._sense(pulley, self._pulley_quantum)
        return Reading(t=float(d.time), motor=motor, pulley=pulley, status=HEALTHY)

    def _write(self, motor_cmd: np.ndarray) -> None:
        m, d = self._model, self._data
        max_step = self.params.servo.max_speed * self.control_period
        d.ctrl[:] = np.minimum(np.maximum(motor_cmd, d.ctrl - max_step), d.ctrl + max_step)
        mujoco.mj_step(m, d, nstep=self._nstep)

    def _sense(self, angle: np.ndarray, quantum: float) -> np.ndarray:
        if self._noise:
            angle = angle + self._rng.normal(0.0, 0.5 * quantum, size=angle.shape)
        return np.rint(angle * (1.0 / quantum)) * quantum


def make_sim_driver(
    object: str | None = "big_cylinder",  # noqa: A002 - config key
    location: float | None = None,
    friction: float | None = None,
    control_period: float = 0.002,
    seed: int | None = None,
    noise: bool = False,
) -> SimDriver:
    """The registry's ``sim`` factory: the scene by name (``"none"`` or ``""``: empty table),
    object location [m] and pad friction, then the driver options of :class:`SimDriver`."""
    try:
        scene = scene_from_options(object, location, friction)
    except ConfigError as exc:
        raise DriverConfigError(exc.field, exc.reason) from None
    return SimDriver(scene, control_period=control_period, seed=seed, noise=noise)
