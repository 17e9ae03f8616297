"""Expiry: a request whose sender gave up is never applied late, against real seagripd processes
(sim driver) and real zenoh sessions on loopback.

* A grasp sent to a frozen daemon (SIGSTOP), whose query timed out, is refused ``expired`` when
  the daemon resumes; the hand stays idle, and a fresh grasp then holds.
* A request that arrives expired (the sender's clock behind this host's) is refused with a
  message that says by how much and changes nothing; ``stop`` is applied whatever its
  ``expires``.
* Every client call honours its timeout, the first connection included: ``seagrip status
  --timeout 1`` against a frozen daemon, or a port that accepts TCP and never answers, exits 1
  within 3 s saying that the endpoint accepts connections.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import time

import msgpack
import pytest
from helpers import wait_until

from seagrip.clients import NotConnected, RequestRejected, RequestTimeout
from seagrip.clients.cli import main as seagrip
from seagrip.clients.launch import free_port

FROZEN_S = 2.5  # [s] under the 3 s zenoh lease: the link (and the queued query) survives


# the refusal as logged: a line of its own, or counted in the rate-limited log's summary line
EXPIRED_GRASP = re.compile(r"refused grasp: expired|grasp expired x\d")


def _refusals(daemon) -> int:
    return len(EXPIRED_GRASP.findall(daemon.output(10**8)))


def _idle(g) -> None:
    phase = g.state().phase
    if phase == "stopped":
        g.clear_fault()
    if phase != "idle":
        g.release().wait(timeout=10.0)
    assert wait_until(lambda: g.state().phase == "idle", 10.0)


def test_a_grasp_sent_to_a_frozen_daemon_is_not_applied_when_it_resumes(daemon):
    with daemon.gripper(timeout=1.0) as g:
        _idle(g)
        assert wait_until(lambda: g.daemon_present is True, 3.0)  # a timeout, not "absent"
        refused = _refusals(daemon)
        os.kill(daemon.proc.pid, signal.SIGSTOP)
        try:
            sent = time.monotonic()
            with pytest.raises(RequestTimeout, match=f"no reply from seagrip/{g.id}/cmd/grasp"):
                g.grasp(type="fingertip")
            assert time.monotonic() - sent < 1.6
            time.sleep(max(0.0, FROZEN_S - (time.monotonic() - sent)))
        finally:
            os.kill(daemon.proc.pid, signal.SIGCONT)
        # the daemon resumes: the queued grasp is refused, the hand stays idle
        assert wait_until(lambda: _refusals(daemon) > refused, 5.0), daemon.output()
        resumed = time.monotonic()
        while time.monotonic() - resumed < 1.0:
            assert g.state(timeout=2.0).phase == "idle"
            time.sleep(0.05)
        outcome = g.grasp(type="fingertip", timeout=2.0).wait(timeout=20.0)
        assert outcome == "holding"
        g.release(timeout=2.0).wait(timeout=10.0)


def test_a_request_that_arrives_expired_says_by_how_much_and_changes_nothing(daemon):
    with daemon.gripper(timeout=2.0) as g:
        _idle(g)
        payload = msgpack.packb({"v": 1, "type": "fingertip", "expires": time.time() - 5.0})
        reply = g.request_raw("grasp", payload)
        assert reply["ok"] is False and reply["error"]["code"] == "expired"
        message = reply["error"]["message"]
        assert "before seagripd received it" in message
        assert "clock is at least 5." in message, message  # 5 s behind, to the ms
        assert g.state().phase == "idle"
        bad = g.request_raw("grasp", msgpack.packb({"v": 1, "expires": "soon"}))
        assert bad["error"]["code"] == "bad_type" and "expires" in bad["error"]["message"]
        # stop is always applied, however old its expires
        stop = g.request_raw("stop", msgpack.packb({"v": 1, "expires": time.time() - 60.0}))
        assert stop["ok"] is True
        assert wait_until(lambda: g.state().phase == "stopped", 2.0)
        g.clear_fault()
        assert wait_until(lambda: g.state().phase == "idle", 5.0)


def test_the_client_sends_expires_and_an_expired_reply_is_a_rejection(daemon):
    """A Gripper whose clock is 10 s behind the daemon's: its request (timeout 1 s) is refused
    with code expired, not applied, and told its clock is at least 9 s behind."""
    with daemon.gripper(timeout=1.0) as g:
        _idle(g)
        real_time = time.time
        try:
            time.time = lambda: real_time() - 10.0  # this client's clock, 10 s behind
            with pytest.raises(RequestRejected, match="clock is at least 9") as err:
                g.grasp(type="fingertip")
        finally:
            time.time = real_time
        assert err.value.code == "expired"
        assert g.state().phase == "idle"


def _status(capsys, endpoint: str, gid: str = "expiry") -> tuple[int, str, float]:
    """``seagrip status --timeout 1``, in-process: its exit status, what it printed, how long
    it took [s]."""
    capsys.readouterr()
    start = time.monotonic()
    status = seagrip(["status", "--timeout", "1", "--connect", endpoint, "--id", gid])
    took = time.monotonic() - start
    out = capsys.readouterr()
    return status, out.out + out.err, took


def test_status_with_timeout_1_against_a_frozen_daemon_exits_1_within_3_s(daemon, capsys):
    os.kill(daemon.proc.pid, signal.SIGSTOP)
    try:
        status, out, took = _status(capsys, daemon.endpoint, daemon.gripper_id)
    finally:
        os.kill(daemon.proc.pid, signal.SIGCONT)
    assert status == 1, out
    assert took < 3.0 + 1.0, took  # 3 s, plus a margin for a loaded host
    assert "accepts TCP connections" in out, out
    assert "start seagripd" not in out


def test_a_first_connection_to_a_silent_port_honours_the_timeout(capsys):
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(8)
        endpoint = f"tcp/127.0.0.1:{listener.getsockname()[1]}"
        from seagrip.clients import Gripper

        start = time.monotonic()
        with pytest.raises(NotConnected, match="accepts TCP connections"):
            Gripper("expiry", connect=endpoint, timeout=1.0).open()
        assert time.monotonic() - start < 2.0
        status, out, took = _status(capsys, endpoint)
        assert status == 1 and took < 3.0 + 1.0, (out, took)
        assert "accepts TCP connections" in out


def test_nothing_listening_is_told_apart(capsys):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    status, out, _ = _status(capsys, endpoint)
    assert status == 1
    assert "accepts TCP" not in out
    assert "start seagripd" in out
