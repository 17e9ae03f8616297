"""seagripd loop timing with the sim driver: tick period p50/p99/max, lateness against the absolute
deadlines, execution time, overruns and the deadline-miss rate, at 500 Hz and 1 kHz.

Measured from outside, as any client sees it: for each rate a real ``seagripd`` runs as a
subprocess (:mod:`seagrip.clients.launch`; sim driver, zenoh service publishing state every tick)
with its stats window set to ``--seconds``, so that ONE message on ``seagrip/<id>/stats`` carries
the daemon's own p50/p99/max of every tick of the run, and its counters. Idle in the open pose
except for a grasp started one second in (so the MIMO controller and contacts are in the loop
too). ``--subscriber``: this process also decodes every state (a subscriber's load on the daemon).

    .venv/bin/python benchmarks/loop_timing.py [--seconds 10] [--rates 500 1000] [--subscriber]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import tempfile
import time
from pathlib import Path
from typing import Any

from seagrip.clients import protocol
from seagrip.clients.launch import DaemonProcess
from seagrip.clients.protocol import F, Key

GRASP_AFTER = 1.0  # [s] after the daemon serves
COUNTERS = (F.TICKS, F.OVERRUNS, F.MISSED)


def run_rate(rate: float, seconds: float, subscriber: bool) -> dict[str, Any]:
    """One daemon at ``rate`` for one stats window of ``seconds``; the figures of that window."""
    gid = "bench"
    with tempfile.TemporaryDirectory(prefix="seagrip-bench-") as tmp:
        config = Path(tmp) / "seagrip.toml"
        config.write_text(f"[loop]\nstats_period_s = {seconds}\n")
        daemon = DaemonProcess(
            "--config", str(config), "--rate", str(rate), "--log-level", "WARNING",
            gripper_id=gid, capture=False,
        )  # fmt: skip
        with daemon, daemon.session() as session:
            windows: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
            session.declare_subscriber(
                protocol.key(gid, Key.STATS),
                lambda s: windows.put(protocol.decode(s.payload.to_bytes())),
            )
            states = [0]
            if subscriber:

                def count(sample) -> None:
                    protocol.decode(sample.payload.to_bytes())
                    states[0] += 1

                session.declare_subscriber(protocol.key(gid, Key.STATE), count)
            time.sleep(GRASP_AFTER)
            with daemon.gripper(timeout=3.0) as g:
                g.grasp(type="fingertip", controller="mimo")
            window, base = _window(windows, seconds)
    ticks, overruns, missed = (window[k] - (base[k] if base else 0) for k in COUNTERS)
    deadlines = ticks + missed
    return {
        "rate_hz": rate,
        "seconds": window[F.WINDOW_S],
        "ticks": ticks,
        "period_us": window[F.PERIOD_US],
        "lateness_us": window[F.LATENESS_US],
        "exec_us": window[F.EXEC_US],
        "overruns": overruns,
        "missed_deadlines": missed,
        "miss_rate": missed / deadlines if deadlines else 0.0,
        "measured_rate_hz": window[F.MEASURED_RATE_HZ],
        "states_received": states[0] if subscriber else None,
    }


def _window(
    windows: queue.SimpleQueue, seconds: float
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The first stats message whose window is the whole run, and the message before it if the
    counters (cumulative since the start) need a base: the first window closes ``seconds`` after
    the loop started, possibly before this process subscribed."""
    first = windows.get(timeout=seconds + 30.0)
    if first[F.UPTIME_S] < 1.5 * seconds:
        return first, None
    return windows.get(timeout=seconds + 30.0), first


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per rate, 2-60 s")
    parser.add_argument("--rates", type=float, nargs="+", default=[500.0, 1000.0])
    parser.add_argument("--subscriber", action="store_true", help="decode every state here too")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if not 2.0 <= args.seconds <= 60.0:  # the daemon's stats period: 0.1-60 s; grasp at 1 s
        parser.error("--seconds: must be within [2, 60]")
    print(f"load average before: {os.getloadavg()}")
    results = [run_rate(rate, args.seconds, args.subscriber) for rate in args.rates]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(
        f"{'rate':>6} {'ticks':>6} | {'period p50/p99/max [us]':>26} | "
        f"{'lateness p50/p99/max [us]':>26} | {'exec p50/p99 [us]':>17} | "
        f"{'overruns':>8} {'missed':>6} {'miss rate':>9}"
    )
    for r in results:
        p, lt, e = r["period_us"], r["lateness_us"], r["exec_us"]
        print(
            f"{r['rate_hz']:6.0f} {r['ticks']:6d} | {p['p50']:8.1f} {p['p99']:8.1f} "
            f"{p['max']:8.1f} | {lt['p50']:8.1f} {lt['p99']:8.1f} {lt['max']:8.1f} | "
            f"{e['p50']:8.1f} {e['p99']:8.1f} | {r['overruns']:8d} {r['missed_deadlines']:6d} "
            f"{100 * r['miss_rate']:8.2f}%"
        )
        if r["states_received"] is not None:
            print(f"       states decoded by this process: {r['states_received']}")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
