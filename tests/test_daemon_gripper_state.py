"""Gripper-level state and the drivable sim, end to end through a real seagripd: aperture, grip
force and ``grasped`` over a grasp, ``object_lost`` when the object is taken out of the hand,
``move`` with ``pose_reached``, an idempotent ``release``, and ``reset`` after a push."""

from __future__ import annotations

import queue
import time

import msgpack
import pytest
from helpers import restore_default_scene

from seagrip.clients.errors import RequestRejected
from seagrip.clients.launch import DaemonProcess


class Events:
    """Every event of the daemon, decoded by a raw zenoh subscriber."""

    def __init__(self, daemon: DaemonProcess):
        self.session = daemon.session()
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.sub = self.session.declare_subscriber(
            f"seagrip/{daemon.gripper_id}/event",
            lambda s: self.queue.put(msgpack.unpackb(s.payload.to_bytes())),
        )

    def wait(self, kind: str, timeout: float = 10.0, **match) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                event = self.queue.get(timeout=0.05)
            except queue.Empty:
                continue
            if event["kind"] == kind and all(event.get(k) == v for k, v in match.items()):
                return event
        raise AssertionError(f"no {kind} event {match} within {timeout} s")

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


@pytest.fixture
def hand(daemon):
    restore_default_scene(daemon)  # whatever the last test left: no fault, open, the cylinder
    with daemon.gripper(timeout=3.0) as g:
        events = Events(daemon)
        try:
            yield g, events
        finally:
            events.close()


def _grasp_and_hold(g, events) -> dict:
    reply = g.request("grasp", {"type": "fingertip", "controller": "mimo"})
    events.wait("grasp_done", timeout=20.0, request=reply["request"], outcome="holding")
    return g.wait_state(lambda s: s["phase"] == "hold", timeout=3.0)


def test_aperture_grip_force_and_grasped_over_a_grasp(hand):
    g, events = hand
    opened = g.state()
    assert opened["grasped"] is False and opened["grip_force"] == 0.0
    assert opened["aperture"] > 0.2  # the open pose: pads about 250 mm apart
    (x1, y1), (x2, y2) = opened["fingertips"]
    assert x1 < 0 < x2 and y1 > 0 and y2 > 0  # finger 1 at x < 0, pointing out of the palm
    held = _grasp_and_hold(g, events)
    assert held["grasped"] is True
    assert held["aperture"] < opened["aperture"]
    # the 67 mm cylinder between the pads (the aperture is taken at the fingertips, beyond it)
    assert 0.055 < held["aperture"] < 0.09
    assert held["grip_force"] > 1.0  # [N]
    g.request("release", {})
    events.wait("pose_reached", timeout=10.0, request=held["request"])
    released = g.state()
    assert released["grasped"] is False and released["phase"] == "idle"
    assert released["aperture"] > 0.2


def test_object_taken_out_of_the_hand_is_lost(hand):
    g, events = hand
    held = _grasp_and_hold(g, events)
    g.request("reset", {"object": "none"})  # takes the object away, the fingers stay
    lost = events.wait("object_lost", timeout=5.0, request=held["request"])
    assert lost["reason"]
    state = g.wait_state(lambda s: s["phase"] in ("release", "idle"), timeout=3.0)
    assert state["grasped"] is False


def test_move_pre_shapes_and_release_is_idempotent(hand):
    g, events = hand
    again = g.request("release", {})  # already open: a success that changes nothing
    assert again["already_open"] is True and again["request"] is None
    g.request("reset", {"object": "none"})
    reply = g.request("move", {"aperture": 0.1, "speed": 0.2})
    assert reply["aperture"] == pytest.approx(0.1)
    reached = events.wait("pose_reached", timeout=10.0, request=reply["request"])
    assert reached["aperture"] == pytest.approx(0.1, abs=0.01)
    assert g.state()["aperture"] == pytest.approx(0.1, abs=0.01)
    back = g.request("release", {})  # back to the open pose
    assert back["request"] is not None
    events.wait("pose_reached", timeout=10.0, request=back["request"])
    assert g.state()["aperture"] > 0.2


def test_a_move_onto_an_object_stalls(hand):
    g, events = hand
    handle = g.move(aperture=0.02, speed=0.2)  # the cylinder is in the way
    result = handle.wait(timeout=10.0)  # the handle ends at the stall
    assert handle.stalled and result.outcome == "stalled" and not result.ok
    assert result.code == "stalled" and result.event.kind == "stalled"
    assert set(result.joints) >= {"p1", "p2"}
    g.release().wait(timeout=10.0)


def test_after_a_push_a_reset_lets_the_next_grasp_hold(hand):
    g, events = hand
    # one finger alone pushes the cylinder off the centre line
    g.request(
        "sea", {"modes": ["torque", None, None, None], "setpoints": [0.4, None, None, None],
                "lease": 0.8},
    )  # fmt: skip
    events.wait("lease_expired", timeout=5.0)  # the lease runs out and the hand opens again
    g.wait_state(lambda s: s["controller"] == "open", timeout=3.0)
    reply = g.request("reset", {"object": {"name": "hexagon", "shape": "prism", "sides": 6,
                                           "diameter": 0.05}})  # fmt: skip
    events.wait("reset", timeout=5.0, request=reply["request"])
    assert _grasp_and_hold(g, events)["grasped"] is True
    g.request("release", {})


def test_reset_refuses_bad_objects_and_the_wrong_phase(hand):
    g, events = hand
    with pytest.raises(RequestRejected) as err:
        g.request("reset", {"object": "teapot"})
    assert err.value.code == "out_of_range" and "teapot" in err.value.message
    with pytest.raises(RequestRejected) as err:
        g.request("reset", {"object": {"name": "x", "shape": "prism", "sides": 2,
                                       "diameter": 0.05}})  # fmt: skip
    assert err.value.code == "out_of_range" and "sides" in err.value.message
    held = _grasp_and_hold(g, events)
    with pytest.raises(RequestRejected) as err:
        g.request("reset", {"object": "small_box"})  # only "none" while a grasp holds
    assert err.value.code == "wrong_phase"
    assert g.state()["request"] == held["request"]  # refused: nothing changed
    g.request("release", {})


def test_reset_is_unsupported_on_real_hardware_drivers():
    """The driver interface's default: no scene to set up (the hil driver is hardware)."""
    from seagrip.controllers.errors import Unsupported
    from seagrip.controllers.vocabulary import ResetRequest
    from seagrip.drivers.hardware import HardwareDriver

    driver = HardwareDriver(port="/dev/null", can_interface="virtual", can_channel="x")
    with pytest.raises(Unsupported) as err:
        driver.reset_scene(ResetRequest(object="none"), keep_hand=False)
    assert err.value.code == "unsupported"


def test_a_snapshot_of_the_running_daemons_scene(daemon, tmp_path, capsys):
    """``seagrip sim snapshot --connect``, run in-process (the entry point's own backend choice,
    MUJOCO_GL unset, is tests/test_sim_driver.py's)."""
    from seagrip.clients.cli import main

    out = tmp_path / "live.png"
    connect = ["--connect", daemon.endpoint]
    assert main(["sim", "snapshot", "--out", str(out), *connect, "--id", daemon.gripper_id,
                 "--width", "320", "--height", "240"]) == 0  # fmt: skip
    assert out.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    capsys.readouterr()
    assert main(["sim", "snapshot", "--out", str(out), *connect, "--id", "nobody"]) != 0
    err = capsys.readouterr().err
    assert "nobody" in err and "Traceback" not in err
