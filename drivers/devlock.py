"""Exclusive locks on the devices a driver opens, taken before any byte goes to one.

Two processes that drive the same bus corrupt each other's traffic, and the one that exits last
closes the adapter under the other. So every device a driver opens is locked first, with a
non-blocking ``flock``:

* a device with a path (a serial port, an slcan adapter's tty, a symlink to one) is locked on
  the device node itself, which every process that opens it sees, whatever path it took;
* a device known by name only (a socketcan interface such as ``can0``) gets a lock file
  ``seagrip-<kind>-<name>.lock`` in :data:`LOCK_DIR` (``$SEAGRIP_LOCK_DIR``, else ``/run/lock``,
  else the temporary directory), which every seagrip process on the host uses.

The lock goes with the file descriptor: a process that dies releases it.
"""

from __future__ import annotations

import fcntl
import os
import re
import tempfile
from pathlib import Path

from .errors import DeviceNotConnected, DriverError

LOCK_DIR_ENV = "SEAGRIP_LOCK_DIR"


class DeviceBusy(DriverError):
    """Another process holds the device (its lock); nothing was sent to it."""


def lock_dir() -> Path:
    """Where lock files of devices without a path go (see the module docstring)."""
    if os.environ.get(LOCK_DIR_ENV):
        return Path(os.environ[LOCK_DIR_ENV])
    run_lock = Path("/run/lock")
    if run_lock.is_dir() and os.access(run_lock, os.W_OK):
        return run_lock
    return Path(tempfile.gettempdir())


class DeviceLock:
    """An exclusive lock on one device; :meth:`acquire` raises :class:`DeviceBusy` (held by
    another process) or :class:`DeviceNotConnected` (a device path that does not exist).

    what: the device in messages (``servo bus``, ``CAN slcan``); path: its device node, or
    None for a device known by ``name`` only (a lock file is used).
    """

    def __init__(self, what: str, *, path: str | None = None, name: str | None = None):
        if (path is None) == (name is None):
            raise ValueError("give a device path or a name")
        self.what = what
        self.path = path
        self.name = name
        self._fd = -1

    @classmethod
    def for_port(cls, what: str, port: str, kind: str) -> DeviceLock:
        """The lock of ``port``: the device node when it is a path (``/dev/ttyUSB0``, an slcan
        adapter's tty), else a lock file per ``kind`` and name (socketcan ``can0``, a pyserial
        URL)."""
        if port.startswith("/"):
            return cls(what, path=port)
        return cls(what, name=f"{kind}-{port}")

    @classmethod
    def for_can(cls, interface: str, channel: str) -> DeviceLock | None:
        """The lock of a python-can channel (None for ``virtual``, which lives inside one
        process)."""
        if interface == "virtual":
            return None
        return cls.for_port(f"CAN {interface}:{channel}", str(channel), f"can-{interface}")

    @property
    def held(self) -> bool:
        return self._fd >= 0

    def _lock_file(self) -> Path:
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", str(self.name))
        return lock_dir() / f"seagrip-{safe}.lock"

    def acquire(self) -> None:
        if self.held:
            return
        if self.path is not None:
            target = self.path
            flags = os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK
        else:
            target = str(self._lock_file())
            flags = os.O_RDWR | os.O_CREAT
        try:
            fd = os.open(target, flags, 0o666)
        except FileNotFoundError:
            raise DeviceNotConnected(f"{self.what}: {target}: no such device") from None
        except OSError as exc:
            raise DeviceNotConnected(
                f"{self.what}: cannot open {target} to lock it: {exc}"
            ) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            holder = "" if self.path is not None else f" (lock file {target})"
            raise DeviceBusy(
                f"{self.what} is in use by another process{holder}: is another seagripd or a "
                "seagrip tool running on it?"
            ) from None
        except OSError as exc:
            os.close(fd)
            raise DeviceNotConnected(f"{self.what}: cannot lock {target}: {exc}") from exc
        if self.path is None:  # who holds it, for a person looking at the lock file
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            os.close(fd)  # closing the descriptor releases the flock

    def __enter__(self) -> DeviceLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


__all__ = ["DeviceBusy", "DeviceLock", "LOCK_DIR_ENV", "lock_dir"]
