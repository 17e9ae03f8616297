"""A grasp that holds keeps its squeeze, and an empty hand fails fast, through a real seagripd
(sim). The 60 s hold is ``benchmarks/hold_grip.py``; here a shorter one."""

from __future__ import annotations

import math
import time

import pytest
from helpers import deployed_daemon

HOLD_S = 6.0  # [s] of hold sampled after the first second


@pytest.fixture(scope="module")
def gripper():
    with deployed_daemon(gripper_id="hold") as d, d.gripper(timeout=5.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
        yield g


def test_a_mimo_hold_keeps_its_grip_force_and_torques(gripper):
    g = gripper
    handle = g.grasp(type="fingertip", controller="mimo", distal_angle=math.radians(30))
    assert handle.wait(timeout=20.0) == "holding"
    time.sleep(1.0)
    first = g.state(max_age=0.2)
    grip0, tau0 = first["grip_force"], math.hypot(*first["tau"])
    assert grip0 > 2.0  # a real squeeze [N]
    end = time.monotonic() + HOLD_S
    while time.monotonic() < end:
        time.sleep(0.2)
        state = g.state(max_age=0.5)
        assert state["phase"] == "hold" and state["grasped"]
        assert state["grip_force"] >= 0.8 * grip0
        assert math.hypot(*state["tau"]) >= 0.8 * tau0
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
