"""State latency: from the tick that produced a state to a subscriber in another process.

Starts ``seagripd`` (sim, 500 Hz) as a subprocess (:mod:`seagrip.clients.launch`); this process
subscribes to ``seagrip/<id>/state`` with plain zenoh + msgpack and compares its receive time with
(a) the publish time the daemon attaches to each state sample (``time.monotonic()`` just before
the zenoh put: publish -> subscriber) and (b) the state's ``t`` (the start of the tick: adds the
tick's own execution and the hand-off to the publisher thread). Same system-wide clock. Also
counts lost states (gaps in ``seq``).

    .venv/bin/python benchmarks/state_latency.py [--seconds 10] [--rate 500]
"""

from __future__ import annotations

import os
import struct
import time

import msgpack
import zenoh
from loopstats import seconds_and_rate

from seagrip.clients.launch import DaemonProcess
from seagrip.controllers.statistics import format_summary, summarize


def main() -> int:
    args = seconds_and_rate(__doc__, 500.0)
    latencies: list[float] = []
    pub_latencies: list[float] = []
    seqs: list[int] = []
    daemon = DaemonProcess(
        "--rate", str(args.rate), "--log-level", "WARNING", gripper_id="lat", capture=False
    )
    with daemon, daemon.session() as session:
        time.sleep(1.0)  # let the daemon settle (it serves already)

        def on_state(sample: zenoh.Sample) -> None:
            now = time.monotonic()
            state = msgpack.unpackb(sample.payload.to_bytes())
            latencies.append(now - state["t"])
            (published,) = struct.unpack("<d", sample.attachment.to_bytes())
            pub_latencies.append(now - published)
            seqs.append(state["seq"])

        print(f"load average before: {os.getloadavg()}")
        sub = session.declare_subscriber("seagrip/lat/state", on_state)
        time.sleep(args.seconds)
        sub.undeclare()
    expected = seqs[-1] - seqs[0] + 1
    print(
        f"state latency to a subscriber in another process, {args.rate:g} Hz, "
        f"{len(seqs)} states over {args.seconds:g} s, lost {expected - len(seqs)} of {expected}"
    )
    for name, values in (
        ("publish (put) -> subscriber", pub_latencies),
        ("tick start -> subscriber", latencies),
    ):
        print(f"  {name:28s} {format_summary(summarize(values, scale=1e6), precision=0)}")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
