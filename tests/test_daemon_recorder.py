"""The flight recorder and the MCAP tools: every recording is read back with the ``mcap``
library's reader and plain ``json``, not with seagrip's writer."""

from __future__ import annotations

import json
import time

import pytest
from helpers import deployed_daemon, restore_default_scene, wait_until
from mcap.reader import make_reader

from seagrip.clients.cli import main as seagrip
from seagrip.controllers.errors import ConfigError
from seagrip.controllers.outputs import GripperState
from seagrip.daemon import config as configuration
from seagrip.daemon.ecosystem_config import RecorderConfig, recordings_dir
from seagrip.daemon.recorder import FlightRecorder


def read_mcap(path) -> dict:
    """{topic: [messages]} plus the metadata and the channel encodings, via mcap's reader."""
    out: dict = {"messages": {}, "encodings": set(), "metadata": {}}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            out["encodings"].add((channel.message_encoding, schema.encoding))
            out["messages"].setdefault(channel.topic, []).append(json.loads(message.data))
        for record in reader.iter_metadata():
            out["metadata"][record.name] = dict(record.metadata)
    return out


@pytest.fixture(scope="module")
def daemon(sim_daemon):
    """The session's sim daemon (default configuration: 500 Hz)."""
    assert sim_daemon.info["rate_hz"] == 500.0
    restore_default_scene(sim_daemon)
    yield sim_daemon
    restore_default_scene(sim_daemon)


