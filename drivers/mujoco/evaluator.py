"""Ground truth of a simulated scene (true joint angles, tendon forces, object pose, contacts):
for scoring experiments, never for controllers."""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from seagrip.controllers.vocabulary import JOINT_NAMES

from .scene import OBJECT_BODY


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
