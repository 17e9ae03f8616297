"""Command round trip: a client's query to ``seagrip/<id>/cmd/<verb>`` until its reply, measured in
another process than ``seagripd`` (sim, 500 Hz), over loopback TCP.

Three paths:
* ``sea`` (accepted): validated on zenoh's thread, queued, applied by the loop at the next tick
  boundary, reply sent by the publisher thread (so it includes the wait for the tick boundary,
  on average half a period);
* ``release`` in idle (already open: a success that changes nothing): the same path;
* a malformed payload (rejected at validation, never reaches the loop);
and ``info`` (a queryable answered from a cached payload).

    .venv/bin/python benchmarks/command_rtt.py [--n 500] [--rate 500]
"""

from __future__ import annotations

import argparse
import os
import random
import time

import msgpack

from seagrip.clients.launch import DaemonProcess
from seagrip.controllers.statistics import format_summary, summarize


def rtt(session, key: str, payload: bytes | None, n: int) -> list[float]:
    """``n`` round trips of ``get(key, payload)`` [s]."""
    out = []
    for _ in range(n):
        t = time.perf_counter()
        replies = list(session.get(key, payload=payload, timeout=2.0))
        out.append(time.perf_counter() - t)
        assert replies and replies[0].ok is not None, key
        msgpack.unpackb(replies[0].ok.payload.to_bytes())
        time.sleep(random.uniform(0.001, 0.005))  # sample every phase of the tick
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=500)
    parser.add_argument("--rate", type=float, default=500.0)
    args = parser.parse_args()
    daemon = DaemonProcess(
        "--rate", str(args.rate), "--log-level", "WARNING", gripper_id="rtt", capture=False
    )
    with daemon, daemon.session() as session:
        time.sleep(1.0)  # let the daemon settle (it serves already)
        print(f"load average before: {os.getloadavg()}")
        hold = msgpack.packb(
            {"v": 1, "modes": ["motor_position"] * 4, "setpoints": [None] * 4, "lease": 0.2}
        )
        cases = [
            ("sea (accepted, via the loop)", "seagrip/rtt/cmd/sea", hold),
            (
                "release in idle (already open, via the loop)",
                "seagrip/rtt/cmd/release",
                msgpack.packb({"v": 1}),
            ),
            ("malformed (rejected at validation)", "seagrip/rtt/cmd/grasp", b"\xc1"),
            ("info (cached)", "seagrip/rtt/info", None),
        ]
        print(
            f"command round trip, client in another process, seagripd at {args.rate:g} Hz,"
            f" {args.n} requests each"
        )
        for name, key, payload in cases:
            summary = summarize(rtt(session, key, payload, args.n), scale=1e6)
            print(f"  {name:46s} {format_summary(summary, precision=0)}")
        print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