def test_dump_holds_every_tick_at_500_hz_and_record_and_plot_read_back(daemon, tmp_path, capsys):
    d, gid = daemon, daemon.gripper_id
    connect = ["--connect", d.endpoint, "--id", gid]
    live = tmp_path / "live.mcap"
    assert seagrip(["record", *connect, "--out", str(live), "--seconds", "1.0"]) == 0
    with d.gripper(timeout=3.0) as g:  # well over 1.5 s of ticks in the ring
        assert wait_until(lambda: g.stats()["uptime_s"] >= 1.7, 5.0)
    out = tmp_path / "dump.mcap"
    assert seagrip(["dump", *connect, "--last", "1.5", "--out", str(out)]) == 0
    recording = read_mcap(out)
    states = recording["messages"][f"/seagrip/{gid}/state"]
    seqs = [s["seq"] for s in states]
    assert 1.4 <= states[-1]["t"] - states[0]["t"] <= 1.5  # the last 1.5 s ...
    assert len(seqs) >= 450  # ... at 500 Hz (fewer ticks when a busy host makes the loop skip)
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # every tick, no gap
    assert {"q", "tau", "phase", "cmd", "aperture", "fingertips", "grip_force"} <= set(states[0])
    assert recording["encodings"] == {("json", "jsonschema")}
    assert recording["metadata"]["seagrip"]["reason"] == "dump"

    live_rec = read_mcap(live)
    assert len(live_rec["messages"][f"/seagrip/{gid}/state"]) > 300
    assert live_rec["messages"][f"/seagrip/{gid}/stats"]

    png = tmp_path / "dump.png"
    assert seagrip(["plot", str(out), "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert "states" in capsys.readouterr().out


def _state(seq: int, t: float, phase: str = "idle", fault=None) -> GripperState:
    values = {name: None for name in GripperState._fields}
    values.update(
        seq=seq, t=t, phase=phase, controller="open", sea_modes=["motor_position"] * 4,
        q=[0.1, 0.0, 0.1, 0.0], qd=[0.0] * 4, tau=[0.0] * 4, motor=[0.0] * 4, pulley=[0.0] * 4,
        cmd=[0.0] * 4, limited=[False] * 4, lease=None, request=None, fault=fault,
    )  # fmt: skip
    return GripperState(**values)


def test_a_fault_writes_a_recording_by_itself(tmp_path):
    cfg = RecorderConfig(seconds=2.0, fault_post_s=0.05, dir=str(tmp_path / "rec"), max_files=2)
    recorder = FlightRecorder("left", cfg, rate_hz=500.0, metadata={"driver": "test"})
    recorder.start()
    try:
        t0 = time.monotonic()
        for i in range(1500):  # 3 s at 500 Hz: the ring keeps the last 2 s
            fault = i == 1400
            events = [{"t": t0 + i / 500, "seq": i, "kind": "fault", "request": None,
                       "code": "driver_error", "message": "bus"}] if fault else ()  # fmt: skip
            recorder.append(_state(i, t0 + i / 500, "fault" if i >= 1400 else "idle"), events)
        deadline = time.monotonic() + 5
        while not recorder.written and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        recorder.close()
    assert len(recorder.written) == 1
    path = recorder.written[0]
    assert path.parent == tmp_path / "rec" and path.name.startswith("left-")
    assert path.name.endswith("-fault.mcap")
    recording = read_mcap(path)
    seqs = [s["seq"] for s in recording["messages"]["/seagrip/left/state"]]
    assert seqs == list(range(1500 - 1001, 1500))  # the ring: 2 s at 500 Hz, + 1
    events = recording["messages"]["/seagrip/left/event"]
    assert [e["kind"] for e in events] == ["fault"] and events[0]["code"] == "driver_error"
    assert recording["metadata"]["seagrip"]["reason"] == "fault"
    assert recording["metadata"]["seagrip"]["driver"] == "test"


def test_recordings_directory():
    assert str(recordings_dir("/data/rec", {})) == "/data/rec"
    assert str(recordings_dir("", {"STATE_DIRECTORY": "/var/lib/seagrip"})) == (
        "/var/lib/seagrip/recordings"
    )
    assert str(recordings_dir("", {"XDG_STATE_HOME": "/home/u/.st"})) == (
        "/home/u/.st/seagrip/recordings"
    )
    assert recordings_dir("", {}).parts[-4:] == (".local", "state", "seagrip", "recordings")


@pytest.mark.parametrize(
    ("section", "field", "value"),
    [
        ("recorder", "seconds", 0.5),
        ("recorder", "max_files", 1.5),
        ("ros2", "domain_id", 300),
        ("ros2", "namespace", "no-slash"),
        ("ros2", "open_position", -0.1),
        ("ros2", "unknown", 1),
    ],
)
def test_config_sections_name_the_field(section, field, value):
    with pytest.raises(ConfigError) as err:
        configuration.from_mapping({section: {field: value}})
    assert err.value.field == f"{section}.{field}"


def test_config_defaults_and_the_flag():
    cfg = configuration.from_mapping({"ros2": {"domain_id": 7, "namespace": "/left"}})
    assert (cfg.ros2.domain_id, cfg.ros2.resolved_namespace("x"), cfg.ros2.enabled) == (
        7, "/left", False)  # fmt: skip
    assert configuration.with_overrides(cfg, ros2=True).ros2.enabled
    assert configuration.DaemonConfig().ros2.resolved_namespace("my-gripper") == "/my_gripper"
    assert configuration.DaemonConfig().recorder.seconds == 30.0


def test_left_over_temporaries_are_removed_and_a_failed_write_is_an_event(tmp_path):
    good = tmp_path / "rec"
    good.mkdir()
    stale = good / "left-20260101T000000.000000Z-fault.mcap.tmp"  # a killed write's half
    stale.write_bytes(b"half")
    recorder = FlightRecorder("left", RecorderConfig(dir=str(good)), rate_hz=500.0)
    assert recorder.check_directory() == "ok" and not stale.exists()

    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    cfg = RecorderConfig(seconds=2.0, fault_post_s=0.0, dir=str(blocker / "rec"))
    recorder = FlightRecorder("left", cfg, rate_hz=500.0)
    seen: list[dict] = []
    recorder.on_failure = seen.append
    recorder.start()
    try:
        assert recorder.dir_state.startswith("unusable")
        t0 = time.monotonic()
        fault = {"t": t0, "seq": 1, "kind": "fault", "request": None, "code": "driver_error"}
        recorder.append(_state(1, t0, "fault"), [fault])
        deadline = time.monotonic() + 5
        while not seen and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        recorder.close()
    assert recorder.failed == 1 and not recorder.written
    assert seen and seen[0]["kind"] == "recorder_failed" and seen[0]["dir"] == str(blocker / "rec")
    assert recorder.describe()["dir_state"].startswith("unusable")
    assert not list(tmp_path.rglob("*.tmp"))


def test_the_daemon_reports_an_unusable_recorder_directory_in_info_and_stats(tmp_path):

    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    config = tmp_path / "seagrip.toml"
    config.write_text(f'[recorder]\ndir = "{blocker / "rec"}"\n[loop]\nstats_period_s = 0.5\n')
    with deployed_daemon("--config", str(config), "--rate", "250", gripper_id="rec") as d:
        assert d.info["recorder"]["dir_state"].startswith("unusable")
        with d.gripper(timeout=3.0) as g:
            stats = g.stats(timeout=3.0)
            assert stats["recorder"]["dir_state"].startswith("unusable"), stats
            assert stats["recorder"]["failed"] == 0


def test_a_recorder_that_falls_behind_holds_at_most_its_ring(tmp_path):
    """The loop's appends wait for the recorder thread in a bounded inbox: when the thread does
    not drain it (here: not started), the oldest ticks go, counted, not the host's memory."""
    cfg = RecorderConfig(seconds=1.0, dir=str(tmp_path))
    recorder = FlightRecorder("left", cfg, rate_hz=100.0)
    t0 = time.monotonic()
    for i in range(1000):
        recorder.append(_state(i, t0 + i / 100))
    assert len(recorder._inbox) == recorder.capacity == 101
    assert recorder.inbox_dropped == 1000 - 101
    assert recorder.drain() == 101
    data, summary = recorder.dump()
    assert summary["first_seq"] == 1000 - 101 and summary["last_seq"] == 999
    assert recorder.describe()["ticks_dropped"] == 899
