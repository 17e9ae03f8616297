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
import os
import time
from typing import Any

from loopstats import MeasuredDaemon, report

from seagrip.clients import protocol
from seagrip.clients.protocol import Key

GRASP_AFTER = 1.0  # [s] after the daemon serves


def run_rate(rate: float, seconds: float, subscriber: bool) -> dict[str, Any]:
    """One run: idle, then a MIMO grasp of the big cylinder from ``GRASP_AFTER`` on."""
    with MeasuredDaemon(rate, seconds) as run:
        states = [0]
        if subscriber:

            def count(sample) -> None:
                protocol.decode(sample.payload.to_bytes())
                states[0] += 1

            run.session.declare_subscriber(protocol.key(run.daemon.gripper_id, Key.STATE), count)
        time.sleep(GRASP_AFTER)
        with run.daemon.gripper(timeout=3.0) as g:
            g.grasp(type="fingertip", controller="mimo")
        window = run.window()
    return {"rate_hz": rate, **window, "states_received": states[0] if subscriber else None}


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

    def decoded(r: dict) -> str | None:
        n = r["states_received"]
        return None if n is None else f"       states decoded by this process: {n}"

    return report(results, args.json, "rate_hz", 8, decoded)


if __name__ == "__main__":
    raise SystemExit(main())
