"""The Python client against a real seagripd: typed State and Event, on_event, release().wait(),
move, reset, the exported errors, NotConnected at once and with the ids that are there, and the
asyncio face."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest
from in_process import nothing_left_open

import seagrip.controllers.errors as tree
from seagrip.clients import (
    AsyncGripper,
    Event,
    Gripper,
    NotConnected,
    RequestRejected,
    RequestTimeout,
    Result,
    SeagripError,
    State,
)
from seagrip.clients.launch import free_port


@pytest.fixture(autouse=True)
def no_session_left(monkeypatch):
    with nothing_left_open(monkeypatch):
        yield


@pytest.fixture
def g(daemon):
    with daemon.gripper(timeout=3.0) as gripper:
        gripper.wait_state(lambda s: s.phase == "idle", timeout=10.0)
        yield gripper
        if gripper.state().phase in ("stopped", "fault"):
            gripper.clear_fault()
        gripper.release().wait(timeout=10.0)


def test_the_errors_are_the_one_tree():
    assert NotConnected is tree.NotConnected and RequestRejected is tree.RequestRejected
    assert issubclass(RequestTimeout, SeagripError) and issubclass(NotConnected, ConnectionError)


def test_an_unopened_gripper_is_not_connected_at_once():
    g = Gripper("api", connect=f"tcp/127.0.0.1:{free_port()}", timeout=5.0)
    for call in (g.state, g.info, g.release, g.stop, lambda: g.move(0.1), g.stats):
        start = time.monotonic()
        with pytest.raises(NotConnected, match="not open"):
            call()
        assert time.monotonic() - start < 0.5


def test_no_daemon_names_the_endpoint():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with pytest.raises(NotConnected, match=endpoint.replace(".", r"\.")):
        Gripper("api", connect=endpoint).open()


def test_a_wrong_id_lists_the_ids_there(daemon):
    with Gripper("nosuch", connect=daemon.endpoint, timeout=1.0) as g:
        assert g.grippers() == [daemon.gripper_id]
        with pytest.raises(NotConnected, match=f"grippers there: {daemon.gripper_id}"):
            g.info()
    for call in (lambda g: g.state(), lambda g: g.info(), lambda g: g.stop()):
        with Gripper("nosuch", connect=daemon.endpoint, timeout=2.0) as g:
            start = time.monotonic()
            there = f"no gripper 'nosuch' .*grippers there: {daemon.gripper_id}"
            with pytest.raises(NotConnected, match=there):
                call(g)
            assert time.monotonic() - start < 1.0  # not the 2 s timeout: as fast as the CLI


def test_the_exports_are_visible():
    import seagrip.clients

    names = set(dir(seagrip.clients))
    assert {"Gripper", "State", "Event", "AsyncGripper", "Result", "PoseHandle"} <= names
    assert all(getattr(seagrip.clients, name) for name in seagrip.clients.__all__)


def test_state_is_typed_and_still_reads_by_wire_key(g):
    s = g.state()
    assert isinstance(s, State) and s.phase == "idle" and s["phase"] == "idle"
    assert len(s.q) == 4 and list(s.q) == s["q"]
    assert isinstance(s.aperture, float) and 0.0 < s.aperture < 0.4
    assert len(s.fingertips) == 2 and all(len(p) == 2 for p in s.fingertips)
    assert s.grasped is False and s.grip_force == pytest.approx(0.0, abs=0.5)
    assert "v" not in s.to_dict()


def test_an_older_daemons_state_has_none_for_the_new_fields():
    s = State.from_wire({"v": 1, "seq": 3, "t": 1.0, "phase": "idle", "q": [0.0] * 4})
    assert s.aperture is None and s.fingertips is None and s.grasped is None
    e = Event.from_wire({"v": 1, "t": 1.0, "seq": 3, "kind": "stalled", "joints": ["p1"]})
    assert e.kind == "stalled" and e.details == {"joints": ["p1"]} and e["joints"] == ["p1"]


def test_on_event_and_release_in_idle_changes_nothing(g):
    seen: list[Event] = []
    cleared = threading.Event()

    def on_event(event: Event) -> None:
        seen.append(event)
        if event.kind == "fault_cleared":
            cleared.set()

    unsubscribe = g.on_event(on_event)
    start = time.monotonic()
    handle = g.release()
    assert handle.already_open and handle.wait(timeout=0.1) == "already_open"
    assert time.monotonic() - start < 1.0
    g.stop()
    g.clear_fault()
    g.wait_state(lambda s: s.phase == "idle", timeout=5.0)
    cleared.wait(timeout=2.0)
    unsubscribe()
    assert {"estop", "fault_cleared"} <= {e.kind for e in seen}
    assert all(isinstance(e, Event) for e in seen)


def test_grasp_then_release_wait_returns_when_the_hand_is_open(g):
    handle = g.grasp(type="fingertip", controller="mimo")
    assert handle.wait(timeout=20.0) == "holding"
    held = g.wait_state(lambda s: s.phase == "hold", timeout=2.0)  # the state after the event
    assert held.grasped is True and held.grip_force > 0.1
    release = g.release()
    result = release.wait(timeout=15.0)
    assert isinstance(result, Result) and result.ok and result.outcome == "reached"
    assert result.event.kind == "pose_reached" and result.request == handle.request
    # the state of the tick that ended the release (the newest one received may be older)
    after = g.wait_state(lambda s: s.seq >= result.event.seq, timeout=2.0)
    assert after.phase == "idle"


def test_move_pre_shapes_and_is_checked_before_sending(g):
    with pytest.raises(RequestRejected) as err:
        g.move(aperture=1.0)
    assert err.value.code == "out_of_range" and err.value.field == "aperture"
    handle = g.move(aperture=0.12, speed=0.2)
    result = handle.wait(timeout=10.0)
    assert result == "reached" and result.event.request == handle.request
    target = handle.aperture  # the target the daemon uses
    g.wait_state(lambda s: abs(s.aperture - target) < 0.005, timeout=2.0)


def test_reset_sets_the_scene_up(g):
    result = g.reset(object="small_box", location=0.1).wait(timeout=10.0)
    assert result.ok and result.outcome == "done" and result.event.kind == "reset"
    with pytest.raises(RequestRejected) as err:
        g.reset(object={"shape": "box", "colour": "red"})
    assert err.value.code == "unknown_field"
    g.reset(object="big_cylinder", location=0.12).wait(timeout=10.0)


def test_the_asyncio_face(daemon):
    async def main() -> tuple[str, object]:
        async with AsyncGripper(daemon.gripper_id, connect=daemon.endpoint) as g:
            state = await g.state()
            handle = await g.release()
            return state.phase, await handle.wait(timeout=5.0)

    phase, result = asyncio.run(main())
    assert phase == "idle" and isinstance(result, Result) and result.outcome == "already_open"


def test_every_wait_returns_a_result_and_a_blocked_move_is_stalled(g):
    """The big cylinder sits between the fingers: a 20 mm pre-shape cannot be reached."""
    stalled = g.move(aperture=0.02, speed=0.3).wait(timeout=10.0)
    assert isinstance(stalled, Result) and stalled.ok is False
    assert stalled.outcome == "stalled" and stalled.code == "stalled"
    assert set(stalled.joints) >= {"p1", "p2"} and stalled.event.kind == "stalled"
    assert "short of the pose" in stalled.message
    g.release().wait(timeout=10.0)
    grasp = g.grasp(type="fingertip").wait(timeout=20.0)
    assert isinstance(grasp, Result) and grasp.ok and grasp == "holding" and str(grasp) == "holding"
    assert grasp.code is None and grasp.event.kind == "grasp_done"
