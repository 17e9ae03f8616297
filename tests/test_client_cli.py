"""The ``seagrip`` client CLI against a real seagripd: the JSON envelope, exit codes, --version,
the no-daemon and wrong-id messages, SIGPIPE, watch with events and stats, password handling.

Commands run in this process (``in_process.seagrip``: what the entry point runs, with its exit
status and output); the installed entry point runs as a subprocess where the process is the
point: its exit status on a usage error, and SIGPIPE when the reader goes away."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time

import pytest
from in_process import ENTRY_POINT, Ran, nothing_left_open, seagrip

from seagrip.clients.launch import free_port

PASSWORD = "SEAGRIP_PASSWORD"


@pytest.fixture
def run(capsys, monkeypatch):
    """``run(*args)``: ``seagrip ARGS`` in this process; no zenoh session or thread is left."""
    with nothing_left_open(monkeypatch):
        yield lambda *args: seagrip(capsys, *args)


def one_object(out: Ran) -> dict:
    """The one JSON object on stdout; its ``ok`` agrees with the exit status (0 / 1)."""
    lines = [line for line in out.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, out.stdout + out.stderr
    data = json.loads(lines[0])
    assert isinstance(data, dict) and isinstance(data["ok"], bool)
    assert out.returncode == (0 if data["ok"] else 1), (out.returncode, data)
    if not data["ok"]:
        assert set(data["error"]) >= {"code", "message"}
    return data


def common(d) -> list[str]:
    return ["--id", d.gripper_id, "--connect", d.endpoint]


def test_version(capsys):
    from seagrip.clients.cli import main

    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("seagrip ") and len(out.split()) == 2


def test_status_and_info_human_and_json(run, daemon):
    out = run("status", *common(daemon))
    assert out.returncode == 0, out.stderr
    assert "phase idle" in out.stdout and "q      [deg]" in out.stdout
    state = one_object(run("status", "--json", *common(daemon)))["state"]
    assert state["phase"] == "idle" and len(state["q"]) == 4  # radians on --json
    info = run("info", *common(daemon))
    assert info.returncode == 0 and "driver sim" in info.stdout
    assert one_object(run("info", "--json", *common(daemon)))["info"]["rate_hz"] == 500.0


def test_every_command_prints_one_json_object_and_its_exit_status(run, daemon):
    c = common(daemon)
    release = one_object(run("release", "--json", *c))  # idle: nothing to release, a success
    assert release["already_open"] is True and release["request"] is None
    assert one_object(run("release", "--json", *c))["ok"]  # idempotent
    sea = one_object(
        run("sea", "--json", "--mode", "p1=torque", "--set", "p1=0.05", "--lease", "0.3", *c)
    )
    assert sea["sea_modes"][0] == "torque"
    bad = one_object(run("sea", "--json", "--mode", "p1=warp", "--set", "p1=0.1", *c))
    assert bad["error"]["code"] == "out_of_range" and "modes[p1]" in bad["error"]["message"]
    grasp = one_object(run("grasp", "--json", "--ratio", "5", *c))  # refused before sending
    assert grasp["error"]["code"] == "out_of_range" and "ratio" in grasp["error"]["message"]
    assert one_object(run("transition", "--json", *c))["error"]["code"] == "wrong_phase"
    stop = one_object(run("stop", "--json", *c))
    assert stop["phase"] == "stopped"
    assert one_object(run("grasp", "--json", *c))["error"]["code"] == "wrong_phase"
    assert one_object(run("clear-fault", "--json", *c))["ok"]
    human = run("grasp", *c)  # in idle again? the open pose may still be on its way: either
    assert human.returncode in (0, 1) and "Traceback" not in human.stderr
    one_object(run("release", "--json", *c))


def test_human_errors_name_the_code_on_stderr(run, daemon):
    out = run("sea", "--mode", "p1=warp", "--set", "p1=0.1", *common(daemon))
    assert out.returncode == 1 and "out_of_range" in out.stderr and out.stdout == ""


def test_no_daemon_names_the_endpoint_within_the_timeout(run):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start = time.monotonic()
    out = run("status", "--connect", endpoint, "--timeout", "2")
    assert time.monotonic() - start < 2.0 + 1.5  # the timeout, and a margin for a loaded host
    assert out.returncode == 1
    assert endpoint in out.stderr and "start seagripd" in out.stderr and "--connect" in out.stderr
    for internals in ("Traceback", "ZError", "orchestrator", ".rs:"):
        assert internals not in out.stderr
    data = one_object(run("grasp", "--json", "--connect", endpoint, "--timeout", "2"))
    assert data["error"]["code"] == "not_connected" and endpoint in data["error"]["message"]


def test_a_wrong_id_is_answered_with_the_ids_that_are_there(run, daemon):
    out = run("status", "--id", "nosuch", "--connect", daemon.endpoint, "--timeout", "2")
    assert out.returncode == 1
    assert "'nosuch'" in out.stderr and daemon.gripper_id in out.stderr
    data = one_object(
        run("watch", "--json", "--id", "nosuch", "--connect", daemon.endpoint, "--timeout", "2")
    )
    assert data["error"]["code"] == "unknown_id"
    assert data["error"]["ids"] == [daemon.gripper_id]


class _FirstWrite:
    """``sys.stdout`` that sets ``written`` once something is printed."""

    def __init__(self, out):
        self.out, self.written = out, threading.Event()

    def write(self, text: str) -> int:
        n = self.out.write(text)
        self.written.set()
        return n

    def __getattr__(self, name: str):
        return getattr(self.out, name)


def test_watch_json_lines_state_events_and_stats(run, daemon, monkeypatch):
    c = common(daemon)
    watch = run("watch", "--json", "--count", "3", "--rate", "20", "--only", "state", *c)
    lines = [json.loads(line) for line in watch.stdout.splitlines() if line.strip()]
    assert watch.returncode == 0 and len(lines) == 3
    assert all(line["ok"] for line in lines)
    assert lines[0]["state"]["seq"] < lines[-1]["state"]["seq"]
    # once watch prints (it is subscribed), another client stops the hand and clears the stop
    stdout = _FirstWrite(sys.stdout)
    monkeypatch.setattr(sys, "stdout", stdout)
    failed: list[BaseException] = []

    def operate(g) -> None:
        try:
            assert stdout.written.wait(20.0), "watch printed nothing"
            g.stop()
            g.clear_fault()
        except BaseException as exc:  # noqa: BLE001 - reported by the test below
            failed.append(exc)

    with daemon.gripper(timeout=3.0) as operator:  # connected before watch starts
        thread = threading.Thread(target=operate, args=(operator,))
        thread.start()
        # 3 s: the two events come a few ms after the first line, a stats map every second
        watched = run("watch", "--json", "--duration", "3", "--rate", "5", *c)
        thread.join(timeout=20.0)
    assert not failed, failed
    assert watched.returncode == 0, watched.stderr
    lines = [json.loads(line) for line in watched.stdout.splitlines()]
    kinds = {next(k for k in line if k != "ok") for line in lines}
    assert kinds == {"state", "event", "stats"}, kinds
    events = [line["event"]["kind"] for line in lines if "event" in line]
    assert "estop" in events and "fault_cleared" in events
    stats = next(line["stats"] for line in lines if "stats" in line)
    assert stats["rate_hz"] == 500.0


def test_a_closed_pipe_ends_watch_quietly(daemon):
    """The installed entry point, as a pipe's writer: exit 141 and nothing on stderr when
    Python flushes stdout at exit (a process matter: a subprocess)."""
    proc = subprocess.Popen(
        [ENTRY_POINT, "watch", "--json", "--rate", "50", *common(daemon)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert json.loads(proc.stdout.readline())["ok"]
    proc.stdout.close()  # what `| head -1` does
    _, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 141  # 128 + SIGPIPE, as a shell reports it
    assert stderr == b""


def test_reset_the_sim_scene(run, daemon):
    c = common(daemon)
    out = one_object(run("reset", "--json", "--object", "small_box", "--location", "0.1", *c))
    assert out["event"]["kind"] == "reset"
    custom = run("reset", "--json", "--shape", "prism", "--sides", "6", "--diameter", "0.05", *c)
    assert one_object(custom)["event"]["kind"] == "reset"
    bad = one_object(run("reset", "--json", "--friction", "9", *c))
    assert bad["error"]["code"] == "out_of_range" and "friction" in bad["error"]["message"]
    back = run("reset", "--object", "big_cylinder", "--location", "0.12", "--friction", "1.2", *c)
    assert back.returncode == 0 and "reset" in back.stdout


def test_move_pre_shapes_the_opening(run, daemon):
    c = common(daemon)
    out = one_object(run("move", "--json", "--aperture", "0.15", "--speed", "0.2", *c))
    assert out["event"]["kind"] == "pose_reached" and out["outcome"] == "reached"
    assert out["aperture"] == pytest.approx(0.15, abs=0.02)  # measured, SI
    assert out["target_aperture"] == pytest.approx(0.15) and out["phase"] == "idle"
    human = run("move", "--aperture", "0.16", "--speed", "0.2", *c)
    assert human.returncode == 0 and RESULT_LINE.match(human.stdout.strip()), human.stdout
    assert human.stdout.startswith("move: reached, aperture 1") and " mm (request " in human.stdout
    assert one_object(run("move", "--json", "--aperture", "2", *c))["error"]["code"] == (
        "out_of_range"
    )
    assert one_object(run("release", "--json", *c))["ok"]


RESULT_LINE = re.compile(r"^[a-z-]+: [a-z ]+(, .+?)?( \((grasp )?request \d+\))?$")


def test_a_move_the_object_blocks_is_stalled(run, daemon):
    """The big cylinder (67 mm) sits between the fingers: a 20 mm aperture cannot be reached."""
    c = common(daemon)
    data = one_object(run("move", "--json", "--aperture", "0.02", "--speed", "0.3", *c))
    assert data["ok"] is False and data["error"]["code"] == "stalled"
    assert data["outcome"] == "stalled" and set(data["joints"]) >= {"p1", "p2"}
    assert data["aperture"] > 0.05  # where the fingers stopped, on the object
    assert "p1" in data["error"]["message"] and "short of the pose" in data["error"]["message"]
    one_object(run("release", "--json", *c))
    human = run("move", "--aperture", "0.02", "--speed", "0.3", *c)
    assert human.returncode == 1 and human.stdout == ""
    assert human.stderr.startswith("seagrip move: stalled, p1") and " mm (request " in human.stderr
    released = one_object(run("release", "--json", *c))
    assert released["outcome"] == "reached" and released["phase"] == "idle"  # once open


def test_every_result_line_has_one_shape(run, daemon):
    c = common(daemon)
    lines = [
        run("release", *c).stdout,  # already open
        run("grasp", *c).stdout,
        run("transition", *c).stdout,
        run("release", *c).stdout,
        run("stop", *c).stdout,
        run("clear-fault", *c).stdout,
    ]
    for line in lines:
        assert RESULT_LINE.match(line.strip()), lines
    assert lines[0].startswith("release: already open")
    assert lines[1].startswith("grasp: holding, grip force ") and " N, aperture " in lines[1]
    assert "(grasp request " in lines[2]
    assert lines[4].startswith("stop: stopped, tick ")
    wrong = run("transition", *c)
    assert wrong.returncode == 1 and "request_transition" not in wrong.stderr
    one_object(run("release", "--json", *c))


def test_messages_speak_the_cli_and_degrees(run, daemon):
    c = common(daemon)
    angle = one_object(run("grasp", "--json", "--distal-angle-deg", "200", *c))
    assert angle["error"]["message"].endswith("--distal-angle-deg: 200 outside [0, 90] deg")
    assert "[0, 90] deg" in " ".join(run("grasp", "--help").stdout.split())
    typo = run("grasp", "--type", "foo", *c)
    assert typo.returncode == 2 and "<" not in typo.stderr and "fingertip, envelop" in typo.stderr
    data = one_object(run("grasp", "--json", "--type", "foo", *c))
    assert "GraspType" not in data["error"]["message"]
    assert run("stop", *c).returncode == 0
    refused = run("grasp", *c)
    assert "seagrip clear-fault first" in refused.stderr and "clear_fault" not in refused.stderr
    assert run("clear-fault", *c).returncode == 0


def test_did_you_mean_and_the_command_list(capsys):
    from seagrip.clients.cli import main

    assert main(["stauts"]) == 2
    assert "did you mean 'status'" in capsys.readouterr().err
    assert main(["move", "--aperature", "0.1"]) == 2
    assert "did you mean '--aperture'" in capsys.readouterr().err
    assert main([]) == 0  # seagrip alone: the commands
    text = capsys.readouterr().out
    assert "status" in text and "doctor" in text and "clear-fault" in text


@pytest.mark.parametrize(
    "command", [("record", "--out", "x.mcap"), ("dump", "--out", "x.mcap"), ("foxglove",)]
)
def test_the_lazy_commands_speak_like_status_without_a_daemon(run, tmp_path, command):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = [a.replace("x.mcap", str(tmp_path / "x.mcap")) for a in command]
    out = run(*args, "--connect", endpoint, "--timeout", "1")
    assert out.returncode == 1, out.stderr
    assert out.stderr.startswith(f"seagrip {command[0]}: no seagripd answers at {endpoint}")
    assert ".rs" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    data = one_object(run(*args, "--json", "--connect", endpoint, "--timeout", "1"))
    assert data["error"]["code"] == "not_connected"


def test_a_plot_of_something_else_is_one_line(run, tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording\n")
    out = run("plot", str(bad), "--out", str(tmp_path / "x.png"))
    assert out.returncode == 1 and out.stderr.count("\n") == 1, out.stderr
    assert out.stderr.startswith(f"seagrip plot: {bad}: not an MCAP recording")
    data = one_object(run("plot", str(bad), "--out", str(tmp_path / "x.png"), "--json"))
    assert data["error"]["code"] == "error"


def test_password_is_never_an_argument(run, tmp_path, daemon, monkeypatch):
    out = run("status", "--password", "secret", *common(daemon))
    assert out.returncode == 2
    assert "argument --password" in out.stderr and "SEAGRIP_PASSWORD" in out.stderr
    assert "secret" not in out.stderr
    missing = run("status", "--password-file", str(tmp_path / "nope"), *common(daemon))
    assert missing.returncode == 2 and "argument --password-file" in missing.stderr
    monkeypatch.setenv(PASSWORD, "x")
    refused = run("status", "--user", "u", *common(daemon))
    assert refused.returncode == 1 and "credentials" in refused.stderr  # no ACL on this one


def test_the_password_comes_from_a_file_or_the_environment(tmp_path, monkeypatch):
    from seagrip.clients.client_cli import _parser, password

    secret = tmp_path / "password"
    secret.write_text("op-secret\n")
    monkeypatch.setenv(PASSWORD, "from-env")
    assert password(_parser().parse_args(["status", "--password-file", str(secret)])) == (
        "op-secret"
    )
    assert password(_parser().parse_args(["status"])) == "from-env"
    monkeypatch.delenv(PASSWORD)
    assert password(_parser().parse_args(["status"])) is None


@pytest.mark.parametrize(
    ("args", "argument"),
    [
        (("status", "--timeout", "soon"), "--timeout"),
        (("status", "--timeout", "0"), "--timeout"),
        (("grasp", "--type", "pinch"), "--type"),
        (("grasp", "--controller", "My-PD"), "--controller"),
        (("sea", "--mode", "p9=torque"), "--mode"),
        (("sea", "--set", "p1=abc"), "--set"),
        (("move",), "--aperture"),
        (("reset", "--diameter", "0.05"), "--diameter"),
        (("reset", "--object", "big_box", "--shape", "box"), "--shape"),
        (("status", "--connect", "localhost"), "--connect"),
        (("status", "--id", "a/b"), "--id"),
        (("squeeze",), "COMMAND"),
        (("demo", "--rate", "fast"), "--rate"),
        (("emulate", "--frame-rate", "fast"), "--frame-rate"),
        (("scan",), "--port"),
        (("servo", "set-id", "--port", "/dev/null"), "--new-id"),
    ],
)
def test_usage_errors_are_exit_2_naming_the_argument(capsys, args, argument):
    from seagrip.clients.cli import main

    assert main(list(args)) == 2  # returned, not raised (no SystemExit, no traceback)
    err = capsys.readouterr().err
    assert argument in err and "error" in err, err


def test_a_usage_error_with_json_is_one_object_too(capsys):
    from seagrip.clients.cli import main

    assert main(["status", "--json", "--timeout", "soon"]) == 1  # --json: 0 ok, 1 otherwise
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is False and data["error"]["code"] == "usage"
    assert "--timeout" in data["error"]["message"]


def test_usage_error_from_the_command_line_has_no_traceback():
    """The installed entry point's exit status (a subprocess: the process is the point)."""
    out = subprocess.run(
        [ENTRY_POINT, "sea", "--mode", "p1=torque", "--set", "p1=lots", "--connect",
         "tcp/127.0.0.1:1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    assert "argument --set" in out.stderr and "Traceback" not in out.stderr


def test_usage_errors_of_the_lazy_commands_are_returned_too(capsys):
    from seagrip.clients.cli import main

    assert main(["sim", "snapshot", "--width", "wide"]) == 2
    assert "argument --width" in capsys.readouterr().err
    assert main(["calibrate", "--help"]) == 0
