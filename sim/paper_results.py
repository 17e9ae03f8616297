"""The paper's results (Chen & Ciocarlie 2018, section VI) and where a sweep may be compared
with them: only a sweep that covers exactly the conditions of the paper's own sweep of the same
experiment (``paper-*.toml``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

# The paper's results (section VI), each for the paper's own sweep of that experiment.
PAPER_SUCCESS: dict[str, dict[str, float]] = {
    "fingertip": {
        "mimo": 0.9167,
        "ftr-0.3": 0.7222,
        "ftr-0.4": 0.7639,
        "ftr-0.5": 0.6667,
        "ua-0.3": 0.8750,
        "ua-0.4": 0.7500,
        "ua-0.5": 0.8750,
    },
    "transition": {"mimo-then-0.5": 0.8333},
}
PAPER_ENVELOP_SUCCESS = 1.0  # both controllers, enveloping sweep
PAPER_POSE_CHANGE_DEG: dict[str, float] = {
    "mimo": 9.96,
    "ftr-0.3": 41.55,
    "ftr-0.4": 31.93,
    "ftr-0.5": 81.14,
}


def angle_text(value: float | None) -> str:
    """A distal angle [deg] as the figures and the conditions write it."""
    return "n/a" if value is None else f"{value:g}"


def experiment_of(results) -> str | None:
    """The experiment every row of ``results`` belongs to; ``None`` if they are mixed."""
    kinds = {r.experiment for r in results}
    return kinds.pop() if len(kinds) == 1 else None


def _conditions(rows) -> set[tuple]:
    """The trials' conditions: object, location [mm], distal angle, friction."""
    return {
        (
            r.object,
            round(float(r.location_mm), 3),
            angle_text(r.distal_angle_deg),
            float(r.friction),
        )
        for r in rows
    }


def paper_values(results, labels: Sequence[str]) -> tuple[dict[str, float], dict[str, float]]:
    """The paper's success rate and mean pose change [deg] per label, for the labels whose
    trials cover exactly the paper's conditions of the same experiment (``paper-*.toml``);
    empty elsewhere, since the paper's figures belong to its own sweep."""
    from .scenario import resolve_scenario

    experiment = experiment_of(results)
    if experiment is None:
        return {}, {}
    paper = resolve_scenario(f"paper-{experiment}")
    paper_specs = paper.trials()
    success, pose = {}, {}
    for label in labels:
        rows = [r for r in results if r.controller == label]
        expected = {
            (s.obj.name, round(s.location * 1000, 3),
             angle_text(None if s.distal_angle is None else round(math.degrees(s.distal_angle), 3)),
             float(s.friction))
            for s in paper_specs
            if s.controller.label == label
            or (s.controller.kind == label.split("-")[0] and experiment == "envelop")
        }  # fmt: skip
        if not rows or not expected or _conditions(rows) != expected:
            continue
        if experiment == "envelop":
            success[label] = PAPER_ENVELOP_SUCCESS
        elif label in PAPER_SUCCESS.get(experiment, {}):
            success[label] = PAPER_SUCCESS[experiment][label]
        if experiment == "fingertip" and label in PAPER_POSE_CHANGE_DEG:
            pose[label] = PAPER_POSE_CHANGE_DEG[label]
    return success, pose
