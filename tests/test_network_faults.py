"""Network faults, with a real seagripd, real zenoh sessions and real sockets.

* A router restart: the daemon (a peer connected to the router) and a client of the router
  reconnect by themselves (``seagrip.clients.transport.LINK_SETTINGS``); during the outage the
  client API raises at once instead of hanging, and a loopback client of the daemon keeps its
  state stream.
* A link that silently stops forwarding (a TCP relay that stops reading, as in zenoh's own
  reconnect tests): the partitioned client's requests time out, its state is reported stale,
  then gone once the zenoh lease runs out; the SEA lease it was streaming expires in the daemon,
  which a loopback client sees (``lease_expired``) without a state gap; when the link forwards
  again the same client reconnects and commands.
* A subscriber in a network namespace whose veth link is taken down costs the loopback clients
  no state gap of :data:`MAX_GAP_S` and no reply of :data:`MAX_REPLY_S` (short run here;
  ``benchmarks/partition.py`` is the 15 s figure, with its goal of 250 and 500 ms).
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import socket
import subprocess
import sys
import threading
import time

import pytest
from helpers import benchmark, deployed_daemon, wait_until

from seagrip.clients import Gripper, NotConnected, RequestTimeout
from seagrip.clients.launch import free_port
from seagrip.clients.transport import LEASE_MS

# What a lost peer, router or link may cost the clients that still reach the daemon. The faults
# guarded against stall them for seconds (a lost link's close blocking zenoh's receive threads
# for 10 s; a lease of 10 s); this 2-core host itself sometimes stalls a process for 100-330 ms
# when it is busy, so the bounds stay above that.
MAX_GAP_S = 0.5  # [s] between two states
MAX_REPLY_S = 1.0  # [s] for a reply to a command

ROUTER = """
import signal, sys, threading, zenoh
from seagrip.clients.transport import zenoh_config
session = zenoh.open(zenoh_config(mode="router", listen=sys.argv[1]))
print("ready", flush=True)
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
stop.wait()
session.close()
"""


class Router:
    """A zenoh router (eclipse-zenoh in a subprocess) listening on ``endpoint``."""

    def __init__(self, endpoint: str):
        self.endpoint = endpoint
        self.proc: subprocess.Popen | None = None

    def start(self) -> Router:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", ROUTER, self.endpoint], stdout=subprocess.PIPE, text=True
        )
        assert self.proc.stdout.readline().strip() == "ready"
        return self

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


class Relay:
    """A TCP relay from a free loopback port to ``target_port``. ``pause()`` makes it stop
    forwarding without closing anything (bytes wait in the socket buffers, as on a link that
    went silent); ``resume()`` forwards again."""

    def __init__(self, target_port: int):
        self.target = ("127.0.0.1", target_port)
        self._server = socket.create_server(("127.0.0.1", 0))
        self.port = self._server.getsockname()[1]
        self._forwarding = threading.Event()
        self._forwarding.set()
        self._closed = False
        self._sockets: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def pause(self) -> None:
        self._forwarding.clear()

    def resume(self) -> None:
        self._forwarding.set()

    def close(self) -> None:
        self._closed = True
        self._forwarding.set()
        for s in [self._server, *self._sockets]:
            with contextlib.suppress(OSError):
                s.close()

    def _accept(self) -> None:
        while not self._closed:
            try:
                downstream, _ = self._server.accept()
                upstream = socket.create_connection(self.target)
            except OSError:
                continue
            self._sockets += [downstream, upstream]
            for src, dst in ((downstream, upstream), (upstream, downstream)):
                threading.Thread(target=self._pump, args=(src, dst), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        while not self._closed:
            self._forwarding.wait()
            try:
                ready, _, _ = select.select([src], [], [], 0.05)
                if not ready:
                    continue
                if not self._forwarding.is_set():  # paused while waiting: leave it unread
                    continue
                data = src.recv(65536)
                if not data:
                    break
                dst.sendall(data)
            except (OSError, ValueError):
                break
        for s in (src, dst):
            with contextlib.suppress(OSError):
                s.close()


LOOPSTATS = benchmark("loopstats")  # the benchmarks' largest gap between arrivals


class Arrivals:
    """Arrival times of a gripper's states: the largest gap in a window."""

    def __init__(self, g: Gripper):
        self.times: list[float] = []
        g.on_state(lambda _s: self.times.append(time.monotonic()))

    def max_gap(self, start: float, end: float) -> float:
        assert sum(start <= t <= end for t in self.times) >= 2, "no state in the window"
        return LOOPSTATS.max_gap(self.times, start, end)


def test_daemon_and_clients_survive_a_router_restart():
    router = Router(f"tcp/127.0.0.1:{free_port()}").start()
    try:
        d = deployed_daemon("--connect", router.endpoint, gripper_id="routed")
        with (
            d,
            Gripper("routed", connect=router.endpoint, timeout=1.0) as remote,
            d.gripper(timeout=1.0) as local,
        ):
            remote.state(timeout=5.0)
            assert wait_until(lambda: remote.daemon_present is True, 5.0)
            arrivals = Arrivals(local)
            router.kill()
            down = time.monotonic()
            assert wait_until(lambda: remote.daemon_present is False, 3.0)
            start = time.monotonic()
            with pytest.raises(NotConnected):
                remote.state()
            with pytest.raises(NotConnected):
                remote.stop()
            assert time.monotonic() - start < 1.5  # said at once, no hang
            time.sleep(0.5)
            up = time.monotonic()
            router.start()
            assert wait_until(lambda: remote.daemon_present is True, 10.0), "no reconnect"
            reconnect = time.monotonic() - up
            assert remote.state(max_age=0.2, timeout=2.0).age_s <= 0.2
            assert remote.stop()["ok"] is True  # commands reach the daemon again
            assert remote.clear_fault()["ok"] is True
            assert arrivals.max_gap(down, time.monotonic()) < MAX_GAP_S
            print(f"reconnected {reconnect:.2f} s after the router was started again")
    finally:
        router.kill()


