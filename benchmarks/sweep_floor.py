"""What a sweep's trials cost, against what their physics alone costs: the floor under any sweep
time the control stack could reach.

Three passes over the same trials of a scenario, one process, one core:

1. **trial**: :func:`~seagrip.sim.experiment.run_trial` as a sweep's worker runs it (scene, the
   supervisor ticked over the sim driver, scoring), CPU time per trial;
2. **record** (untimed): the same trials again with ``mujoco.mj_step`` wrapped, keeping each
   trial's ``MjData`` as it was at its first step, every step's ``ctrl`` and every change of
   ``xfrc_applied`` (the disturbance stage's force);
3. **physics**: each trial's steps replayed by ``mj_step`` alone from that first state: the same
   trajectory and contacts without the Python tick (each replay is checked against the trial's
   last ``qpos``).

The figures scale to the full sweep (``--replicates`` of the whole scenario) on ``--jobs``
cores: ``physics`` is the least wall time any tick, however fast, could run that sweep in.

    .venv/bin/python benchmarks/sweep_floor.py [--scenario paper-fingertip] [--stride 3]
        [--replicates 5] [--jobs 2]
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import time
from dataclasses import dataclass, field

os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from seagrip.sim.experiment import RunnerConfig, run_trial  # noqa: E402
from seagrip.sim.scenario import resolve_scenario  # noqa: E402


@dataclass
class Recording:
    """One trial's physics: its first state, then per step its ``ctrl`` and ``nstep``, and the
    ``xfrc_applied`` that changed before a step (step index -> the new array)."""

    model: mujoco.MjModel
    start: mujoco.MjData
    ctrl: list[np.ndarray] = field(default_factory=list)
    nstep: list[int] = field(default_factory=list)
    xfrc: dict[int, np.ndarray] = field(default_factory=dict)
    last_qpos: np.ndarray | None = None


class StepRecorder:
    """Stands in for ``mujoco.mj_step`` while installed: records, then steps."""

    def __init__(self) -> None:
        self.recordings: list[Recording] = []
        self._data: mujoco.MjData | None = None
        self._step = mujoco.mj_step

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        if d is not self._data:
            self._data = d
            self.recordings.append(Recording(m, copy.copy(d)))
            self._xfrc = d.xfrc_applied.copy()
        rec = self.recordings[-1]
        if not np.array_equal(d.xfrc_applied, self._xfrc):
            self._xfrc = d.xfrc_applied.copy()
            rec.xfrc[len(rec.ctrl)] = self._xfrc
        rec.ctrl.append(d.ctrl.copy())
        rec.nstep.append(nstep)
        self._step(m, d, nstep)
        rec.last_qpos = d.qpos.copy()


def replay(rec: Recording) -> tuple[float, bool]:
    """Wall time [s] of ``rec``'s steps by ``mj_step`` alone, and whether it ended where the
    trial did."""
    m, d = rec.model, copy.copy(rec.start)
    ctrl, xfrc, step = d.ctrl, d.xfrc_applied, mujoco.mj_step
    changes = rec.xfrc
    start = time.perf_counter()
    for k, (row, nstep) in enumerate(zip(rec.ctrl, rec.nstep, strict=True)):
        if k in changes:
            xfrc[:] = changes[k]
        ctrl[:] = row
        step(m, d, nstep)
    wall = time.perf_counter() - start
    return wall, bool(np.array_equal(d.qpos, rec.last_qpos))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-fingertip")
    parser.add_argument("--stride", type=int, default=3, help="every STRIDE-th trial of one "
                        "replicate")  # fmt: skip
    parser.add_argument("--replicates", type=int, default=5, help="of the sweep scaled to")
    parser.add_argument("--jobs", type=int, default=2, help="cores of the sweep scaled to")
    args = parser.parse_args()
    scenario = resolve_scenario(args.scenario)
    config = RunnerConfig(grasp=scenario.grasp)
    every = scenario.trials(replicates=1)
    specs = every[:: args.stride]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cpus, load {os.getloadavg()[0]:.2f} | "
        f"mujoco {mujoco.__version__} | {scenario.name}: {len(specs)} of {len(every)} trials "
        f"(every {args.stride}), control period {config.control_period * 1e3:g} ms"
    )
    trial_cpu = sim_s = 0.0
    for spec in specs:
        t0 = time.process_time()
        result = run_trial(spec, config)
        trial_cpu += time.process_time() - t0
        sim_s += result.sim_s
    recorder = StepRecorder()
    mujoco.mj_step = recorder
    try:
        for spec in specs:
            run_trial(spec, config)
    finally:
        mujoco.mj_step = recorder._step
    physics = 0.0
    matched = 0
    for rec in recorder.recordings:
        wall, same = replay(rec)
        physics += wall
        matched += same
    ticks = sum(len(r.ctrl) for r in recorder.recordings)
    scale = len(every) * args.replicates / len(specs) / args.jobs
    print(f"simulated {sim_s:.1f} s in {ticks} ticks; replays that ended where the trial did: "
          f"{matched} of {len(recorder.recordings)}")  # fmt: skip
    print(f"{'':<9}{'per trial':>12}{'per tick':>12}{'real time':>11}"
          f"{f'sweep of {len(every) * args.replicates}, --jobs {args.jobs}':>32}")  # fmt: skip
    for name, cpu in (("trial", trial_cpu), ("physics", physics)):
        print(
            f"{name:<9}{cpu / len(specs) * 1e3:10.1f} ms{cpu / ticks * 1e6:9.1f} us"
            f"{sim_s / cpu:10.1f}x{cpu * scale:30.1f} s"
        )
    print(f"physics share of a trial: {physics / trial_cpu:.2f}")


if __name__ == "__main__":
    main()
