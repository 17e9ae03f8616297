"""``seagrip tune``: the MIMO gains and the sequencer's thresholds, tuned on a development scenario.

One **evaluation** runs every MIMO trial of the scenario (``mimo``, and ``mimo-then-R`` of a
transition scenario; with its replicates and nuisances) under one candidate grasp
configuration, through an executor (local processes or Ray). Every evaluation runs the same
trials with the same seeds, so candidates are compared on the very same draws.

**Objective** (minimised), success first, then pose change, at matched torque::

    J = (1 - S) + (1 / n) * P / (P + 1 deg)

``S``: the success rate over the ``n`` trials; ``P``: the mean pose change [deg] of the
successful trials. The pose term is below ``1 / n``, so one more success always outweighs any
pose change. **Matched torque** is a constraint: the mean final torque norm ``T`` of the
successful trials must stay within ``torque_tolerance`` (relative) of a reference ``T_ref``;
optuna's TPE sampler handles the constraint, and the best evaluation is the feasible one with
the lowest ``J`` (no feasible one: the least violating). Gains that buy successes by squeezing
harder do not count. ``torque_target`` sets ``T_ref``:

* ``"start"`` (default): the final torque of the starting (hand-scaled) configuration, which is
  always the first evaluation: tuned gains grasp as firmly as the ones they replace;
* ``"baselines"``: the mean final torque of the scenario's fixed-torque-ratio baselines
  (``ftr-R``, successful trials, the same seeds), run once: MIMO tuned to grasp as firmly as the
  controllers it is compared with;
* a number [N*m].

**Search space** (:func:`search_space`): the baselines ``b1..b6`` (log, /4..x4 around the
start), the off-diagonal weights ``w2`` and ``w4`` (log, up to 1; ``w1`` and ``w3`` stay: scaling
them is the same as scaling the baselines), the reference torque ramp, and the thresholds of the
touch and settle detectors. The thresholds are the sequencer's, shared by every controller.

**Outputs** in the study directory: ``study.db`` (optuna's SQLite storage: a run stopped at any
point resumes where it stopped, and a larger ``budget`` extends it), ``evaluations.csv`` (one
row per finished evaluation) and ``best.toml`` (a ``[grasp]`` table, see
:mod:`seagrip.sim.gains`), both rewritten after every evaluation.

The paper's sweeps are the test set: tuning on a ``paper-*`` scenario, or on one that shares a
condition with them, is refused unless explicitly allowed.
"""

from __future__ import annotations

import csv
import hashlib
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.sequencer import GraspConfig
from seagrip.controllers.statistics import wilson_interval

from .executor import TrialExecutor
from .experiment import RunnerConfig, TrialResult, TrialSpec
from .gains import apply_gains, gains_table, gains_toml
from .scenario import SCENARIO_DIR, Scenario, load_scenario

POSE_SCALE_DEG = 1.0  # [deg] P0 of the pose term P / (P + P0)
DEFAULT_TORQUE_TOLERANCE = 0.1  # relative band around the reference torque
TORQUE_TARGETS = ("start", "baselines")  # or a number [N*m]
STUDY_NAME = "seagrip-tune"
MIMO_KINDS = ("mimo", "transition")  # controller kinds whose gains are tuned


@dataclass(frozen=True)
class Param:
    """One tuned number: ``mimo.b1`` .. ``mimo.b6``, ``mimo.w2``, ``mimo.w4``,
    ``mimo.ramp_time`` or a :class:`GraspConfig` field; searched in ``[low, high]``."""

    name: str
    low: float
    high: float
    log: bool = True

    def value(self, config: GraspConfig) -> float:
        """This parameter's value in ``config``."""
        group, _, key = self.name.partition(".")
        if group != "mimo":
            return float(getattr(config, self.name))
        if key == "ramp_time":
            return float(config.mimo.ramp_time)
        vector = config.mimo.baselines if key[0] == "b" else config.mimo.weights
        return float(vector[int(key[1:]) - 1])