def test_a_link_that_stops_forwarding(daemon):
    d = daemon
    relay = Relay(d.port)
    try:
        with (
            Gripper(d.gripper_id, connect=f"tcp/127.0.0.1:{relay.port}", timeout=0.5) as far,
            d.gripper(timeout=1.0) as near,
        ):
            far.wait_state(lambda s: s.phase == "idle", timeout=10.0)
            assert wait_until(lambda: far.daemon_present is True, 3.0)
            arrivals = Arrivals(near)
            lease = 0.3
            for _ in range(5):  # stream SEA setpoints: the daemon holds them for the lease
                assert far.set_sea(["torque"] * 4, [0.02] * 4, lease=lease)["ok"] is True
                time.sleep(0.05)
            near.wait_state(lambda s: s.controller == "sea", timeout=1.0)
            events_before = len(near.events)
            relay.pause()
            cut = time.monotonic()

            start = time.monotonic()
            with pytest.raises(RequestTimeout, match="within 0.5 s"):
                far.set_sea(["torque"] * 4, [0.02] * 4, lease=lease)
            assert time.monotonic() - start < 1.5
            # the daemon lets the stream's lease expire; a loopback client sees it
            assert wait_until(
                lambda: any(e.kind == "lease_expired" for e in list(near.events)[events_before:]),
                lease + 1.0,
            )
            expired = near.wait_state(lambda s: s.lease is None, timeout=1.0)
            assert expired.controller != "sea"
            with pytest.raises(RequestTimeout, match="more than max_age"):
                far.state(max_age=0.2, timeout=0.2)
            # the zenoh lease: the far client's session gives the link up
            assert wait_until(lambda: far.daemon_present is False, LEASE_MS / 1e3 + 3.0)
            gone = time.monotonic() - cut
            with pytest.raises(NotConnected, match="liveliness token went away"):
                far.state()
            assert arrivals.max_gap(cut, time.monotonic()) < MAX_GAP_S

            relay.resume()
            resumed = time.monotonic()
            assert wait_until(lambda: far.daemon_present is True, 10.0), "no reconnect"
            back = time.monotonic() - resumed
            assert far.state(max_age=0.2, timeout=2.0).phase == "idle"
            assert far.release(timeout=2.0).already_open
            print(
                f"link given up {gone:.2f} s after it went silent, back {back:.2f} s after "
                "it forwarded again"
            )
    finally:
        relay.close()


# --- a namespace link taken down -----------------------------------------------------------------
# the namespace, its veth link and the grasp loop are benchmarks/partition.py's
PARTITION = benchmark("partition")
SUBSCRIBER = """
import sys, threading, time, zenoh
from seagrip.clients.transport import zenoh_config
received = threading.Event()
with zenoh.open(zenoh_config(connect=sys.argv[1])) as s:
    for k in ("state", "event", "stats"):
        s.declare_subscriber(f"seagrip/{sys.argv[2]}/" + k, lambda _s: received.set())
    print("ready" if received.wait(10) else "nothing received", flush=True)
    time.sleep(float(sys.argv[3]))
"""


def _netns_possible() -> str | None:
    if shutil.which("ip") is None:
        return "needs iproute2 (ip)"
    if os.geteuid() != 0:
        return "needs root for ip netns"
    return None


@pytest.mark.skipif(_netns_possible() is not None, reason=str(_netns_possible()))
def test_a_namespace_subscriber_whose_link_goes_down_costs_the_others_nothing():
    try:
        context = PARTITION.namespace_link("sgnf", 213)
        ns, host_if, host_ip = context.__enter__()
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"ip netns refused: {exc.stderr}")
    try:
        port = free_port()
        remote_ep = f"tcp/{host_ip}:{free_port()}"
        with deployed_daemon("--listen", remote_ep, gripper_id="netns", port=port) as d:
            # three: closing links to unreachable peers blocks a zenoh receive thread each
            subs = [PARTITION.python_in(ns, SUBSCRIBER, remote_ep, "netns", "30") for _ in range(3)]
            try:
                for sub in subs:  # each has received from the daemon
                    assert sub.stdout.readline().strip() == "ready"
                with d.gripper(timeout=2.0) as g:
                    g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
                    arrivals = Arrivals(g)
                    PARTITION.ip("link", "set", host_if, "down")
                    cut = time.monotonic()
                    replies: list[float] = []
                    # the zenoh lease ends at 3 s
                    PARTITION.grasps_and_releases(g, 4.0, replies, outcomes=[])
                    g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
                    end = time.monotonic()
                    gap = arrivals.max_gap(cut, end)
                    print(
                        f"max state gap {gap * 1e3:.0f} ms, max reply {max(replies) * 1e3:.0f} ms"
                    )
                    assert gap < MAX_GAP_S
                    assert max(replies) < MAX_REPLY_S
            finally:
                # the link back first: the daemon's lingering closes of the lost peers' links
                # (SO_LINGER 10 s) end as the peers go, rather than holding up its stop
                PARTITION.ip("link", "set", host_if, "up")
                for sub in subs:
                    sub.kill()
                    sub.wait()
    finally:
        context.__exit__(None, None, None)
