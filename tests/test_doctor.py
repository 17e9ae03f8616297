"""``seagrip doctor`` on this machine against a real seagripd, and with things broken on purpose:
no daemon at the endpoint, a GL backend that does not exist, a wrong id, a serial port that is
not there, a pty whose (sysfs) latency timer is the FTDI default of 16 ms. The doctor runs in
this process (its GL probes are its own child processes)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from in_process import Ran, nothing_left_open, seagrip

from seagrip.clients.doctor import FAIL, OK, SKIP, WARN, check_serial
from seagrip.clients.launch import free_port


@pytest.fixture
def doctor(capsys, monkeypatch):
    """``doctor(*args, MUJOCO_GL=...)``: ``seagrip doctor ARGS`` in this process with those
    environment variables; no zenoh session or thread is left."""

    def run(*args: str, **env: str) -> Ran:
        for name, value in env.items():
            monkeypatch.setenv(name, value)
        return seagrip(capsys, "doctor", *args)

    with nothing_left_open(monkeypatch):
        yield run


def lines_of(out: Ran) -> dict[str, str]:
    """{check name: its line} of the human output."""
    return {line[6:22].strip(): line for line in out.stdout.splitlines() if line[:5].strip()}


@pytest.fixture(scope="module")
def daemon(sim_daemon):
    return sim_daemon  # the doctor only asks it who it is


def test_a_healthy_machine_passes(doctor, daemon):
    out = doctor("--connect", daemon.endpoint, "--id", daemon.gripper_id, MUJOCO_GL="egl")
    assert out.returncode == 0, out.stdout + out.stderr
    checks = lines_of(out)
    for name in ("python", "mujoco", "gl backend", "endpoint", "daemon"):
        assert checks[name].startswith(OK), checks[name]
    assert "driver sim" in checks["daemon"]
    assert out.stdout.strip().splitlines()[-1].startswith("doctor: ok, ")
    assert all(len(line) <= 200 for line in out.stdout.splitlines())


def test_broken_on_purpose_every_failure_names_its_fix(doctor, daemon):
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
    # a wrong id, with --json: the envelope, each check with its status and fix
    wrong = doctor("--connect", daemon.endpoint, "--id", "nosuch", "--json", MUJOCO_GL="egl")
    assert wrong.returncode == 1
    data = json.loads(wrong.stdout)
    assert data["ok"] is False and data["error"]["code"] == "error"
    checks = {c["name"]: c for c in data["checks"]}
    assert checks["endpoint"]["status"] == OK and checks["gl backend"]["status"] == OK
    assert checks["daemon"]["status"] == FAIL and checks["daemon"]["fix"]
    assert f"grippers there: {daemon.gripper_id}" in checks["daemon"]["detail"]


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
