"""``seagrip tune``: a controller's parameters tuned on a development scenario.

The controller is MIMO (``--controller mimo``, the default: its gains and the sequencer's
thresholds) or a plugin controller (``--controller NAME``: the numeric keys of its
``[grasp.NAME]`` table). The search space and its bounds are in :mod:`seagrip.sim.tune_space`.

One **evaluation** runs every trial of the tuned controller in the scenario (for MIMO ``mimo``,
and ``mimo-then-R`` of a transition scenario; for a plugin its label; with the replicates and
nuisances) under one candidate grasp configuration, through an executor (local processes or
Ray). Every evaluation runs the same trials with the same seeds, so candidates are compared on
the very same draws.

**Objective** (minimised), success first, then pose change, at matched torque::

    J = (1 - S) + (1 / n) * P / (P + 1 deg)

``S``: the success rate over the ``n`` trials; ``P``: the mean pose change [deg] of the
successful trials. The pose term is below ``1 / n``, so one more success always outweighs any
pose change. **Matched torque** is a constraint: the mean final torque norm ``T`` of the
successful trials must stay within ``torque_tolerance`` (relative) of a reference ``T_ref``;
optuna's TPE sampler handles the constraint, and the best evaluation is the feasible one with
the lowest ``J`` (no feasible one: the least violating). Parameters that buy successes by
squeezing harder do not count. ``torque_target`` sets ``T_ref``:

* ``"start"`` (default): the final torque of the starting configuration, which is always the
  first evaluation: tuned parameters grasp as firmly as the ones they replace;
* ``"baselines"``: the mean final torque of the scenario's fixed-torque-ratio baselines
  (``ftr-R``, successful trials, the same seeds), run once: tuned to grasp as firmly as the
  controllers it is compared with;
* ``"mimo"`` (a plugin only): the mean final torque of the scenario's MIMO trials under the
  starting configuration, run once: the plugin tuned to grasp as firmly as MIMO;
* a number [N*m].

**Outputs** in the study directory: ``study.db`` (optuna's SQLite storage: a run stopped at any
point resumes where it stopped, and a larger ``budget`` extends it), ``evaluations.csv`` (one
row per finished evaluation) and ``best.toml`` (a ``[grasp]`` table, with ``[grasp.NAME]`` for a
plugin, see :mod:`seagrip.sim.gains`), both rewritten after every evaluation
(:mod:`seagrip.sim.tune_results`).

The paper's sweeps are the test set: tuning on a ``paper-*`` scenario, or on one that shares a
condition with them, is refused unless explicitly allowed.
"""

from __future__ import annotations

import hashlib
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.registry import ControllerError, default_registry
from seagrip.controllers.sequencer import GraspConfig

from .executor import TrialExecutor
from .experiment import RunnerConfig, TrialSpec
from .scenario import SCENARIO_DIR, Scenario, load_scenario
from .tune_results import (  # noqa: F401 - re-exported: the public API of tune
    Score,
    TuneOutcome,
    best_trial,
    format_outcome,
    score,
    torque_violation,
    write_outputs,
)
from .tune_space import GROUPS, MIMO, Param, candidate, search_space

DEFAULT_TORQUE_TOLERANCE = 0.1  # relative band around the reference torque
TORQUE_TARGETS = ("start", "baselines", "mimo")  # or a number [N*m]
STUDY_NAME = "seagrip-tune"
MIMO_KINDS = ("mimo", "transition")  # controller kinds whose gains are tuned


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


# --- the study ------------------------------------------------------------------------------


@dataclass
class TuneSettings:
    """What a study is made of; a resumed study must have been made of the same."""

    scenario: Scenario
    source: str  # the scenario's name or path, as given
    budget: int  # evaluations in the study, the starting one included
    seed: int | None = None  # base seed of the trials (default the scenario's); sampler seed
    replicates: int | None = None  # default the scenario's
    params: Sequence[str] | None = None  # names or groups (default: the controller's all)
    torque_tolerance: float = DEFAULT_TORQUE_TOLERANCE
    torque_target: str | float = "start"  # T_ref: "start", "baselines", "mimo" or [N*m]
    base: GraspConfig | None = None  # start (default the scenario's grasp configuration)
    allow_test_set: bool = False
    controller: str = MIMO  # "mimo", or the label of a plugin controller of the scenario
    bounds: Mapping[str, tuple[float, float]] | None = None  # {param: (low, high)}, over the
    # [grasp.<plugin>.tune] table's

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
            if target == "mimo" and self.controller == MIMO:
                raise ConfigError("torque_target", "'mimo' matches another controller to MIMO")
        elif isinstance(target, bool) or not (
            isinstance(target, int | float) and math.isfinite(target) and 0 < target <= 10
        ):
            raise ConfigError("torque_target", f"must be in (0, 10] N*m, got {target!r}")
        if self.seed is not None and (not isinstance(self.seed, int) or self.seed < 0):
            raise ConfigError("seed", f"must be an integer >= 0, got {self.seed!r}")
        plugins = [c.label for c in self.scenario.controllers if c.kind == "plugin"]
        if self.controller != MIMO and self.controller not in plugins:
            raise ConfigError(
                "controller", f"{self.controller!r} is neither mimo nor a plugin controller of "
                f"{self.scenario.name} (its plugins: {', '.join(plugins) or 'none'})",
            )  # fmt: skip

    def tuned(self, spec: TrialSpec) -> bool:
        """``spec`` is a trial of the tuned controller."""
        if self.controller == MIMO:
            return spec.controller.kind in MIMO_KINDS
        return spec.controller.label == self.controller


