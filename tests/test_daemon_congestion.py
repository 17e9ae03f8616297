"""No client stalls the others, and requests are bounded: a real seagripd, real sessions.

* A subscriber whose callback blocks (its session stops reading), with its link to the daemon
  full, does not delay the state other clients receive, nor the replies to their commands. The
  other clients run in a process of their own at the daemon's priority, which records when the
  host did not run it: that time is not counted against the daemon.
* 20 MB requests are refused (``too_large``) quickly with a short reply, before being decoded,
  while the loop keeps its rate.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
from itertools import pairwise
from pathlib import Path

import msgpack
import zenoh
from helpers import DEFAULT_RATE_HZ as RATE
from helpers import UNIT_NICE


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


# The clients a blocked subscriber must not delay, in a process of their own at the daemon's
# priority (a slow client is another program): a state watcher and an operator commanding every
# 20 ms, for argv[3] seconds. A thread waking every millisecond records when this process could
# not run (the host's stalls, which no daemon can prevent). Prints one JSON map: "states"
# [(arrival, publish time, tick time, seq)], "replies" [(sent, answered)], "stalls"
# [(from, to)], "window" (from, to), all CLOCK_MONOTONIC [s], the daemon's clock too.
OTHER_CLIENTS = """
import json, struct, sys, threading, time
import zenoh
from seagrip.clients import Gripper
from seagrip.clients.protocol import Key, decode, key
from seagrip.clients.transport import zenoh_config

endpoint, gid, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
states, replies, stalls = [], [], []
done = threading.Event()

def beat():
    last = time.monotonic()
    while not done.is_set():
        time.sleep(0.001)
        now = time.monotonic()
        if now - last > 0.005:
            stalls.append((last + 0.001, now))
        last = now

def arrived(sample):
    now = time.monotonic()
    state = decode(sample.payload.to_bytes())
    published = struct.unpack("<d", sample.attachment.to_bytes())[0]
    states.append((now, published, state["t"], state["seq"]))

beater = threading.Thread(target=beat, daemon=True)
beater.start()
with zenoh.open(zenoh_config(connect=endpoint)) as session:
    session.declare_subscriber(key(gid, Key.STATE), arrived)
    with Gripper(gid, connect=endpoint, timeout=2.0) as operator:
        operator.state(timeout=5.0)
        print("ready", flush=True)
        sys.stdin.readline()  # the slow client's link is full now
        start = time.monotonic()
        while time.monotonic() - start < seconds:
            sent = time.monotonic()
            assert operator.set_sea(["torque"] * 4, [0.02] * 4, lease=0.05)["ok"] is True
            replies.append((sent, time.monotonic()))
            time.sleep(0.02)
        end = time.monotonic()
