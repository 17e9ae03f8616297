"""The lifecycle the emulated buses and the plant share: a daemon thread from start to stop."""

from __future__ import annotations

import threading
from typing import Self


class ServingThread:
    """Runs :meth:`_serve` on a daemon thread named ``thread_name`` from :meth:`start` on;
    :meth:`stop` sets ``_stop`` (which ``_serve`` polls) and waits up to 2 s for the thread."""

    thread_name = "emulator"

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _serve(self) -> None:
        raise NotImplementedError

    def start(self) -> Self:
        self._thread = threading.Thread(target=self._serve, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
