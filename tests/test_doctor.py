"""``seagrip doctor`` on this machine against a real seagripd, and with things broken on purpose:
no daemon at the endpoint, a GL backend that does not exist, a wrong id, a serial port that is
not there, a pty whose (sysfs) latency timer is the FTDI default of 16 ms."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from seagrip.clients.doctor import FAIL, OK, SKIP, WARN, check_serial
from seagrip.clients.launch import free_port

SEAGRIP = [sys.executable, "-c", "from seagrip.clients.cli import main; raise SystemExit(main())"]


def doctor(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*SEAGRIP, "doctor", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **env},
    )


def lines_of(out: subprocess.CompletedProcess) -> dict[str, str]:
    """{check name: its line} of the human output."""
    return {line[6:22].strip(): line for line in out.stdout.splitlines() if line[:5].strip()}


@pytest.fixture(scope="module")
def daemon(sim_daemon):
    return sim_daemon  # the doctor only asks it who it is


def test_a_healthy_machine_passes(daemon):
    out = doctor("--connect", daemon.endpoint, "--id", daemon.gripper_id, MUJOCO_GL="egl")
    assert out.returncode == 0, out.stdout + out.stderr
    checks = lines_of(out)
    for name in ("python", "mujoco", "gl backend", "endpoint", "daemon"):
        assert checks[name].startswith(OK), checks[name]
    assert "driver sim" in checks["daemon"]
    assert out.stdout.strip().splitlines()[-1].startswith("doctor: ok, ")
    assert all(len(line) <= 200 for line in out.stdout.splitlines())


def test_broken_on_purpose_every_failure_names_its_fix(daemon):
    dead = f"tcp/127.0.0.1:{free_port()}"
    out = doctor("--connect", dead, "--serial", "/dev/ttyUSB97", MUJOCO_GL="nonsense")
    assert out.returncode == 1
    checks = lines_of(out)
    assert checks["endpoint"].startswith(FAIL) and "start seagripd" in checks["endpoint"]
    assert checks["daemon"].startswith(SKIP)
    assert checks["gl backend"].startswith(WARN) and "MUJOCO_GL=nonsense" in checks["gl backend"]
    assert "export MUJOCO_GL=egl" in checks["gl backend"]  # the backend that renders here
    assert checks["serial ttyUSB97"].startswith(FAIL) and "-> " in checks["serial ttyUSB97"]
    assert "Traceback" not in out.stderr and out.stderr.startswith("seagrip doctor: 2 of ")
    data = json.loads(doctor("--connect", dead, "--json").stdout)
    assert data["ok"] is False and data["error"]["code"] == "error"
    endpoint = next(c for c in data["checks"] if c["name"] == "endpoint")
    assert endpoint["status"] == FAIL and endpoint["fix"]
    wrong = lines_of(doctor("--connect", daemon.endpoint, "--id", "nosuch", MUJOCO_GL="egl"))
    assert (
        wrong["daemon"].startswith(FAIL)
        and f"grippers there: {daemon.gripper_id}" in wrong["daemon"]
    )


def test_the_latency_timer_of_a_serial_port(tmp_path):
    leader, follower = os.openpty()
    try:
        port = Path(os.ttyname(follower))
        assert [c.status for c in check_serial(port, sysfs=tmp_path)] == [OK, SKIP]
        timer = tmp_path / "class" / "tty" / port.name / "device" / "latency_timer"
        timer.parent.mkdir(parents=True)
        timer.write_text("16\n")  # the FTDI driver's default
        opened, latency = check_serial(port, sysfs=tmp_path)
        assert opened.status == OK and latency.status == WARN and "16 ms" in latency.detail
        assert f"echo 1 | sudo tee {timer}" in latency.fix
        timer.write_text("1\n")
        assert check_serial(port, sysfs=tmp_path)[1].status == OK
    finally:
        os.close(leader)
        os.close(follower)
