"""The state rate ``seagrip record`` sustains: a real ``seagripd`` at 1 kHz (state published every
tick), ``seagrip record --seconds S`` as a subprocess writing MCAP; the states written per
second, the ticks it missed (gaps in ``seq``), its CPU time and the file size.

    .venv/bin/python benchmarks/record_rate.py [--seconds 10] [--rate 1000]
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from loopstats import seconds_and_rate

from seagrip.clients.launch import DaemonProcess


def main() -> int:
    args = seconds_and_rate(__doc__, 1000.0)
    print(f"load average before: {os.getloadavg()}")
    with (
        tempfile.TemporaryDirectory(prefix="seagrip-bench-") as tmp,
        DaemonProcess(
            "--rate", str(args.rate), "--log-level", "WARNING", gripper_id="bench"
        ) as daemon,
    ):
        out = Path(tmp) / "rec.mcap"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "seagrip.clients.cli", "record", "--connect", daemon.endpoint,
             "--id", "bench", "--out", str(out), "--seconds", str(args.seconds)],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        wall = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        size = out.stat().st_size
    line = proc.stdout.strip().splitlines()[-1]
    m = re.search(r"(\d+) states \((\d+)/s, (\d+) ticks missed\)", line)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(f"daemon at {args.rate:g} Hz, seagrip record for {args.seconds:g} s:")
    print(f"  {line}")
    if m:
        states, per_s, missed = (int(x) for x in m.groups())
        total = states + missed
        print(
            f"  sustained {per_s} states/s of {args.rate:g}; missed {missed} of {total} ticks "
            f"({100 * missed / total if total else 0:.2f}%)"
        )
    print(f"  recorder CPU {cpu:.2f} s in {wall:.1f} s wall ({100 * cpu / wall:.0f}% of a core, "
          f"start-up included); file {size / 1e6:.2f} MB")  # fmt: skip
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
