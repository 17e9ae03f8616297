"""No client stalls the others, and requests are bounded: a real seagripd, real sessions.

* A client whose subscriber callback blocks (its session stops reading) and that keeps sending
  commands, with its link to the daemon full and the replies to those commands finding no
  room, does not delay the state other clients receive, nor the replies to their commands,
  while those replies pile up, when the daemon closes its link, and after; reading again, it
  gets the state again. The other clients run in a process
  of their own at the daemon's priority, which records when the host did not run it: that time
  is not counted against the daemon.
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

# The bounds on what a blocked client may cost the others. This 2-core host itself sometimes
# stalls a process, or one thread of it, for 100-190 ms while the others run (measured with a
# 1 ms heartbeat at nice -10): below that a bound tests the host. The faults guarded against
# stall for seconds (zenoh's 5 s wait_before_close: replies 2.0 s late, state for 5 s).
MAX_GAP_S = 0.25  # [s] between two states the other clients receive
MAX_REPLY_S = 0.5  # [s] for the reply to one of their commands
RESUME_S = 15.0  # [s] for the slow client, reading again, to get the state again (its backlog
# read, the closed link seen, reconnected by connect/retry: 0.3-3 s measured)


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


# The clients a blocked client must not delay, in a process of their own at the daemon's
# priority (a slow client is another program): a state watcher and an operator commanding every
# 20 ms, from "go" on stdin (the slow client's link is full) until "stop". A thread waking every
# millisecond records when this process could not run (the host's stalls, which no daemon can
# prevent). Prints one JSON map: "states" [(arrival, publish time, tick time, seq)], "replies"
# [(sent, answered, ok)], "stalls" [(from, to)], "window" (from, to), all CLOCK_MONOTONIC [s],
# the daemon's and the test's too.
OTHER_CLIENTS = """
import json, struct, sys, threading, time
import zenoh
from seagrip.clients import Gripper
from seagrip.clients.protocol import Key, decode, key
from seagrip.clients.transport import zenoh_config

endpoint, gid, longest = sys.argv[1], sys.argv[2], float(sys.argv[3])
states, replies, stalls = [], [], []
done, stop = threading.Event(), threading.Event()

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

def stopped():
    sys.stdin.readline()
    stop.set()

beater = threading.Thread(target=beat, daemon=True)
beater.start()
with zenoh.open(zenoh_config(connect=endpoint)) as session:
    session.declare_subscriber(key(gid, Key.STATE), arrived)
    with Gripper(gid, connect=endpoint, timeout=2.0) as operator:
        operator.state(timeout=5.0)
        print("ready", flush=True)
        sys.stdin.readline()  # the slow client's link is full
        threading.Thread(target=stopped, daemon=True).start()
        start = time.monotonic()
        while not stop.is_set() and time.monotonic() - start < longest:
            sent = time.monotonic()
            try:
                ok = operator.set_sea(["torque"] * 4, [0.02] * 4, lease=0.05)["ok"]
            except Exception as exc:  # a timeout: the reply took at least that long
                ok = repr(exc)
            replies.append((sent, time.monotonic(), ok))
            time.sleep(0.02)
        end = time.monotonic()