done.set()
beater.join()
window = [s for s in states if start <= s[0] <= end]
print(json.dumps({"states": window, "replies": replies, "stalls": stalls, "window": (start, end)}))
"""


def _stalled(stalls: list[list[float]], a: float, b: float) -> float:
    """How much of ``(a, b)`` [s] falls in ``stalls`` (intervals the host did not run the other
    clients' process)."""
    return sum(max(0.0, min(b, e) - max(a, s)) for s, e in stalls)


def _most_unsent(port: int) -> int:
    """The most bytes one TCP socket on local ``port`` holds that its peer has not taken
    (``/proc/net/tcp``'s tx_queue)."""
    most = 0
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as rows:
            next(rows)
            for row in rows:
                fields = row.split()
                if int(fields[1].rsplit(":", 1)[1], 16) == port:
                    most = max(most, int(fields[4].split(":")[0], 16))
    return most


def _congest(session: zenoh.Session, daemon, timeout: float = 10.0) -> int:
    """Fill the daemon's link to ``session`` (which no longer reads) with ``info`` replies,
    until the daemon's socket to it is full (the kernel's send buffer, up to ``tcp_wmem``'s
    maximum, would absorb some 15 s of state first); then as many again as one socket buffer
    of zenoh's own queue. Returns the bytes the socket holds."""
    full = 0.95 * int(Path("/proc/sys/net/ipv4/tcp_wmem").read_text().split()[2])
    key = f"seagrip/{daemon.gripper_id}/info"
    deadline = time.monotonic() + timeout
    while (unsent := _most_unsent(daemon.port)) < full:
        assert time.monotonic() < deadline, f"the slow client's link holds only {unsent} bytes"
        for _ in range(100):
            session.get(key, lambda _reply: None)
    for _ in range(100):  # zenoh's queue for that link, behind the full socket
        session.get(key, lambda _reply: None)
    return unsent


def test_a_blocked_subscriber_does_not_delay_other_clients(daemon):
    """While a session in this process has stopped reading, the other clients (a process at the
    daemon's priority) get the state of >= 80 % of the loop's ticks, with no gap of 100 ms and no
    reply slower than 200 ms, counting neither of them the time the host did not run that
    process (the daemon cannot cause it); and the loop ran >= 80 % of its ticks meanwhile."""
    gid = daemon.gripper_id
    release = threading.Event()
    blocked = threading.Event()

    def stuck(_sample: zenoh.Sample) -> None:  # the slow client's zenoh thread stops reading
        blocked.set()
        release.wait(60.0)

    with daemon.session() as slow:
        for suffix in ("state", "event", "stats"):
            slow.declare_subscriber(f"seagrip/{gid}/{suffix}", stuck)
        try:
            assert blocked.wait(2.0)
            others = subprocess.Popen(
                ["nice", "-n", str(UNIT_NICE), sys.executable, "-c", OTHER_CLIENTS]
                + [daemon.endpoint, gid, "3.0"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            try:  # connected and receiving before the slow client's link is full
                assert others.stdout.readline().strip() == "ready", others.communicate()[1]
                unsent = _congest(slow, daemon)
                out, err = others.communicate("go\n", timeout=30.0)
                still = _most_unsent(daemon.port)
            finally:
                others.kill()
                others.wait()
        finally:
            release.set()
    assert others.returncode == 0, err[-2000:]
    assert still > 0.9 * unsent, (still, unsent)  # the slow client's link stayed full
    measured = json.loads(out)
    states, stalls = measured["states"], measured["stalls"]
    start, end = measured["window"]
    assert len(states) > 1, f"{len(states)} states reached the other clients in 3 s"
    ran = states[-1][3] - states[0][3] + 1  # ticks of the loop between the first and the last
    host = _stalled(stalls, start, end)
    assert ran > 0.8 * RATE * (end - start - host), (ran, host)
    assert len(states) > 0.8 * ran, (len(states), ran)
    delays = [(b[0] - a[0]) - _stalled(stalls, a[0], b[0]) for a, b in pairwise(states)]
    worst = max(range(len(delays)), key=delays.__getitem__)
    (arrived, published, tick, seq), after = states[worst], states[worst + 1]
    where = (
        f"after seq {seq}: ticks {seq} and {after[3]} {(after[2] - tick) * 1e3:.1f} ms apart, "
        f"published {(after[1] - published) * 1e3:.1f} ms apart, arrived "
        f"{(after[0] - arrived) * 1e3:.1f} ms apart, of which the host stalled this process "
        f"{_stalled(stalls, arrived, after[0]) * 1e3:.1f} ms"
    )
    replies = [(b - a) - _stalled(stalls, a, b) for a, b in measured["replies"]]
    print(
        f"states {len(states)} of {ran} ticks, largest delay {delays[worst] * 1e3:.1f} ms "
        f"({where}); host stalls {host * 1e3:.0f} ms; {len(replies)} replies, largest "
        f"{max(replies) * 1e3:.1f} ms; {unsent} bytes unsent to the slow client"
    )
    assert delays[worst] < 0.1, where
    assert max(replies) < 0.2, max(replies)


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
