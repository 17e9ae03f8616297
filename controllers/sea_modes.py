"""The three SEA-level modes, per actuator and switchable online: motor position, pulley position
and torque. Joint position and joint torque control are these modes behind the linear joint maps
(:class:`JointSpace`).

Every mode produces a motor position command. A mode change is bumpless: the new mode's integrator
is initialised so that its first command equals the last one sent, and every command is
rate-limited to what the servo can follow (this alone carries motor position mode, which has no
integrator), so no mode or setpoint change makes the command jump.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .base import Proprioception
from .sea import SeaModel
from .vocabulary import SeaMode


@dataclass(frozen=True)
class SeaGains:
    """Gains of the SEA-level loops."""

    pulley_kp: float = 0.5  # [rad motor / rad pulley error] on top of the feed-forward
    pulley_ki: float = 8.0  # [1/s]
    torque_kp: float = 0.3  # [-] proportional gain on the torque error, relative to feed-forward
    torque_ki: float = 12.0  # [1/s] integral gain on the torque error, relative to feed-forward
    max_command_rate: float = 6.0  # [rad/s] slew limit of the motor command (servo speed)
    motor_min: float | None = None  # [rad] command limits (anti-windup bounds);
    motor_max: float | None = None  # [rad] None: the servo's limits from the parameter set


class SeaModes:
    """Per-actuator SEA controllers for the four actuators ``[p1, d1, p2, d2]``.

    Setpoint units by mode: motor position and pulley position in rad (motor shaft / pulley),
    torque as *joint* torque in N*m (the SEA's spring torque mapped through the tendon).
    """

    def __init__(self, model: SeaModel, gains: SeaGains | None = None):
        self.model = model
        self.gains = gains or SeaGains()
        servo = model.params.servo
        g = self.gains
        self.motor_min = servo.min_angle if g.motor_min is None else g.motor_min  # [rad]
        self.motor_max = servo.max_angle if g.motor_max is None else g.motor_max  # [rad]
        self._modes = [SeaMode.MOTOR_POSITION] * 4
        self._setpoints = np.zeros(4)
        self._integral = np.zeros(4)  # [rad] motor-command contribution of each integrator
        self._last_cmd: np.ndarray | None = None
        self._rebase = [True] * 4  # integrators to initialise for continuity on the next step
        self._law_gains: tuple[np.ndarray, ...] | None = None  # cached per mode assignment
        self._rad_per_torque = 1.0 / model.torque_per_deflection  # [rad/(N*m)]

    @property
    def modes(self) -> tuple[SeaMode, ...]:
        return tuple(self._modes)

    @property
    def setpoints(self) -> np.ndarray:
        return self._setpoints.copy()

    @property
    def last_command(self) -> np.ndarray | None:
        return None if self._last_cmd is None else self._last_cmd.copy()

    def set(self, index: int, mode: SeaMode | str, setpoint: float) -> None:
        """Put actuator ``index`` in ``mode`` with ``setpoint`` (units: see class docstring)."""
        mode = SeaMode(mode)
        if not np.isfinite(setpoint):
            raise ValueError(f"setpoint[{index}]: not finite")
        if mode is not self._modes[index]:
            self._modes[index] = mode
            self._rebase[index] = True
            self._law_gains = None
        self._setpoints[index] = float(setpoint)

    def set_all(self, modes: Sequence[SeaMode | str], setpoints: Sequence[float]) -> None:
        for i, (mode, sp) in enumerate(zip(modes, setpoints, strict=True)):
            self.set(i, mode, sp)

    def hold_current(self, sense: Proprioception, mode: SeaMode | str) -> None:
        """Switch every actuator to ``mode`` with the setpoint it currently measures."""
        mode = SeaMode(mode)
        if mode is SeaMode.MOTOR_POSITION:
            current = self._last_cmd if self._last_cmd is not None else sense.motor
        elif mode is SeaMode.PULLEY_POSITION:
            current = sense.pulley
        else:
            current = sense.tau
        self.set_all([mode] * 4, current)

    def reset(self, sense: Proprioception, motor_cmd: np.ndarray) -> None:
        """Continue from ``motor_cmd`` (the command last sent to the servos)."""
        self._last_cmd = np.asarray(motor_cmd, dtype=float).copy()
        self._rebase = [True] * 4

    def step(self, sense: Proprioception, dt: float) -> np.ndarray:
        """Motor position commands [rad] for one tick of ``dt`` [s]."""
        g = self.gains
        if self._last_cmd is None:
            self._last_cmd = np.asarray(sense.motor, dtype=float).copy()
        base, error, kp, ki = self._laws(sense)
        proportional = base + kp * error
        if any(self._rebase):
            rebase = np.array(self._rebase)
            # a mode with an integrator starts where the last command was; motor position
            # mode has none and relies on the rate limit below for continuity
            start = np.where(ki > 0, self._last_cmd - proportional, 0.0)
            self._integral = np.where(rebase, start, self._integral)
            self._rebase = [False] * 4
        max_step = g.max_command_rate * dt
        low = np.maximum(self._last_cmd - max_step, self.motor_min)
        high = np.minimum(self._last_cmd + max_step, self.motor_max)
        integral = self._integral + ki * error * dt
        wanted = proportional + integral
        # anti-windup: do not integrate further while the command is held at a limit
        windup = ((wanted > high) & (error > 0)) | ((wanted < low) & (error < 0))
        self._integral = np.where(windup, self._integral, integral)
        cmd = np.minimum(np.maximum(proportional + self._integral, low), high)
        self._last_cmd = cmd
        return cmd.copy()

    def _laws(self, sense: Proprioception) -> tuple[np.ndarray, ...]:
        """(feed-forward command, error, kp, ki) per actuator, all in motor-command rad."""
        if self._law_gains is None:
            self._law_gains = self._mode_gains()
        is_pulley, is_torque, kp, ki = self._law_gains
        sp = self._setpoints
        inv_per_rad = self._rad_per_torque
        base = np.where(is_torque, sense.pulley + sp * inv_per_rad, sp)
        error = np.where(is_pulley, sp - sense.pulley, is_torque * (sp - sense.tau) * inv_per_rad)
        return base, error, kp, ki

    def _mode_gains(self) -> tuple[np.ndarray, ...]:
        g = self.gains
        is_pulley = np.array([m is SeaMode.PULLEY_POSITION for m in self._modes])
        is_torque = np.array([m is SeaMode.TORQUE for m in self._modes])
        kp = np.where(is_pulley, g.pulley_kp, np.where(is_torque, g.torque_kp, 0.0))
        ki = np.where(is_pulley, g.pulley_ki, np.where(is_torque, g.torque_ki, 0.0))
        return is_pulley, is_torque, kp, ki


class JointSpace:
    """Joint position and joint torque control on top of :class:`SeaModes`."""

    def __init__(self, modes: SeaModes):
        self.modes = modes

    def set_joint_position(self, index: int, q: float) -> None:
        """Hold joint ``index`` at angle ``q`` [rad] (pulley position mode)."""
        pulley = float(self.modes.model.pulley_angle(np.full(4, q))[index])
        self.modes.set(index, SeaMode.PULLEY_POSITION, pulley)

    def set_joint_torque(self, index: int, tau: float) -> None:
        """Apply joint torque ``tau`` [N*m] at joint ``index`` (torque mode)."""
        self.modes.set(index, SeaMode.TORQUE, tau)

    def set_positions(self, q: Sequence[float]) -> None:
        for i, value in enumerate(q):
            self.set_joint_position(i, value)

    def set_torques(self, tau: Sequence[float]) -> None:
        for i, value in enumerate(tau):
            self.set_joint_torque(i, value)
