"""The experiment runner: the daemon's tick without the clock, over a sweep of trials.

One trial is the daemon's :class:`~seagrip.controllers.supervisor.Supervisor` over a
:class:`SimDriver` in lock-step (``read`` -> ``step`` -> ``write``), as fast as the machine
allows, with the grasp submitted as a request; then a ground-truth score
(:mod:`seagrip.sim.scoring`). Trials are independent and run in parallel worker processes.

Outputs (DESIGN section 6): ``trials.csv`` (one row per trial), ``summary.json`` and
``figures/*.png``.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.sequencer import GraspConfig
from seagrip.controllers.supervisor import Supervisor, run_tick
from seagrip.controllers.vocabulary import (
    Controller,
    EventKind,
    GraspRequest,
    GraspType,
    Phase,
    TransitionRequest,
)

from .objects import ObjectSpec
from .scoring import KINDS, ScoringConfig, score_grasp, smallest_width, torque_magnitude


@dataclass(frozen=True)
class ControllerLabel:
    """A controller of the sweep, by its summary label (``mimo``, ``ftr-0.4``, ``ua-0.3``,
    ``mimo-then-0.5``, ``torque-0.8`` for joint torque control with a ratio)."""

    label: str
    kind: str  # "mimo" | "ftr" | "ua" | "transition" | "torque"
    ratio: float | None = None

    @property
    def uses_touch_angle(self) -> bool:
        return self.kind != "ua"


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial."""

    index: int
    experiment: str  # fingertip | envelop | transition
    controller: ControllerLabel
    obj: ObjectSpec
    location: float  # [m]
    distal_angle: float | None  # [rad]; None for the underactuated variant
    friction: float
    seed: int


@dataclass(frozen=True)
class RunnerConfig:
    """Timing of a trial (simulated seconds) and the controller configuration."""

    control_period: float = 0.004  # [s] one tick (250 Hz; 2 physics steps per tick): results
    # match 500 Hz (docs/experiments.md) at half the Python work per simulated second
    hold_time: float = 0.3  # [s] hold after the sequencer reports holding, before scoring
    max_time: float = 8.0  # [s] hard cap of one trial
    noise: bool = True  # sensor noise on top of quantisation (seeded per trial)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    scoring: ScoringConfig = field(default_factory=ScoringConfig)
    squeeze_torque: float | None = None  # [N*m] override of the request torque
    envelop_mimo_ratio: float = 0.3  # distal/proximal reference torques of enveloping MIMO
    params: GripperParams = DEFAULT_PARAMS  # the gripper (what-if studies change it here)


@dataclass
class TrialResult:
    index: int
    experiment: str
    controller: str
    object: str
    location_mm: float
    distal_angle_deg: float | None
    friction: float
    seed: int
    outcome: str  # sequencer outcome
    reason: str
    success: bool
    kind: str
    score_reason: str
    pose_change_deg: float | None
    torque_initial: float | None  # [N*m] at touch
    torque_final: float | None  # [N*m] at the end
    touch_time_s: float | None
    sim_s: float
    wall_s: float


CSV_FIELDS = [f for f in TrialResult.__dataclass_fields__]


