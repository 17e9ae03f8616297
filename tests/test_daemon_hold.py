"""A grasp that holds keeps its squeeze, and an empty hand fails fast, through a real seagripd
(sim, the session's shared daemon). The 60 s hold is ``benchmarks/hold_grip.py``; here a shorter
one."""

from __future__ import annotations

import math
import time

import pytest
from helpers import restore_default_scene

# [s] of hold sampled after the first second, shorter than it was (6 s): the same 80 % bound on
# every sample; how the grip does over a minute is benchmarks/hold_grip.py's figure
HOLD_S = 3.0


@pytest.fixture(scope="module")
def gripper(sim_daemon):
    restore_default_scene(sim_daemon)
    with sim_daemon.gripper(timeout=5.0) as g:
        yield g
    restore_default_scene(sim_daemon)


def test_a_mimo_hold_keeps_its_grip_force_and_torques(gripper):
    g = gripper
    handle = g.grasp(type="fingertip", controller="mimo", distal_angle=math.radians(30))
    assert handle.wait(timeout=20.0) == "holding"
    done = next(e for e in handle.events if e["kind"] == "grasp_done")
    # the reference: the state 1 s (daemon time) after grasp_done, as hold_grip.py takes it
    first = g.wait_state(lambda s: s["t"] >= done["t"] + 1.0, timeout=5.0)
    grip0, tau0 = first["grip_force"], math.hypot(*first["tau"])
    assert grip0 > 2.0  # a real squeeze [N]
    end = first["t"] + HOLD_S
    samples = 0
    while (state := g.state(max_age=0.5))["t"] < end:
        assert state["phase"] == "hold" and state["grasped"]
        assert state["grip_force"] >= 0.8 * grip0
        assert math.hypot(*state["tau"]) >= 0.8 * tau0
        samples += 1
        time.sleep(0.1)
    assert samples >= 10
    assert not [e for e in handle.events if e["kind"] == "grip_lost"]
    g.release().wait(timeout=10.0)


def test_an_empty_hand_fails_within_8_s(gripper):
    g = gripper
    g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
    g.reset(object="none").wait(timeout=10.0)
    for distal_deg in (0, 60):  # at 60 deg the tips meet in front of room for an object
        start = time.monotonic()
        handle = g.grasp(type="fingertip", controller="mimo", distal_angle=math.radians(distal_deg))
        assert handle.wait(timeout=20.0) == "failed"
        assert time.monotonic() - start < 8.0
        assert "nothing held" in handle.reason
        g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