# name -> (factor below and above the start value, log scale, absolute cap or None)
_RANGES: dict[str, tuple[float, bool, float | None]] = {
    **{f"mimo.b{i}": (4.0, True, None) for i in range(1, 7)},
    "mimo.w2": (4.0, True, 1.0),  # coupling to the other joints, at most the own weight
    "mimo.w4": (4.0, True, 1.0),
    "mimo.ramp_time": (3.0, True, None),
    "touch_band": (3.0, True, None),  # [rad] touch: proximal angles still within this ...
    "touch_dwell": (3.0, True, None),  # [s] ... for this long
    "touch_torque_fraction": (1.5, False, 0.98),  # ... while pulling this x approach torque
    "settle_torque_band": (3.0, True, None),  # [N*m] settled: torques within this ...
    "settle_angle_band": (3.0, True, None),  # [rad] ... angles within this ...
    "settle_dwell": (3.0, True, None),  # [s] ... for this long
}
_TRANSITION_RANGES: dict[str, tuple[float, bool, float | None]] = {
    "transition_pull_ratio": (2.0, False, 1.0),  # distal/proximal ratio of the pull-in
    "transition_pull_torque": (2.0, True, None),  # [N*m] its proximal torque
    "transition_pull_time": (2.0, True, None),  # [s] its longest time
    "transition_torque": (2.0, True, None),  # [N*m] proximal torque of the final grasp
}
_RANGES.update(_TRANSITION_RANGES)
GROUPS: dict[str, tuple[str, ...]] = {
    "mimo": tuple(n for n in _RANGES if n.startswith("mimo.")),
    "thresholds": tuple(
        n for n in _RANGES if not n.startswith("mimo.") and n not in _TRANSITION_RANGES
    ),
    "transition": tuple(_TRANSITION_RANGES),
}


def search_space(base: GraspConfig, names: Sequence[str] | None = None) -> list[Param]:
    """The parameters named (names, or the groups ``mimo`` and ``thresholds``; default all),
    each ranging around its value in ``base``. Raises ConfigError("params") on an unknown name."""
    wanted: list[str] = []
    for name in names or ("mimo", "thresholds"):
        members = GROUPS.get(name, (name,))
        for member in members:
            if member not in _RANGES:
                valid = ", ".join([*GROUPS, *_RANGES])
                raise ConfigError("params", f"unknown parameter {name!r}; valid: {valid}")
            if member not in wanted:
                wanted.append(member)
    space = []
    for name in wanted:
        factor, log, cap = _RANGES[name]
        start = Param(name, 0.0, 0.0).value(base)
        low, high = start / factor, start * factor
        if cap is not None:
            high = max(min(high, cap), start)
        space.append(Param(name, low, high, log))
    return space


def candidate(base: GraspConfig, values: dict[str, float]) -> GraspConfig:
    """``base`` with the parameters' ``values`` (by :class:`Param` name)."""
    return apply_gains(base, _table(base, values))


def _table(base: GraspConfig, values: dict[str, float]) -> dict[str, Any]:
    table: dict[str, Any] = {k: v for k, v in values.items() if not k.startswith("mimo.")}
    b, w = list(base.mimo.baselines), list(base.mimo.weights)
    mimo: dict[str, Any] = {}
    for name, value in values.items():
        key = name.removeprefix("mimo.")
        if key == name:
            continue
        if key == "ramp_time":
            mimo["ramp_time"] = value
        elif key[0] == "b":
            b[int(key[1:]) - 1] = value
        else:
            w[int(key[1:]) - 1] = value
    table["mimo"] = {"b": b, "w": w, **mimo}
    return table


# --- the test set is not tuned on ---------------------------------------------------------


def _object_key(obj) -> tuple:
    return (obj.shape, obj.diameter, obj.size_x, obj.size_y, obj.sides, round(obj.yaw, 9))


def _cell(spec: TrialSpec) -> tuple:
    angle = None if spec.distal_angle is None else round(spec.distal_angle, 9)
    return (spec.experiment, _object_key(spec.obj), round(spec.location, 9), angle, spec.friction)


def conflicts_with_test_set(scenario: Scenario, source: str) -> list[str]:
    """Why tuning on this scenario would tune on the test set: it is a paper sweep, or its
    conditions (experiment, object geometry, location, touch angle, friction) meet theirs."""
    test_files = sorted(SCENARIO_DIR.glob("paper-*.toml"))
    path = Path(source)
    if any(source == f.stem for f in test_files) or (
        path.is_file() and any(path.resolve() == f.resolve() for f in test_files)
    ):
        return [f"{source} is one of the paper's sweeps (the test set)"]
    test_cells: dict[tuple, str] = {}
    for test_file in test_files:
        for spec in load_scenario(test_file).trials(0, replicates=1):
            test_cells.setdefault(_cell(spec), test_file.stem)
    shared = []
    for spec in scenario.trials(0, replicates=1):
        where = test_cells.get(_cell(spec))
        if where is not None:
            angle = "-" if spec.distal_angle is None else f"{math.degrees(spec.distal_angle):g}"
            shared.append(
                f"{spec.obj.name} at {spec.location * 1000:g} mm, touch {angle} deg, "
                f"friction {spec.friction:g} is a condition of {where}"
            )
    return sorted(set(shared))


