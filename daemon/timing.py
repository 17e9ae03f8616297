"""Fixed-rate scheduling against absolute deadlines, and loop statistics.

Deadlines are ``t0 + k * period``: a late tick never shifts the ones after it (no drift). The
clock sleeps until ``spin`` seconds before the deadline (``time.sleep`` overshoots by ~100 us on
these machines), then spins on ``perf_counter``. When a tick ends after the next deadline has
already passed it is an *overrun*; whole periods that were missed are skipped (counted in
``missed``) instead of being run back to back.
"""

from __future__ import annotations

import time
from collections import deque

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.statistics import summarize

HARD_SPIN = 50e-6  # [s]


class DeadlineClock:
    """Absolute-deadline tick scheduler.

    period: tick period [s]; spin: busy-wait window before each deadline [s].
    """

    def __init__(self, period: float, spin: float = 200e-6, now=time.perf_counter):
        if not period > 0:
            raise ConfigError("period", f"must be positive, got {period!r} s")
        self.period = period
        self.spin = spin
        self._now = now
        self.t0 = now()
        self.k = 0  # index of the next deadline
        self.overruns = 0  # ticks that ended after the following deadline
        self.missed = 0  # deadlines skipped because the loop was more than a period late

    @property
    def next_deadline(self) -> float:
        return self.t0 + self.k * self.period

    def wait(self) -> tuple[float, float]:
        """Block until the next deadline; return ``(deadline, lateness)`` [s] of the tick."""
        deadline = self.next_deadline
        now = self._now()
        if now <= deadline:
            remaining = deadline - now - self.spin
            if remaining > 0:
                time.sleep(remaining)
            # Spin: yield the GIL (zenoh callbacks may run) until the last HARD_SPIN seconds,
            # then hold it so that nothing can come between the deadline and the tick.
            yield_until = deadline - HARD_SPIN
            while self._now() < yield_until:
                time.sleep(0)
            while self._now() < deadline:
                pass
            now = self._now()
        else:
            self.overruns += 1
            late_periods = int((now - deadline) / self.period)
            if late_periods >= 1:
                # Skip deadlines that already passed; keep the grid (no drift).
                self.missed += late_periods
                self.k += late_periods
                deadline = self.next_deadline
        self.k += 1
        return deadline, now - deadline


class LoopStats:
    """Rolling window of tick period, execution time and lateness [s]."""

    def __init__(self, window: int):
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ConfigError("window", f"must be a positive number of ticks, got {window!r}")
        self.periods: deque[float] = deque(maxlen=window)
        self.exec_times: deque[float] = deque(maxlen=window)
        self.lateness: deque[float] = deque(maxlen=window)
        self.ticks = 0
        self._last_start: float | None = None

    def record(self, start: float, end: float, lateness: float) -> None:
        if self._last_start is not None:
            self.periods.append(start - self._last_start)
        self._last_start = start
        self.exec_times.append(end - start)
        self.lateness.append(lateness)
        self.ticks += 1

    @staticmethod
    def summary_us(samples) -> dict[str, float]:
        """p50/p99/max [us] of a sequence of durations [s], to 0.1 us."""
        return summarize(samples, scale=1e6, ndigits=1)

    def measured_rate(self) -> float:
        if not self.periods:
            return 0.0
        mean = sum(self.periods) / len(self.periods)
        return 1.0 / mean if mean > 0 else 0.0


class RateWatch:
    """Watches the loop's rate over consecutive windows of ``window`` [s]: a window with fewer
    than ``fraction`` x ``rate_hz`` x ``window`` ticks is *slow*. The first slow window is a
    warning, ``windows`` slow ones in a row a fault; a good window resets the count.
    ``fraction`` 0 switches the watch off."""

    def __init__(self, rate_hz: float, fraction: float, window: float = 1.0, windows: int = 2):
        if not 0.0 <= fraction < 1.0:
            raise ConfigError("loop.min_rate_fraction", f"must be within [0, 1), got {fraction}")
        self.expected = fraction * rate_hz * window  # ticks a window must have
        self.window = window
        self.windows = windows
        self.slow = 0  # slow windows in a row
        self.measured_hz = rate_hz
        self._start: float | None = None
        self._ticks = 0

    def tick(self, now: float) -> str | None:
        """One tick at ``now`` [s]; at the end of a window ``"slow"`` or ``"fault"`` when it
        was slow (``measured_hz`` says how slow), else ``None``."""
        if self.expected <= 0:
            return None
        if self._start is None:
            self._start = now
        self._ticks += 1
        elapsed = now - self._start
        if elapsed < self.window:
            return None
        self.measured_hz = self._ticks / elapsed
        slow = self._ticks < self.expected * elapsed / self.window
        self._start, self._ticks = now, 0
        if not slow:
            self.slow = 0
            return None
        self.slow += 1
        return "fault" if self.slow >= self.windows else "slow"
