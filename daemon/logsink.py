"""Where seagripd's log records go: a bounded queue, and a thread that writes them to stderr (the
journal under systemd).

A log line never makes the control loop (or a zenoh thread) wait for a slow or stalled reader of
stderr, and a stalled reader never costs memory without bound: the queue holds at most
:data:`MAX_QUEUED` records; a record that finds it full is dropped and counted
(:attr:`LogSink.dropped`, published as ``log_dropped`` in ``seagrip/<id>/stats``). When the
writer gets going again, the first line it writes says how many were dropped.
"""

from __future__ import annotations

import logging
import logging.handlers
import queue
import sys
import threading
from typing import TextIO

MAX_QUEUED = 1000  # log records waiting for the writer thread; beyond: dropped and counted
STOP_WAIT_S = 2.0  # [s] longest wait at exit for the writer to write out what is queued
FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


class _DroppingHandler(logging.handlers.QueueHandler):
    """Puts records on a bounded queue; a full queue drops the record and counts it."""

    def __init__(self, records: queue.Queue):
        super().__init__(records)
        self._lock_dropped = threading.Lock()
        self.dropped = 0

    def emit(self, record: logging.LogRecord) -> None:
        if self.queue.full():  # before formatting it: a dropped record costs next to nothing
            self._count_drop()
            return
        super().emit(record)

    def enqueue(self, record: logging.LogRecord) -> None:
        try:
            self.queue.put_nowait(record)
        except queue.Full:
            self._count_drop()

    def _count_drop(self) -> None:
        with self._lock_dropped:
            self.dropped += 1


class LogSink:
    """The daemon's log: :meth:`start` installs it on the root logger, :meth:`stop` writes out
    what is queued (waiting at most :data:`STOP_WAIT_S`) and removes it."""

    def __init__(
        self, level: str = "INFO", stream: TextIO | None = None, maxsize: int = MAX_QUEUED
    ):
        self.level = level
        self._records: queue.Queue = queue.Queue(maxsize)
        self._handler = _DroppingHandler(self._records)
        self._stream = logging.StreamHandler(stream or sys.stderr)
        self._stream.setFormatter(logging.Formatter(FORMAT))
        self._thread = threading.Thread(target=self._write, name="seagripd-log", daemon=True)
        self._reported = 0

    @property
    def dropped(self) -> int:
        """Records dropped because the queue was full, since start."""
        return self._handler.dropped

    def start(self) -> LogSink:
        root = logging.getLogger()
        root.setLevel(self.level)
        root.addHandler(self._handler)
        self._thread.start()
        return self

    def _write(self) -> None:
        while (record := self._records.get()) is not None:
            dropped = self._handler.dropped
            if dropped != self._reported:
                note = logging.makeLogRecord(
                    {
                        "name": "seagripd",
                        "levelno": logging.WARNING,
                        "levelname": "WARNING",
                        "msg": f"log: {dropped - self._reported} lines dropped (stderr was not "
                        f"read fast enough; {dropped} since start)",
                    }
                )
                self._reported = dropped
                self._stream.handle(note)
            self._stream.handle(record)

    def stop(self) -> None:
        logging.getLogger().removeHandler(self._handler)
        try:
            self._records.put(None, timeout=STOP_WAIT_S)
        except queue.Full:
            return  # stderr is stalled: what is queued is lost (the thread is a daemon)
        self._thread.join(STOP_WAIT_S)


__all__ = ["MAX_QUEUED", "LogSink"]
