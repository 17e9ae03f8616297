"""Soak: ``seagripd`` (sim driver) under a steady mixed workload for ``--minutes`` (10 by default),
printing its memory slope and its deadline misses.

The workload, all from this process over loopback: a client grasps the big cylinder, holds it two
seconds, releases it and puts it back (``reset``), again and again; a second client sends a
request every 20 ms (``info``; ``clear_fault``, which the loop refuses outside a fault; a
malformed payload); a third session connects, subscribes and disconnects once a second. Every
``--sample`` seconds the daemon's resident set (``/proc/<pid>/status`` VmRSS), threads and open
files are read, and its stats window gives the ticks and missed deadlines of that period
(``loopstats.MeasuredDaemon``). The RSS slope is the least-squares fit over the samples after
the first minute (start-up, and the flight recorder filling its 30 s ring, excluded; after half
the run in runs under two minutes); the slope of the last half is printed beside it, to show
whether the growth levels off.

``--ros2`` turns the daemon's ROS 2 face on. ``--tracemalloc`` traces the daemon's Python
allocations (``$SEAGRIP_TRACEMALLOC``, :mod:`seagrip.daemon.memtrace`): a snapshot every
``--snapshot`` seconds; at the end the traced Python heap's slope is printed beside the RSS
slope (what the Python heap does not explain is native: zenoh, MuJoCo, the C allocator), and
the allocation sites that grew most between the first snapshot after the warm-up and the last.
Tracing slows every allocation and each snapshot stalls the loop for a moment, so the deadline
figures of such a run are not the daemon's own.

    .venv/bin/python benchmarks/soak.py [--minutes 10] [--sample 10] [--ros2]
        [--tracemalloc [--snapshot 300]] [--json]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import queue
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Any

import msgpack
import zenoh
from loopstats import DeployedPriority, MeasuredDaemon, add_deployed_options, deployed

from seagrip.clients import SeagripError, protocol
from seagrip.clients.client import client_config

WARM_UP_S = 60.0  # [s] left out of the RSS fit
GRASP_PHASES = ("approach", "squeeze", "hold", "transition")  # where release applies


def process_figures(pid: int) -> dict[str, float]:
    """RSS [MiB], threads and open file descriptors of ``pid``."""
    status = Path(f"/proc/{pid}/status").read_text()
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    return {
        "rss_mib": int(fields["VmRSS"].split()[0]) / 1024,
        "threads": int(fields["Threads"]),
        "fds": len(os.listdir(f"/proc/{pid}/fd")),
    }


def slope_per_hour(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of ``(t [s], value)`` pairs, per hour (0 with fewer than 3)."""
    if len(samples) < 3:
        return 0.0
    n = len(samples)
    mt = sum(t for t, _ in samples) / n
    mv = sum(v for _, v in samples) / n
    var = sum((t - mt) ** 2 for t, _ in samples)
    cov = sum((t - mt) * (v - mv) for t, v in samples)
    return 3600.0 * cov / var if var else 0.0


def heap_growth(directory: Path, warm_up_s: float, period_s: float, top: int = 12) -> dict:
    """From the daemon's tracemalloc snapshots (one every ``period_s``):
    the traced Python heap [MiB] per snapshot, its slope after ``warm_up_s`` [MiB/h], and the
    ``top`` allocation sites that grew most from the first snapshot after the warm-up to the
    last (``file:line``, KiB, blocks)."""
    paths = sorted(directory.glob("snapshot-*.tracemalloc"))
    if len(paths) < 2:
        return {"snapshots": len(paths)}
    snapshots = [tracemalloc.Snapshot.load(str(p)) for p in paths]
    totals = [sum(s.size for s in snap.statistics("filename")) / 2**20 for snap in snapshots]
    times = [period_s * (k + 1) for k in range(len(snapshots))]
    first = next((k for k, t in enumerate(times) if t >= warm_up_s), 0)
    first = min(first, len(snapshots) - 2)
    diff = snapshots[-1].compare_to(snapshots[first], "lineno")
    return {
        "snapshots": len(paths),
        "heap_mib": [round(t, 3) for t in totals],
        "heap_slope_mib_per_hour": slope_per_hour(list(zip(times, totals, strict=True))[first:]),
        "grew_most": [
            {
                "site": f"{d.traceback[0].filename}:{d.traceback[0].lineno}",
                "kib": round(d.size_diff / 1024, 1),
                "blocks": d.count_diff,
            }
            for d in diff[:top]
        ],
    }


