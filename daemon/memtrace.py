"""A diagnostic for memory growth: Python allocations traced with :mod:`tracemalloc`, snapshots
written to a directory at a fixed period.

Off unless ``$SEAGRIP_TRACEMALLOC`` is set to ``DIR`` or ``DIR:PERIOD_S`` (default period
300 s); ``benchmarks/soak.py --tracemalloc`` sets it and compares the snapshots. Tracing costs
CPU on every allocation and each snapshot holds the interpreter lock while it copies the traces
(tens to hundreds of milliseconds: missed deadlines), so it is for soaks, never for a cell.
"""

from __future__ import annotations

import logging
import os
import threading
import tracemalloc
from pathlib import Path

ENV = "SEAGRIP_TRACEMALLOC"
DEFAULT_PERIOD_S = 300.0
FRAMES = 1  # one frame per trace: the allocating line (cheapest; enough to find a leak's site)

log = logging.getLogger("seagripd")


class MemoryTrace:
    """Traces allocations from :meth:`start` on; a daemon thread dumps a snapshot to
    ``directory/snapshot-NNNN.tracemalloc`` every ``period_s`` [s]."""

    def __init__(self, directory: Path, period_s: float = DEFAULT_PERIOD_S):
        self.directory = directory
        self.period_s = period_s
        self._stop = threading.Event()
        self._dumped = 0
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="seagripd-memtrace", daemon=True)

    @classmethod
    def from_environment(cls) -> MemoryTrace | None:
        value = os.environ.get(ENV, "")
        if not value:
            return None
        directory, sep, period = value.rpartition(":")
        if not sep or not period.replace(".", "", 1).isdigit():
            directory, period = value, ""
        return cls(Path(directory), float(period) if period else DEFAULT_PERIOD_S)

    def start(self) -> MemoryTrace:
        self.directory.mkdir(parents=True, exist_ok=True)
        tracemalloc.start(FRAMES)
        self._thread.start()
        log.warning(
            "tracemalloc on (%s): a snapshot every %g s to %s (a diagnostic: it slows the loop)",
            ENV,
            self.period_s,
            self.directory,
        )
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.dump()

    def dump(self) -> None:
        """Write the next snapshot."""
        with self._lock:
            snapshot = tracemalloc.take_snapshot()
            snapshot.dump(str(self.directory / f"snapshot-{self._dumped:04d}.tracemalloc"))
            self._dumped += 1

    def stop(self) -> None:
        """Tracing off (no snapshot at the stop: by then the loop has let go of its buffers)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        tracemalloc.stop()


__all__ = ["ENV", "MemoryTrace"]