def run_trial(spec: TrialSpec, config: RunnerConfig | None = None) -> TrialResult:
    """Run one trial to its end and score it.

    The trial is the daemon's tick without the clock: the supervisor of a sim driver, ticked
    through :func:`~seagrip.controllers.supervisor.run_tick`, with the grasp and the transition
    submitted as requests (the path the wire's requests take). Ground truth only scores.
    """
    from seagrip.drivers.sim import SimDriver

    from .scene import SceneSpec

    cfg = config or RunnerConfig()
    params = cfg.params
    ctrl = spec.controller
    ua = ctrl.kind == "ua"
    scene = SceneSpec(
        obj=spec.obj,
        location=spec.location,
        friction=spec.friction,
        variant="underactuated" if ua else "sea",
        ua_ratio=ctrl.ratio if ua else None,
    )
    wall0 = time.perf_counter()
    with SimDriver(
        scene, control_period=cfg.control_period, seed=spec.seed, noise=cfg.noise, params=params
    ) as driver:
        dt = driver.control_period
        supervisor = Supervisor(
            params,
            driver.motor_limits[0],
            driver.motor_limits[1],
            dt,
            grasp=cfg.grasp,
            open_pose=driver.open_pose_motor(),
            underactuated_ratio=ctrl.ratio if ua else None,
        )
        evaluator = driver.evaluator
        now = 0.0
        supervisor.start(driver.read(), now)
        reply = supervisor.apply(_request(spec, cfg), now)
        if not reply.ok:
            raise ConfigError("trial", f"the grasp request was refused: {reply.message}")
        trial = _TrialLog(ctrl)
        holding_since: float | None = None
        transition_done = ctrl.kind != "transition"
        for _ in range(int(round(cfg.max_time / dt))):
            now += dt
            out = run_tick(supervisor, driver, now)
            state = out.state
            if trial.record(out.events, state) and trial.touch_q is None:
                trial.touch_q = evaluator.joint_angles()
            phase = state.phase
            if phase == Phase.HOLD:
                if holding_since is None:
                    holding_since = now
                if now - holding_since >= cfg.hold_time:
                    if transition_done:
                        break
                    supervisor.apply(TransitionRequest(ctrl.ratio), now)
                    transition_done = True
                    holding_since = None
            elif phase in (Phase.RELEASE, Phase.IDLE, Phase.STOPPED, Phase.FAULT):
                break
            else:
                holding_since = None
        # the hand still holds (a transition that timed out keeps holding): judge by ground truth
        holding = supervisor.phase is Phase.HOLD
        score = score_grasp(
            evaluator, params, trial.touch_q, holding, cfg.scoring, smallest_width(spec.obj)
        )
        final_tau = trial.measured_torques(state.tau)
        sim_s = evaluator.time
    return TrialResult(
        index=spec.index,
        experiment=spec.experiment,
        controller=ctrl.label,
        object=spec.obj.name,
        location_mm=round(spec.location * 1000, 3),
        distal_angle_deg=(
            None if spec.distal_angle is None else round(math.degrees(spec.distal_angle), 3)
        ),
        friction=spec.friction,
        seed=spec.seed,
        outcome=trial.outcome or "none",
        reason=trial.reason or "",
        success=score.success,
        kind=score.kind if score.success else "failed",
        score_reason=score.reason,
        pose_change_deg=score.pose_change_deg,
        torque_initial=None if trial.touch_tau is None else torque_magnitude(trial.touch_tau),
        torque_final=torque_magnitude(final_tau),
        touch_time_s=trial.touch_t,
        sim_s=sim_s,
        wall_s=time.perf_counter() - wall0,
    )


class _TrialLog:
    """What a trial keeps of the supervisor's events: the touch and the last outcome."""

    def __init__(self, ctrl: ControllerLabel):
        self.ctrl = ctrl
        self.touch_q: np.ndarray | None = None  # [rad] true joint angles at touch
        self.touch_tau: np.ndarray | None = None  # [N*m] measured joint torques at touch
        self.touch_t: float | None = None  # [s]
        self.outcome: str | None = None
        self.reason: str | None = None

    def record(self, events, state) -> bool:
        """Take this tick's events; True on the tick of the touch."""
        touched = False
        for event in events:
            if event.kind == EventKind.TOUCH and self.touch_tau is None:
                self.touch_tau = self.measured_torques(state.tau)
                self.touch_t = event.t
                touched = True
            elif event.kind == EventKind.GRASP_DONE:
                self.outcome = event.details.get("outcome")
                self.reason = event.details.get("reason")
        return touched

    def measured_torques(self, tau) -> np.ndarray:
        """The four joint torques as measured; on the underactuated variant the distal torques
        are ``ratio x proximal`` by construction (one tendon), since no distal SEA measures them."""
        tau = np.array(tau, dtype=float)
        if self.ctrl.kind == "ua":
            tau[[1, 3]] = self.ctrl.ratio * tau[[0, 2]]
        return tau


