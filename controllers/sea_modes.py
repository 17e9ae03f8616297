"""The three SEA-level modes, per actuator and switchable online: motor position, pulley position
and torque. Joint position and joint torque control are these modes behind the linear joint maps
(:class:`JointSpace`).

Every mode produces a motor position command. A mode change is bumpless: the new mode's integrator
is initialised so that its first command equals the last one sent, and every command is
rate-limited to what the servo can follow (this alone carries motor position mode, which has no
integrator), so no mode or setpoint change makes the command jump.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .base import Proprioception
from .checks import finite
from .errors import ConfigError
from .sea import SeaModel
from .vocabulary import JOINT_NAMES, SeaMode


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

    The tick runs on plain floats (:meth:`step_floats`); :meth:`step` wraps it for numpy callers.
    """

    def __init__(self, model: SeaModel, gains: SeaGains | None = None):
        self.model = model
        self.gains = gains or SeaGains()
        servo = model.params.servo
        g = self.gains
        self.motor_min = servo.min_angle if g.motor_min is None else g.motor_min  # [rad]
        self.motor_max = servo.max_angle if g.motor_max is None else g.motor_max  # [rad]
        self._modes = [SeaMode.MOTOR_POSITION] * 4
        self._modes_t = tuple(self._modes)
        self._mode_values = tuple(m.value for m in self._modes)
        self._setpoints = [0.0] * 4
        self._integral = [0.0] * 4  # [rad] motor-command contribution of each integrator
        self._last_cmd: list[float] | None = None  # [rad]
        self._rebase = True  # integrators to initialise for continuity on the next step ...
        self._rebase_which = [True] * 4  # ... and which
        self._laws: tuple[tuple[SeaMode, float, float, float], ...] | None = None  # per mode
        self._rad_per_torque = (1.0 / model.torque_per_deflection).tolist()  # [rad/(N*m)]

    @property
    def modes(self) -> tuple[SeaMode, ...]:
        return self._modes_t

    @property
    def mode_values(self) -> tuple[str, ...]:
        """The modes as their string values (``"torque"``, ...)."""
        return self._mode_values

    @property
    def setpoints(self) -> np.ndarray:
        return np.array(self._setpoints)

    def set(self, index: int, mode: SeaMode | str, setpoint: float) -> None:
        """Put actuator ``index`` in ``mode`` with ``setpoint`` (units: see class docstring).

        Raises :class:`ConfigError` for an unknown index or mode, or a non-finite setpoint."""
        i = _actuator(index)
        if type(mode) is not SeaMode:
            mode = _sea_mode(mode, f"modes[{JOINT_NAMES[i]}]")
        value = finite(f"setpoint[{i}]", setpoint)
        if mode is not self._modes[i]:
            self._modes[i] = mode
            self._modes_t = tuple(self._modes)
            self._mode_values = tuple(m.value for m in self._modes)
            self._rebase = self._rebase_which[i] = True
            self._laws = None
        self._setpoints[i] = value

    def set_all(self, modes: Sequence[SeaMode | str], setpoints: Sequence[float]) -> None:
        """:meth:`set` for every actuator: four modes, four setpoints."""
        if len(modes) != 4 or len(setpoints) != 4:
            raise ConfigError("modes", "set_all: expected 4 modes and 4 setpoints")
        for i in range(4):
            self.set(i, modes[i], setpoints[i])

    def hold_current(self, sense: Proprioception, mode: SeaMode | str) -> None:
        """Switch every actuator to ``mode`` with the setpoint it currently measures."""
        mode = _sea_mode(mode, "mode")
        if mode is SeaMode.MOTOR_POSITION:
            current = self._last_cmd if self._last_cmd is not None else sense.motor
        elif mode is SeaMode.PULLEY_POSITION:
            current = sense.pulley
        else:
            current = sense.tau
        self.set_all([mode] * 4, current)

    def reset(self, sense: Proprioception, motor_cmd: np.ndarray) -> None:
        """Continue from ``motor_cmd`` (the command last sent to the servos) [rad]."""
        self._last_cmd = _four_floats(motor_cmd, "motor_cmd")
        self._rebase = True
        self._rebase_which = [True] * 4

    def step(self, sense: Proprioception, dt: float) -> np.ndarray:
        """Motor position commands [rad] for one tick of ``dt`` [s]."""
        return np.array(
            self.step_floats(sense.motor.tolist(), sense.pulley.tolist(), sense.tau.tolist(), dt)
        )

    def step_floats(
        self, motor: list[float], pulley: list[float], tau: list[float], dt: float
    ) -> list[float]:
        """:meth:`step` on lists of floats: measured ``motor`` and ``pulley`` angles [rad] and
        joint torques ``tau`` [N*m] (e.g. :attr:`ProprioceptionFilter.lists`); returns the motor
        commands [rad] as a new list."""
        if self._last_cmd is None:
            self._last_cmd = [float(x) for x in motor]
        laws = self._laws or self._make_laws()
        last, integral, setpoints = self._last_cmd, self._integral, self._setpoints
        torque, pulley_position = _TORQUE, _PULLEY
        rebase = self._rebase_which if self._rebase else None
        max_step = self.gains.max_command_rate * dt
        motor_min, motor_max = self.motor_min, self.motor_max
        cmd = [0.0] * 4
        # plain comparisons, not min()/max(): the same values at a fraction of the cost
        for i in range(4):
            mode, kp, ki, k = laws[i]
            sp = setpoints[i]
            if mode is torque:  # feed-forward: the deflection that makes sp [rad]
                base = pulley[i] + sp * k
                error = (sp - tau[i]) * k
            elif mode is pulley_position:
                base, error = sp, sp - pulley[i]
            else:  # motor position: the setpoint itself, no loop
                base, error = sp, 0.0
            proportional = base + kp * error
            previous = last[i]
            if rebase is not None and rebase[i]:
                # a mode with an integrator starts where the last command was; motor position
                # mode has none and relies on the rate limit below for continuity
                integral[i] = previous - proportional if ki > 0 else 0.0
            low = previous - max_step
            if motor_min > low:
                low = motor_min
            high = previous + max_step
            if motor_max < high:
                high = motor_max
            held = integral[i]
            integrated = held + ki * error * dt
            wanted = proportional + integrated
            # anti-windup: do not integrate further while the command is held at a limit
            if not ((wanted > high and error > 0) or (wanted < low and error < 0)):
                integral[i] = held = integrated
            c = proportional + held
            if low > c:
                c = low
            cmd[i] = high if high < c else c
        if rebase is not None:
            self._rebase = False
            self._rebase_which = [False] * 4
        self._last_cmd = cmd
        return list(cmd)

    def _make_laws(self) -> tuple[tuple[SeaMode, float, float, float], ...]:
        """(mode, kp, ki, rad per N*m of joint torque) per actuator, the gains in motor-command
        rad per unit error."""
        g = self.gains
        gains = {
            SeaMode.MOTOR_POSITION: (0.0, 0.0),
            SeaMode.PULLEY_POSITION: (g.pulley_kp, g.pulley_ki),
            SeaMode.TORQUE: (g.torque_kp, g.torque_ki),
        }
        self._laws = tuple(
            (m, *gains[m], k) for m, k in zip(self._modes, self._rad_per_torque, strict=True)
        )
        return self._laws


