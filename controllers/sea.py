"""SEA model: conversions between motor/pulley angles and joint angles, forces and torques.

All functions take and return numpy arrays ordered ``[p1, d1, p2, d2]``. The sign conventions are
in :mod:`seagrip.controllers.params`.
"""

from __future__ import annotations

import numpy as np

from .params import DEFAULT_PARAMS, GripperParams


class SeaModel:
    """Linear maps of the four SEAs of a gripper (paper eq. 1 and the joint maps)."""

    def __init__(self, params: GripperParams = DEFAULT_PARAMS):
        self.params = params
        self.spring_stiffness = np.array(
            [params.spring_stiffness(i) for i in range(4)]
        )  # [N*m/rad]
        self.sea_pulley_radius = np.full(4, params.sea.pulley_radius)  # [m]
        self.joint_pulley_radius = np.array(
            [params.joint(i).pulley_radius for i in range(4)]
        )  # [m]
        self.joint_per_pulley = self.sea_pulley_radius / self.joint_pulley_radius  # [rad/rad]
        self.torque_per_deflection = (
            self.spring_stiffness / self.sea_pulley_radius * self.joint_pulley_radius
        )  # [N*m/rad]: joint torque per rad of spring deflection

    # --- angles -------------------------------------------------------------------------------
    def joint_angle(self, pulley: np.ndarray) -> np.ndarray:
        """Joint angles q [rad] from pulley angles [rad] (valid while the tendon is taut)."""
        return np.asarray(pulley, dtype=float) * self.joint_per_pulley

    def pulley_angle(self, q: np.ndarray) -> np.ndarray:
        """Pulley angles [rad] that correspond to joint angles q [rad]."""
        return np.asarray(q, dtype=float) / self.joint_per_pulley

    # --- forces and torques -------------------------------------------------------------------
    def deflection(self, motor: np.ndarray, pulley: np.ndarray) -> np.ndarray:
        """Spring deflection ``theta_motor - theta_pulley`` [rad]; positive when pulling."""
        return np.asarray(motor, dtype=float) - np.asarray(pulley, dtype=float)

    def tendon_force(self, motor: np.ndarray, pulley: np.ndarray) -> np.ndarray:
        """Tendon force F [N] = K_spring * deflection / R_pulley (paper eq. 1).

        Not clipped: a small negative value is sensor noise or quantisation, and callers that
        need a tension-only value clip it themselves.
        """
        return self.spring_stiffness * self.deflection(motor, pulley) / self.sea_pulley_radius

    def joint_torque(self, motor: np.ndarray, pulley: np.ndarray) -> np.ndarray:
        """Joint torque tau [N*m] applied by the tendon: F * R_joint."""
        return self.torque_per_deflection * self.deflection(motor, pulley)

    def force_to_torque(self, force: np.ndarray) -> np.ndarray:
        """Joint torque [N*m] from tendon force [N]."""
        return np.asarray(force, dtype=float) * self.joint_pulley_radius

    def torque_to_force(self, tau: np.ndarray) -> np.ndarray:
        """Tendon force [N] from joint torque [N*m]."""
        return np.asarray(tau, dtype=float) / self.joint_pulley_radius

    def motor_for_torque(self, tau: np.ndarray, pulley: np.ndarray) -> np.ndarray:
        """Motor angle [rad] that deflects the spring to produce joint torque ``tau`` [N*m]."""
        return np.asarray(pulley, dtype=float) + np.asarray(tau, dtype=float) / (
            self.torque_per_deflection
        )

    def motor_for_joint(self, q: np.ndarray, tau: np.ndarray | float = 0.0) -> np.ndarray:
        """Motor angle [rad] holding joint angle q [rad] with joint torque ``tau`` [N*m]."""
        return self.motor_for_torque(np.broadcast_to(tau, (4,)), self.pulley_angle(q))


def nominal_open_pose(params: GripperParams, slack: float = 0.005) -> np.ndarray:
    """Motor commands [rad] of the open pose: joints at their open limits, tendons slack."""
    return SeaModel(params).pulley_angle(np.array(params.joint_lower)) - slack