def _request(spec: TrialSpec, cfg: RunnerConfig) -> GraspRequest:
    ctrl = spec.controller
    grasp_type = GraspType.ENVELOP if spec.experiment == "envelop" else GraspType.FINGERTIP
    distal = spec.distal_angle or 0.0
    if ctrl.kind in ("mimo", "transition"):
        ratio = cfg.envelop_mimo_ratio if grasp_type is GraspType.ENVELOP else 0.5
        return GraspRequest(grasp_type, Controller.MIMO, ratio, None, distal)
    return GraspRequest(grasp_type, Controller.TORQUE_RATIO, ctrl.ratio, cfg.squeeze_torque, distal)


# --- sweeps ---------------------------------------------------------------------------------


def _run_one(args: tuple[TrialSpec, RunnerConfig]) -> TrialResult:
    spec, cfg = args
    return run_trial(spec, cfg)


def run_trials(
    specs: list[TrialSpec],
    config: RunnerConfig | None = None,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[TrialResult]:
    """Run ``specs`` on ``jobs`` worker processes; results in the order of ``specs``."""
    cfg = config or RunnerConfig()
    results: list[TrialResult] = []
    total = len(specs)
    if progress:
        progress(0, total)
    work = [(s, cfg) for s in specs]
    if jobs <= 1:
        for k, item in enumerate(work, 1):
            results.append(_run_one(item))
            if progress:
                progress(k, total)
    else:
        ctx = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
        with ctx.Pool(processes=jobs) as pool:
            for k, res in enumerate(pool.imap_unordered(_run_one, work, chunksize=1), 1):
                results.append(res)
                if progress:
                    progress(k, total)
    results.sort(key=lambda r: r.index)
    return results


class ProgressBar:
    """A one-line progress bar on a stream (stderr by default)."""

    def __init__(self, label: str, stream=None, width: int = 30):
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.start = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        frac = done / total if total else 1.0
        filled = int(round(self.width * frac))
        elapsed = time.perf_counter() - self.start
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {done}/{total} {elapsed:5.1f} s")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


# --- outputs --------------------------------------------------------------------------------


def summarize(results: Iterable[TrialResult], labels: list[str]) -> dict:
    """The ``controllers`` section of ``summary.json`` (DESIGN section 6)."""
    by_label: dict[str, list[TrialResult]] = {label: [] for label in labels}
    for r in results:
        by_label.setdefault(r.controller, []).append(r)
    out = {}
    for label, rows in by_label.items():
        n = len(rows)
        outcomes = {k: 0.0 for k in KINDS}
        for r in rows:
            outcomes[r.kind] += 1
        successes = [r for r in rows if r.success]
        changes = [r.pose_change_deg for r in successes if r.pose_change_deg is not None]
        t_init = [r.torque_initial for r in successes if r.torque_initial is not None]
        t_final = [r.torque_final for r in successes if r.torque_final is not None]
        out[label] = {
            "trials": n,
            "success_rate": len(successes) / n if n else 0.0,
            "outcomes": {k: (v / n if n else 0.0) for k, v in outcomes.items()},
            "caged": (sum(1 for r in rows if r.score_reason == "caged") / n) if n else 0.0,
            "pose_change_deg_mean": _mean(changes),
            "torque_initial_mean": _mean(t_init),
            "torque_final_mean": _mean(t_final),
        }
    return out


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def write_outputs(
    out_dir: Path,
    scenario_name: str,
    experiment: str,
    labels: list[str],
    results: list[TrialResult],
    wall_s: float,
    jobs: int,
    seed: int,
    figures: bool = True,
) -> dict:
    """Write ``trials.csv``, ``summary.json`` and the figures; returns the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "trials.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for r in results:
            row = asdict(r)
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    summary = {
        "scenario": scenario_name,
        "experiment": experiment,
        "controllers": summarize(results, labels),
        "trials": len(results),
        "wall_s": round(wall_s, 3),
        "sim_s": round(sum(r.sim_s for r in results), 3),
        "jobs": jobs,
        "seed": seed,
        "cpu_count": os.cpu_count(),
    }
    if figures:
        from .report import write_figures

        paths = write_figures(out_dir / "figures", results, labels)
        summary["figures"] = [str(p.relative_to(out_dir)) for p in paths]
    with open(out_dir / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=2)
        fh.write("\n")
    return summary
