"""The statistics of a sweep: per-controller rates with intervals, and paired comparisons.

:func:`summarize` gives ``summary.json``'s ``controllers`` section, :func:`comparisons` its
``comparisons`` list. The rows are trial results (:class:`~seagrip.sim.experiment.TrialResult`)
with the attributes ``controller``, ``experiment``, ``object``, ``location_mm``,
``distal_angle_deg``, ``friction``, ``replicate``, ``success``, ``held``, ``kind``,
``pose_change_deg``, ``torque_initial`` and ``torque_final``.

Per controller:

* ``success_rate`` and ``success_ci95``: the fraction of successful trials and its 95 % Wilson
  score interval ``[low, high]``; ``held_rate`` and ``held_ci95`` the same for "object in the
  hand at the end, caged included" (the success of the envelop and transition experiments
  needs an enveloping grasp; held is the looser reading, reported beside it).
* ``errors``: the number of trials that ended in a fault (a plugin controller that raised or
  returned a bad command: ``controller_error``); they count as failures.
* ``outcomes``: the fraction of trials of each kind of final state (:data:`KINDS`; they sum
  to 1).
* ``pose_change_deg_mean``, ``pose_change_deg_median`` and ``pose_change_deg_iqr`` (the
  ``[25th, 75th]`` percentiles, not their difference): the pose change of the successful
  trials [deg], as the paper computes it for successes only. ``None`` without a success.
* ``torque_initial_mean`` and ``torque_final_mean``: the mean torque magnitude [N*m] of the
  successful trials at the touch and at the end, so that success and pose change can be read
  at the torque each controller reached.
* ``gave_up`` and ``gave_up_while_held``: the fractions of trials in which the sequencer
  opened the hand on its own (it found the hand empty, or timed out), and in which it did so
  while ground truth had the object between the fingers (a wrong verdict). Success is judged
  by ground truth either way.
* ``disturbance`` (when the disturbance stage ran, :mod:`seagrip.sim.disturbance`): per
  figure (``pullout_loss_N``, ``lateral_5mm_N``, ``lateral_loss_N``, ``torque_5deg_Nm``,
  ``torque_loss_Nm``) its ``median``, ``iqr`` (``[25th, 75th]`` percentiles) and ``n`` over the
  successful trials.
* transition trials only: ``held_before_transition``, the fraction of trials whose object was
  held at rest between the fingers when the transition began, and ``enveloped_given_held``,
  the fraction of those that ended enveloped (``None`` without any).

Paired comparisons (:func:`comparisons`): the reference controller against each other one, over
the trials run in the same conditions and with the same replicate. Two trials pair when they
share ``(experiment, object, location_mm, distal_angle_deg, friction, replicate)``; the test is
the exact McNemar test on the discordant pairs (:func:`~seagrip.controllers.statistics.
mcnemar_exact`). A controller without the touch-pose dimension (the underactuated variant,
``distal_angle_deg`` None) has one trial per cell ``(experiment, object, location_mm, friction,
replicate)`` where the reference has one per touch pose. Pairing each of its trials with the
reference's three would count the same trial three times and make the test look stronger than it
is; scoring the cell by the fraction of the reference's poses that succeeded would favour the
other side whenever both succeed often (a fraction below 1 loses to a 1 more often than a
fraction above 0 beats a 0). So the unit is then the cell with one reference trial drawn from
it: the touch pose rotates from cell to cell (cells in sorted order), every pair is one trial
against one trial, each of the other side's trials is used once, and the reference's other
poses count as ``unpaired`` (``unit`` says which pairing was used).

With the disturbance stage, each comparison adds ``disturbance[figure]`` = ``pairs`` (the pairs
in which both trials succeeded and were pushed), ``median_ratio`` (the median over those pairs
of a's load over b's) and ``p_value`` (the exact two-sided Wilcoxon signed-rank test,
:func:`~seagrip.sim.signed_rank.wilcoxon_signed_rank`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.statistics import mcnemar_exact, percentile, wilson_interval

from .disturbance import METRICS
from .scoring import KINDS
from .signed_rank import wilcoxon_signed_rank


def _replicate(row) -> int:
    return int(getattr(row, "replicate", 0))


def _held(row) -> bool:
    held = getattr(row, "held", None)
    return row.kind != "failed" if held is None else bool(held)


def _by_label(results: Iterable, labels: Sequence[str]) -> dict[str, list]:
    table: dict[str, list] = {label: [] for label in labels}
    for r in results:
        table.setdefault(r.controller, []).append(r)
    return table


def _present(values: Iterable[float | None]) -> list[float]:
    return [v for v in values if v is not None]


def _mean(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def summarize(results: Iterable, labels: Sequence[str]) -> dict[str, dict]:
    """``summary.json``'s ``controllers`` section: one entry per label (the module docstring
    defines every field); labels found in ``results`` but not in ``labels`` come last."""
    out = {}
    for label, rows in _by_label(results, labels).items():
        n = len(rows)
        counts = dict.fromkeys(KINDS, 0)
        for r in rows:
            if r.kind not in counts:
                raise ConfigError("kind", f"{r.kind!r} of a {label} trial is not one of {KINDS}")
            counts[r.kind] += 1
        wins = [r for r in rows if r.success]
        held = sum(1 for r in rows if _held(r))
        changes = sorted(r.pose_change_deg for r in wins if r.pose_change_deg is not None)
        out[label] = {
            "trials": n,
            "errors": sum(1 for r in rows if getattr(r, "error", "")),  # trials ended in a fault
            "success_rate": len(wins) / n if n else 0.0,
            "success_ci95": list(wilson_interval(len(wins), n)),
            "held_rate": held / n if n else 0.0,
            "held_ci95": list(wilson_interval(held, n)),
            "outcomes": {k: (v / n if n else 0.0) for k, v in counts.items()},
            "pose_change_deg_mean": _mean(changes),
            "pose_change_deg_median": percentile(changes, 50.0) if changes else None,
            "pose_change_deg_iqr": (
                [percentile(changes, 25.0), percentile(changes, 75.0)] if changes else None
            ),
            "torque_initial_mean": _mean(
                [r.torque_initial for r in wins if r.torque_initial is not None]
            ),
            "torque_final_mean": _mean(
                [r.torque_final for r in wins if r.torque_final is not None]
            ),
            "gave_up": _fraction(rows, "gave_up"),
            "gave_up_while_held": _fraction(rows, "gave_up_while_held"),
        }
        pushed = _disturbance_stats(wins)
        if pushed:
            out[label]["disturbance"] = pushed
        before = [r for r in rows if _present_flag(getattr(r, "held_before_transition", None))]
        if before:
            held_first = [r for r in before if _truthy(r.held_before_transition)]
            out[label]["held_before_transition"] = len(held_first) / len(before)
            out[label]["enveloped_given_held"] = (
                sum(1 for r in held_first if r.success) / len(held_first) if held_first else None
            )
    return out


def metric(row, name: str) -> float | None:
    """A trial's disturbance figure ``name`` (:data:`~seagrip.sim.disturbance.METRICS`), from
    a ``TrialResult`` or a ``trials.csv`` row; None where the stage did not run."""
    pushed = getattr(row, "disturbance", None)
    value = pushed.get(name) if isinstance(pushed, dict) else getattr(row, name, None)
    if value is None or value == "":
        return None
    return float(value)


def _disturbance_stats(wins: list) -> dict[str, dict]:
    out = {}
    for name in METRICS:
        values = sorted(v for v in (metric(r, name) for r in wins) if v is not None)
        if values:
            out[name] = {
                "median": percentile(values, 50.0),
                "iqr": [percentile(values, 25.0), percentile(values, 75.0)],
                "n": len(values),
            }
    return out


def _disturbance_comparison(pairs: list) -> dict[str, dict]:
    out = {}
    for name in METRICS:
        a_values, b_values = [], []
        for xs, ys in pairs:
            x, y = metric(xs[0], name), metric(ys[0], name)
            if x is not None and y is not None:
                a_values.append(x)
                b_values.append(y)
        if not a_values:
            continue
        ratios = sorted(x / y for x, y in zip(a_values, b_values, strict=True) if y > 0)
        out[name] = {
            "pairs": len(a_values),
            "median_ratio": percentile(ratios, 50.0) if ratios else None,
            "p_value": wilcoxon_signed_rank(a_values, b_values),
        }
    return out


def _present_flag(value) -> bool:
    """A ``held_before_transition`` that was recorded (not None, not an empty CSV cell)."""
    return value is not None and value != ""


def _truthy(value) -> bool:
    """A boolean field of a trial, from a ``TrialResult`` or a ``trials.csv`` row."""
    return value is True or (isinstance(value, str) and value.strip().lower() == "true")


def _fraction(rows: Sequence, name: str) -> float:
    """The fraction of ``rows`` whose boolean field ``name`` is true (absent: false)."""
    return sum(1 for r in rows if _truthy(getattr(r, name, False))) / len(rows) if rows else 0.0


def trial_key(row) -> tuple:
    """The conditions of a trial that its paired trial shares (module docstring)."""
    return (
        row.experiment,
        row.object,
        round(float(row.location_mm), 6),
        None if row.distal_angle_deg is None else round(float(row.distal_angle_deg), 6),
        round(float(row.friction), 6),
        _replicate(row),
    )


def cell_key(row) -> tuple:
    """:func:`trial_key` without the touch pose."""
    experiment, obj, location, _, friction, replicate = trial_key(row)
    return experiment, obj, location, friction, replicate


def _unique(rows: list, label: str) -> dict[tuple, object]:
    table: dict[tuple, object] = {}
    for r in rows:
        key = trial_key(r)
        if key in table:
            raise ConfigError(
                "results", f"two {label} trials share the conditions {key}: pairing is ambiguous"
            )
        table[key] = r
    return table


def compare(a_rows: list, b_rows: list, a: str, b: str) -> dict:
    """The paired comparison of controller ``a`` against ``b`` (module docstring)."""
    a_trials, b_trials = _unique(a_rows, a), _unique(b_rows, b)
    per_cell = any(k[3] is not None for k in a_trials) and all(k[3] is None for k in b_trials)
    if per_cell:
        a_cells: dict[tuple, list] = defaultdict(list)
        for r in a_trials.values():
            a_cells[cell_key(r)].append(r)
        b_cells = {cell_key(r): r for r in b_trials.values()}
        common = sorted((k for k in a_cells if k in b_cells), key=repr)
        # one touch pose of a per cell, rotating through the poses from cell to cell: every pair
        # is one trial against one trial, and each b trial is used once (a cell's fraction of
        # successful poses against b's 0 or 1 would favour b whenever both succeed often)
        pairs = []
        for i, k in enumerate(common):
            poses = sorted(a_cells[k], key=lambda r: float(r.distal_angle_deg))
            pairs.append(([poses[i % len(poses)]], [b_cells[k]]))
        paired_a = paired_b = len(common)
    else:
        common = [k for k in a_trials if k in b_trials]
        pairs = [([a_trials[k]], [b_trials[k]]) for k in common]
        paired_a = paired_b = len(common)
    a_only = b_only = 0
    a_rate = b_rate = 0.0
    for xs, ys in pairs:
        x = sum(r.success for r in xs) / len(xs)
        y = sum(r.success for r in ys) / len(ys)
        a_rate += x
        b_rate += y
        a_only += int(x > y)
        b_only += int(y > x)
    n = len(pairs)
    a_wins = [r for xs, _ in pairs for r in xs if r.success and r.torque_final is not None]
    b_wins = [r for _, ys in pairs for r in ys if r.success and r.torque_final is not None]
    return {
        "a": a,
        "b": b,
        "unit": "cell" if per_cell else "trial",
        "pairs": n,
        "a_only": a_only,
        "b_only": b_only,
        "p_value": mcnemar_exact(a_only, b_only),
        "a_success_rate": a_rate / n if n else None,
        "b_success_rate": b_rate / n if n else None,
        "a_torque_final_mean": _mean([r.torque_final for r in a_wins]),
        "b_torque_final_mean": _mean([r.torque_final for r in b_wins]),
        "unpaired": (len(a_trials) - paired_a) + (len(b_trials) - paired_b),
        **({"disturbance": pushed} if (pushed := _disturbance_comparison(pairs)) else {}),
    }


def comparisons(results: Iterable, labels: Sequence[str], reference: str = "mimo") -> list[dict]:
    """``summary.json``'s ``comparisons``: ``reference`` paired against every other label of
    ``labels`` that shares conditions with it, in that order; empty when ``reference`` is not
    among ``labels`` or has no trials.

    Each entry: ``a`` (the reference), ``b``, ``unit`` (``trial`` or ``cell``), ``pairs``,
    ``a_only`` / ``b_only`` (discordant pairs won by each side), ``p_value`` (exact two-sided
    McNemar), ``a_success_rate`` / ``b_success_rate`` over the pairs, ``a_torque_final_mean`` /
    ``b_torque_final_mean`` [N*m] of each side's successful paired trials, and ``unpaired``
    (trials of either side without a partner).
    """
    table = _by_label(results, labels)
    if reference not in labels or not table[reference]:
        return []
    out = []
    for label in labels:
        rows = table[label]
        if label == reference or not rows:
            continue
        entry = compare(table[reference], rows, reference, label)
        if entry["pairs"]:
            out.append(entry)
    return out


__all__ = ["cell_key", "compare", "comparisons", "summarize", "trial_key"]
