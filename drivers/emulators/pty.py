"""Pseudo-terminal pairs for the emulators: the emulator keeps the master end, a driver opens
the slave path (``/dev/pts/N``) exactly as it would open ``/dev/ttyUSB0``.

A pty gets a new number every time, so an emulator that is stopped and started again (what an
unplug and a replug look like) would come back under another name. With ``link``, the pair
owns a stable symlink to its slave path instead, like the ``/dev/serial/by-id/...`` names udev
gives a USB adapter: a new pair with the same link takes it over."""

from __future__ import annotations

import contextlib
import os
import select
import termios
import time
import tty


class PtyPair:
    """A raw pty; ``path`` is what a driver opens (the slave, or ``link`` to it), ``master``
    what the emulator reads/writes. ``pty_path``: the slave itself."""

    def __init__(self, link: str | os.PathLike[str] | None = None) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave, termios.TCSANOW)  # no echo, no line discipline
        os.set_blocking(self.master, False)
        self.pty_path = os.ttyname(self._slave)
        # The emulator holds the slave open too, so the master never sees a hang-up (EIO)
        # between two clients.
        self.link = None if link is None else os.fspath(link)
        if self.link is not None:
            try:
                replace_symlink(self.pty_path, self.link)
            except OSError:
                self.close()
                raise
        self.path = self.link or self.pty_path

    def close(self) -> None:
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.master = self._slave = -1
        if self.link is not None:
            with contextlib.suppress(OSError):
                if os.readlink(self.link) == self.pty_path:  # not taken over by another
                    os.unlink(self.link)

    def read_available(self, size: int, timeout: float = 0.05) -> bytes:
        """What the driver wrote, up to ``size`` bytes, waiting up to ``timeout`` [s] for it;
        ``b""`` when nothing came (or no client has opened the slave side yet)."""
        ready, _, _ = select.select([self.master], [], [], timeout)
        if not ready:
            return b""
        try:
            return os.read(self.master, size)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:  # no client on the slave side yet
            time.sleep(0.01)
            return b""

    def write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.master, view)
            except BlockingIOError:
                select.select([], [self.master], [], 0.01)
                continue
            view = view[n:]

    def write_or_drop(self, data: bytes) -> bool:
        """Write ``data`` if the pty has room now, else drop all of it (an adapter overflow)."""
        _, writable, _ = select.select([], [self.master], [], 0)
        if not writable:
            return False
        try:
            n = os.write(self.master, data)
        except (BlockingIOError, OSError):
            return False
        if n < len(data):
            self.write_all(data[n:])  # finish the line so the stream stays framed
        return True


def replace_symlink(target: str, link: str) -> None:
    """Make ``link`` a symlink to ``target``, atomically replacing whatever ``link`` was."""
    tmp = f"{link}.{os.getpid()}.tmp"
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
    os.symlink(target, tmp)
    try:
        os.replace(tmp, link)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
