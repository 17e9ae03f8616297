"""Start ``seagripd`` as a subprocess and wait until it serves: the one launcher of the daemon for
``seagrip demo``, the tests and the benchmarks.

    from seagrip.clients.launch import DaemonProcess

    with DaemonProcess("--rate", "500", gripper_id="demo") as daemon:   # on a free loopback port
        with daemon.gripper() as g:
            print(g.state()["phase"])

The daemon is a separate process (``python -m seagrip.daemon.main``): nothing here imports its
code. "Up" means what a client sees: it answers ``info`` and publishes state, checked through
the client API (:class:`~seagrip.clients.client.Gripper`). Imports the standard library, zenoh and
the client only.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import zenoh

from .client import Gripper, client_config, wait_for_daemon
from .errors import NotConnected, RequestTimeout, SeagripError

SEAGRIPD_MODULE = "seagrip.daemon.main"
START_TIMEOUT = 60.0  # [s] loading the sim (or starting the hil emulators) on a busy host
LOOPBACK_TCP = "tcp/127.0.0.1:{port}"


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that nothing listens on right now (the kernel's choice)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def seagripd_command(*args: str, nice: int | None = None) -> list[str]:
    """The command line that runs ``seagripd ARGS`` with this interpreter.

    nice: the daemon's nice value, as ``Nice=`` in its systemd unit (``nice -n``: below 0 needs
        root; refused, ``nice`` says so on stderr and the daemon runs at this process's value);
        None: this process's.
    """
    command = [sys.executable, "-m", SEAGRIPD_MODULE, *args]
    return command if nice is None else ["nice", "-n", str(nice), *command]


class DaemonProcess:
    """``seagripd ARGS`` as a subprocess that listens on ``listen``; a context manager.

    args: seagripd arguments (``--sim``, ``--rate``, ``--config``, ...); ``--listen`` and ``--id``
        are added from ``listen`` and ``gripper_id``.
    port: the port put into ``listen`` (default: a free one).
    listen: the endpoint, ``{port}`` replaced by ``port`` (e.g. ``"tls/localhost:{port}"``).
    env: added to this process's environment.
    capture: send the daemon's output to a temporary log (:meth:`output`) instead of inheriting
        this process's stdout and stderr.
    user, password, config_file: how clients authenticate (passed to every :meth:`gripper`).
    nice: the daemon's nice value (see :func:`seagripd_command`).

    ``start()`` (or ``with``) returns once the daemon answers ``info`` and publishes state;
    ``info`` then holds its info map. ``stop()`` sends SIGTERM and returns the exit status.
    """

    def __init__(
        self,
        *args: str,
        gripper_id: str = "gripper",
        port: int | None = None,
        listen: str = LOOPBACK_TCP,
        env: Mapping[str, str] | None = None,
        capture: bool = True,
        user: str | None = None,
        password: str | None = None,
        config_file: str | os.PathLike[str] | None = None,
        nice: int | None = None,
    ):
        self.port = port or free_port()
        self.endpoint = listen.replace("{port}", str(self.port))
        self.gripper_id = gripper_id
        self.args = ["--listen", self.endpoint, "--id", gripper_id, *args]
        self.env = {**os.environ, **(env or {})}
        self.capture = capture
        self.nice = nice
        self.client_options: dict[str, Any] = {
            "user": user,
            "password": password,
            "config_file": None if config_file is None else os.fspath(config_file),
        }
        self.proc: subprocess.Popen | None = None
        self.info: dict[str, Any] | None = None
        self._log: IO[bytes] | None = None

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self, timeout: float = START_TIMEOUT) -> DaemonProcess:
        """Start seagripd and wait until it serves; on failure stop it and raise
        :class:`NotConnected` (it exited) or :class:`RequestTimeout` (it did not come up), with
        the end of its log."""
        if self.proc is not None:
            return self
        if self.capture:
            self._log = tempfile.NamedTemporaryFile(  # noqa: SIM115 - closed by close()
                prefix="seagripd-", suffix=".log", delete=False
            )
        out = self._log if self.capture else None
        self.proc = subprocess.Popen(
            seagripd_command(*self.args, nice=self.nice), stdout=out, stderr=out, env=self.env
        )
        try:
            self.wait_ready(timeout)
        except BaseException:
            self.close()
            raise
        return self

    def wait_ready(self, timeout: float = START_TIMEOUT) -> dict[str, Any]:
        """Block until the daemon answers ``info`` and publishes a state; returns the info."""
        if self.proc is None:
            raise NotConnected("seagripd was not started (call start() or use `with`)")
        deadline = time.monotonic() + timeout
        last: Exception | None = None
        while True:
            if self.proc.poll() is not None:
                raise NotConnected(
                    f"seagripd exited with status {self.proc.returncode}{self._tail()}"
                )
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise RequestTimeout(
                    f"seagripd on {self.endpoint} did not come up within {timeout:g} s "
                    f"({last}){self._tail()}"
                )
            try:
                with self.gripper(timeout=min(2.0, remaining)) as g:
                    info = wait_for_daemon(g, timeout=min(2.0, remaining))
                    g.state(timeout=min(2.0, remaining))
                self.info = info
                return info
            except SeagripError as exc:  # still starting
                last = exc
                time.sleep(0.2)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout`` [s]; the exit status (0: a clean stop)."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def close(self) -> None:
        """Stop the daemon and delete its log."""
        self.stop()
        if self._log is not None:
            self._log.close()
            with contextlib.suppress(OSError):
                os.unlink(self._log.name)
            self._log = None

    def __enter__(self) -> DaemonProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- clients and output -------------------------------------------------------------------
    def gripper(self, **options: Any) -> Gripper:
        """A :class:`Gripper` of this daemon (not yet open), with its client options."""
        return Gripper(self.gripper_id, connect=self.endpoint, **{**self.client_options, **options})

    def session(self) -> zenoh.Session:
        """A raw zenoh session (client mode) to this daemon, with its client options."""
        return zenoh.open(client_config(self.endpoint, **self.client_options))

    def output(self, limit: int = 4000) -> str:
        """The last ``limit`` characters of the daemon's log ("" when not captured)."""
        if self._log is None:
            return ""
        self._log.flush()
        return Path(self._log.name).read_text(errors="replace")[-limit:]

    def _tail(self) -> str:
        text = self.output()
        return f"; its log ends:\n{text}" if text else ""


__all__ = ["DaemonProcess", "START_TIMEOUT", "free_port", "seagripd_command"]
