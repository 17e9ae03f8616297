"""The client's life cycle on a real daemon: a handle's ``wait()`` returns with the client's
state at least as new as the event that finished it (events and states travel on separate keys,
so the event can arrive first, and ``state()`` right after ``wait()`` must not show the tick
before it); a program that ends with a gripper left open still exits."""

from __future__ import annotations

import subprocess
import sys


def test_state_after_wait_is_the_state_of_the_finishing_tick_or_newer(daemon):
    with daemon.gripper(timeout=3.0) as g:
        for _ in range(2):
            g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
            grasp = g.grasp(type="fingertip", controller="mimo")
            assert grasp.wait(timeout=20.0) == "holding", grasp.events
            held = g.state()
            assert held.seq >= grasp.event.seq, (held.seq, grasp.event.seq)
            assert held["phase"] == "hold", held["phase"]
            release = g.release()
            assert release.wait(timeout=20.0) == "reached", release.events
            assert g.state().seq >= release.event.seq


def test_a_program_that_leaves_its_gripper_open_still_exits(daemon):
    script = (
        "from seagrip.clients import Gripper\n"
        f"g = Gripper({daemon.gripper_id!r}, connect={daemon.endpoint!r}, timeout=5.0).open()\n"
        "g.on_state(lambda s: None)\n"
        "print(g.state()['phase'])\n"
    )  # no close(): the session's callback thread is not a daemon thread
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=30
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() in ("idle", "release", "hold")