# --- one evaluation -------------------------------------------------------------------------


@dataclass(frozen=True)
class Score:
    """What an evaluation measured over its MIMO trials."""

    trials: int
    successes: int
    pose_change_deg: float | None  # mean over the successful trials
    torque_final: float | None  # [N*m] mean final torque norm over the successful trials

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    @property
    def objective(self) -> float:
        """``J`` of the module docstring (lower is better)."""
        n = max(self.trials, 1)
        if self.pose_change_deg is None:
            return 1.0 - self.success_rate + 1.0 / n
        p = self.pose_change_deg
        return 1.0 - self.success_rate + p / (p + POSE_SCALE_DEG) / n


def score(results: Sequence[TrialResult]) -> Score:
    """The :class:`Score` of one evaluation's trials."""
    held = [r for r in results if r.success]
    poses = [r.pose_change_deg for r in held if r.pose_change_deg is not None]
    torques = [r.torque_final for r in held if r.torque_final is not None]
    return Score(
        trials=len(results),
        successes=len(held),
        pose_change_deg=sum(poses) / len(poses) if poses else None,
        torque_final=sum(torques) / len(torques) if torques else None,
    )


def torque_violation(torque: float | None, reference: float, tolerance: float) -> float:
    """How far ``torque`` is outside ``reference x (1 +- tolerance)``, relative (<= 0: inside)."""
    if torque is None:
        return 1.0
    return abs(torque / reference - 1.0) - tolerance


# --- the study ------------------------------------------------------------------------------