class TuneStudy:
    """A study made ready: the settings checked, the trials listed, the study opened (or
    resumed) in ``out_dir``; :meth:`run` evaluates up to the budget.

    Raises :class:`ConfigError` naming the field for bad settings, a test-set scenario, a
    scenario without trials of the tuned controller, bounds its factory refuses, or a study of
    other settings in ``out_dir``, before anything runs. ``note(text)``: what a user should see
    (the warning when tuning on test conditions is allowed)."""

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
        self.conflicts = self._check_test_set(note)
        self.base = settings.base or scenario.grasp
        self.space = search_space(self.base, settings.params, settings.controller, settings.bounds)
        _check_plugin_bounds(settings.controller, self.base, self.space)
        seed = scenario.seed if settings.seed is None else settings.seed
        trials = scenario.trials(seed, replicates=settings.replicates)
        self.specs = [s for s in trials if settings.tuned(s)]
        if not self.specs:
            which = "MIMO controller (mimo, mimo-then-R)"
            if settings.controller != MIMO:
                which = f"controller {settings.controller!r} (its labels: {scenario.labels})"
            raise ConfigError("scenario", f"{scenario.name} has no {which}")
        reference_kind = {"baselines": "ftr", "mimo": "mimo"}.get(str(settings.torque_target))
        self.reference_specs = [s for s in trials if s.controller.kind == reference_kind]
        if reference_kind and not self.reference_specs:
            what = "fixed-ratio baseline (ftr-R)" if reference_kind == "ftr" else "mimo trial"
            raise ConfigError("torque_target", f"{scenario.name} has no {what} to match")
        self.out = Path(out_dir)
        self.study = self._open_study(seed)

    def _check_test_set(self, note: Callable[[str], None] | None) -> list[str]:
        settings = self.settings
        conflicts = conflicts_with_test_set(settings.scenario, settings.source)
        if conflicts and not settings.allow_test_set:
            listed = "; ".join(conflicts[:3])
            if len(conflicts) > 3:
                listed += f"; and {len(conflicts) - 3} more"
            raise ConfigError(
                "scenario",
                f"tuning here would tune on the test set: {listed}. Tune on a development "
                "scenario (sim/scenarios/dev-*.toml), or pass --allow-test-set to do it anyway",
            )
        if conflicts and note:
            note(
                f"WARNING: tuning on {len(conflicts)} condition(s) of the paper's test set "
                "(--allow-test-set): results on those sweeps are no longer held-out evidence"
            )
        return conflicts

    def _open_study(self, seed: int):
        optuna, settings = self._optuna, self.settings
        signature = _signature(
            self.specs, self.base, self.space, settings.torque_tolerance, settings.torque_target
        )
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
            study.set_user_attr("scenario", settings.scenario.name)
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
        return study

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
        best = best_trial(trials).user_attrs
        pose = best["pose_change_deg_mean"]
        held = f"best: {best['successes']}/{best['trials']} held"
        return held + (", -" if pose is None else f", {pose:.4f} deg")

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
        if (
            done < budget
            and self.reference_specs
            and "torque_reference" not in (self.study.user_attrs)
        ):
            self._reference_from_trials(executor)
        while done < budget:
            self.study.optimize(lambda t: self._evaluate(t, executor), n_trials=1, catch=())
            done = self.done
            self._write_outputs()
            if progress:
                progress(done, budget)
        return self._write_outputs()

    def _reference_from_trials(self, executor: TrialExecutor) -> None:
        """T_ref from the baselines' or MIMO's trials under the starting configuration."""
        specs = self.reference_specs
        measured = score(executor.map(specs, RunnerConfig(grasp=self.base)))
        what = "the fixed-ratio baselines" if specs[0].controller.kind == "ftr" else "MIMO"
        if measured.torque_final is None:
            raise ConfigError("torque_target", f"{what} hold nothing here")
        labels = sorted({s.controller.label for s in specs})
        self.study.set_user_attr("torque_reference", measured.torque_final)
        self.study.set_user_attr(
            "torque_reference_source",
            f"{what} ({', '.join(labels)}; {measured.successes}/{measured.trials} held)",
        )

    def _evaluate(self, trial, executor: TrialExecutor) -> float:
        values = {p.name: _suggest(trial, p) for p in self.space}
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
                    f"the starting configuration holds nothing on "
                    f"{self.settings.scenario.name}: no torque to match",
                )
            reference = evaluation.torque_final
            self.study.set_user_attr("torque_reference", reference)
            self.study.set_user_attr("torque_reference_source", "the starting configuration")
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
        return write_outputs(
            self.study, self.space, self.base, self.out / "evaluations.csv",
            self.out / "best.toml", self.conflicts, self.settings.controller,
        )  # fmt: skip


def _suggest(trial, p: Param) -> float | int:
    if p.integer:
        return trial.suggest_int(p.name, int(p.low), int(p.high), log=p.log)
    return trial.suggest_float(p.name, p.low, p.high, log=p.log)


def _check_plugin_bounds(controller: str, base: GraspConfig, space: list[Param]) -> None:
    """A plugin's factory accepts both ends of every bound (ConfigError ``bounds`` if not)."""
    if controller == MIMO:
        return
    for p in space:
        if not p.name.startswith(f"{controller}."):
            continue
        for end in (p.low, p.high):
            value = int(end) if p.integer else end
            table = candidate(base, {p.name: value}).plugins[controller]
            try:
                default_registry().create(controller, DEFAULT_PARAMS, table)
            except (ConfigError, ControllerError) as exc:
                raise ConfigError(
                    "bounds", f"{p.name} = {value:g} (a bound) is refused by the controller: "
                    f"{exc}; give its bounds in [grasp.{controller}.tune] or --bounds",
                ) from None  # fmt: skip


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


def stderr_note(text: str) -> None:
    print(text, file=sys.stderr)


__all__ = [
    "GROUPS",
    "TORQUE_TARGETS",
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