_TORQUE, _PULLEY = SeaMode.TORQUE, SeaMode.PULLEY_POSITION


def _sea_mode(mode: SeaMode | str, field: str) -> SeaMode:
    """``mode`` as a :class:`SeaMode`, or :class:`ConfigError` naming ``field``."""
    try:
        return SeaMode(mode)
    except ValueError:
        valid = ", ".join(m.value for m in SeaMode)
        raise ConfigError(field, f"{mode!r} is not one of {valid}") from None


def _actuator(index: int) -> int:
    """``index`` as an actuator index 0..3 (``[p1, d1, p2, d2]``), or :class:`ConfigError`."""
    try:
        i = operator.index(index)
    except TypeError:
        raise ConfigError("index", f"expected an actuator index 0..3, got {index!r}") from None
    if not 0 <= i < 4:
        raise ConfigError("index", f"expected an actuator index 0..3, got {i}")
    return i


def _four_floats(values: Sequence[float] | np.ndarray, name: str) -> list[float]:
    """Four numbers as a list of floats, or :class:`ConfigError` naming ``name``."""
    try:
        out = np.asarray(values, dtype=float).tolist()
    except (TypeError, ValueError):
        raise ConfigError(name, f"expected 4 numbers, got {values!r}") from None
    if not isinstance(out, list) or len(out) != 4 or isinstance(out[0], list):
        raise ConfigError(name, f"expected 4 numbers, got {values!r}")
    return out


class JointSpace:
    """Joint position and joint torque control on top of :class:`SeaModes`."""

    def __init__(self, modes: SeaModes):
        self.modes = modes

    def set_joint_position(self, index: int, q: float) -> None:
        """Hold joint ``index`` at angle ``q`` [rad] (pulley position mode)."""
        i = _actuator(index)
        q = finite(f"q[{i}]", q)
        pulley = float(self.modes.model.pulley_angle(np.full(4, q))[i])
        self.modes.set(i, SeaMode.PULLEY_POSITION, pulley)

    def set_joint_torque(self, index: int, tau: float) -> None:
        """Apply joint torque ``tau`` [N*m] at joint ``index`` (torque mode)."""
        self.modes.set(index, SeaMode.TORQUE, tau)

    def set_torques(self, tau: Sequence[float]) -> None:
        for i, value in enumerate(tau):
            self.set_joint_torque(i, value)
