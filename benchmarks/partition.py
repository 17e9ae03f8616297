"""A partitioned subscriber costs the others nothing: ``seagripd`` (sim driver) serves loopback
clients and ``--remote`` subscribers in a network namespace; one second in, the namespace's veth
link is taken down (the remote sessions go silent, no FIN, no RST), and a loopback client runs
grasps and releases for ``--seconds`` (15 by default). Prints the loopback client's largest state
gap and slowest command reply; the goal is no gap of 250 ms and no reply of 500 ms or more.

Needs root (``ip netns``, a veth pair). The remote subscribers report what they received before
the link went down, so the figure is known to include a live remote peer. The daemon's loop
statistics of the run come from its stats window (``loopstats.MeasuredDaemon``).

    sudo .venv/bin/python benchmarks/partition.py [--seconds 15] [--remote 3] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

from loopstats import (
    DeployedPriority,
    MeasuredDaemon,
    add_deployed_options,
    deployed,
    max_gap,
    timed,
)

from seagrip.clients import Gripper
from seagrip.clients.launch import free_port
from seagrip.controllers.statistics import format_summary, summarize

CUT_AFTER = 1.0  # [s] of grasping before the link goes down

REMOTE = """
import sys, threading, time, zenoh
from seagrip.clients.transport import zenoh_config
counts = {"state": 0, "event": 0, "stats": 0}
with zenoh.open(zenoh_config(connect=sys.argv[1])) as s:
    for k in counts:
        s.declare_subscriber(f"seagrip/{sys.argv[2]}/" + k,
                             lambda _s, k=k: counts.__setitem__(k, counts[k] + 1))
    print("ready", flush=True)
    sys.stdin.readline()  # the link is about to go down
    print(counts["state"], counts["event"], counts["stats"], flush=True)
    time.sleep(float(sys.argv[3]))
"""


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


@contextlib.contextmanager
def namespace_link(prefix: str, block: int) -> Iterator[tuple[str, str, str]]:
    """A network namespace joined to this one by a veth pair, named ``prefix`` and this
    process's id, on a /24 of 10.``block``.0.0/16: (namespace, host interface, host address)."""
    tag = str(os.getpid() % 100000)
    ns, host_if, ns_if = f"{prefix}{tag}", f"{prefix}h{tag}", f"{prefix}n{tag}"
    subnet = 16 + os.getpid() % 200
    host_ip, ns_ip = f"10.{block}.{subnet}.1", f"10.{block}.{subnet}.2"
    ip("netns", "add", ns)
    try:
        ip("link", "add", host_if, "type", "veth", "peer", "name", ns_if)
        ip("link", "set", ns_if, "netns", ns)
        ip("addr", "add", f"{host_ip}/24", "dev", host_if)
        ip("link", "set", host_if, "up")
        ip("-n", ns, "addr", "add", f"{ns_ip}/24", "dev", ns_if)
        ip("-n", ns, "link", "set", ns_if, "up")
        ip("-n", ns, "link", "set", "lo", "up")
        yield ns, host_if, host_ip
    finally:
        with contextlib.suppress(subprocess.CalledProcessError):
            ip("link", "del", host_if)
        with contextlib.suppress(subprocess.CalledProcessError):
            ip("netns", "del", ns)


def python_in(ns: str, code: str, *args: str, stdin=None) -> subprocess.Popen:
    """``python -c code args`` in the network namespace ``ns``, its stdout a text pipe."""
    command = ["ip", "netns", "exec", ns, sys.executable, "-c", code, *args]
    return subprocess.Popen(command, stdin=stdin, stdout=subprocess.PIPE, text=True)


