"""The watch on the driver's readings: a healthy one updates the sensing; a bad one (a failed
read, a reading the driver flags, a non-finite or malformed one) is counted, and enough of them
in a row, or a read that failed outright, is a fault."""

from __future__ import annotations

from .base import ReadFailure, Reading
from .sensing import ProprioceptionFilter, four_angles
from .vocabulary import JOINT_NAMES


class ReadingWatch:
    """Readings into ``sensing``; ``stale_ticks`` bad readings in a row fault.

    ``ok``: the last reading was healthy; ``bad_in_a_row``; ``bad_ticks``: ticks that ran on the
    last good reading since the start."""

    def __init__(self, sensing: ProprioceptionFilter, stale_ticks: int):
        self.sensing = sensing
        self.stale_ticks = stale_ticks
        self.ok = False
        self.bad_in_a_row = 0
        self.bad_ticks = 0

    def healthy(self, reading: Reading | ReadFailure) -> bool:
        """A reading that is not flagged and is four finite angles of each kind updates the
        sensing: True."""
        if type(reading) is ReadFailure or not reading.status.ok:
            return False
        motor, pulley = four_angles(reading.motor), four_angles(reading.pulley)
        if motor is None or pulley is None:
            return False
        self.ok = True
        self.bad_in_a_row = 0
        self.sensing.update(reading.t, motor, pulley)
        return True

    def bad(self, reading: Reading | ReadFailure) -> tuple[str, str] | None:
        """Count a reading that :meth:`healthy` refused; the fault it makes (code, message),
        if it makes one. A failed read faults at once, unless it is transient (a timeout after
        the bus driver's retries): that, a flagged, a non-finite or a malformed reading holds
        the command, and ``stale_ticks`` of them in a row fault."""
        self.ok = False
        if type(reading) is ReadFailure:
            if not reading.transient:
                return "driver_error", reading.message
            why = reading.message
        else:
            stale = [n for n, s in zip(JOINT_NAMES, reading.status.stale, strict=True) if s]
            why = ", ".join(reading.status.faults) or (
                f"stale: {','.join(stale)}" if stale else "non-finite or malformed reading"
            )
        self.bad_in_a_row += 1
        self.bad_ticks += 1
        if self.bad_in_a_row >= self.stale_ticks:
            return "stale_reading", f"{self.bad_in_a_row} bad readings in a row ({why})"
        return None
