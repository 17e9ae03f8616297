"""Drivers for the four SEAs: one interface, several backends (sim, hardware, hil)."""

from .base import ActuatorSpec, Driver, DriverStatus, HardwareDescription, Reading
from .errors import BusFault, DeviceNotConnected, DriverConfigError, DriverError, DriverTimeout
from .registry import DRIVERS, make_driver

__all__ = [
    "DRIVERS",
    "ActuatorSpec",
    "BusFault",
    "Driver",
    "DriverConfigError",
    "DriverError",
    "DriverStatus",
    "DriverTimeout",
    "HardwareDescription",
    "DeviceNotConnected",
    "Reading",
    "make_driver",
]
