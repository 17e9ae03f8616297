"""Reliability under load, short runs against a real seagripd (the figures: benchmarks/load.py,
churn.py and soak.py).

* A request flood (thousands per second from two sessions, valid, cached and malformed requests
  mixed) gets a reply to every request, ``ok``, ``busy`` or the refusal it deserves, and the loop
  keeps its rate.
* Subscriber sessions that connect and disconnect in a loop during a grasp do not disturb it: the
  grasp holds, a steady subscriber's state stream has no gap, the loop keeps its rate.
"""

from __future__ import annotations

import collections
import queue
import random
import threading
import time

import msgpack
import zenoh
from helpers import DEFAULT_RATE_HZ as RATE

from seagrip.clients import protocol
from seagrip.clients.client import client_config

# [s] of flood at 800 requests a second from each of two sessions (the rate is what the test is
# about; the longer floods are benchmarks/load.py's)
FLOOD_S = 1.0


def stats_after(session: zenoh.Session, gid: str, timeout: float = 4.0) -> dict:
    """The next stats sample."""
    got: queue.SimpleQueue = queue.SimpleQueue()
    sub = session.declare_subscriber(
        f"seagrip/{gid}/stats", lambda s: got.put(protocol.decode(s.payload.to_bytes()))
    )
    try:
        return got.get(timeout=timeout)
    finally:
        sub.undeclare()


def flood(session: zenoh.Session, gid: str, requests: int, rate: float, counts) -> None:
    """``requests`` queries at up to ``rate`` [1/s], at most 64 outstanding (a slow host sends
    them more slowly, never fewer); reply codes into ``counts``."""
    sea = msgpack.packb({"v": 1, "modes": ["motor_position"] * 4, "setpoints": [None] * 4})
    cases = [
        (f"seagrip/{gid}/cmd/sea", sea),
        (f"seagrip/{gid}/info", None),
        (f"seagrip/{gid}/cmd/sea", sea),
        (f"seagrip/{gid}/cmd/grasp", b"\xc1garbage"),
    ]
    slots = threading.BoundedSemaphore(64)
    lock = threading.Lock()
    start = time.monotonic()
    sent = 0
    while sent < requests:
        if (now := time.monotonic()) < start + sent / rate:
            time.sleep(start + sent / rate - now)
        key, payload = cases[sent % len(cases)]
        code = ["no_reply"]

        def on_reply(reply, code=code, info=payload is None) -> None:
            if reply.ok is None:
                code[0] = "zenoh_error"
                return
            m = protocol.decode(reply.ok.payload.to_bytes())
            code[0] = "ok" if info or m["ok"] else m["error"]["code"]

        def on_done(code=code) -> None:
            with lock:
                counts[code[0]] += 1
            slots.release()

        slots.acquire()
        session.get(
            key, payload=payload, timeout=3.0, handler=zenoh.handlers.Callback(on_reply, on_done)
        )
        sent += 1
    for _ in range(64):
        slots.acquire(timeout=5.0)
    with lock:
        counts["sent"] += sent


def test_a_request_flood_gets_replies_and_the_loop_keeps_its_rate(daemon):
    gid = daemon.gripper_id
    counts: collections.Counter = collections.Counter()
    with daemon.session() as a, daemon.session() as b, daemon.session() as watcher:
        before = stats_after(watcher, gid)
        per_session = round(800 * FLOOD_S)
        threads = [
            threading.Thread(target=flood, args=(s, gid, per_session, 800.0, counts))
            for s in (a, b)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        after = stats_after(watcher, gid)
    sent = counts.pop("sent")
    assert sent == 2 * per_session
    assert sum(counts.values()) == sent and counts["no_reply"] == 0, counts
    assert set(counts) <= {"ok", "busy", "malformed"}, counts
    assert abs(counts["malformed"] - sent / 4) <= 2  # one case in four, in each of two floods
    assert counts["ok"] > sent / 4  # info, and sea unless busy
    ticks = after["ticks"] - before["ticks"]
    missed = after["missed"] - before["missed"]
    # the rate's tolerance for both: a loop the flood starved would lose far more, while this
    # 2-core host alone sometimes stalls every process for 100-300 ms (50-150 ticks)
    assert missed < 0.2 * ticks
    assert after["measured_rate_hz"] > 0.8 * RATE
    print(f"{sent} requests: {dict(counts)}; missed {missed} of {ticks}")


def test_subscriber_churn_during_a_grasp(daemon):
    gid = daemon.gripper_id
    stop = threading.Event()
    sessions = collections.Counter()

    def churn(k: int) -> None:
        rng = random.Random(k)
        while not stop.is_set():
            with zenoh.open(client_config(daemon.endpoint)) as s:
                for suffix in ("state", "event", "stats"):
                    s.declare_subscriber(f"seagrip/{gid}/{suffix}", lambda _s: None)
                time.sleep(rng.uniform(0.05, 0.2))
            sessions["closed"] += 1

    with daemon.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
        stamps: list[float] = []  # the daemon's tick time of every state received
        g.on_state(lambda s: stamps.append(s.t))
        before = g.stats(timeout=3.0)
        # eight sessions in a loop (about 60 a second): the churn's heavy rates (50 sessions, 150
        # a second) are benchmarks/churn.py's; here the other test workers share the two cores
        churners = [threading.Thread(target=churn, args=(k,)) for k in range(8)]
        for t in churners:
            t.start()
        start = time.monotonic()
        handle = g.grasp(type="fingertip")
        assert handle.wait(timeout=20.0) == "holding"
        time.sleep(max(0.0, 2.0 - (time.monotonic() - start)))
        stop.set()
        for t in churners:
            t.join()
        end = time.monotonic()
        # a state the daemon published after the churn (t: its monotonic clock, this host's)
        held = g.wait_state(lambda s: s.t >= end, timeout=5.0)
        assert held.phase == "hold" and held.grasped, held.phase  # nothing dropped it
        after = g.stats(timeout=3.0)
        while after["ticks"] <= before["ticks"]:
            time.sleep(0.1)
            after = g.stats()
        g.release().wait(timeout=15.0)
    # gaps in the stream as published (a host that delays this test process's own threads
    # delays arrivals, which is not the daemon's doing)
    window = sorted(t for t in stamps if start <= t <= end)
    gaps = [b - a for a, b in zip(window, window[1:], strict=False)]
    assert sessions["closed"] >= 40
    assert max(gaps) < 0.25, max(gaps)
    ticks = after["ticks"] - before["ticks"]
    assert after["missed"] - before["missed"] < 0.1 * ticks
    print(f"{sessions['closed']} sessions; max state gap {max(gaps) * 1e3:.0f} ms")
