"""The handshake of ``seagrip emulate``: once its emulators serve, it prints ONE JSON line (device
paths and ids: ``{"servo_port": ..., "can_interface": "slcan", "can_channel": ..., ...}``) on
stdout, then serves until SIGTERM or SIGINT.

Both sides live here: :func:`write_handshake` (the emulator) and :func:`read_handshake` (whoever
started it); :class:`EmulatorProcess` starts ``seagrip emulate ARGS`` and waits for the line (the
hil driver, the tests and the benchmarks use it).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from typing import IO, Any

from ..errors import DeviceNotConnected

START_TIMEOUT = 30.0  # [s] for the emulator subprocess to print its JSON line


def emulate_command(*args: str) -> list[str]:
    """The command line that runs ``seagrip emulate ARGS`` with this interpreter."""
    return [sys.executable, "-m", "seagrip.drivers.cli", "emulate", *args]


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


class EmulatorProcess:
    """``seagrip emulate ARGS`` as a subprocess in its own session (a Ctrl-C meant for the
    parent does not stop the emulated hardware first); a context manager.

    ``start()`` returns once the handshake is in ``info`` (:class:`DeviceNotConnected` if it does
    not come); ``stop()`` sends SIGTERM to its process group (SIGKILL after ``timeout``) and
    returns the exit status.
    """

    def __init__(
        self,
        args: Sequence[str] = (),
        *,
        timeout: float = START_TIMEOUT,
        stderr: int | IO[Any] | None = None,
    ):
        self.argv = emulate_command(*args)
        self.timeout = timeout
        self.stderr = stderr
        self.proc: subprocess.Popen | None = None
        self.info: dict[str, Any] | None = None

    def start(self) -> EmulatorProcess:
        if self.proc is not None and self.info is not None:
            return self
        self.proc = subprocess.Popen(
            self.argv,
            stdout=subprocess.PIPE,
            stderr=self.stderr,
            text=True,
            start_new_session=True,
        )
        try:
            self.info = read_handshake(self.proc, self.timeout)
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self, timeout: float = 5.0) -> int | None:
        """Stop the emulator (if it still runs); its exit status (None if never started)."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            _signal_group(proc, signal.SIGTERM)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
        return proc.returncode

    def __enter__(self) -> EmulatorProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):  # already gone
        os.killpg(proc.pid, sig)


def hardware_config(
    info: Mapping[str, Any], calibration: str | os.PathLike[str], **hardware: Any
) -> str:
    """A seagripd config (TOML text) whose ``hardware`` driver opens the emulator of handshake
    ``info`` with the calibration file ``calibration``; ``hardware``: more ``[hardware]`` keys
    (numbers, strings, booleans)."""
    section: dict[str, Any] = {
        "port": info["servo_port"],
        "can_interface": info["can_interface"],
        "can_channel": info["can_channel"],
        "calibration": os.fspath(calibration),
        **hardware,
    }
    lines = ['driver = "hardware"', "", "[hardware]"]
    lines += [f"{key} = {json.dumps(value)}" for key, value in section.items()]
    for table in ("servo_ids", "encoder_ids"):
        ids = ", ".join(f"{name} = {number}" for name, number in info[table].items())
        lines.append(f"{table} = {{ {ids} }}")
    return "\n".join(lines) + "\n"


__all__ = [
    "START_TIMEOUT",
    "EmulatorProcess",
    "hardware_config",
    "emulate_command",
    "read_handshake",
    "write_handshake",
]