@dataclass
class TuneSettings:
    """What a study is made of; a resumed study must have been made of the same."""

    scenario: Scenario
    source: str  # the scenario's name or path, as given
    budget: int  # evaluations in the study, the hand-scaled one included
    seed: int | None = None  # base seed of the trials (default the scenario's); sampler seed
    replicates: int | None = None  # default the scenario's
    params: Sequence[str] | None = None  # names or groups (default all)
    torque_tolerance: float = DEFAULT_TORQUE_TOLERANCE
    torque_target: str | float = "start"  # T_ref: "start", "baselines" or [N*m]
    base: GraspConfig | None = None  # start (default the scenario's grasp configuration)
    allow_test_set: bool = False

    def check(self) -> None:
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ConfigError("budget", f"must be an integer >= 1, got {self.budget!r}")
        if not (math.isfinite(self.torque_tolerance) and 0 < self.torque_tolerance <= 1):
            raise ConfigError(
                "torque_tolerance", f"must be in (0, 1], got {self.torque_tolerance!r}"
            )
        target = self.torque_target
        if isinstance(target, str):
            if target not in TORQUE_TARGETS:
                raise ConfigError(
                    "torque_target", f"{target!r} is not one of {list(TORQUE_TARGETS)} or N*m"
                )
        elif isinstance(target, bool) or not (
            isinstance(target, int | float) and math.isfinite(target) and 0 < target <= 10
        ):
            raise ConfigError("torque_target", f"must be in (0, 10] N*m, got {target!r}")
        if self.seed is not None and (not isinstance(self.seed, int) or self.seed < 0):
            raise ConfigError("seed", f"must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class TuneOutcome:
    """The best evaluation and the hand-scaled one, from the whole study."""

    best_number: int
    best: Score
    best_values: dict[str, float]
    default: Score
    torque_reference: float
    torque_reference_source: str
    evaluations: int
    best_toml: Path
    evaluations_csv: Path
    test_set_conflicts: list[str]


class TuneStudy:
    """A study made ready: the settings checked, the trials listed, the study opened (or
    resumed) in ``out_dir``; :meth:`run` evaluates up to the budget.

    Raises :class:`ConfigError` naming the field for bad settings, a test-set scenario, a
    scenario without MIMO trials, or a study of other settings in ``out_dir``, before anything
    runs. ``note(text)``: what a user should see (the warning when tuning on test conditions is
    allowed)."""

    def __init__(
        self,
        settings: TuneSettings,
        out_dir: str | Path,
        note: Callable[[str], None] | None = None,
    ):
        try:
            import optuna
        except ImportError:
            raise ConfigError("tune", "needs optuna: pip install 'seagrip[tune]'") from None
        self._optuna = optuna
        settings.check()
        self.settings = settings
        scenario = settings.scenario
        self.conflicts = conflicts_with_test_set(scenario, settings.source)
        if self.conflicts and not settings.allow_test_set:
            listed = "; ".join(self.conflicts[:3])
            if len(self.conflicts) > 3:
                listed += f"; and {len(self.conflicts) - 3} more"
            raise ConfigError(
                "scenario",
                f"tuning here would tune on the test set: {listed}. Tune on a development "
                "scenario (sim/scenarios/dev-*.toml), or pass --allow-test-set to do it anyway",
            )
        if self.conflicts and note:
            note(
                f"WARNING: tuning on {len(self.conflicts)} condition(s) of the paper's test set "
                "(--allow-test-set): results on those sweeps are no longer held-out evidence"
            )
        self.base = settings.base or scenario.grasp
        self.space = search_space(self.base, settings.params)
        seed = scenario.seed if settings.seed is None else settings.seed
        self.specs = [
            s
            for s in scenario.trials(seed, replicates=settings.replicates)
            if s.controller.kind in MIMO_KINDS
        ]
        if not self.specs:
            raise ConfigError(
                "scenario", f"{scenario.name} has no MIMO controller (mimo, mimo-then-R)"
            )
        self.baseline_specs = [
            s for s in scenario.trials(seed, replicates=settings.replicates)
            if s.controller.kind == "ftr"
        ]  # fmt: skip
        if settings.torque_target == "baselines" and not self.baseline_specs:
            raise ConfigError(
                "torque_target", f"{scenario.name} has no fixed-ratio baseline (ftr-R) to match"
            )
        signature = _signature(
            self.specs, self.base, self.space, settings.torque_tolerance, settings.torque_target
        )

        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        storage = f"sqlite:///{(self.out / 'study.db').resolve()}"
        study = optuna.create_study(
            study_name=STUDY_NAME, storage=storage, sampler=optuna.samplers.TPESampler(seed=seed),
            direction="minimize", load_if_exists=True,
        )  # fmt: skip
        stored = study.user_attrs.get("signature")
        if stored is None:
            study.set_user_attr("signature", signature)
            study.set_user_attr("scenario", scenario.name)
            study.set_user_attr("seed", seed)
            study.set_user_attr("torque_tolerance", settings.torque_tolerance)
            target = settings.torque_target
            if not isinstance(target, str):
                study.set_user_attr("torque_reference", float(target))
                study.set_user_attr("torque_reference_source", f"{float(target):g} N*m, given")
            study.set_user_attr("space", [[p.name, p.low, p.high, p.log] for p in self.space])
        elif stored != signature:
            raise ConfigError(
                "out",
                f"{self.out} holds a study of other trials, gains or search space (scenario "
                f"{study.user_attrs.get('scenario')!r}, seed {study.user_attrs.get('seed')}); "
                "use another directory",
            )
        kept = (optuna.trial.TrialState.WAITING, optuna.trial.TrialState.COMPLETE)
        if not any(t.user_attrs.get("role") == "start" for t in study.get_trials(states=kept)):
            start = {p.name: p.value(self.base) for p in self.space}
            study.enqueue_trial(start, user_attrs={"role": "start"})
        self.study = study

    @property
    def done(self) -> int:
        """Finished evaluations in the study."""
        complete = self._optuna.trial.TrialState.COMPLETE
        return len(self.study.get_trials(deepcopy=False, states=(complete,)))

    def best_note(self) -> str:
        """The best evaluation so far, in a few words (for a progress bar)."""
        complete = self._optuna.trial.TrialState.COMPLETE
        trials = self.study.get_trials(deepcopy=False, states=(complete,))
        if not trials:
            return ""
        best = _score_of(best_trial(trials))
        return f"best: {best.successes}/{best.trials} held, {_fmt(best.pose_change_deg, 'deg')}"

    def run(
        self, executor: TrialExecutor, progress: Callable[[int, int], None] | None = None
    ) -> TuneOutcome:
        """Evaluate through ``executor`` until the study holds ``budget`` evaluations (none if
        it does already); ``progress(done, budget)`` after each. The outputs are rewritten
        after every evaluation."""
        budget = self.settings.budget
        done = self.done
        if progress:
            progress(min(done, budget), budget)
        needs_baselines = self.settings.torque_target == "baselines"
        if done < budget and needs_baselines and "torque_reference" not in self.study.user_attrs:
            self._reference_from_baselines(executor)
        while done < budget:
            self.study.optimize(lambda t: self._evaluate(t, executor), n_trials=1, catch=())
            done = self.done
            self._write_outputs()
            if progress:
                progress(done, budget)
        return self._write_outputs()

    def _reference_from_baselines(self, executor: TrialExecutor) -> None:
        specs = self.baseline_specs
        config = RunnerConfig(grasp=self.base)
        baselines = score(executor.map(specs, config))
        if baselines.torque_final is None:
            raise ConfigError("torque_target", "the fixed-ratio baselines hold nothing here")
        labels = sorted({s.controller.label for s in specs})
        self.study.set_user_attr("torque_reference", baselines.torque_final)
        self.study.set_user_attr(
            "torque_reference_source",
            f"the fixed-ratio baselines ({', '.join(labels)}; {baselines.successes}/"
            f"{baselines.trials} held)",
        )

    def _evaluate(self, trial, executor: TrialExecutor) -> float:
        values = {p.name: trial.suggest_float(p.name, p.low, p.high, log=p.log) for p in self.space}
        config = RunnerConfig(grasp=candidate(self.base, values))
        wall0 = time.perf_counter()
        evaluation = score(executor.map(self.specs, config))
        reference = self.study.user_attrs.get("torque_reference")
        if reference is None:
            if trial.user_attrs.get("role") != "start":
                raise ConfigError("out", "the study has no reference evaluation; start anew")
            if evaluation.torque_final is None:
                raise ConfigError(
                    "scenario",
                    f"the starting gains hold nothing on {self.settings.scenario.name}: "
                    "no torque to match",
                )
            reference = evaluation.torque_final
            self.study.set_user_attr("torque_reference", reference)
            self.study.set_user_attr("torque_reference_source", "the starting gains")
        violation = torque_violation(
            evaluation.torque_final, reference, self.settings.torque_tolerance
        )
        for key, value in (
            ("trials", evaluation.trials),
            ("successes", evaluation.successes),
            ("pose_change_deg_mean", evaluation.pose_change_deg),
            ("torque_final_mean", evaluation.torque_final),
            ("torque_violation", violation),
            ("wall_s", round(time.perf_counter() - wall0, 3)),
        ):
            trial.set_user_attr(key, value)
        trial.set_constraint("torque_violation", violation)  # feasible: <= 0
        return evaluation.objective

    def _write_outputs(self) -> TuneOutcome:
        return _write_outputs(
            self.study, self.space, self.base, self.out / "evaluations.csv",
            self.out / "best.toml", self.conflicts,
        )  # fmt: skip


def tune(
    settings: TuneSettings,
    out_dir: str | Path,
    executor: TrialExecutor,
    progress: Callable[[int, int], None] | None = None,
    note: Callable[[str], None] | None = None,
) -> TuneOutcome:
    """Run (or resume) the study in ``out_dir`` up to ``settings.budget`` evaluations
    (:class:`TuneStudy`, then :meth:`TuneStudy.run`)."""
    return TuneStudy(settings, out_dir, note).run(executor, progress)


def _signature(specs, base: GraspConfig, space: list[Param], *torque) -> str:
    text = repr((specs, base, space, *torque))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _score_of(trial) -> Score:
    a = trial.user_attrs
    return Score(a["trials"], a["successes"], a["pose_change_deg_mean"], a["torque_final_mean"])


def best_trial(trials: Sequence) -> Any:
    """The feasible evaluation (torque matched) with the lowest objective, the earlier on a
    tie; with none feasible, the least violating."""
    feasible = [t for t in trials if t.user_attrs.get("torque_violation", 1.0) <= 0]
    if feasible:
        return min(feasible, key=lambda t: (t.value, t.number))
    return min(trials, key=lambda t: (t.user_attrs.get("torque_violation", 1.0), t.number))


def _write_outputs(study, space, base, out_csv: Path, out_toml: Path, conflicts) -> TuneOutcome:
    import optuna

    trials = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    trials = sorted(trials, key=lambda t: t.number)
    names = [p.name for p in space]
    fields = [
        "evaluation", *names, "trials", "successes", "success_rate", "success_ci95_low",
        "success_ci95_high", "pose_change_deg_mean", "torque_final_mean", "torque_reference",
        "torque_violation", "feasible", "objective", "wall_s",
    ]  # fmt: skip
    tmp = out_csv.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for t in trials:
            s = _score_of(t)
            low, high = wilson_interval(s.successes, s.trials)
            row = {
                "evaluation": t.number,
                **{n: t.params.get(n) for n in names},
                "trials": s.trials,
                "successes": s.successes,
                "success_rate": s.success_rate,
                "success_ci95_low": low,
                "success_ci95_high": high,
                "pose_change_deg_mean": s.pose_change_deg,
                "torque_final_mean": s.torque_final,
                "torque_reference": study.user_attrs["torque_reference"],
                "torque_violation": t.user_attrs["torque_violation"],
                "feasible": t.user_attrs["torque_violation"] <= 0,
                "objective": t.value,
                "wall_s": t.user_attrs.get("wall_s"),
            }
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    tmp.replace(out_csv)
    start = next(t for t in trials if t.user_attrs.get("role") == "start")
    best = best_trial(trials)
    reference = study.user_attrs["torque_reference"]
    source = study.user_attrs["torque_reference_source"]
    chosen = candidate(base, dict(best.params))
    keys = [n for n in names if not n.startswith("mimo.")]
    bs, ds = _score_of(best), _score_of(start)
    comments = [
        f"seagrip tune: evaluation {best.number}, the best of {len(trials)} on "
        f"{study.user_attrs['scenario']} (seed {study.user_attrs['seed']}, {bs.trials} MIMO "
        "trials each)",
        f"  success {bs.successes}/{bs.trials}, pose change {_fmt(bs.pose_change_deg, 'deg')}, "
        f"final torque {_fmt(bs.torque_final, 'N*m')}",
        f"  hand-scaled start: success {ds.successes}/{ds.trials}, pose change "
        f"{_fmt(ds.pose_change_deg, 'deg')}, final torque {_fmt(ds.torque_final, 'N*m')}",
        f"  torque matched to {reference:.4f} N*m within "
        f"{study.user_attrs['torque_tolerance']:.0%}: {source}"
        + ("" if best.user_attrs["torque_violation"] <= 0 else " (NOT MET by any evaluation)"),
        "A [grasp] table: paste it into a scenario file or seagripd's config, or pass this",
        "file to `seagrip experiment run SCENARIO --gains FILE`.",
    ]
    if conflicts:
        comments.insert(1, "  WARNING: tuned on conditions of the paper's test set")
    tmp = out_toml.with_suffix(".toml.tmp")
    tmp.write_text(gains_toml(gains_table(chosen, keys), comments))
    tmp.replace(out_toml)
    return TuneOutcome(
        best_number=best.number,
        best=bs,
        best_values=dict(best.params),
        default=ds,
        torque_reference=reference,
        torque_reference_source=source,
        evaluations=len(trials),
        best_toml=out_toml,
        evaluations_csv=out_csv,
        test_set_conflicts=list(conflicts),
    )


def _fmt(value: float | None, unit: str) -> str:
    return "-" if value is None else f"{value:.4f} {unit}"


def format_outcome(outcome: TuneOutcome) -> str:
    """A short human-readable account of a study."""
    b, d = outcome.best, outcome.default
    rows = [
        f"{'':<22}{'success':>12}{'pose chg':>12}{'|tau| end':>12}",
        f"{'hand-scaled (eval 0)':<22}{d.successes:>6}/{d.trials:<5}"
        f"{_fmt(d.pose_change_deg, 'deg'):>12}{_fmt(d.torque_final, ''):>12}",
        f"{'best (eval ' + str(outcome.best_number) + ')':<22}{b.successes:>6}/{b.trials:<5}"
        f"{_fmt(b.pose_change_deg, 'deg'):>12}{_fmt(b.torque_final, ''):>12}",
        f"final torque matched to {outcome.torque_reference:.4f} N*m: "
        f"{outcome.torque_reference_source}",
        f"{outcome.evaluations} evaluations; {outcome.best_toml}, {outcome.evaluations_csv}",
    ]
    return "\n".join(rows)


def stderr_note(text: str) -> None:
    print(text, file=sys.stderr)


__all__ = [
    "GROUPS",
    "Param",
    "Score",
    "TuneOutcome",
    "TuneSettings",
    "TuneStudy",
    "best_trial",
    "candidate",
    "format_outcome",
    "score",
    "search_space",
    "conflicts_with_test_set",
    "torque_violation",
    "tune",
]
