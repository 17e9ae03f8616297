"""A Ray cluster's head for the tests that join an existing cluster."""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping
from pathlib import Path


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextlib.contextmanager
def ray_head(work: Path, cpus: int = 2, env: Mapping[str, str] | None = None) -> Iterator[str]:
    """A head started by ``ray start --head --block`` with ``cpus`` CPUs (and ``env``, default
    this process's environment), ended by its pid, which takes its raylet and GCS with it.
    Yields its address; its log is in ``work``."""
    port = free_port()
    log_path = work / f"ray-start-{port}.log"
    temp_dir = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # Ray's socket paths: < 108 bytes
    command = [
        str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
        f"--port={port}", f"--num-cpus={cpus}", "--include-dashboard=false",
        "--disable-usage-stats", "--object-store-memory=100000000", f"--temp-dir={temp_dir}",
    ]  # fmt: skip
    # Ray >= 2.5x starts a head only with an authentication token; this process joins with it
    token = os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(16))
    head_env = {**(os.environ if env is None else env), "RAY_AUTH_TOKEN": token}
    with open(log_path, "w") as log:
        head = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=head_env)
    try:
        deadline = time.monotonic() + 60
        while "--block" not in log_path.read_text():
            assert head.poll() is None, log_path.read_text()
            assert time.monotonic() < deadline, "ray start did not come up"
            time.sleep(0.2)
        yield f"127.0.0.1:{port}"
    finally:
        head.terminate()
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        shutil.rmtree(temp_dir, ignore_errors=True)
