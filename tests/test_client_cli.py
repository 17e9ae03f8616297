"""The ``seagrip`` client CLI against a real seagripd: human output, --json, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from seagrip.clients.launch import DaemonProcess, free_port

SEAGRIP = [sys.executable, "-c", "from seagrip.clients.cli import main; raise SystemExit(main())"]


def run(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([*SEAGRIP, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def daemon():
    with DaemonProcess(gripper_id="cli") as d:
        yield d


def common(d) -> list[str]:
    return ["--id", d.gripper_id, "--connect", d.endpoint]


def test_status_info_watch(daemon):
    out = run("status", *common(daemon))
    assert out.returncode == 0, out.stderr
    assert "phase idle" in out.stdout and "q      [deg]" in out.stdout
    state = json.loads(run("status", "--json", *common(daemon)).stdout)
    assert state["phase"] == "idle" and len(state["q"]) == 4  # radians on --json
    info = run("info", *common(daemon))
    assert info.returncode == 0 and "driver sim" in info.stdout
    assert json.loads(run("info", "--json", *common(daemon)).stdout)["rate_hz"] == 500.0
    watch = run("watch", "--json", "--count", "3", "--rate", "20", *common(daemon))
    lines = [json.loads(line) for line in watch.stdout.splitlines() if line.strip()]
    assert len(lines) == 3 and lines[0]["seq"] < lines[-1]["seq"]


def test_sea_stop_clear_and_rejections(daemon):
    out = run(
        "sea",
        "--mode",
        "p1=torque",
        "--set",
        "p1=0.1",
        "--mode",
        "p2=torque",
        "--set",
        "p2=0.1",
        "--lease",
        "0.5",
        *common(daemon),
    )
    assert out.returncode == 0, out.stderr
    assert "torque motor_position torque motor_position" in out.stdout
    bad = run("sea", "--mode", "p1=warp", "--set", "p1=0.1", *common(daemon))
    assert bad.returncode == 1 and "out_of_range" in bad.stderr
    stop = run("stop", "--json", *common(daemon))
    assert stop.returncode == 0 and json.loads(stop.stdout)["phase"] == "stopped"
    rejected = run("grasp", *common(daemon))
    assert rejected.returncode == 1 and "wrong_phase" in rejected.stderr
    assert run("clear-fault", *common(daemon)).returncode == 0
    release = run("release", *common(daemon))  # nothing to release: a success
    assert release.returncode == 0, release.stderr


def test_no_daemon_is_exit_2():
    out = run("status", "--connect", f"tcp/127.0.0.1:{free_port()}", "--timeout", "1")
    assert out.returncode == 2
    assert "seagrip status" in out.stderr


@pytest.mark.parametrize(
    ("args", "argument"),
    [
        (("status", "--timeout", "soon"), "--timeout"),
        (("grasp", "--type", "pinch"), "--type"),
        (("sea", "--mode", "p9=torque"), "--mode"),
        (("sea", "--set", "p1=abc"), "--set"),
        (("status", "--connect", "localhost"), "--connect"),
        (("status", "--id", "a/b"), "--id"),
        (("squeeze",), "command"),
        (("demo", "--rate", "fast"), "--rate"),
        (("emulate", "--frame-rate", "fast"), "--frame-rate"),
    ],
)
def test_usage_errors_are_exit_2_naming_the_argument(capsys, args, argument):
    from seagrip.clients.cli import main

    assert main(list(args)) == 2  # returned, not raised (no SystemExit, no traceback)
    err = capsys.readouterr().err
    assert f"argument {argument}" in err, err


def test_usage_error_from_the_command_line_has_no_traceback():
    out = run("sea", "--mode", "p1=torque", "--set", "p1=lots", "--connect", "tcp/127.0.0.1:1")
    assert out.returncode == 2
    assert "argument --set" in out.stderr and "Traceback" not in out.stderr


def test_usage_errors_of_the_lazy_commands_are_returned_too(capsys):
    from seagrip.clients.cli import main

    assert main(["sim", "snapshot", "--width", "wide"]) == 2
    assert "argument --width" in capsys.readouterr().err
    assert main(["calibrate", "--help"]) == 0
