"""End-to-end grasp through a real seagripd on the MuJoCo sim (the big cylinder at 120 mm):
grasp -> holding, transition -> enveloping and holding, release -> open; then an e-stop that
aborts a grasp in progress."""

from __future__ import annotations

import time

import pytest

from seagrip.clients import Gripper
from seagrip.clients.errors import RequestRejected


def phases(handle) -> list[str]:
    return [e["phase"] for e in handle.events if e["kind"] == "phase"]


def test_grasp_transition_release_big_cylinder(daemon):
    with Gripper(daemon.gripper_id, connect=daemon.endpoint, timeout=3.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle", timeout=5.0)
        handle = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0)
        assert handle.reply["phase"] == "approach"
        assert handle.wait(timeout=20.0) == "holding", handle.events
        held = g.wait_state(lambda s: s["phase"] == "hold", timeout=2.0)
        # the phase event follows grasp_done in the same tick; give a loaded host time to deliver
        deadline = time.monotonic() + 3.0
        while "hold" not in phases(handle) and time.monotonic() < deadline:
            time.sleep(0.02)
        kinds = [e["kind"] for e in handle.events]
        assert kinds.index("touch") < kinds.index("grasp_done")
        assert phases(handle)[:3] == ["approach", "squeeze", "hold"]
        assert held["controller"] == "mimo" and held["request"] == handle.request
        assert min(held["tau"][0], held["tau"][2]) > 0.1  # squeezing through both fingers

        with pytest.raises(RequestRejected) as err:
            g.grasp()
        assert err.value.code == "wrong_phase"

        trans = g.transition(ratio=0.5)
        assert trans.request == handle.request
        assert trans.wait(timeout=20.0) == "holding", trans.events
        wrapped = g.wait_state(lambda s: s["phase"] == "hold", timeout=2.0)
        # enveloping: the distal joints flexed well beyond the fingertip touch pose
        assert wrapped["q"][1] > held["q"][1] + 0.3 and wrapped["q"][3] > held["q"][3] + 0.3
        assert wrapped["tau"][1] == pytest.approx(0.5 * wrapped["tau"][0], abs=0.08)

        g.release()
        idle = g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
        assert idle["controller"] == "open" and idle["request"] is None
        assert "release" in phases(handle)


def test_estop_aborts_a_grasp_in_progress(daemon):
    with Gripper(daemon.gripper_id, connect=daemon.endpoint, timeout=3.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle" and s["controller"] == "open", timeout=10.0)
        handle = g.grasp(type="envelop", controller="torque_ratio", ratio=0.5)
        g.wait_state(lambda s: s["phase"] == "approach", timeout=2.0)
        reply = g.stop()
        assert reply["phase"] == "stopped"
        assert handle.wait(timeout=3.0) == "aborted"
        assert handle.reason == "e-stop"
        state = g.wait_state(lambda s: s["seq"] > reply["applied_seq"] + 5, timeout=2.0)
        assert state["phase"] == "stopped" and state["controller"] == "hold"
        g.clear_fault()
        g.wait_state(lambda s: s["phase"] == "idle", timeout=2.0)
