"""systemd notification: READY=1 once the loop runs, WATCHDOG=1 from the loop, STOPPING=1 on
SIGTERM, over a real unix datagram socket, as systemd provides with Type=notify + WatchdogSec;
and the liveliness token, present while the loop runs."""

from __future__ import annotations

import contextlib
import socket
import time

from helpers import deployed_daemon

from seagrip.daemon.notify import SystemdNotifier


def test_notifier_outside_systemd_is_a_no_op():
    n = SystemdNotifier(environ={})
    assert not n.enabled and n.watchdog_interval is None
    assert n.ready() is False


def test_abstract_socket_and_watchdog_interval():
    n = SystemdNotifier(environ={"NOTIFY_SOCKET": "@seagrip-test", "WATCHDOG_USEC": "2000000"})
    assert n.enabled and n.watchdog_interval == 1.0
    n.close()


def test_daemon_notifies_ready_watchdog_and_stopping(tmp_path):
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(0.2)
    messages: list[tuple[float, str]] = []

    def drain(until: float, enough=lambda: False) -> None:
        while time.monotonic() < until and not enough():
            with contextlib.suppress(TimeoutError):
                messages.append((time.monotonic(), sock.recv(4096).decode()))

    def pings_after_ready() -> int:
        texts = [m for _, m in messages]
        ready = next((k for k, m in enumerate(texts) if m.startswith("READY=1")), None)
        return 0 if ready is None else texts[ready:].count("WATCHDOG=1")

    env = {"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "200000"}
    alive: list[str] = []
    d = deployed_daemon(gripper_id="notify", env=env)
    with d, d.session() as session:
        session.liveliness().declare_subscriber(
            "seagrip/notify/alive", lambda s: alive.append(str(s.kind)), history=True
        )
        drain(time.monotonic() + 10.0, lambda: pings_after_ready() >= 10)
        assert d.stop() == 0  # SIGTERM: a clean exit
        drain(time.monotonic() + 0.5)
    sock.close()
    # the liveliness token was there while the loop ran, and went with the daemon
    assert alive == ["SampleKind.PUT", "SampleKind.DELETE"]
    texts = [m for _, m in messages]
    assert any(m.startswith("READY=1") for m in texts), texts
    pings = [t for t, m in messages if m == "WATCHDOG=1"]
    assert len(pings) >= 8  # every 0.1 s (half of WatchdogSec)
    assert max(b - a for a, b in zip(pings, pings[1:], strict=False)) < 0.2
    assert texts[-1] == "STOPPING=1"
