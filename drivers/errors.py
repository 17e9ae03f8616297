"""Driver errors: the ``DriverError`` branch of the one error tree
(:mod:`seagrip.controllers.errors`), re-exported where driver code looks for them."""

from __future__ import annotations

from seagrip.controllers.errors import (
    BusFault,
    DeviceNotConnected,
    DriverConfigError,
    DriverError,
    DriverTimeout,
)

__all__ = ["BusFault", "DeviceNotConnected", "DriverConfigError", "DriverError", "DriverTimeout"]
