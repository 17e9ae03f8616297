"""Real-time factor of the simulated gripper ticked by the full control stack, against the physics.

The stack is the daemon's tick without the clock, as the experiment runner and the tests run it:
:func:`~seagrip.controllers.shell.run_for` (``run_tick`` after ``run_tick``) over a
:class:`SimDriver`, i.e. the driver's read (quantisation) -> :class:`Supervisor` ``.step``
(sensing, the active controller, the safety limits, the state snapshot) -> the driver's write
(servo slew, ``mj_step``). Two figures:

* **sea**: a ``SeaRequest`` puts all four SEAs in torque mode, squeezing the big cylinder
  (the request is renewed every second, as a streaming client does);
* **mimo**: a ``GraspRequest`` for a MIMO fingertip grasp of the same cylinder: approach, touch,
  squeeze, then hold.

The physics-only figure replays the run's actuator commands (``MjData.ctrl``, recorded per tick
in an untimed first run) through ``mj_step`` alone on a fresh copy of the same scene: the same
trajectory, the same contacts, no Python control (only the copy of each tick's ``ctrl``).
``stack / physics`` is the share of the wall time spent in physics (1.0: the control stack is
free). The driver-only figure replays the supervisor's motor commands (recorded in the same
first run) through the sim driver's ``read`` and ``write`` alone: the stack without the
supervisor. What the supervisor may cost for a ratio of 0.5 is then ``2 * physics - driver``
per tick, beside what it costs (``stack - driver``). Each figure is the best of ``--repeat``
runs (the least disturbed by other load on the machine); the median of the runs' own
stack/physics ratios is printed beside it.

    .venv/bin/python benchmarks/sim_speed.py [--seconds 4] [--rate 1000] [--repeat 9]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np

from seagrip.controllers.outputs import TickOutput
from seagrip.controllers.shell import run_for, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import (
    Controller,
    GraspRequest,
    GraspType,
    Phase,
    Request,
    SeaMode,
    SeaRequest,
)
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
from seagrip.drivers.mujoco.scene import SceneSpec

SCENE = SceneSpec(obj=PAPER_OBJECTS["big_cylinder"], location=0.12, friction=1.2)
SQUEEZE_TORQUES = (0.25, 0.1, 0.25, 0.1)  # [N*m] joint torque setpoints of the sea figure
LEASE_S = 5.0  # [s] the longest lease the default safety settings allow
RENEW_S = 1.0  # [s] the sea figure re-sends its request this often


def sea_request() -> SeaRequest:
    return SeaRequest((SeaMode.TORQUE,) * 4, SQUEEZE_TORQUES, lease=LEASE_S)


def mimo_request() -> GraspRequest:
    return GraspRequest(GraspType.FINGERTIP, Controller.MIMO)


class StackRun(NamedTuple):
    """One run of the stack."""

    wall: float  # [s]
    ticks: int
    phase: str  # reached at the end
    in_contact: bool  # at the end
    last_ctrl: np.ndarray  # [rad] the actuator commands at the end
    ctrl: np.ndarray | None  # [rad] MjData.ctrl of every tick, if recorded
    commands: list[list[float]] | None  # [rad] the supervisor's command of every tick, if recorded


def run_stack(
    rate_hz: float,
    sim_seconds: float,
    request: Callable[[], Request],
    renew: float | None,
    record: bool = False,
) -> StackRun:
    """``sim_seconds`` of the supervisor over a sim driver via ``run_tick``; ``record``: keep
    ``MjData.ctrl`` of every tick for the physics replay (untimed runs only)."""
    with SimDriver(SCENE, control_period=1.0 / rate_hz) as driver:
        low, high = driver.motor_limits
        dt = driver.control_period
        supervisor = Supervisor(driver.params, low, high, dt, open_pose=driver.open_pose_motor())
        start_from_driver(supervisor, driver, 0.0)
        ticks = int(round(sim_seconds * rate_hz))
        renew_every = ticks + 1 if renew is None else max(1, int(round(renew * rate_hz)))
        ctrl = driver.mj_data.ctrl
        log = np.empty((ticks, ctrl.size)) if record else None
        commands: list[list[float]] | None = [] if record else None
        counter = iter(range(1, ticks + 1))

        def after_tick(out: TickOutput, now: float) -> bool:
            k = next(counter)
            if log is not None and commands is not None:
                log[k - 1] = ctrl
                commands.append(out.command)
            if k % renew_every == 0:  # the next tick's request, at this tick boundary
                reply = supervisor.apply(request(), now)
                if not reply.ok:
                    raise RuntimeError(f"the benchmark request was refused: {reply.message}")
            return False

        reply = supervisor.apply(request(), 0.0)
        if not reply.ok:
            raise RuntimeError(f"the benchmark request was refused: {reply.message}")
        start = time.perf_counter()
        run = run_for(supervisor, driver, sim_seconds, until=after_tick)
        wall = time.perf_counter() - start
        in_contact = bool(driver.evaluator.contacts())
        phase = run.last.state.phase
        return StackRun(wall, run.ticks, phase, in_contact, ctrl.copy(), log, commands)


def run_physics(rate_hz: float, ctrl: np.ndarray) -> float:
    """Wall time [s] of ``mj_step`` alone replaying ``ctrl`` (one row per tick)."""
    with SimDriver(SCENE, control_period=1.0 / rate_hz) as driver:
        m, d = driver.mj_model, driver.mj_data
        nstep = round(driver.control_period / m.opt.timestep)
        target = d.ctrl
        start = time.perf_counter()
        for row in ctrl:
            target[:] = row
            mujoco.mj_step(m, d, nstep)
        return time.perf_counter() - start


def run_driver(rate_hz: float, commands: list[list[float]]) -> float:
    """Wall time [s] of the sim driver's ``read`` and ``write`` alone, writing ``commands`` (one
    per tick): the stack's trajectory without the supervisor."""
    with SimDriver(SCENE, control_period=1.0 / rate_hz) as driver:
        read, write = driver.read, driver.write
        start = time.perf_counter()
        for command in commands:
            read()
            write(command)
        return time.perf_counter() - start


