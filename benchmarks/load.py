"""Request floods: several client processes send requests to one ``seagripd`` (sim driver) as fast
as the daemon answers them, and the daemon keeps its loop on time.

Each flood client (its own process and zenoh session, on loopback) keeps ``--inflight`` queries
outstanding for ``--seconds``: a mix of ``sea`` requests (valid: validated on zenoh's thread,
queued, applied by the loop at a tick boundary), ``info`` queries (answered from a cached
payload) and malformed payloads (refused at validation). A request beyond the daemon's queue is
answered ``busy``. Meanwhile this process watches the state stream (largest gap between two
states) and probes with one ``info`` query every 50 ms. The daemon's own statistics of the run
(period, lateness, missed deadlines) come from its stats window (``loopstats.MeasuredDaemon``).

    .venv/bin/python benchmarks/load.py [--clients 3] [--seconds 10] [--inflight 64] [--json]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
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
)

from seagrip.controllers.statistics import format_summary, summarize

SEA = {"v": 1, "modes": ["motor_position"] * 4, "setpoints": [None] * 4, "lease": 0.2}
MIX = (("sea", 2), ("info", 1), ("malformed", 1))  # kind, weight


def flood(endpoint: str, gid: str, seconds: float, inflight: int, rate: float) -> dict[str, Any]:
    """One flood client, ``rate`` [1/s] requests per second at most (0: as fast as they are
    answered): returns its counts of reply codes and its reply times [s]."""
    import msgpack
    import zenoh

    from seagrip.clients.client import client_config

    requests = {
        "sea": (f"seagrip/{gid}/cmd/sea", msgpack.packb(SEA)),
        "info": (f"seagrip/{gid}/info", None),
        "malformed": (f"seagrip/{gid}/cmd/grasp", b"\xc1\x00garbage"),
    }
    order = [kind for kind, weight in MIX for _ in range(weight)]
    slots = threading.BoundedSemaphore(inflight)
    lock = threading.Lock()
    counts: collections.Counter = collections.Counter()
    times: list[float] = []
    sent = 0
    with zenoh.open(client_config(endpoint)) as session:

        def send(kind: str) -> None:
            key, payload = requests[kind]
            start = time.perf_counter()
            code = ["no_reply"]

            def on_reply(reply: zenoh.Reply) -> None:
                if reply.ok is None:
                    code[0] = "zenoh_error"
                    return
                message = msgpack.unpackb(reply.ok.payload.to_bytes())
                if kind == "info":
                    code[0] = "ok"
                else:
                    code[0] = "ok" if message.get("ok") else message["error"]["code"]

            def on_done() -> None:
                with lock:
                    counts[f"{kind}:{code[0]}"] += 1
                    times.append(time.perf_counter() - start)
                slots.release()

            session.get(
                key,
                payload=payload,
                timeout=3.0,
                handler=zenoh.handlers.Callback(on_reply, on_done),
            )

        start = time.monotonic()
        end = start + seconds
        while (now := time.monotonic()) < end:
            if rate > 0 and now < start + sent / rate:
                time.sleep(start + sent / rate - now)
            slots.acquire()
            send(order[sent % len(order)])
            sent += 1
        for _ in range(inflight):  # the last replies
            slots.acquire(timeout=5.0)
        elapsed = time.monotonic() - start
    return {"sent": sent, "seconds": elapsed, "counts": dict(counts), "times": times}


def worker_main(argv: list[str]) -> int:
    endpoint, gid = argv[0], argv[1]
    seconds, inflight, rate = float(argv[2]), int(argv[3]), float(argv[4])
    print(json.dumps(flood(endpoint, gid, seconds, inflight, rate)), flush=True)
    return 0


class Watch:
    """State arrival times and ``info`` probe reply times in this process."""

    def __init__(self, run: MeasuredDaemon):
        self.arrivals: list[float] = []
        self.probes: list[float] = []
        self.probe_failures = 0
        self._stop = threading.Event()
        gid = run.daemon.gripper_id
        run.session.declare_subscriber(
            f"seagrip/{gid}/state", lambda _s: self.arrivals.append(time.monotonic())
        )
        self._thread = threading.Thread(target=self._probe, args=(run, gid), daemon=True)
        self._thread.start()

    def _probe(self, run: MeasuredDaemon, gid: str) -> None:
        while not self._stop.is_set():
            start = time.perf_counter()
            replies = list(run.session.get(f"seagrip/{gid}/info", timeout=2.0))
            if replies and replies[0].ok is not None:
                self.probes.append(time.perf_counter() - start)
            else:
                self.probe_failures += 1
            self._stop.wait(0.05)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        return worker_main(sys.argv[2:])
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=3, help="flood client processes")
    parser.add_argument("--seconds", type=float, default=10.0, help="flood duration, 2-60 s")
    parser.add_argument("--inflight", type=int, default=64, help="queries outstanding per client")
    parser.add_argument(
        "--client-rate", type=float, default=0.0, help="requests/s per client (0: unpaced)"
    )
    add_deployed_options(parser)
    args = parser.parse_args()
    if not 2.0 <= args.seconds <= 60.0:
        parser.error("--seconds: must be within [2, 60]")
    print(f"load average before: {os.getloadavg()}")
    priority = DeployedPriority(not args.same_priority)
    # the stats window covers the flood and the spawning of its clients
    measured = MeasuredDaemon(args.rate, args.seconds + 2.0)
    with deployed(measured, priority) as run:
        watch = Watch(run)
        workers = [
            subprocess.Popen(
                [
                    sys.executable,
                    __file__,
                    "--worker",
                    run.daemon.endpoint,
                    run.daemon.gripper_id,
                    str(args.seconds),
                    str(args.inflight),
                    str(args.client_rate),
                ],
                stdout=subprocess.PIPE,
                text=True,
            )  # fmt: skip
            for _ in range(args.clients)
        ]
        start = time.monotonic()
        results = [json.loads(w.communicate(timeout=args.seconds + 60)[0]) for w in workers]
        if not workers:  # the baseline: no flood
            time.sleep(args.seconds)
        end = time.monotonic()
        watch.stop()
        window = run.window()
    counts: collections.Counter = collections.Counter()
    for r in results:
        counts.update(r["counts"])
    sent = sum(r["sent"] for r in results)
    seconds = max((r["seconds"] for r in results), default=end - start)
    times = summarize([t for r in results for t in r["times"]] or [0.0], scale=1e3)
    paced = f"@{args.client_rate:g}/s" if args.client_rate > 0 else ""
    row = {
        "run": f"{args.clients}x{args.inflight}{paced}",
        **window,
        "requests": sent,
        "requests_per_s": sent / seconds,
        "codes": dict(sorted(counts.items())),
        "reply_ms": times,
        "max_state_gap_ms": 1e3 * max_gap(watch.arrivals, start, end),
        "probe_ms": summarize(watch.probes, scale=1e3),
        "probe_failures": watch.probe_failures,
    }

    def notes(r: dict) -> str:
        codes = ", ".join(f"{k} {v}" for k, v in r["codes"].items())
        return (
            f"  {priority.describe()}\n"
            f"  {r['requests']} requests in {seconds:.1f} s from {args.clients} clients: "
            f"{r['requests_per_s']:.0f}/s; replies: {codes}\n"
            f"  reply time: {format_summary(r['reply_ms'], 'ms', precision=2)}\n"
            f"  meanwhile: largest state gap {r['max_state_gap_ms']:.1f} ms, info probe "
            f"{format_summary(r['probe_ms'], 'ms', precision=2)}, probe failures "
            f"{r['probe_failures']}"
        )

    return report([row], args.json, "run", 14, notes)


if __name__ == "__main__":
    raise SystemExit(main())
