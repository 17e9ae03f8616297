"""What a plugin controller costs per tick, against the built-in squeeze controllers.

A fingertip grasp of the big cylinder on the sim driver, ticked by the daemon's supervisor
(:func:`~seagrip.controllers.shell.run_for`), with each controller in turn: ``mimo``,
``torque_ratio`` and the tutorial's plugin ``pd_squeeze`` (``examples/pd_squeeze``; install it
first: ``pip install --no-build-isolation -e examples/pd_squeeze``). Once the grasp holds, the
supervisor's ``step`` alone (sensing, the sequencer, the controller, the safety limits, the
state) is timed for ``--ticks`` ticks: p50, p99 and max [us]. A plugin's tick also checks its
command (shape, finite); that and the plugin's own numpy arithmetic are the difference. The
figures are the best of ``--repeat`` runs (the least disturbed by other load on the machine).

    .venv/bin/python benchmarks/plugin_tick.py [--ticks 3000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from seagrip.controllers.registry import default_registry
from seagrip.controllers.shell import run_for, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import GraspRequest, Phase
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.scene import SceneSpec

CONTROLLERS = ("mimo", "torque_ratio", "pd_squeeze")
RATE_HZ = 500.0


def one_run(controller: str, ticks: int) -> np.ndarray:
    """The step times [us] of ``ticks`` ticks of a held grasp by ``controller``."""
    with SimDriver(SceneSpec(), control_period=1.0 / RATE_HZ, seed=0) as driver:
        low, high = driver.motor_limits
        sup = Supervisor(
            driver.params, low, high, driver.control_period, open_pose=driver.open_pose_motor()
        )
        start_from_driver(sup, driver, 0.0)
        reply = sup.apply(GraspRequest(controller=controller, distal_angle=0.5), 0.0)
        assert reply.ok, reply
        holding = run_for(sup, driver, 5.0, until=lambda out, now: out.state.phase == Phase.HOLD)
        now = holding.now
        assert sup.phase is Phase.HOLD, f"{controller}: not holding ({sup.phase})"
        times = np.empty(ticks)
        for k in range(ticks):
            now += driver.control_period
            reading = driver.read()
            t0 = time.perf_counter()
            out = sup.step(reading, now)
            times[k] = time.perf_counter() - t0
            driver.write(out.command)
        return times * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=3000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    if "pd_squeeze" not in default_registry().names():
        raise SystemExit(
            "pd_squeeze is not installed: pip install --no-build-isolation -e examples/pd_squeeze"
        )
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"
    load = os.getloadavg()[0]
    print(f"# {machine}, load {load:.1f}; {args.ticks} held ticks, best of {args.repeat}")
    print(f"{'controller':<14}{'p50 [us]':>10}{'p99 [us]':>10}{'max [us]':>10}")
    for controller in CONTROLLERS:
        runs = [one_run(controller, args.ticks) for _ in range(args.repeat)]
        best = min(runs, key=lambda t: float(np.percentile(t, 50)))
        p50, p99 = np.percentile(best, [50, 99])
        print(f"{controller:<14}{p50:>10.1f}{p99:>10.1f}{best.max():>10.1f}")


if __name__ == "__main__":
    main()