def measure(
    name: str,
    rate_hz: float,
    sim_seconds: float,
    repeat: int,
    request: Callable[[], Request],
    renew: float | None,
) -> dict:
    """Best-of-``repeat`` stack and physics wall times, interleaved so that load drift hits
    both. A first, untimed run records the trajectory that the physics runs replay (the sim is
    noise-free, so every run of the stack follows it exactly: checked)."""
    recorded = run_stack(rate_hz, sim_seconds, request, renew, record=True)
    assert recorded.ctrl is not None and recorded.commands is not None
    stack_walls, physics_walls, driver_walls = [], [], []
    for _ in range(repeat):
        run = run_stack(rate_hz, sim_seconds, request, renew)
        if not np.array_equal(run.last_ctrl, recorded.last_ctrl):
            raise RuntimeError("the stack is not deterministic: the physics replay would differ")
        stack_walls.append(run.wall)
        physics_walls.append(run_physics(rate_hz, recorded.ctrl))
        driver_walls.append(run_driver(rate_hz, recorded.commands))
    stack_best, physics_best = min(stack_walls), min(physics_walls)
    pair_ratios = [p / s for s, p in zip(stack_walls, physics_walls, strict=True)]
    ticks = recorded.ticks
    return {
        "name": name,
        "stack_rtf": sim_seconds / stack_best,
        "physics_rtf": sim_seconds / physics_best,
        "stack_us": stack_best / ticks * 1e6,
        "physics_us": physics_best / ticks * 1e6,
        "driver_us": min(driver_walls) / ticks * 1e6,
        "median_pair_ratio": float(np.median(pair_ratios)),
        "phase": recorded.phase,
        "in_contact": recorded.in_contact,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated time per run [s]")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    parser.add_argument("--repeat", type=int, default=9, help="runs per figure (best counts)")
    args = parser.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"machine: {platform.machine()} {platform.processor() or platform.system()}, "
        f"{os.cpu_count()} cpus, load {load:.2f} | python {platform.python_version()} | "
        f"mujoco {mujoco.__version__} | numpy {np.__version__}"
    )
    print(
        f"control {args.rate:.0f} Hz, {args.seconds:g} s simulated per run, best of {args.repeat}"
    )
    figures = [
        measure("sea", args.rate, args.seconds, args.repeat, sea_request, RENEW_S),
        measure("mimo", args.rate, args.seconds, args.repeat, mimo_request, None),
    ]
    print(
        f"{'figure':<6} {'stack':>9} {'physics':>9} {'stack/physics':>14} {'(median)':>9} "
        f"{'us/tick':>9} {'of which physics':>17}  end"
    )
    for f in figures:
        end = f"{f['phase']}, {'in contact' if f['in_contact'] else 'NO CONTACT'}"
        print(
            f"{f['name']:<6} {f['stack_rtf']:8.1f}x {f['physics_rtf']:8.1f}x "
            f"{f['stack_rtf'] / f['physics_rtf']:14.2f} {f['median_pair_ratio']:9.2f} "
            f"{f['stack_us']:9.1f} {f['physics_us']:17.1f}  {end}"
        )
    print(
        "stack/physics: best stack over best physics; (median): of the runs' own ratios, each "
        "measured back to back"
    )
    print(
        f"{'figure':<6} {'driver only':>12} {'supervisor':>11} {'supervisor at 0.5':>18}  [us/tick]"
    )
    for f in figures:
        print(
            f"{f['name']:<6} {f['driver_us']:12.1f} {f['stack_us'] - f['driver_us']:11.1f} "
            f"{2 * f['physics_us'] - f['driver_us']:18.1f}"
        )
    print(
        "driver only: the sim driver's read and write replaying the supervisor's commands; "
        "supervisor: stack - driver only; at 0.5: what it may cost for stack/physics 0.5"
    )
    mimo = figures[1]
    if mimo["phase"] != Phase.HOLD:
        print(f"warning: the mimo grasp ended in {mimo['phase']!r}, not hold")


if __name__ == "__main__":
    main()
