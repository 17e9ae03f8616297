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
import os
import time

from loopstats import MeasuredDaemon, report

from seagrip.clients import protocol

GRASP_AFTER = 1.0  # [s]
CONFIGS: dict[str, tuple[str, list[str]]] = {
    "baseline (no recorder, no ROS 2)": ("[recorder]\nenabled = false\n", []),
    "flight recorder": ("", []),
    "recorder + --ros2 (joint_states 100 Hz)": ("", ["--ros2"]),
    "recorder + --ros2 (joint_states every tick)": (
        "[ros2]\nrate_hz = 0.0\n",
        ["--ros2"],
    ),
    "recorder + --ros2 + a full dump mid-run": ("", ["--ros2", "dump"]),
}


def run(name: str, extra_toml: str, args: list[str], rate: float, seconds: float) -> dict:
    """One configuration: idle, a MIMO grasp from ``GRASP_AFTER`` on, and a dump of the flight
    recorder half way when ``args`` asks for one."""
    dump = "dump" in args
    args = [a for a in args if a != "dump"]
    dump_s = size = None
    with MeasuredDaemon(rate, seconds, *args, extra_toml=extra_toml) as run:
        time.sleep(GRASP_AFTER)
        with run.daemon.gripper(timeout=3.0) as g:
            g.grasp(type="fingertip", controller="mimo")
        if dump:
            time.sleep(seconds / 2 - GRASP_AFTER)
            t = time.perf_counter()
            key = protocol.key(run.daemon.gripper_id, "recorder")
            reply = next(iter(run.session.get(key, timeout=30)))
            dump_s = time.perf_counter() - t
            size = len(protocol.decode(reply.ok.payload.to_bytes())["data"])
        window = run.window()
    return {"config": name, **window, "dump_s": dump_s, "dump_bytes": size}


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
    print(f"{args.rate:g} Hz, {args.seconds:g} s per configuration")

    def dumped(r: dict) -> str | None:
        if r["dump_s"] is None:
            return None
        return f"{'':44}   dump: {r['dump_bytes'] / 1e6:.1f} MB MCAP in {r['dump_s']:.2f} s"

    return report(results, args.json, "config", 44, dumped)


if __name__ == "__main__":
    raise SystemExit(main())
