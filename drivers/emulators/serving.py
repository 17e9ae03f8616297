"""The lifecycle the emulated buses and the plant share: daemon threads from start to stop."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Self


class ServingThread:
    """Runs each of :meth:`_loops` (by default :meth:`_serve`, named ``thread_name``) on a daemon
    thread from :meth:`start` on; :meth:`stop` sets ``_stop`` (which the loops poll) and waits up
    to 2 s for each thread."""

    thread_name = "emulator"

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def _serve(self) -> None:
        """The one loop of a single-threaded emulator (a subclass's): serve until ``_stop``."""
        raise NotImplementedError(f"{type(self).__name__} serves no loop of its own")

    def _loops(self) -> list[tuple[Callable[[], None], str]]:
        """The (loop, thread name) pairs :meth:`start` runs."""
        return [(self._serve, self.thread_name)]

    def threads(self) -> list[threading.Thread]:
        """The threads :meth:`start` started (none before it)."""
        return list(self._threads)

    def start(self) -> Self:
        for target, name in self._loops():
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