class Workload:
    """The three clients of the soak, on their own threads until :meth:`stop`."""

    def __init__(self, run: MeasuredDaemon):
        self.run = run
        self.counts: collections.Counter = collections.Counter()
        self.errors: dict[str, str] = {}  # the first message of each kind of error
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._safe, args=(f,), daemon=True)
            for f in (self._grasps, self._requests, self._churn)
        ]
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=30.0)

    def _safe(self, body) -> None:
        try:
            body()
        except Exception as exc:  # counted and shown: a soak reports, it does not stop
            self.counts[f"error in {body.__name__}: {type(exc).__name__}: {exc}"] += 1

    def _grasps(self) -> None:
        with self.run.daemon.gripper(timeout=3.0) as g:
            recent: collections.deque = collections.deque(maxlen=8)  # why a grasp was dropped
            g.on_event(lambda e: recent.append(f"{e.kind} {e.details}"))
            while not self._stop.is_set():
                try:
                    g.wait_state(lambda s: s.phase == "idle", timeout=15.0)
                    outcome = g.grasp(type="fingertip").wait(timeout=15.0)
                    self.counts[f"grasp {outcome}"] += 1
                    if outcome == "holding":
                        self._stop.wait(2.0)
                        state = g.state()
                        if state.phase != "hold":
                            self.counts["dropped while held"] += 1
                            self.errors.setdefault(
                                "dropped while held",
                                f"phase {state.phase}, fault {state.fault}; events: "
                                + " | ".join(recent),
                            )
                    if g.state().phase in GRASP_PHASES:
                        g.release().wait(timeout=15.0)
                    g.wait_state(lambda s: s.phase == "idle", timeout=15.0)
                    g.reset(object="big_cylinder").wait(timeout=15.0)  # the object back in place
                except SeagripError as exc:
                    self.counts[f"grasp cycle: {type(exc).__name__}"] += 1
                    self.errors.setdefault(type(exc).__name__, str(exc))

    def _requests(self) -> None:
        gid = self.run.daemon.gripper_id
        cases = [
            (f"seagrip/{gid}/info", None),
            (f"seagrip/{gid}/cmd/clear_fault", msgpack.packb({"v": 1})),
            (f"seagrip/{gid}/cmd/move", b"\xc1garbage"),
        ]
        with zenoh.open(client_config(self.run.daemon.endpoint)) as session:
            k = 0
            while not self._stop.wait(0.02):
                key, payload = cases[k % len(cases)]
                k += 1
                replies = list(session.get(key, payload=payload, timeout=2.0))
                if not replies or replies[0].ok is None:
                    self.counts["request without reply"] += 1
                    continue
                reply = protocol.decode(replies[0].ok.payload.to_bytes())
                code = "ok" if reply.get("ok", True) else reply["error"]["code"]
                self.counts[f"{key.rsplit('/', 1)[-1]} {code}"] += 1

    def _churn(self) -> None:
        gid = self.run.daemon.gripper_id
        while not self._stop.wait(1.0):
            with zenoh.open(client_config(self.run.daemon.endpoint)) as session:
                for suffix in ("state", "event", "stats"):
                    session.declare_subscriber(f"seagrip/{gid}/{suffix}", lambda _s: None)
                time.sleep(0.2)
            self.counts["subscriber sessions"] += 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="how long (default 10)")
    parser.add_argument("--sample", type=float, default=10.0, help="sample period [s], 2-60")
    parser.add_argument("--ros2", action="store_true", help="the daemon's ROS 2 face on")
    parser.add_argument(
        "--tracemalloc", action="store_true", help="trace the daemon's Python heap (slower)"
    )
    parser.add_argument(
        "--snapshot", type=float, default=300.0, help="tracemalloc snapshot period [s]"
    )
    add_deployed_options(parser)
    args = parser.parse_args()
    if not 2.0 <= args.sample <= 60.0 or args.minutes * 60 < 3 * args.sample:
        parser.error("--sample: 2-60 s, and --minutes at least three samples long")
    print(f"load average before: {os.getloadavg()}")
    priority = DeployedPriority(not args.same_priority)
    windows: queue.SimpleQueue = queue.SimpleQueue()
    rows: list[dict[str, Any]] = []
    traces = tempfile.TemporaryDirectory(prefix="seagrip-soak-trace-")
    if args.tracemalloc:  # read by the daemon (seagrip.daemon.memtrace)
        os.environ["SEAGRIP_TRACEMALLOC"] = f"{traces.name}:{args.snapshot:g}"
    extra = ("--ros2",) if args.ros2 else ()
    with deployed(MeasuredDaemon(args.rate, args.sample, *extra), priority) as run:
        pid = run.daemon.proc.pid
        run.session.declare_subscriber(
            f"seagrip/{run.daemon.gripper_id}/stats",
            lambda s: windows.put(protocol.decode(s.payload.to_bytes())),
        )
        start = time.monotonic()
        workload = Workload(run)
        previous = None
        if not args.json:
            print(f"{'t [s]':>7} {'RSS [MiB]':>9} {'threads':>7} {'fds':>4} {'ticks':>6} "
                  f"{'missed':>6} {'lateness p99/max [us]':>22}")  # fmt: skip
        while time.monotonic() - start < args.minutes * 60:
            stats = windows.get(timeout=args.sample + 30)
            figures = process_figures(pid)
            if previous is not None:
                row = {
                    "t_s": time.monotonic() - start,
                    **figures,
                    "ticks": stats["ticks"] - previous["ticks"],
                    "missed": stats["missed"] - previous["missed"],
                    "lateness_us": stats["lateness_us"],
                }
                rows.append(row)
                if not args.json:
                    lt = row["lateness_us"]
                    print(f"{row['t_s']:7.0f} {row['rss_mib']:9.1f} {row['threads']:7d} "
                          f"{row['fds']:4d} {row['ticks']:6d} {row['missed']:6d} "
                          f"{lt['p99']:10.0f} {lt['max']:10.0f}", flush=True)  # fmt: skip
            previous = stats
        workload.stop()
    fit_from = min(WARM_UP_S, rows[-1]["t_s"] / 2)
    fit = [(r["t_s"], r["rss_mib"]) for r in rows if r["t_s"] >= fit_from]
    half = [(r["t_s"], r["rss_mib"]) for r in rows if r["t_s"] >= rows[-1]["t_s"] / 2]
    heap = heap_growth(Path(traces.name), WARM_UP_S, args.snapshot) if args.tracemalloc else {}
    traces.cleanup()
    ticks = sum(r["ticks"] for r in rows)
    missed = sum(r["missed"] for r in rows)
    summary = {
        "minutes": args.minutes,
        "rss_first_mib": rows[0]["rss_mib"],
        "rss_last_mib": rows[-1]["rss_mib"],
        "rss_slope_mib_per_hour": slope_per_hour(fit),
        "rss_slope_last_half_mib_per_hour": slope_per_hour(half),
        "rate_hz": args.rate,
        "ros2": args.ros2,
        "python_heap": heap,
        "threads": (rows[0]["threads"], rows[-1]["threads"]),
        "fds": (rows[0]["fds"], rows[-1]["fds"]),
        "ticks": ticks,
        "missed": missed,
        "miss_rate": missed / (ticks + missed) if ticks + missed else 0.0,
        "worst_window_missed": max(r["missed"] for r in rows),
        "workload": dict(sorted(workload.counts.items())),
        "errors": workload.errors,
        "priority": priority.describe(),
    }
    if args.json:
        print(json.dumps({"summary": summary, "samples": rows}, indent=2))
        return 0
    print(
        f"RSS {summary['rss_first_mib']:.1f} -> {summary['rss_last_mib']:.1f} MiB, slope "
        f"{summary['rss_slope_mib_per_hour']:+.2f} MiB/h (fit after {fit_from:.0f} s; last half "
        f"{summary['rss_slope_last_half_mib_per_hour']:+.2f} MiB/h); threads "
        f"{summary['threads'][0]} -> {summary['threads'][1]}, fds {summary['fds'][0]} -> "
        f"{summary['fds'][1]}"
    )
    print(
        f"deadlines: {ticks} ticks, {missed} missed ({100 * summary['miss_rate']:.3f} %), worst "
        f"{args.sample:g} s window {summary['worst_window_missed']}"
    )
    print(f"workload: {summary['workload']}")
    if heap.get("heap_mib"):
        print(
            f"traced Python heap: {heap['heap_mib'][0]:.2f} -> {heap['heap_mib'][-1]:.2f} MiB over "
            f"{heap['snapshots']} snapshots, slope {heap['heap_slope_mib_per_hour']:+.2f} MiB/h "
            "after the warm-up; grew most:"
        )
        for site in heap["grew_most"]:
            print(f"  {site['kib']:+9.1f} KiB {site['blocks']:+7d} blocks  {site['site']}")
    for kind, message in workload.errors.items():
        print(f"  first {kind}: {message}")
    print(f"{summary['priority']}; load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
