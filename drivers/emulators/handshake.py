"""The handshake of ``seagrip emulate``: once its emulators serve, it prints ONE JSON line (device
paths and ids: ``{"servo_port": ..., "can_interface": "slcan", "can_channel": ..., ...}``) on
stdout, then serves until SIGTERM or SIGINT.

Both sides of the line live here: :func:`write_handshake` (the emulator) and
:func:`read_handshake` (whoever started it, e.g.
:class:`~seagrip.drivers.emulators.process.EmulatorProcess`).
"""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from collections.abc import Mapping
from typing import IO, Any

from ..errors import DeviceNotConnected

START_TIMEOUT = 30.0  # [s] for the emulator subprocess to print its JSON line


def write_handshake(info: Mapping[str, Any], stream: IO[str] | None = None) -> None:
    """Print the handshake: ``info`` as one JSON line, flushed at once."""
    print(json.dumps(dict(info)), file=stream or sys.stdout, flush=True)


def read_handshake(proc: subprocess.Popen, timeout: float = START_TIMEOUT) -> dict[str, Any]:
    """Wait up to ``timeout`` [s] for the JSON line of ``proc`` (started with ``stdout=PIPE``,
    text mode) and return it; :class:`DeviceNotConnected` if it exits first, prints something
    else, or stays silent."""
    if proc.stdout is None:
        raise DeviceNotConnected("emulator: its stdout is not a pipe; no handshake to read")
    fd = proc.stdout.fileno()
    deadline = time.monotonic() + timeout
    while True:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if line:
                try:
                    info = json.loads(line)
                except json.JSONDecodeError:
                    info = None
                if not isinstance(info, dict):
                    raise DeviceNotConnected(
                        f"emulator: printed {line.strip()[:80]!r}, not its JSON line"
                    )
                return info
        if proc.poll() is not None:
            raise DeviceNotConnected(
                f"emulator: exited with status {proc.returncode} before its JSON line"
            )
        if time.monotonic() > deadline:
            raise DeviceNotConnected(f"emulator: no JSON line within {timeout:g} s")


__all__ = ["START_TIMEOUT", "read_handshake", "write_handshake"]
