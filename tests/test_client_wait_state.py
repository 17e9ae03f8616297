"""A handle's ``wait()`` returns with the client's state at least as new as the event that
finished it: events and states travel on separate keys, so the event can arrive first, and
``state()`` right after ``wait()`` must not show the tick before it."""

from __future__ import annotations

import pytest
from helpers import restore_default_scene


@pytest.fixture(scope="module")
def daemon(sim_daemon):
    restore_default_scene(sim_daemon)
    yield sim_daemon
    restore_default_scene(sim_daemon)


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
