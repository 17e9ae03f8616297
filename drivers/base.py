"""The driver interface: the four SEAs of the gripper, whatever is behind them.

A driver reports only what the real sensors measure (motor and pulley angles, quantised) and takes
only what the real servos accept (motor position commands). Public methods do the shared checks
and call one private hook per backend, in the style of python-can's ``BusABC``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, NamedTuple

from seagrip.controllers.base import HEALTHY, DriverStatus, Reading
from seagrip.controllers.errors import DeviceNotConnected, DriverError, Unsupported
from seagrip.controllers.params import GripperParams
from seagrip.controllers.vocabulary import ResetRequest

__all__ = [
    "HEALTHY",
    "ActuatorSpec",
    "Driver",
    "DriverStatus",
    "HardwareDescription",
    "Reading",
]

N_ACTUATORS = 4


class ActuatorSpec(NamedTuple):
    """What the driver knows about one SEA."""

    name: str  # "p1", "d1", "p2" or "d2"
    motor_counts_per_rev: int  # servo position sensor resolution
    pulley_counts_per_rev: int  # pulley encoder resolution
    motor_min: float  # [rad] lowest accepted motor command
    motor_max: float  # [rad] highest accepted motor command


class HardwareDescription(NamedTuple):
    """Description of the hardware behind a driver."""

    driver: str  # registry name, e.g. "sim"
    actuators: tuple[ActuatorSpec, ...]
    details: Mapping[str, Any]  # backend specifics (ports, ids, model file, ...)


class Driver(ABC):
    """The four SEAs. Use as a context manager: ``with make_driver("sim") as drv: ...``."""

    name: ClassVar[str] = ""

    def __init__(self) -> None:
        self._is_open = False
        self._limits: tuple[list[float], list[float]] | None = None
        self._closing_holds = False  # what the close in progress leaves (see close())

    # --- lifecycle ----------------------------------------------------------------------------
    def open(self) -> None:
        """Connect and prepare the devices. Opening an open driver does nothing. Devices that
        are already set up and holding are adopted as they are (see :meth:`held_command`)."""
        if not self._is_open:
            self._open()
            self._is_open = True

    def close(self, *, hold: bool = False) -> None:
        """Disconnect. Idempotent, and it never raises for a device that went away (what
        cannot be done is logged). By default the devices are left safe (torque off on
        hardware); ``hold``: left as they are, holding their last commands (torque on), for a
        restart that adopts them."""
        if self._is_open:
            self._is_open = False
            self._closing_holds = hold
            try:
                self._close()
            finally:
                self._closing_holds = False

    def close_after_failed_start(self) -> None:
        """Close after a start that failed before the loop ran: what the devices held when
        the driver opened, they hold still (a hardware driver switches off only what its
        open switched on)."""
        self.close(hold=True)

    @property
    def is_open(self) -> bool:
        return self._is_open

    def __enter__(self) -> Driver:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- I/O ----------------------------------------------------------------------------------
    def read(self) -> Reading:
        """Sample motor and pulley angles of the four SEAs (tuples of four floats [rad])."""
        self._require_open()
        return self._read()

    def write(self, motor_cmd: Sequence[float]) -> None:
        """Send four motor position commands [rad], ordered ``[p1, d1, p2, d2]``.

        Commands outside the actuator limits are rejected, not clipped: limits are the
        caller's (the safety supervisor's) job, and a driver never moves somewhere unasked.
        """
        self._require_open()
        self._write(self._checked(motor_cmd))

    def _checked(self, motor_cmd: Sequence[float]) -> list[float]:
        """``motor_cmd`` as four floats within the actuator limits, or :class:`DriverError`
        naming the actuator (NaN is never within them)."""
        try:
            cmd = [float(c) for c in motor_cmd]
        except (TypeError, ValueError):
            raise DriverError(f"motor_cmd: expected 4 numbers, got {motor_cmd!r}") from None
        if len(cmd) != N_ACTUATORS:
            raise DriverError(f"motor_cmd: expected 4 values, got {len(cmd)}")
        low, high = self.motor_limits
        for i, c in enumerate(cmd):
            if not low[i] <= c <= high[i]:
                spec = self.description.actuators[i]
                raise DriverError(
                    f"motor_cmd[{spec.name}]: {c!r} rad is not within "
                    f"[{spec.motor_min:.4f}, {spec.motor_max:.4f}]"
                )
        return cmd

    def clear_faults(self) -> None:
        """Clear what the devices latched or lost: reopen a bus that went away, reboot a servo
        in hardware error. Nothing to clear: nothing changes."""
        self._require_open()
        self._clear_faults()

    def held_command(self) -> list[float] | None:
        """[rad] the motor commands the devices hold now, as last read back (adopted on open,
        or after :meth:`clear_faults`), or ``None``: not known. A (re)started supervisor
        starts from them, so its first command equals what the servos already hold."""
        return None

    def counters(self) -> dict[str, int]:
        """Counters of bus events since the driver was built (retries, timeouts, CRC errors,
        ...), for the daemon's stats; a driver without a bus has none."""
        return {}

    # --- capabilities (defaults for backends that have nothing to say) -------------------------
    def open_pose_motor(self) -> list[float] | None:
        """[rad] motor commands of this hardware's open pose (fingers open, tendons just slack),
        or ``None``: the supervisor derives it from the parameter set."""
        return None

    def reset_scene(self, request: ResetRequest, *, keep_hand: bool) -> None:
        """Set the scene up again (a simulation's object, place and friction; see
        :class:`~seagrip.controllers.vocabulary.ResetRequest`); ``keep_hand``: leave the
        fingers as they are and only take the object away. Real hardware has no scene:
        the default raises :class:`Unsupported`."""
        raise Unsupported(f"reset: the {self.name or 'this'} driver has no scene to set up")

    def scene_description(self) -> dict[str, Any] | None:
        """What a picture of the scene needs (a simulation's model and state, see
        :meth:`SimDriver.scene_description`), or ``None``: real hardware has no scene."""
        return None

    def calibrated_params(self, params: GripperParams) -> GripperParams:
        """``params`` with what this driver's calibration identified (spring rates); the
        default has no calibration and returns ``params`` unchanged."""
        return params

    @property
    def motor_limits(self) -> tuple[list[float], list[float]]:
        """Lowest and highest accepted motor command [rad] per actuator (four floats each)."""
        if self._limits is None:
            actuators = self.description.actuators
            self._limits = (
                [float(a.motor_min) for a in actuators],
                [float(a.motor_max) for a in actuators],
            )
        return self._limits

    @property
    @abstractmethod
    def description(self) -> HardwareDescription:
        """Names, resolutions and limits of the actuators."""

    # --- backend hooks ------------------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _close(self) -> None: ...

    @abstractmethod
    def _read(self) -> Reading: ...

    @abstractmethod
    def _write(self, motor_cmd: list[float]) -> None: ...

    def _clear_faults(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Backend hook of :meth:`clear_faults`; backends without latched faults keep this."""

    def _require_open(self) -> None:
        if not self._is_open:
            raise DeviceNotConnected(f"driver {self.name!r} is not open")
