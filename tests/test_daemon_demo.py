"""The README's main job: ``seagrip demo`` starts seagripd on the sim and runs a grasp, a
transition and a release through the Python client. The command runs in this process; the
daemon it starts is its own subprocess, as for a user."""

from __future__ import annotations

import contextlib
import os

from helpers import UNIT_NICE
from in_process import nothing_left_open, seagrip


@contextlib.contextmanager
def deployed_priority():
    """This thread, and so the daemon the demo starts, at the unit's nice value for the
    duration (as every other test daemon runs: a loaded host must not starve its loop into a
    ``loop_overrun`` fault); unchanged where that is not permitted."""
    before = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, UNIT_NICE)
    except PermissionError:
        yield
        return
    try:
        yield
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)


def test_demo_grasps_transitions_and_releases(capsys, monkeypatch):
    with nothing_left_open(monkeypatch), deployed_priority():
        out = seagrip(capsys, "demo")
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    assert "grasp outcome 'holding'" in text
    assert "transition outcome 'holding'" in text
    assert text.index("touch at") < text.index("grasp done: holding")
    assert "phase release -> idle" in text
    assert "after: phase idle, controller open" in text