def grasps_and_releases(
    g: Gripper,
    seconds: float,
    replies: list[float],
    outcomes: list[str],
    reset_object: str | None = None,
) -> None:
    """Grasp, release, again for ``seconds`` [s], an ``info`` query every 20 ms in between;
    every reply time [s] into ``replies``, every grasp's outcome into ``outcomes``. With
    ``reset_object``, a ``reset`` puts that object back in place after each release."""
    end = time.monotonic() + seconds

    def meanwhile(done) -> None:
        while not done() and time.monotonic() < end:
            timed(replies, g.info)
            time.sleep(0.02)

    while time.monotonic() < end:
        handle = timed(replies, g.grasp, type="fingertip")
        meanwhile(lambda h=handle: h.done)
        outcomes.append(handle.outcome or "unfinished at the end")
        if g.state().phase in ("approach", "squeeze", "hold", "transition"):
            timed(replies, g.release)
        meanwhile(lambda: g.state().phase == "idle")
        if reset_object and g.state().phase == "idle" and time.monotonic() < end:
            reset = timed(replies, g.reset, object=reset_object)
            meanwhile(lambda r=reset: r.done)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=15.0, help="of grasps, 3-50 s")
    parser.add_argument("--remote", type=int, default=3, help="subscribers in the namespace")
    add_deployed_options(parser)
    args = parser.parse_args()
    if not 3.0 <= args.seconds <= 50.0:
        parser.error("--seconds: must be within [3, 50]")
    if os.geteuid() != 0:
        parser.error("needs root (ip netns, veth)")
    print(f"load average before: {os.getloadavg()}")
    priority = DeployedPriority(not args.same_priority)
    with namespace_link("sgp", 214) as (ns, host_if, host_ip):
        remote_ep = f"tcp/{host_ip}:{free_port()}"
        measured = MeasuredDaemon(args.rate, args.seconds + 2.0, "--listen", remote_ep)
        with deployed(measured, priority) as run:
            remote = (remote_ep, run.daemon.gripper_id, str(args.seconds + 10))
            remotes = [
                python_in(ns, REMOTE, *remote, stdin=subprocess.PIPE) for _ in range(args.remote)
            ]
            try:
                for r in remotes:
                    assert r.stdout.readline().strip() == "ready", "remote subscriber failed"
                arrivals: list[float] = []
                replies: list[float] = []
                outcomes: list[str] = []
                with run.daemon.gripper(timeout=3.0) as g:
                    g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
                    g.on_state(lambda _s: arrivals.append(time.monotonic()))
                    time.sleep(0.5)
                    work = threading.Thread(
                        target=grasps_and_releases,
                        args=(g, args.seconds, replies, outcomes, "big_cylinder"),
                    )
                    start = time.monotonic()
                    work.start()
                    time.sleep(CUT_AFTER)
                    received = []
                    for r in remotes:
                        r.stdin.write("\n")
                        r.stdin.flush()
                        received.append([int(x) for x in r.stdout.readline().split()])
                    ip("link", "set", host_if, "down")
                    cut = time.monotonic()
                    work.join()
                    end = time.monotonic()
                window = run.window()
            finally:
                for r in remotes:
                    r.kill()
                    r.wait()
    result = {
        "seconds": end - start,
        "remote_subscribers": args.remote,
        "remote_received_before_cut": received,
        "states_after_cut": sum(cut <= t <= end for t in arrivals),
        "max_state_gap_ms": 1e3 * max_gap(arrivals, cut, end),
        "reply_ms": summarize(replies, scale=1e3),
        "replies": len(replies),
        "grasp_outcomes": outcomes,
        "loop": window,
        "priority": priority.describe(),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"{args.remote} remote subscriber(s) received (state, event, stats) "
        f"{received} before the link went down {CUT_AFTER:g} s into {result['seconds']:.1f} s "
        f"of grasps and releases ({len(outcomes)} grasps: {', '.join(sorted(set(outcomes)))})"
    )
    print(
        f"loopback client after the cut: {result['states_after_cut']} states, largest gap "
        f"{result['max_state_gap_ms']:.1f} ms (goal < 250 ms); {len(replies)} replies, "
        f"{format_summary(result['reply_ms'], 'ms', precision=2)} (goal < 500 ms)"
    )
    w = window
    print(
        f"daemon loop over the run: {w['ticks']} ticks, {w['missed']} missed "
        f"({100 * w['miss_rate']:.2f} %), lateness p99 {w['lateness_us']['p99']:.0f} us, max "
        f"{w['lateness_us']['max']:.0f} us"
    )
    print(f"{result['priority']}; load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
