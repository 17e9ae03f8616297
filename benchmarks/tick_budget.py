"""Where the supervisor's time per tick goes, against what it may take for ``sim_speed.py``'s
stack/physics of 0.5: how much of it compiled control laws could save.

For each of ``sim_speed.py``'s figures (sea: four SEAs in torque mode; mimo: a MIMO fingertip
grasp), the sim driver's readings of a run are recorded, then fed to a fresh
:class:`Supervisor` in a loop without the driver and the physics:

* **supervisor alone**: ``Supervisor.step`` on those readings, as it is;
* **laws free**: the same with the arithmetic of the three control laws of the tick taken
  away (``SeaModes.step``, ``MimoController.step`` and ``SafetyLimits.limit`` each return the
  commands of their first call, at the cost of a dictionary look-up): what the rest of the
  supervisor (sensing, the reading watch, phases, leases, the sequencer's decisions, events, the
  state) costs by itself. No compiled law can make a tick cheaper than that.

Run back to back in a loop, a step costs less than inside the stack (``sim_speed.py``'s
"supervisor" figure), where MuJoCo's step runs between two of them: compare the two figures with
each other, and with ``sim_speed.py``'s "supervisor at 0.5".

    .venv/bin/python benchmarks/tick_budget.py [--ticks 4000] [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from sim_speed import RENEW_S, SCENE, mimo_request, sea_request

from seagrip.controllers.base import Reading
from seagrip.controllers.mimo import MimoController
from seagrip.controllers.safety import SafetyLimits
from seagrip.controllers.sea_modes import SeaModes
from seagrip.controllers.shell import run_tick, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import Request
from seagrip.drivers.mujoco.driver import SimDriver

PERIOD_S = 0.001  # [s] sim_speed.py's 1 kHz
LAWS = ((SeaModes, "step"), (MimoController, "step"), (SafetyLimits, "limit"))


def record(request: Callable[[], Request], renew: float | None, ticks: int) -> list[Reading]:
    """The driver's readings of the stack serving ``request``: the one it started from, then
    one per tick for ``ticks`` ticks."""
    readings: list[Reading] = []
    with SimDriver(SCENE, control_period=PERIOD_S) as driver:
        read = driver.read

        def recording_read() -> Reading:
            reading = read()
            readings.append(reading)
            return reading

        driver.read = recording_read  # the stack's own reads, kept
        supervisor = new_supervisor()
        start_from_driver(supervisor, driver, 0.0)
        apply(supervisor, request, 0.0)
        for k in range(1, ticks + 1):
            run_tick(supervisor, driver, k * PERIOD_S)
            if renew is not None and k % round(renew / PERIOD_S) == 0:
                apply(supervisor, request, k * PERIOD_S)
    return readings


def new_supervisor() -> Supervisor:
    with SimDriver(SCENE, control_period=PERIOD_S) as driver:
        low, high = driver.motor_limits
        return Supervisor(driver.params, low, high, PERIOD_S, open_pose=driver.open_pose_motor())


def apply(supervisor: Supervisor, request: Callable[[], Request], now: float) -> None:
    reply = supervisor.apply(request(), now)
    if not reply.ok:
        raise RuntimeError(f"the benchmark request was refused: {reply.message}")


def steps(
    readings: list[Reading], start: Reading, request: Callable[[], Request], renew: float | None
) -> float:
    """[s] per tick: a fresh supervisor's ``step`` over ``readings``."""
    supervisor = new_supervisor()
    supervisor.start(start, 0.0, None, held=None)
    apply(supervisor, request, 0.0)
    every = len(readings) + 1 if renew is None else round(renew / PERIOD_S)
    step = supervisor.step
    begin = time.perf_counter()
    for k, reading in enumerate(readings, 1):
        step(reading, k * PERIOD_S)
        if k % every == 0:
            apply(supervisor, request, k * PERIOD_S)
    return (time.perf_counter() - begin) / len(readings)


def free_steps(
    readings: list[Reading], start: Reading, request: Callable[[], Request], renew: float | None
) -> float:
    """:func:`steps` with the laws free (:func:`laws_free`)."""
    with laws_free():
        return steps(readings, start, request, renew)


@contextmanager
def laws_free() -> Iterator[None]:
    """Each law returns what its first call on that object returned (the laws' arithmetic
    gone, a call and a look-up left)."""
    originals = [(cls, name, getattr(cls, name)) for cls, name in LAWS]
    first: dict[tuple[object, int], object] = {}
    for cls, name, law in originals:

        def remembered(self, *args, _law=law, **kwargs):
            key = (_law, id(self))
            if key not in first:
                first[key] = _law(self, *args, **kwargs)
            return first[key]

        setattr(cls, name, remembered)
    try:
        yield
    finally:
        for cls, name, law in originals:
            setattr(cls, name, law)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=4000, help="ticks per run")
    parser.add_argument("--repeat", type=int, default=7, help="runs per figure (best counts)")
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cpus, load {os.getloadavg()[0]:.2f} | "
        f"python {platform.python_version()} | {args.ticks} ticks at "
        f"{1 / PERIOD_S:.0f} Hz, best of {args.repeat}"
    )
    print(f"{'figure':<6} {'supervisor alone':>17} {'laws free':>10}  [us/tick]")
    for name, request, renew in (("sea", sea_request, RENEW_S), ("mimo", mimo_request, None)):
        readings = record(request, renew, args.ticks)
        start, rest = readings[0], readings[1:]
        alone = min(steps(rest, start, request, renew) for _ in range(args.repeat))
        free = min(free_steps(rest, start, request, renew) for _ in range(args.repeat))
        print(f"{name:<6} {alone * 1e6:17.1f} {free * 1e6:10.1f}")


if __name__ == "__main__":
    main()
