"""``seagrip record``, ``dump`` and ``plot`` as a user meets them, against a real seagripd: the
documented channels are in every recording (the event channel with no events too), the result
lines, Ctrl-C ending a live recording, and a plot readable as a figure (seconds from the start, a
legend of the phases, the fingers told apart, event names off the plots).

One grasp and release, recorded live by a ``seagrip record`` process and kept by the daemon's
flight recorder, serves the module; the other commands run in this process."""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

import pytest
from helpers import wait_until
from mcap.reader import make_reader

from seagrip.clients.cli import main

SEAGRIP = [sys.executable, "-c", "from seagrip.clients.cli import main; raise SystemExit(main())"]
STATS_PERIOD_S = 1.0  # [s] the daemon's loop.stats_period_s (default)


def seagrip(capsys, *args: str) -> tuple[int, str]:
    """``seagrip ARGS`` run in this process: (exit status, stdout)."""
    capsys.readouterr()
    code = main(list(args))
    return code, capsys.readouterr().out


def channels(path) -> dict[str, int]:
    """{topic: messages} of every channel the recording declares (with or without messages)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    return {c.topic: counts.get(i, 0) for i, c in summary.channels.items()}


def client_options(d) -> list[str]:
    return ["--connect", d.endpoint, "--id", d.gripper_id]


class Recorded(NamedTuple):
    live: Path  # what `seagrip record` wrote
    returncode: int
    stdout: str
    stderr: str
    dumped: Path  # the flight recorder's dump of the same grasp and release


@pytest.fixture(scope="module")
def recorded(daemon, tmp_path_factory) -> Recorded:
    """A grasp and a release, recorded live by ``seagrip record`` (no ``--seconds``: ended by
    Ctrl-C, i.e. SIGINT) and then dumped from the flight recorder."""
    tmp = tmp_path_factory.mktemp("recorded")
    c = client_options(daemon)
    live = tmp / "live.mcap"
    recorder = subprocess.Popen(
        [*SEAGRIP, "record", "--out", str(live), *c],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        # the recorder opens its file once it has subscribed and installed its signal handlers
        wait_until(lambda: live.exists() or recorder.poll() is not None, timeout=30.0)
        if not live.exists() or recorder.poll() is not None:
            recorder.kill()
            pytest.fail(f"seagrip record did not start: {recorder.communicate()[1]}")
        subscribed = started = time.monotonic()
        assert main(["grasp", *c]) == 0
        assert main(["release", *c]) == 0
        # a stats message is published every period: the recording spans at least one
        time.sleep(max(0.0, 1.5 * STATS_PERIOD_S - (time.monotonic() - subscribed)))
        recorder.send_signal(signal.SIGINT)
        out, err = recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.communicate()
    dumped = tmp / "grasp.mcap"
    last = f"{time.monotonic() - started + 0.5:.2f}"  # [s] back to before the grasp
    assert main(["dump", "--last", last, "--out", str(dumped), *c]) == 0
    return Recorded(live, recorder.returncode, out, err, dumped)


def test_record_and_dump_write_the_documented_channels(daemon, recorded, tmp_path, capsys):
    c = client_options(daemon)
    live = recorded.live
    assert recorded.returncode == 0, recorded.stderr  # Ctrl-C: a recording, not an error
    out = recorded.stdout
    assert out.startswith(f"record: written, {live}: ") and " states (" in out
    topics = channels(live)
    prefix = f"/seagrip/{daemon.gripper_id}"
    assert set(topics) == {f"{prefix}/{k}" for k in ("state", "event", "stats")}
    assert all(topics.values())

    quiet = tmp_path / "quiet.mcap"

    def quiet_dump() -> bool:  # the last half second without an event (the hand is idle)
        code, out = seagrip(capsys, "dump", "--last", "0.5", "--out", str(quiet), *c)
        assert code == 0 and out.startswith("dump: written, ")
        return channels(quiet)[f"{prefix}/event"] == 0

    assert wait_until(quiet_dump, timeout=10.0, step=0.2)
    assert channels(quiet)[f"{prefix}/state"] > 0  # the event channel declared all the same
    code, out = seagrip(capsys, "dump", "--last", "0.5", "--out", str(quiet), "--json", *c)
    data = json.loads(out)
    assert code == 0 and data["ok"] and data["out"] == str(quiet) and "data" not in data

    png = tmp_path / "live.png"
    code, out = seagrip(capsys, "plot", str(live), "--out", str(png))
    assert code == 0 and out.startswith(f"plot: written, {png}: ")
    width, height = struct.unpack(">II", png.read_bytes()[16:24])
    assert width >= 1800 and height >= 1600  # 200 dpi
    pdf = tmp_path / "live.pdf"
    assert seagrip(capsys, "plot", str(live), "--out", str(pdf))[0] == 0
    assert pdf.read_bytes()[:5] == b"%PDF-"


def test_the_recording_plot_reads_as_a_figure(daemon, recorded):
    import matplotlib

    matplotlib.use("Agg")
    from seagrip.clients.recording_plot import figure, read_recording

    rec = read_recording(recorded.dumped)[daemon.gripper_id]
    # the shared daemon's recorder also holds what other modules asked just before (their
    # clients number their requests too): the figure's events are this module's grasp, the
    # last one, from its request on, and the release
    events = rec["event"]
    done = max(i for i, e in enumerate(events) if e["kind"] == "grasp_done")
    start = max(
        i
        for i, e in enumerate(events[:done])
        if e["kind"] == "request" and e.get("request") == events[done]["request"]
    )
    events = [e for e in events[start:] if e["kind"] != "phase"]
    fig = figure(rec["state"], events, "a title")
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
    assert overlaps == 0, [(e["kind"], e["t"]) for e in events]
