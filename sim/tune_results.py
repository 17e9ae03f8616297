"""What a ``seagrip tune`` study measured and what it writes: the score of an evaluation, the best
evaluation (:func:`best_trial`), ``evaluations.csv``, ``best.toml`` and the account printed
at the end (:func:`format_outcome`). The objective is in :mod:`seagrip.sim.tune`'s docstring.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seagrip.controllers.statistics import wilson_interval

from .experiment import TrialResult
from .gains import gains_table, gains_toml
from .tune_space import MIMO, candidate

POSE_SCALE_DEG = 1.0  # [deg] P0 of the pose term P / (P + P0)


@dataclass(frozen=True)
class Score:
    """What an evaluation measured over the tuned controller's trials."""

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


@dataclass(frozen=True)
class TuneOutcome:
    """The best evaluation and the starting one, from the whole study."""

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


def write_outputs(
    study, space, base, out_csv: Path, out_toml: Path, conflicts, controller: str = MIMO
) -> TuneOutcome:
    """(Re)write ``evaluations.csv`` and ``best.toml`` from the study's finished evaluations."""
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
    keys = [n for n in names if "." not in n]  # the sequencer's own: mimo.* and plugins apart
    plugins = sorted({n.split(".")[0] for n in names if "." in n} - {MIMO})
    bs, ds = _score_of(best), _score_of(start)
    comments = [
        f"seagrip tune: evaluation {best.number}, the best of {len(trials)} on "
        f"{study.user_attrs['scenario']} (seed {study.user_attrs['seed']}, {bs.trials} "
        f"{controller} trials each)",
        f"  success {bs.successes}/{bs.trials}, pose change {_fmt(bs.pose_change_deg, 'deg')}, "
        f"final torque {_fmt(bs.torque_final, 'N*m')}",
        f"  the start (evaluation 0): success {ds.successes}/{ds.trials}, pose change "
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
    tmp.write_text(gains_toml(gains_table(chosen, keys, plugins), comments))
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
        f"{'start (eval 0)':<22}{d.successes:>6}/{d.trials:<5}"
        f"{_fmt(d.pose_change_deg, 'deg'):>12}{_fmt(d.torque_final, ''):>12}",
        f"{'best (eval ' + str(outcome.best_number) + ')':<22}{b.successes:>6}/{b.trials:<5}"
        f"{_fmt(b.pose_change_deg, 'deg'):>12}{_fmt(b.torque_final, ''):>12}",
        f"final torque matched to {outcome.torque_reference:.4f} N*m: "
        f"{outcome.torque_reference_source}",
        f"{outcome.evaluations} evaluations; {outcome.best_toml}, {outcome.evaluations_csv}",
    ]
    return "\n".join(rows)


__all__ = [
    "Score",
    "TuneOutcome",
    "best_trial",
    "format_outcome",
    "score",
    "torque_violation",
    "write_outputs",
]
