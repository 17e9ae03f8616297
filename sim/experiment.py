"""The experiment runner: the daemon's tick without the clock, over a sweep of trials.

One trial is the daemon's :class:`~seagrip.controllers.supervisor.Supervisor` over a
:class:`SimDriver` in lock-step (``read`` -> ``step`` -> ``write``), as fast as the machine
allows, with the grasp submitted as a request; then a ground-truth score
(:mod:`seagrip.sim.scoring`). A trial on the randomised bench carries its drawn nuisances
(:mod:`seagrip.sim.nuisance`): they go into the scene's physics and the sim driver's sensing and
actuation, never into the controller. Trials are independent and run in parallel worker
processes.

Outputs: ``trials.csv`` (one row per trial, the drawn nuisances in its ``nz_*`` columns),
``summary.json`` (:mod:`seagrip.sim.summary`) and ``figures/*.png``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.sequencer import GraspConfig
from seagrip.controllers.shell import run_for, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import (
    Code,
    Controller,
    EventKind,
    GraspRequest,
    GraspType,
    Phase,
    TransitionRequest,
)
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.scene import SceneSpec

from .disturbance import Held, disturb
from .nuisance import Nuisance
from .scoring import LimitWatch, between_fingers, score_grasp, smallest_width, torque_magnitude
from .trial import CSV_FIELDS, ControllerLabel, RunnerConfig, TrialResult, TrialSpec


def run_trial(spec: TrialSpec, config: RunnerConfig | None = None) -> TrialResult:
    """Run one trial to its end and score it.

    The trial is the daemon's tick without the clock: the supervisor of a sim driver, ticked
    through :func:`~seagrip.controllers.shell.run_for`, with the grasp and the transition
    submitted as requests (the path the wire's requests take). Ground truth only scores, and
    it alone judges: a sequencer that gives up opens the hand, the trial runs on until the
    hand is open, and the object is judged where that leaves it.
    """
    cfg = config or RunnerConfig()
    params = cfg.params
    ctrl = spec.controller
    nuisance = spec.nuisance
    scene = _scene(spec)
    imperfections = None if nuisance is None else nuisance.imperfections()
    wall0 = time.perf_counter()
    with SimDriver(
        scene, control_period=cfg.control_period, seed=spec.seed, noise=cfg.noise,
        params=params, imperfections=imperfections,
    ) as driver:  # fmt: skip
        supervisor = _supervisor(driver, spec, cfg)
        evaluator = driver.evaluator
        start_from_driver(supervisor, driver, 0.0)
        reply = supervisor.apply(_request(spec, cfg), 0.0)
        trial = _TrialLog(ctrl)
        seconds = cfg.max_time
        if not reply.ok:
            if reply.code != Code.CONTROLLER_ERROR:
                raise ConfigError("trial", f"the grasp request was refused: {reply.message}")
            # a plugin that fails to build: an error row
            trial.fault, seconds = {"code": reply.code, "message": reply.message}, 0.0
        watch = _TrialWatch(supervisor, evaluator, trial, LimitWatch(params, cfg.scoring), cfg,
                            smallest_width(spec.obj), spec.experiment)  # fmt: skip
        run = run_for(supervisor, driver, seconds, until=watch)
        state = supervisor.snapshot(0.0) if run.last is None else run.last.state
        score = watch.score()
        final_tau = trial.measured_torques(state.tau)
        sim_s = evaluator.time
        pushed = None
        if cfg.disturbance is not None and score.success:
            pushed = disturb(Held(driver, supervisor, run.now, cfg.scoring), cfg.disturbance)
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
        replicate=spec.replicate,
        seed=spec.seed,
        outcome=trial.outcome or "none",
        reason=trial.reason or "",
        gave_up=watch.gave_up,
        gave_up_while_held=watch.gave_up_while_held,
        held_before_transition=watch.held_before_transition,
        success=score.success and trial.fault is None,
        held=score.held,
        kind=score.kind,
        score_reason=score.reason,
        pose_change_deg=score.pose_change_deg,
        torque_initial=None if trial.touch_tau is None else torque_magnitude(trial.touch_tau),
        torque_final=torque_magnitude(final_tau),
        touch_time_s=trial.touch_t,
        sim_s=sim_s,
        wall_s=time.perf_counter() - wall0,
        nuisance=None if nuisance is None else nuisance.columns(spec.obj.shape, params),
        error="" if trial.fault is None else f"{trial.fault['code']}: {trial.fault['message']}",
        disturbance=pushed,
    )


def _supervisor(driver: SimDriver, spec: TrialSpec, cfg: RunnerConfig) -> Supervisor:
    """The daemon's supervisor for ``driver``, with the trial's grasp configuration."""
    ctrl = spec.controller
    low, high = driver.motor_limits
    return Supervisor(
        cfg.params, low, high, driver.control_period,
        grasp=_calibrated(_for_label(cfg.grasp, ctrl), spec.nuisance),
        open_pose=driver.open_pose_motor(),
        underactuated_ratio=ctrl.ratio if ctrl.kind == "ua" else None,
    )  # fmt: skip


def _for_label(grasp: GraspConfig, ctrl: ControllerLabel) -> GraspConfig:
    """``grasp`` as the label runs it: ``mimo-paper`` is eq. 2-4 exactly (no yielding pose)."""
    if ctrl.kind != "mimo-paper" or grasp.mimo.yield_band is None:
        return grasp
    return replace(grasp, mimo=replace(grasp.mimo, yield_band=None))


def _scene(spec: TrialSpec) -> SceneSpec:
    """The trial's scene: its object, place and pads, on the variant its controller needs, with
    the bench's drawn nuisances."""
    ctrl = spec.controller
    ua = ctrl.kind == "ua"
    scene = SceneSpec(
        obj=spec.obj,
        location=spec.location,
        friction=spec.friction,
        variant="underactuated" if ua else "sea",
        ua_ratio=ctrl.ratio if ua else None,
    )
    return scene if spec.nuisance is None else spec.nuisance.scene(scene)


def _calibrated(grasp: GraspConfig, nuisance: Nuisance | None) -> GraspConfig:
    """``grasp`` with the bench's calibrated tendon compliance where it leaves it open: a
    calibrated bench knows its nominal cable stretch (0 on the ideal bench, which has none)."""
    if grasp.tendon_compliance is not None:
        return grasp
    return replace(grasp, tendon_compliance=0.0 if nuisance is None else nuisance.cable_stretch)


class _TrialWatch:
    """What a trial looks at after every tick (the ``until`` of :func:`run_for`): the touch
    and the outcome (``trial``), whether a joint bears on a limit from the touch on
    (``limits``), the transition to request after ``hold_time`` of holding, and what ground
    truth saw when the sequencer gave up (``gave_up``, ``gave_up_while_held``) or a transition
    began (``held_before_transition``); True ends the trial (held long enough, the hand open
    again, stopped or in fault)."""

    def __init__(self, supervisor, evaluator, trial: _TrialLog, limits: LimitWatch, cfg,
                 width: float, experiment: str):  # fmt: skip
        self.supervisor, self.evaluator = supervisor, evaluator
        self.trial, self.limits, self.cfg = trial, limits, cfg
        self.width, self.experiment = width, experiment  # [m] the object's smallest width
        self.holding_since: float | None = None
        self.transition_done = trial.ctrl.kind != "transition"
        self.gave_up = False
        self.gave_up_while_held = False
        # a transition trial whose fingertip grasp never held counts as not held before it
        self.held_before_transition: bool | None = None if self.transition_done else False

    def __call__(self, out, now: float) -> bool:
        state, trial = out.state, self.trial
        if trial.record(out.events, state) and trial.touch_q is None:
            trial.touch_q = self.evaluator.joint_angles()
        if trial.touch_q is not None:  # from the touch on: did a joint bear on a limit?
            self.limits.observe(self.evaluator)
        phase = state.phase
        if phase == Phase.RELEASE:
            if not self.gave_up:  # the runner never asks for a release: the sequencer gave up
                self.gave_up = True
                self.gave_up_while_held = between_fingers(
                    self.evaluator, self.cfg.params, self.width, self.cfg.scoring
                )
            return False
        if phase in _ENDS:
            return True
        if phase != Phase.HOLD:
            self.holding_since = None
            return False
        if self.holding_since is None:
            self.holding_since = now
        if now - self.holding_since < self.cfg.hold_time:
            return False
        if self.transition_done:
            return True
        self.held_before_transition = self.score().kind in _HELD_AT_REST
        reply = self.supervisor.apply(TransitionRequest(trial.ctrl.ratio), now)
        if not reply.ok:
            raise ConfigError("trial", f"the transition request was refused: {reply.message}")
        self.transition_done = True
        self.holding_since = None
        return False

    def score(self):
        """The ground-truth score of the hand as it is now."""
        return score_grasp(
            self.evaluator, self.cfg.params, self.trial.touch_q, self.cfg.scoring, self.width,
            experiment=self.experiment, bore_on_limit=self.limits.bore,
        )  # fmt: skip


_HELD_AT_REST = ("fingertip", "enveloping", "joint_limit")
_ENDS = (Phase.IDLE, Phase.STOPPED, Phase.FAULT)


class _TrialLog:
    """What a trial keeps of the supervisor's events: the touch and the last outcome."""

    def __init__(self, ctrl: ControllerLabel):
        self.ctrl = ctrl
        self.touch_q: np.ndarray | None = None  # [rad] true joint angles at touch
        self.touch_tau: np.ndarray | None = None  # [N*m] measured joint torques at touch
        self.touch_t: float | None = None  # [s]
        self.outcome: str | None = None
        self.reason: str | None = None
        self.fault: dict[str, str] | None = None  # the supervisor's fault: code, message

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
            elif event.kind == EventKind.FAULT and self.fault is None:
                self.fault = {k: str(event.details.get(k, "")) for k in ("code", "message")}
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
    if ctrl.kind == "plugin":
        return GraspRequest(grasp_type, ctrl.label, 0.5, None, distal)
    if ctrl.kind in ("mimo", "mimo-paper", "transition"):
        ratio = cfg.envelop_mimo_ratio if grasp_type is GraspType.ENVELOP else 0.5
        return GraspRequest(grasp_type, Controller.MIMO, ratio, None, distal)
    return GraspRequest(grasp_type, Controller.TORQUE_RATIO, ctrl.ratio, cfg.squeeze_torque, distal)


# --- outputs --------------------------------------------------------------------------------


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
    *,
    replicates: int | None = None,
    nuisance: dict | str | None = None,
) -> dict:
    """Write ``trials.csv``, ``summary.json`` and the figures; returns the summary.

    ``replicates``: of the sweep (default: counted from ``results``); ``nuisance``: what the
    trials were drawn from (:meth:`Scenario.nuisance_description
    <seagrip.sim.scenario.Scenario.nuisance_description>`; default: ``"ideal"`` when no trial
    has drawn nuisances, else None, unknown).
    """
    from .summary import comparisons, summarize

    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "trials.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for r in results:
            writer.writerow({k: ("" if v is None else v) for k, v in r.row().items()})
    if replicates is None:
        replicates = 1 + max((r.replicate for r in results), default=0)
    if nuisance is None and all(r.nuisance is None for r in results):
        nuisance = "ideal"
    summary = {
        "scenario": scenario_name,
        "experiment": experiment,
        "controllers": summarize(results, labels),
        "comparisons": comparisons(results, labels),
        "trials": len(results),
        "replicates": replicates,
        "nuisance": nuisance,
        "wall_s": round(wall_s, 3),
        "sim_s": round(sum(r.sim_s for r in results), 3),
        "jobs": jobs,
        "seed": seed,
        "cpu_count": os.cpu_count(),
    }
    if figures:
        from .report import write_figures

        paths = write_figures(
            out_dir / "figures", results, labels, summary=summary, title=scenario_name
        )
        summary["figures"] = [str(p.relative_to(out_dir)) for p in paths]
    with open(out_dir / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=2)
        fh.write("\n")
    return summary
