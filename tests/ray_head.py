"""A Ray cluster's head for the tests that join an existing cluster: one per session, shared by
the modules that need a head whose nodes have no plugin controllers."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest

START_TIMEOUT_S = 90.0  # [s] a loaded 2-core machine takes 20-40 s to bring a head up


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start(work: Path, cpus: int, env: Mapping[str, str]) -> tuple[subprocess.Popen, str, str]:
    """``ray start --head --block``; returns (process, address, its temp dir) once it is up,
    or raises with the log if it ended first."""
    port = free_port()
    log_path = work / f"ray-start-{port}.log"
    temp_dir = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # Ray's socket paths: < 108 bytes
    command = [
        str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
        f"--port={port}", f"--num-cpus={cpus}", "--include-dashboard=false",
        "--disable-usage-stats", "--object-store-memory=100000000", f"--temp-dir={temp_dir}",
    ]  # fmt: skip
    with open(log_path, "w") as log:
        head = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=dict(env))
    deadline = time.monotonic() + START_TIMEOUT_S
    while "--block" not in log_path.read_text():
        if head.poll() is not None or time.monotonic() > deadline:
            _stop(head, temp_dir)
            raise RuntimeError(f"ray start did not come up:\n{log_path.read_text()[-3000:]}")
        time.sleep(0.1)
    return head, f"127.0.0.1:{port}", temp_dir


def _stop(head: subprocess.Popen, temp_dir: str) -> None:
    """Ends the head by its pid, which takes its raylet, GCS and workers with it."""
    head.terminate()
    try:
        head.wait(timeout=30)
    except subprocess.TimeoutExpired:
        head.kill()
        head.wait()
    for pid in _processes_of(temp_dir):  # a start that failed half-way may leave some behind
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    shutil.rmtree(temp_dir, ignore_errors=True)


def _processes_of(temp_dir: str) -> list[int]:
    """The pids of the processes whose command line names ``temp_dir`` (this head's own)."""
    pids = []
    for proc in Path("/proc").glob("[0-9]*"):
        with contextlib.suppress(OSError):
            if temp_dir.encode() in (proc / "cmdline").read_bytes():
                pids.append(int(proc.name))
    return pids


@contextlib.contextmanager
def ray_head(work: Path, cpus: int = 2, env: Mapping[str, str] | None = None) -> Iterator[str]:
    """A head started by ``ray start --head --block`` with ``cpus`` CPUs (and ``env``, default
    this process's environment), ended by its pid. Yields its address; its log is in ``work``.

    Ray gives its node 30 s to register and its agents 15 s to report their ports, then the
    start fails; a machine busy enough for that gets one more try."""
    # Ray >= 2.5x starts a head only with an authentication token; this process joins with it
    token = os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(16))
    head_env = {**(os.environ if env is None else env), "RAY_AUTH_TOKEN": token}
    try:
        head, address, temp_dir = _start(work, cpus, head_env)
    except RuntimeError:
        head, address, temp_dir = _start(work, cpus, head_env)
    try:
        yield address
    finally:
        _stop(head, temp_dir)


# the test modules that take the shared head: it is ended when the last of them that this
# session runs is done with it (not at the end of the session, idle beside other modules)
USERS = ("test_executor", "test_controller_plugins")
_SHARED: dict = {"done": set()}


def shared_head(request: pytest.FixtureRequest) -> str:
    """The session's head (2 CPUs, nodes without this session's plugin controllers: no
    ``PYTHONPATH``), for a fixture or test of one of :data:`USERS`: started on first use and
    ended once every user module this session runs has released it (at the end of ``request``'s
    scope). Returns its address."""
    module = request.module.__name__
    assert module in USERS, module
    if "address" not in _SHARED:
        stack = contextlib.ExitStack()
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        work = request.getfixturevalue("tmp_path_factory").mktemp("ray")
        _SHARED["address"] = stack.enter_context(ray_head(work, 2, env))
        _SHARED["stack"] = stack
        request.config.add_cleanup(_end_shared)  # whatever happens, gone when pytest ends
    request.addfinalizer(lambda: _release(request.session, module))
    return _SHARED["address"]


def _release(session: pytest.Session, module: str) -> None:
    _SHARED["done"].add(module)
    pending = {getattr(getattr(i, "module", None), "__name__", "") for i in session.items}
    if pending & set(USERS) <= _SHARED["done"]:
        _end_shared()


def _end_shared() -> None:
    stack = _SHARED.pop("stack", None)
    _SHARED.pop("address", None)
    if stack is not None:
        stack.close()


def job_pythonpath(path: Path) -> dict[str, str]:
    """The environment that gives one job's workers ``PYTHONPATH=path`` (a job's runtime
    environment, as ``ray job submit --runtime-env-json`` hands it to the job's driver)."""
    runtime_env = {"env_vars": {"PYTHONPATH": str(path)}}
    return {"RAY_JOB_CONFIG_JSON_ENV_VAR": json.dumps({"runtime_env": runtime_env})}
