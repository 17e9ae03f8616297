"""How long the README's test command takes from a fresh clone, install included: the figure the
test suite's speed goal is about (at most 150 s on a quiet 2-core machine, and green with another
process keeping one core busy).

Clones the repository's HEAD into a temporary directory, runs ``make test`` there (which creates
the venv, installs, runs the suite and ruff) and prints the install's and the tests' share of the
wall time, pytest's own summary line and the exit status. ``--busy-cores N`` keeps N cores busy
with spinning processes (nice 0) for the whole run; ``--runs K`` repeats it, each from its own
clone.

    .venv/bin/python benchmarks/suite_time.py [--busy-cores 1] [--runs 1] [--keep]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SUMMARY = re.compile(r"^=*\s*(\d+ (passed|failed).*) in ([\d.]+)s", re.M)


def spin() -> None:
    """Keep one core busy (the process that does this is killed at the end of the run)."""
    while True:
        continue


def run_once(keep: bool) -> dict:
    """One fresh clone and ``make test`` in it: times [s], the exit status, pytest's summary."""
    work = Path(tempfile.mkdtemp(prefix="seagrip-suite-"))
    clone = work / "seagrip"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("VIRTUAL_ENV")}
    start = time.monotonic()
    installed = None
    with subprocess.Popen(
        ["make", "test"], cwd=clone, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True,
    ) as make:  # fmt: skip
        lines = []
        for line in make.stdout:
            lines.append(line)
            if installed is None and (clone / ".venv" / ".installed").exists():
                installed = time.monotonic() - start
        status = make.wait()
    total = time.monotonic() - start
    output = "".join(lines)
    found = SUMMARY.findall(output)
    if not keep:
        shutil.rmtree(work, ignore_errors=True)
    return {
        "status": status,
        "total_s": total,
        "install_s": installed,
        "pytest": found[-1][0] if found else None,
        "pytest_s": float(found[-1][2]) if found else None,
        "tail": "" if status == 0 else output[-3000:],
        "failures": [ln.rstrip() for ln in lines if ln.startswith(("FAILED ", "ERROR "))],
        "where": str(clone) if keep else None,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy-cores", type=int, default=0, help="cores kept busy meanwhile")
    parser.add_argument("--runs", type=int, default=1, help="fresh clones, one after the other")
    parser.add_argument("--keep", action="store_true", help="keep the clones (for a failure)")
    args = parser.parse_args()
    print(
        f"{platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load {os.getloadavg()[0]:.2f} before; {args.busy_cores} core(s) kept busy"
    )
    spinners = [multiprocessing.Process(target=spin, daemon=True) for _ in range(args.busy_cores)]
    for p in spinners:
        p.start()
    failed = 0
    try:
        for k in range(args.runs):
            r = run_once(args.keep)
            install = "?" if r["install_s"] is None else f"{r['install_s']:.0f} s"
            print(
                f"run {k + 1}: make test exit {r['status']} in {r['total_s']:.0f} s "
                f"(install {install}; pytest {r['pytest']})"
            )
            if r["status"] != 0:
                failed += 1
                for line in r["failures"]:
                    print(f"  {line}")
                print(r["tail"], file=sys.stderr)
                if r["where"]:
                    print(f"the clone is at {r['where']}", file=sys.stderr)
    finally:
        for p in spinners:
            p.terminate()
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
