"""What the flight recorder and ROS 2 (rmw_zenoh) cost the control loop: tick period, lateness
and execution time at 1 kHz with neither, with the flight recorder, with the recorder and
``--ros2`` (joint_states at 100 Hz, and at every tick), and with a flight-recorder dump of the
whole ring in the middle of the run.

Measured from outside like ``benchmarks/loop_timing.py``: a real ``seagripd`` subprocess per
configuration, its stats window set to ``--seconds`` so that one stats message carries the
p50/p99/max of every tick of the run. Idle in the open pose except for a grasp one second in,
sent through the client API in every configuration (so the MIMO controller and contacts are in
the loop). The dump asks for the whole ring (``recorder.seconds`` = 30 s, i.e. everything since
the start here) half-way through the run.

    .venv/bin/python benchmarks/ros2_recorder.py [--seconds 8] [--rate 1000]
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

GRASP_AFTER = 1.0  # [s]
COUNTERS = (F.TICKS, F.OVERRUNS, F.MISSED)
CONFIGS: dict[str, tuple[str, list[str]]] = {
    "baseline (no recorder, no ROS 2)": ("[recorder]\nenabled = false\n", []),
    "flight recorder": ("", []),
    "recorder + --ros2 (joint_states 100 Hz)": ("", ["--ros2"]),
    "recorder + --ros2 (joint_states every tick)": (
        "[ros2]\njoint_states_rate_hz = 0.0\n",
        ["--ros2"],
    ),
    "recorder + --ros2 + a full dump mid-run": ("", ["--ros2", "dump"]),
}


def run(name: str, extra_toml: str, args: list[str], rate: float, seconds: float) -> dict:
    gid = "bench"
    dump = "dump" in args
    args = [a for a in args if a != "dump"]
    with tempfile.TemporaryDirectory(prefix="seagrip-bench-") as tmp:
        config = Path(tmp) / "seagrip.toml"
        config.write_text(f"[loop]\nstats_period_s = {seconds}\n{extra_toml}")
        daemon = DaemonProcess(
            "--config", str(config), "--rate", str(rate), "--log-level", "WARNING", *args,
            gripper_id=gid, capture=False,
        )  # fmt: skip
        with daemon, daemon.session() as session:
            windows: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
            session.declare_subscriber(
                protocol.key(gid, Key.STATS),
                lambda s: windows.put(protocol.decode(s.payload.to_bytes())),
            )
            time.sleep(GRASP_AFTER)
            with daemon.gripper(timeout=3.0) as g:
                g.grasp(type="fingertip", controller="mimo")
            dump_s = None
            if dump:
                time.sleep(seconds / 2 - GRASP_AFTER)
                t = time.perf_counter()
                reply = next(iter(session.get(protocol.key(gid, "recorder"), timeout=30)))
                dump_s = time.perf_counter() - t
                size = len(protocol.decode(reply.ok.payload.to_bytes())["data"])
            first = windows.get(timeout=seconds + 30.0)
            base = None
            if first[F.UPTIME_S] >= 1.5 * seconds:
                base, first = first, windows.get(timeout=seconds + 30.0)
    ticks, overruns, missed = (first[k] - (base[k] if base else 0) for k in COUNTERS)
    return {
        "config": name,
        "ticks": ticks,
        "period_us": first[F.PERIOD_US],
        "lateness_us": first[F.LATENESS_US],
        "exec_us": first[F.EXEC_US],
        "overruns": overruns,
        "missed": missed,
        "dump_s": dump_s,
        "dump_bytes": size if dump else None,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="per configuration, 4-60 s")
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if not 4.0 <= args.seconds <= 60.0:
        parser.error("--seconds: must be within [4, 60]")
    print(f"load average before: {os.getloadavg()}")
    results = [
        run(name, toml, extra, args.rate, args.seconds) for name, (toml, extra) in CONFIGS.items()
    ]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f"{args.rate:g} Hz, {args.seconds:g} s per configuration")
    print(
        f"{'configuration':44} | {'period p50/p99/max [us]':>26} | "
        f"{'lateness p50/p99/max [us]':>26} | {'exec p50/p99 [us]':>17} | {'overruns':>8} "
        f"{'missed':>6}"
    )
    for r in results:
        p, lt, e = r["period_us"], r["lateness_us"], r["exec_us"]
        print(
            f"{r['config']:44} | {p['p50']:8.1f} {p['p99']:8.1f} {p['max']:8.1f} | "
            f"{lt['p50']:8.1f} {lt['p99']:8.1f} {lt['max']:8.1f} | {e['p50']:8.1f} "
            f"{e['p99']:8.1f} | {r['overruns']:8d} {r['missed']:6d}"
        )
        if r["dump_s"] is not None:
            print(f"{'':44}   dump: {r['dump_bytes'] / 1e6:.1f} MB MCAP in {r['dump_s']:.2f} s")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
