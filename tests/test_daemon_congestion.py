"""No client stalls the others, and requests are bounded: a real seagripd, real sessions.

* A subscriber whose callback blocks for seconds (its session stops reading) does not delay the
  state other clients receive, nor the replies to their commands.
* 20 MB requests are refused (``too_large``) quickly with a short reply, before being decoded,
  while the loop keeps its rate.
"""

from __future__ import annotations

import queue
import threading
import time

import msgpack
import zenoh
from helpers import DEFAULT_RATE_HZ as RATE

from seagrip.clients import Gripper


def _stats(session: zenoh.Session, gid: str, n: int, timeout: float) -> dict:
    """The ``n``-th stats sample from now."""
    q: queue.SimpleQueue = queue.SimpleQueue()
    sub = session.declare_subscriber(
        f"seagrip/{gid}/stats", lambda s: q.put(msgpack.unpackb(s.payload.to_bytes()))
    )
    try:
        for _ in range(n - 1):
            q.get(timeout=timeout)
        return q.get(timeout=timeout)
    finally:
        sub.undeclare()


def test_a_blocked_subscriber_does_not_delay_other_clients(daemon):
    gid = daemon.gripper_id
    release = threading.Event()
    blocked = threading.Event()

    def stuck(_sample: zenoh.Sample) -> None:  # the slow client's zenoh thread stops reading
        blocked.set()
        release.wait(4.0)

    arrivals: list[float] = []
    with daemon.session() as slow, daemon.session() as watcher:
        watcher.declare_subscriber(
            f"seagrip/{gid}/state", lambda _s: arrivals.append(time.monotonic())
        )
        for suffix in ("state", "event", "stats"):
            slow.declare_subscriber(f"seagrip/{gid}/{suffix}", stuck)
        with Gripper(gid, connect=daemon.endpoint, timeout=2.0) as operator:
            assert blocked.wait(2.0)
            start = time.monotonic()
            replies = []
            while time.monotonic() - start < 3.0:  # commands, each with its events
                t = time.monotonic()
                assert operator.set_sea(["torque"] * 4, [0.02] * 4, lease=0.05)["ok"] is True
                replies.append(time.monotonic() - t)
                time.sleep(0.02)
            end = time.monotonic()
            release.set()
            window = [t for t in arrivals if start <= t <= end]
    gaps = [b - a for a, b in zip(window, window[1:], strict=False)]
    assert len(window) > 0.8 * RATE * (end - start), len(window)
    assert max(gaps) < 0.1, max(gaps)
    assert max(replies) < 0.2, max(replies)
    print(
        f"states {len(window)}, max gap {max(gaps) * 1e3:.1f} ms, "
        f"{len(replies)} replies, max {max(replies) * 1e3:.1f} ms"
    )


def test_huge_requests_are_refused_quickly_without_echo(daemon):
    gid = daemon.gripper_id
    huge = msgpack.packb({"v": 1, "aperture": 0.05, "speed": "x" * 20_000_000})
    with daemon.session() as session:
        before = _stats(session, gid, 1, timeout=3.0)
        for _ in range(5):
            t = time.monotonic()
            replies = list(session.get(f"seagrip/{gid}/cmd/move", payload=huge, timeout=3.0))
            took = time.monotonic() - t
            raw = [r.ok.payload.to_bytes() for r in replies if r.ok is not None]
            assert len(raw) == 1
            reply = msgpack.unpackb(raw[0])
            assert reply["ok"] is False and reply["error"]["code"] == "too_large", reply
            assert len(raw[0]) < 4096
            assert took < 0.5, took
        after = _stats(session, gid, 2, timeout=4.0)
    assert after["rejected"] - before["rejected"] >= 5
    assert after["measured_rate_hz"] > 0.9 * RATE
    ticks = after["ticks"] - before["ticks"]
    assert after["missed"] - before["missed"] < 0.05 * ticks
