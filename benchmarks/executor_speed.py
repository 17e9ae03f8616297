"""Wall time of one sweep on the local process pool against Ray (a local instance), and whether
both give the same rows.

For each executor: the time to start it (Ray: ``ray.init`` of a local instance with ``--jobs``
CPUs, its workers not yet started), to run the sweep (``map``: what ``summary.json`` reports as
``wall_s``), and to stop it. The rows of the two runs are compared with ``wall_s`` left out.
The machine's load average is printed beside: other work on the two cores shows in the figures.
Repeats are interleaved (process, ray, process, ...) and the best of each is shown.

    .venv/bin/python benchmarks/executor_speed.py [--scenario paper-fingertip] [--replicates 1]
        [--jobs 2] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import asdict

os.environ.setdefault("MUJOCO_GL", "disable")

from seagrip.sim.executor import open_executor  # noqa: E402
from seagrip.sim.experiment import RunnerConfig  # noqa: E402
from seagrip.sim.scenario import resolve_scenario  # noqa: E402


def timed_run(executor: str, specs, config, jobs: int) -> tuple[dict[str, float], list]:
    t0 = time.perf_counter()
    pool = open_executor(executor, jobs)
    t1 = time.perf_counter()
    results = pool.map(specs, config)
    t2 = time.perf_counter()
    pool.close()
    t3 = time.perf_counter()
    return {"start": t1 - t0, "sweep": t2 - t1, "stop": t3 - t2, "total": t3 - t0}, results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-fingertip")
    parser.add_argument("--replicates", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=1, help="runs of each; the best is shown")
    args = parser.parse_args()

    scenario = resolve_scenario(args.scenario)
    specs = scenario.trials(replicates=args.replicates)
    config = RunnerConfig(grasp=scenario.grasp)
    print(
        f"{scenario.name}: {len(specs)} trials, --jobs {args.jobs}, {os.cpu_count()} CPUs, "
        f"load average before {os.getloadavg()[0]:.2f}"
    )
    print(f"{'executor':<10}{'start':>9}{'sweep':>9}{'stop':>9}{'total':>9}  [s], best of "
          f"{args.repeat}")  # fmt: skip
    rows: dict[str, list] = {}
    best: dict[str, dict[str, float]] = {}
    for _ in range(args.repeat):  # interleaved, so that a burst of other load hits both
        for executor in ("process", "ray"):
            times, results = timed_run(executor, specs, config, args.jobs)
            if executor not in best or times["total"] < best[executor]["total"]:
                best[executor] = times
            rows[executor] = [
                {k: v for k, v in asdict(r).items() if k != "wall_s"} for r in results
            ]
    for executor, times in best.items():
        cells = "".join(f"{times[k]:>9.2f}" for k in ("start", "sweep", "stop", "total"))
        print(f"{executor:<10}{cells}")
    same = rows["process"] == rows["ray"]
    print(f"rows identical apart from wall_s: {same}; load average after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
