"""The three SEA-level modes, per actuator and switchable online: motor position, pulley position
and torque (joint torque: the SEA's spring torque mapped through the tendon).

Every mode produces a motor position command. A mode change is bumpless: the new mode's integrator
is initialised so that its first command equals the last one sent, and every command is
rate-limited to what the servo can follow (this alone carries motor position mode, which has no
integrator), so no mode or setpoint change makes the command jump.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from dataclasses import dataclass

from .antiwindup import clamp_with_antiwindup
from .base import Proprioception
from .checks import finite, four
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
        # [rad/(N*m)] per actuator
        self._rad_per_torque = [1.0 / k for k in model.torque_per_deflection.tolist()]

    @property
    def modes(self) -> tuple[SeaMode, ...]:
        return self._modes_t

    @property
    def mode_values(self) -> tuple[str, ...]:
        """The modes as their string values (``"torque"``, ...)."""
        return self._mode_values

    @property
    def setpoints(self) -> list[float]:
        """The setpoints [rad or N*m, see above], a new list."""
        return list(self._setpoints)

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

    def switch(
        self,
        sense: Proprioception,
        last_cmd: Sequence[float],
        modes: Sequence[SeaMode],
        force: bool = False,
    ) -> None:
        """Change to ``modes`` bumplessly, each actuator holding what it measures (``last_cmd``
        [rad], the command last sent, in motor position mode), before new setpoints; ``force``:
        every actuator, changed or not.

        A changed mode's integrator is re-based on its next step so that the first command
        equals the last one sent; a zero-length step here does that re-basing while the
        setpoint still equals the measured value, so the setpoints set afterwards act in full
        (a motor position setpoint is reached exactly, not offset by the re-basing)."""
        changed = force
        for i, mode in enumerate(modes):
            if force or mode is not self._modes[i]:
                if mode is SeaMode.MOTOR_POSITION:
                    held = last_cmd[i]
                elif mode is SeaMode.PULLEY_POSITION:
                    held = sense.pulley[i]
                else:
                    held = sense.tau[i]
                self.set(i, mode, held)
                changed = True
        if changed:
            self.step(sense, 0.0)

    def reset(self, motor_cmd: Sequence[float]) -> None:
        """Continue from ``motor_cmd`` (the command last sent to the servos) [rad]."""
        self._last_cmd = four("motor_cmd", motor_cmd)
        self._rebase = True
        self._rebase_which = [True] * 4

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        """Motor position commands [rad] for one tick of ``dt`` [s], as a new list: from the
        measured ``motor`` and ``pulley`` angles and joint torques ``tau`` of ``sense``."""
        pulley, tau = sense.pulley, sense.tau
        if self._last_cmd is None:
            self._last_cmd = list(sense.motor)
        laws = self._laws or self._make_laws()
        last, integral, setpoints = self._last_cmd, self._integral, self._setpoints
        torque, pulley_position = _TORQUE, _PULLEY
        rebase = self._rebase_which if self._rebase else None
        base = [0.0] * 4
        increment = [0.0] * 4
        for i in range(4):
            mode, kp, ki, k = laws[i]
            sp = setpoints[i]
            if mode is torque:  # feed-forward: the deflection that makes sp [rad]
                feed = pulley[i] + sp * k
                error = (sp - tau[i]) * k
            elif mode is pulley_position:
                feed, error = sp, sp - pulley[i]
            else:  # motor position: the setpoint itself, no loop
                feed, error = sp, 0.0
            base[i] = proportional = feed + kp * error
            increment[i] = ki * error * dt
            if rebase is not None and rebase[i]:
                # a mode with an integrator starts where the last command was; motor position
                # mode has none and relies on the rate limit for continuity
                integral[i] = last[i] - proportional if ki > 0 else 0.0
        if rebase is not None:
            self._rebase = False
            self._rebase_which = [False] * 4
        self._last_cmd = cmd = clamp_with_antiwindup(
            base,
            increment,
            integral,
            last,
            self.gains.max_command_rate * dt,
            self.motor_min,
            self.motor_max,
        )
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
