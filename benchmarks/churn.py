"""Subscriber churn: ``--subscribers`` zenoh sessions connect to ``seagripd`` (sim driver),
subscribe to its state, events and stats, and disconnect again, in a loop, while a client grasps
and releases the big cylinder (put back by a ``reset`` after each release); every grasp must
hold and the loop must stay on time.

The churning sessions live in one other process (a thread each: open a client session,
subscribe, receive for 50-300 ms, close, again). This process runs the grasps (``grasp`` ->
``holding`` -> one second held -> ``release`` -> open) and watches the state stream of a steady
session (largest gap between two states). The daemon's own loop statistics of the run come from
its stats window (``loopstats.MeasuredDaemon``).

    .venv/bin/python benchmarks/churn.py [--subscribers 50] [--seconds 20] [--json]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import subprocess
import sys
import threading
import time
from typing import Any

from loopstats import (
    DeployedPriority,
    MeasuredDaemon,
    add_deployed_options,
    deployed,
    max_gap,
    report,
    timed,
)

from seagrip.clients import SeagripError
from seagrip.controllers.statistics import format_summary, summarize


def churn(endpoint: str, gid: str, subscribers: int, seconds: float) -> dict[str, Any]:
    """``subscribers`` threads, each connecting, subscribing and disconnecting in a loop."""
    import zenoh

    from seagrip.clients.client import client_config

    lock = threading.Lock()
    totals = collections.Counter()
    open_times: list[float] = []
    end = time.monotonic() + seconds

    def one(k: int) -> None:
        rng = random.Random(k)
        while time.monotonic() < end:
            received = collections.Counter()
            start = time.perf_counter()
            try:
                session = zenoh.open(client_config(endpoint))
            except zenoh.ZError:
                with lock:
                    totals["open_failed"] += 1
                continue
            opened = time.perf_counter() - start
            try:
                for suffix in ("state", "event", "stats"):
                    session.declare_subscriber(
                        f"seagrip/{gid}/{suffix}",
                        lambda _s, n=received: n.update(("sample",)),
                    )
                time.sleep(rng.uniform(0.05, 0.3))
            finally:
                session.close()
            with lock:
                totals["sessions"] += 1
                totals["samples"] += received["sample"]
                totals["silent_sessions"] += received["sample"] == 0
                open_times.append(opened)

    threads = [threading.Thread(target=one, args=(k,)) for k in range(subscribers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return {**totals, "open_times": open_times}


def grasps(run: MeasuredDaemon, seconds: float) -> dict[str, Any]:
    """Grasp, hold one second, release, again, for ``seconds`` [s]; outcomes and reply times."""
    outcomes: collections.Counter = collections.Counter()
    replies: list[float] = []
    end = time.monotonic() + seconds
    with run.daemon.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
        while time.monotonic() < end - 4.0:  # room for one more grasp and its release
            try:
                handle = timed(replies, g.grasp, type="fingertip", controller="mimo")
                outcome = handle.wait(timeout=15.0).outcome
                outcomes[outcome] += 1
                if outcome == "holding":
                    time.sleep(1.0)
                    if g.state().phase != "hold":
                        outcomes["dropped while held"] += 1
                if g.state().phase in ("approach", "squeeze", "hold", "transition"):
                    timed(replies, g.release).wait(timeout=15.0)
                g.wait_state(lambda s: s.phase == "idle", timeout=15.0)
                g.reset(object="big_cylinder").wait(timeout=15.0)  # the object back in place
            except SeagripError as exc:  # counted and shown: the run goes on
                outcomes[f"{type(exc).__name__}: {exc}"] += 1
    return {"outcomes": dict(outcomes), "replies": replies}


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        endpoint, gid, n, seconds = sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
        print(json.dumps(churn(endpoint, gid, n, seconds)), flush=True)
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--subscribers", type=int, default=50, help="churning sessions")
    parser.add_argument("--seconds", type=float, default=20.0, help="6-60 s")
    add_deployed_options(parser)
    args = parser.parse_args()
    if not 6.0 <= args.seconds <= 60.0:
        parser.error("--seconds: must be within [6, 60]")
    print(f"load average before: {os.getloadavg()}")
    priority = DeployedPriority(not args.same_priority)
    with deployed(MeasuredDaemon(args.rate, args.seconds + 1.0), priority) as run:
        arrivals: list[float] = []
        run.session.declare_subscriber(
            f"seagrip/{run.daemon.gripper_id}/state", lambda _s: arrivals.append(time.monotonic())
        )
        worker = subprocess.Popen(
            [sys.executable, __file__, "--worker", run.daemon.endpoint, run.daemon.gripper_id,
             str(args.subscribers), str(args.seconds)],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        start = time.monotonic()
        held = grasps(run, args.seconds)
        churned = json.loads(worker.communicate(timeout=args.seconds + 60)[0])
        end = time.monotonic()
        window = run.window()
    row = {
        "run": f"{args.subscribers} subs",
        **window,
        "grasps": held["outcomes"],
        "reply_ms": summarize(held["replies"] or [0.0], scale=1e3),
        "sessions": churned.get("sessions", 0),
        "silent_sessions": churned.get("silent_sessions", 0),
        "open_failed": churned.get("open_failed", 0),
        "session_open_ms": summarize(churned["open_times"] or [0.0], scale=1e3),
        "max_state_gap_ms": 1e3 * max_gap(arrivals, start, end),
    }

    def notes(r: dict) -> str:
        return (
            f"  {priority.describe()}\n"
            f"  grasps: {r['grasps']}; command replies {format_summary(r['reply_ms'], 'ms')}\n"
            f"  {r['sessions']} subscriber sessions opened and closed in {end - start:.1f} s "
            f"({r['sessions'] / (end - start):.0f}/s), {r['silent_sessions']} received nothing, "
            f"{r['open_failed']} failed to open; open {format_summary(r['session_open_ms'], 'ms')}"
            f"\n  largest state gap of a steady subscriber: {r['max_state_gap_ms']:.1f} ms"
        )

    return report([row], args.json, "run", 10, notes)


if __name__ == "__main__":
    raise SystemExit(main())
