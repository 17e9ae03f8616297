"""The README's main job: ``seagrip demo`` starts seagripd on the sim and runs a grasp, a
transition and a release through the Python client. The command runs in this process; the
daemon it starts is its own subprocess, as for a user."""

from __future__ import annotations

from in_process import nothing_left_open, seagrip


def test_demo_grasps_transitions_and_releases(capsys, monkeypatch):
    with nothing_left_open(monkeypatch):
        out = seagrip(capsys, "demo")
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    assert "grasp outcome 'holding'" in text
    assert "transition outcome 'holding'" in text
    assert text.index("touch at") < text.index("grasp done: holding")
    assert "phase release -> idle" in text
    assert "after: phase idle, controller open" in text
