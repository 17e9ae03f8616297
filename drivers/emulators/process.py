"""``seagrip emulate ARGS`` as a subprocess: :class:`EmulatorProcess` starts it and waits for its
handshake (:mod:`.handshake`); :func:`hardware_config` turns the handshake into a seagripd
config that opens the emulated hardware. The hil driver, the tests and the benchmarks use it."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from typing import IO, Any

from .handshake import START_TIMEOUT, read_handshake


def emulate_command(*args: str) -> list[str]:
    """The command line that runs ``seagrip emulate ARGS`` with this interpreter."""
    return [sys.executable, "-m", "seagrip.drivers.cli", "emulate", *args]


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


__all__ = ["EmulatorProcess", "emulate_command", "hardware_config"]
