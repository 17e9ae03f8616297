"""The client knows how old its state is and when the daemon is gone, against real seagripd
processes and real zenoh sessions on loopback.

* ``State.age_s`` / ``received_at``; ``state(max_age=...)`` refuses an old state.
* Once the daemon's liveliness token goes (SIGKILL, or a daemon frozen for longer than the zenoh
  lease), ``state()``, ``wait_state()`` and a waiting grasp handle raise ``NotConnected``; a
  daemon started again on the endpoint is picked up by the same ``Gripper``.
* Errors say what happened: a real timeout ("within N s", after N s), a query that ended at
  once without a reply, and an error reply from zenoh are told apart.

The session's shared daemon is the one frozen (and restored for the next module); the killed one
and its successor are this module's own.
"""

from __future__ import annotations

import os
import signal
import time

import msgpack
import pytest
import zenoh
from helpers import deployed_daemon, wait_until
from in_process import nothing_left_open

from seagrip.clients import Gripper, NotConnected, RequestRejected, RequestTimeout, State
from seagrip.clients.launch import free_port
from seagrip.clients.transport import LEASE_MS, zenoh_config


def present(g: Gripper, timeout: float = 3.0) -> None:
    assert wait_until(lambda: g.daemon_present is True, timeout), "no liveliness token"


@pytest.fixture(autouse=True)
def no_session_left(monkeypatch):
    with nothing_left_open(monkeypatch):
        yield


def test_state_says_how_old_it_is(daemon):
    with daemon.gripper(timeout=2.0) as g:
        s = g.state()
        assert isinstance(s, State) and 0.0 <= s.age_s < 0.5
        assert abs(s.received_at + s.age_s - time.monotonic()) < 0.05
        assert g.state(max_age=0.05).age_s <= 0.05  # a fresh one comes every tick
        present(g)
    old = State.from_wire({"v": 1, "seq": 1}, received_at=time.monotonic() - 2.0)
    assert 2.0 <= old.age_s < 2.5


def test_a_frozen_daemon_times_out_then_is_gone_then_comes_back(daemon):
    """SIGSTOP: the link stays up but nothing answers (a real timeout, named as one); after the
    lease the token goes (NotConnected); SIGCONT: the same Gripper works again."""
    with daemon.gripper(timeout=0.5) as g:
        g.state()
        present(g)
        os.kill(daemon.proc.pid, signal.SIGSTOP)
        try:
            stopped = time.monotonic()
            with pytest.raises(
                RequestTimeout, match=rf"no reply from seagrip/{daemon.gripper_id}/cmd/stop within"
            ):
                g.stop()
            assert 0.4 < time.monotonic() - stopped < 1.5  # it did wait for the timeout
            with pytest.raises(RequestTimeout, match=r"s old, more than max_age 0.1 s"):
                g.state(max_age=0.1, timeout=0.2)
            assert g.state().age_s > 0.5  # without max_age: the newest, and how old it is
            assert wait_until(lambda: g.daemon_present is False, LEASE_MS / 1e3 + 3.0)
            gone = time.monotonic() - stopped
            with pytest.raises(NotConnected, match="liveliness token went away"):
                g.state()
            with pytest.raises(NotConnected, match="liveliness token went away"):
                g.wait_state(lambda s: s.phase == "idle", timeout=1.0)
            with pytest.raises(NotConnected, match="liveliness token went away"):
                g.info()
        finally:
            os.kill(daemon.proc.pid, signal.SIGCONT)
        assert LEASE_MS / 1e3 - 0.5 < gone < LEASE_MS / 1e3 + 3.0, gone
        # the session reconnects by itself; until then state() says NotConnected at once
        assert wait_until(lambda: g.daemon_present is True, 10.0)
        fresh = g.state(timeout=2.0)
        assert fresh.age_s < 0.5
        # the stop that timed out may still reach the daemon once it runs again (it is then
        # e-stopped, the safe side); either way the same Gripper commands it again
        if wait_until(lambda: g.state().phase == "stopped", 1.0):
            g.clear_fault(timeout=2.0)
            assert wait_until(lambda: g.state().phase == "idle", 5.0)
        assert g.release(timeout=2.0).already_open


def test_a_killed_daemon_ends_waits_with_not_connected_and_a_new_one_is_picked_up():
    port = free_port()
    d = deployed_daemon("--rate", "250", gripper_id="killed", port=port)
    with d, d.gripper(timeout=2.0) as g:
        g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
        present(g)
        handle = g.grasp(type="fingertip")
        d.proc.kill()
        d.proc.wait()
        killed = time.monotonic()
        with pytest.raises(NotConnected, match="while the request was in progress"):
            handle.wait(timeout=20.0)
        assert time.monotonic() - killed < 2.0  # not the 20 s of the wait
        with pytest.raises(NotConnected, match="liveliness token went away"):
            g.state()
        with pytest.raises(NotConnected):
            g.stop(timeout=0.5)
        with deployed_daemon("--rate", "250", gripper_id="killed", port=port):
            assert wait_until(lambda: g.daemon_present is True, 10.0)
            s = g.state(timeout=2.0)
            assert s.age_s < 0.5  # a state from now: the new daemon's
            assert g.daemon_present is True and g.info()["id"] == "killed"


def _fake_daemon(gid: str, answer) -> tuple[zenoh.Session, list]:
    """A raw zenoh peer with ``gid``'s liveliness token and ``answer`` as its cmd queryable
    (None: no queryable): stands in for a daemon that misbehaves on the network."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = zenoh.open(zenoh_config(mode="peer", listen=endpoint))
    keep = [session.liveliness().declare_token(f"seagrip/{gid}/alive")]
    if answer is not None:
        keep.append(session.declare_queryable(f"seagrip/{gid}/cmd/**", answer))
    return session, [endpoint, *keep]


@pytest.mark.parametrize("case", ["held", "none", "error"])
def test_timeout_messages_say_what_happened(case):
    held: list[zenoh.Query] = []

    def answer(query: zenoh.Query) -> None:
        if case == "held":
            held.append(query)  # kept: zenoh waits for a reply until the client's timeout
        else:
            query.reply_err(msgpack.packb("refused by the fake"))

    session, keep = _fake_daemon("fake", None if case == "none" else answer)
    try:
        with Gripper("fake", connect=keep[0], timeout=0.5) as g:
            present(g)
            start = time.monotonic()
            if case == "held":
                with pytest.raises(RequestTimeout, match=r"cmd/stop within 0.5 s$"):
                    g.stop()
                assert time.monotonic() - start >= 0.45
            elif case == "none":
                with pytest.raises(RequestTimeout, match="ended after .* ms without one although"):
                    g.stop()
                assert time.monotonic() - start < 0.4  # no timeout was waited for
            else:
                with pytest.raises(RequestRejected, match="zenoh answered an error") as err:
                    g.stop()
                assert err.value.code == "transport"
    finally:
        held.clear()
        session.close()


def test_no_daemon_at_all_is_not_connected_at_once():
    session, keep = _fake_daemon("someone", None)  # a zenoh peer, but no seagrip token of ours
    try:
        with Gripper("absent", connect=keep[0], timeout=2.0) as g:
            start = time.monotonic()
            with pytest.raises(NotConnected, match="grippers there: someone"):
                g.stop()
            assert time.monotonic() - start < 1.5
    finally:
        session.close()
