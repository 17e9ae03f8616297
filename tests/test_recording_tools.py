"""``seagrip record``, ``dump`` and ``plot`` as a user meets them, against a real seagripd: the
documented channels are in every recording (the event channel with no events too), the result
lines, and a plot readable as a figure (seconds from the start, a legend of the phases, the fingers
told apart, event names off the plots)."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time

import pytest
from helpers import deployed_daemon
from mcap.reader import make_reader

SEAGRIP = [sys.executable, "-c", "from seagrip.clients.cli import main; raise SystemExit(main())"]


def seagrip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*SEAGRIP, *args], capture_output=True, text=True, timeout=60)


def channels(path) -> dict[str, int]:
    """{topic: messages} of every channel the recording declares (with or without messages)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    return {c.topic: counts.get(i, 0) for i, c in summary.channels.items()}


@pytest.fixture(scope="module")
def daemon():
    with deployed_daemon("--log-level", "WARNING", gripper_id="rec") as d:
        yield d


def test_record_and_dump_write_the_documented_channels(daemon, tmp_path):
    c = ["--connect", daemon.endpoint, "--id", "rec"]
    live = tmp_path / "live.mcap"
    recorder = subprocess.Popen(
        [*SEAGRIP, "record", "--out", str(live), "--seconds", "6", *c],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(1.5)
    assert seagrip("grasp", *c).returncode == 0
    assert seagrip("release", *c).returncode == 0
    out, err = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, err
    assert out.startswith(f"record: written, {live}: ") and " states (" in out
    topics = channels(live)
    assert set(topics) == {f"/seagrip/rec/{k}" for k in ("state", "event", "stats")}
    assert all(topics.values())
    time.sleep(1.0)  # idle: a second without events
    quiet = tmp_path / "quiet.mcap"
    dumped = seagrip("dump", "--last", "0.5", "--out", str(quiet), *c)
    assert dumped.returncode == 0 and dumped.stdout.startswith("dump: written, ")
    topics = channels(quiet)
    assert topics["/seagrip/rec/event"] == 0 and topics["/seagrip/rec/state"] > 0  # declared
    data = json.loads(seagrip("dump", "--last", "0.5", "--out", str(quiet), "--json", *c).stdout)
    assert data["ok"] and data["out"] == str(quiet) and "data" not in data

    png = tmp_path / "live.png"
    plotted = seagrip("plot", str(live), "--out", str(png))
    assert plotted.returncode == 0 and plotted.stdout.startswith(f"plot: written, {png}: ")
    width, height = struct.unpack(">II", png.read_bytes()[16:24])
    assert width >= 1800 and height >= 1600  # 200 dpi
    pdf = tmp_path / "live.pdf"
    assert seagrip("plot", str(live), "--out", str(pdf)).returncode == 0
    assert pdf.read_bytes()[:5] == b"%PDF-"


def test_the_recording_plot_reads_as_a_figure(daemon, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from seagrip.clients.recording_plot import figure, read_recording

    c = ["--connect", daemon.endpoint, "--id", "rec"]
    assert seagrip("grasp", *c).returncode == 0
    assert seagrip("release", *c).returncode == 0
    path = tmp_path / "last.mcap"
    assert seagrip("dump", "--last", "8", "--out", str(path), *c).returncode == 0
    rec = read_recording(path)["rec"]
    fig = figure(rec["state"], [e for e in rec["event"] if e["kind"] != "phase"], "a title")
    strip, angles, torques, motors = fig.axes[:4]
    assert motors.get_xlabel() == "time [s] from the start of the recording"
    phases = [t.get_text() for t in torques.get_legend().get_texts()]
    assert {"approach", "squeeze", "hold", "release"} <= set(phases)
    joints = {line.get_label(): line for line in angles.get_lines()}
    p1, p2 = joints["p1 (finger 1, proximal)"], joints["p2 (finger 2, proximal)"]
    assert p1.get_linestyle() != p2.get_linestyle() and p1.get_color() != p2.get_color()
    labels = [t for t in strip.texts]  # the event names: in their own strip, not on the plots
    assert {"touch", "grasp_done", "pose_reached"} <= {t.get_text() for t in labels}
    assert not angles.texts and angles.get_legend() is not None
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in labels]
    overlaps = sum(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    assert overlaps == 0