done.set()
beater.join()
window = [s for s in states if start <= s[0] <= end]
print(json.dumps({"states": window, "replies": replies, "stalls": stalls, "window": (start, end)}))
"""
SEA = msgpack.packb({"v": 1, "modes": ["torque"] * 4, "setpoints": [0.02] * 4, "lease": 0.05})


def _stalled(stalls: list[list[float]], a: float, b: float) -> float:
    """How much of ``(a, b)`` [s] falls in ``stalls`` (intervals the host did not run the other
    clients' process)."""
    return sum(max(0.0, min(b, e) - max(a, s)) for s, e in stalls)


def _late(a: list[float], b: list[float]) -> float:
    """How far the daemon's loop itself fell behind between states ``a`` and ``b`` [s]: their
    ticks' times apart beyond their ``seq`` apart at the loop's rate (a publisher that stalls
    skips ticks on time, a late loop ticks late)."""
    return max(0.0, (b[2] - a[2]) - (b[3] - a[3]) / RATE)


def _daemon_sockets(port: int) -> dict[tuple[str, str], tuple[int, int]]:
    """The TCP sockets on local ``port``: (local, remote address) -> (state, bytes its peer has
    not taken), from ``/proc/net/tcp`` (state 1: established; tx_queue)."""
    sockets = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as rows:
            next(rows)
            for row in rows:
                fields = row.split()
                if int(fields[1].rsplit(":", 1)[1], 16) == port:
                    unsent = int(fields[4].split(":")[0], 16)
                    sockets[fields[1], fields[2]] = (int(fields[3], 16), unsent)
    return sockets


def _congest(session: zenoh.Session, daemon, timeout: float = 10.0) -> tuple[tuple, int]:
    """Fill the daemon's link to ``session`` (which no longer reads) with ``info`` replies,
    until the daemon's socket to it is full (the kernel's send buffer, up to ``tcp_wmem``'s
    maximum, would absorb some 15 s of state first); then half a batch of zenoh's queue for it,
    which the commands of the slow client fill. Returns that socket and the bytes it held."""
    full = 0.95 * int(Path("/proc/sys/net/ipv4/tcp_wmem").read_text().split()[2])
    key = f"seagrip/{daemon.gripper_id}/info"

    def info(n: int) -> None:
        for _ in range(n):
            session.get(key, lambda _reply: None)

    deadline = time.monotonic() + timeout
    while True:
        sock, (_, unsent) = max(_daemon_sockets(daemon.port).items(), key=lambda s: s[1][1])
        if unsent >= full:
            info(15)  # into zenoh's queue for that link, behind the full socket
            return sock, unsent
        assert time.monotonic() < deadline, f"the slow client's link holds only {unsent} bytes"
        info(100)


def test_a_blocked_client_does_not_delay_other_clients(daemon):
    """A session in this process stops reading; once its link to the daemon is full it sends 20
    commands every 5 ms for 1.5 s, whose replies find no room. From then until 1 s after, the
    other clients (a process at the daemon's priority) get the state of >= 80 % of the loop's
    ticks, with no gap of :data:`MAX_GAP_S`, and every reply to their commands within
    :data:`MAX_REPLY_S`, counting
    neither the time the host did not run that process (the daemon cannot cause it) nor the
    time the daemon's loop ticked late (its tick times say so); the loop ran >= 80 % of its
    ticks. The daemon closed the slow client's link, or it stayed
    full; once it reads again, it gets the state again (:data:`RESUME_S`)."""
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
                + [daemon.endpoint, gid, "20.0"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            try:  # connected and receiving before the slow client's link fills
                assert others.stdout.readline().strip() == "ready", others.communicate()[1]
                sock, unsent = _congest(slow, daemon)
                others.stdin.write("go\n")
                others.stdin.flush()
                filled = time.monotonic()
                commands = 0
                while time.monotonic() - filled < 1.5:  # replies to these have no room
                    for _ in range(20):
                        slow.get(f"seagrip/{gid}/cmd/sea", lambda _reply: None, payload=SEA)
                    commands += 20
                    time.sleep(0.005)
                time.sleep(1.0)
                after = _daemon_sockets(daemon.port).get(sock)
                out, err = others.communicate("stop\n", timeout=30.0)
            finally:
                others.kill()
                others.wait()
        finally:
            release.set()
        fresh: queue.SimpleQueue = queue.SimpleQueue()
        slow.declare_subscriber(f"seagrip/{gid}/state", fresh.put)
        reading = time.monotonic()
        try:  # reading again, the slow client gets the state again (reconnected if closed)
            fresh.get(timeout=RESUME_S)
            resumed = time.monotonic() - reading
        except queue.Empty:
            resumed = None
    assert others.returncode == 0, err[-2000:]
    closed = after is None or after[0] != 1
    assert closed or after[1] > 0.9 * unsent, (after, unsent)  # closed, or it stayed full
    assert resumed is not None, f"the slow client got no state within {RESUME_S} s of reading"
    measured = json.loads(out)
    states, stalls = measured["states"], measured["stalls"]
    start, end = measured["window"]
    assert len(states) > 1, f"{len(states)} states reached the other clients"
    ran = states[-1][3] - states[0][3] + 1  # ticks of the loop between the first and the last
    host = _stalled(stalls, start, end)
    assert ran > 0.8 * RATE * (end - start - host), (ran, host)
    assert len(states) > 0.8 * ran, (len(states), ran)
    delays = [
        (b[0] - a[0]) - _stalled(stalls, a[0], b[0]) - _late(a, b) for a, b in pairwise(states)
    ]
    worst = max(range(len(delays)), key=delays.__getitem__)
    loop_late = max(map(_late, states, states[1:]))
    (arrived, published, tick, seq), later = states[worst], states[worst + 1]
    where = (
        f"after seq {seq} ({arrived - filled:+.3f} s from the full link): ticks {seq} and "
        f"{later[3]} {(later[2] - tick) * 1e3:.1f} ms apart, published "
        f"{(later[1] - published) * 1e3:.1f} ms apart, arrived "
        f"{(later[0] - arrived) * 1e3:.1f} ms apart, of which the host stalled this process "
        f"{_stalled(stalls, arrived, later[0]) * 1e3:.1f} ms, the loop ticked late "
        f"{_late(states[worst], later) * 1e3:.1f} ms (at most {loop_late * 1e3:.1f} ms)"
    )
    replies = [(b - a) - _stalled(stalls, a, b) for a, b, _ in measured["replies"]]
    slowest = max(range(len(replies)), key=replies.__getitem__)
    print(
        f"{end - start:.1f} s from the full link on, "
        f"{'closed' if closed else 'still full'} 2.5 s later ({commands} commands), state again "
        f"{resumed:.2f} s after reading again; "
        f"states {len(states)} of {ran} ticks, largest delay {delays[worst] * 1e3:.1f} ms "
        f"({where}); host stalls {host * 1e3:.0f} ms; {len(replies)} replies, largest "
        f"{replies[slowest] * 1e3:.1f} ms ({measured['replies'][slowest][0] - filled:+.3f} s); "
        f"{unsent} bytes unsent to the slow client"
    )
    assert delays[worst] < MAX_GAP_S, where
    assert max(replies) < MAX_REPLY_S, max(replies)
    refused = [(sent - filled, ok) for sent, _, ok in measured["replies"] if ok is not True]
    assert not refused, refused[:5]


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
    assert after["missed"] - before["missed"] < 0.1 * ticks  # the rate's own tolerance
