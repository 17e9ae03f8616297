"""Figures in the style of the paper's Fig. 6-8 (matplotlib, PNG, headless).

* ``vs_fixed_ratio.png`` / ``vs_underactuated.png`` (Fig. 6 and 8; ``results.png`` for other
  sweeps): top row, stacked success rate per controller split into fingertip / enveloping /
  joint-limit successes (solid, dotted, hatched as in the paper) for each swept dimension
  (object, location, touch pose, friction) and overall; bottom row, mean pose change [deg] of
  the successful trials.
* ``torque.png`` (Fig. 7): torque magnitude before (at touch) and after squeezing.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

DIMENSIONS: dict[str, tuple[str, Callable]] = {
    "object": ("object", lambda r: r.object.replace("_", "\n")),
    "location": ("object location [mm]", lambda r: f"{r.location_mm:g}"),
    "touch_pose": ("initial distal angle [deg]", lambda r: _angle(r.distal_angle_deg)),
    "friction": ("fingertip friction", lambda r: f"{r.friction:g}"),
    "overall": ("overall", lambda r: "all"),
}
KIND_STYLE = {
    "fingertip": {"hatch": "", "alpha": 1.0},
    "enveloping": {"hatch": "..", "alpha": 0.55},
    "joint_limit": {"hatch": "//", "alpha": 0.55},
}


def _angle(value: float | None) -> str:
    return "n/a" if value is None else f"{value:g}"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _groups(results, key: Callable, labels: Sequence[str]):
    """{label: {group: [results]}} and the ordered list of groups."""
    table: dict[str, dict[str, list]] = {label: defaultdict(list) for label in labels}
    order: list[str] = []
    for r in results:
        g = key(r)
        if g not in order:
            order.append(g)
        table.setdefault(r.controller, defaultdict(list))[g].append(r)
    return table, order


def _colors(labels: Sequence[str]) -> dict[str, tuple]:
    plt = _pyplot()
    cmap = plt.get_cmap("tab10")
    return {label: cmap(i % 10) for i, label in enumerate(labels)}


def _bars(results, labels: Sequence[str], dimension: str):
    """(axis title, results by label and group, groups, colours, bar width, group positions)."""
    title, key = DIMENSIONS[dimension]
    table, groups = _groups(results, key, labels)
    return title, table, groups, _colors(labels), 0.8 / max(len(labels), 1), np.arange(len(groups))


def _success_panel(ax, results, labels: Sequence[str], dimension: str) -> None:
    title, table, groups, colors, width, x = _bars(results, labels, dimension)
    for k, label in enumerate(labels):
        bottom = np.zeros(len(groups))
        for kind, style in KIND_STYLE.items():
            frac = np.array(
                [
                    _fraction(table[label].get(g, []), lambda r, kind=kind: r.kind == kind)
                    for g in groups
                ]
            )
            ax.bar(
                x + (k - (len(labels) - 1) / 2) * width, frac * 100, width, bottom=bottom * 100,
                color=colors[label], alpha=style["alpha"], hatch=style["hatch"],
                edgecolor="black", linewidth=0.4,
                label=label if kind == "fingertip" else None,
            )  # fmt: skip
            bottom += frac
    ax.set_xticks(x, groups, fontsize=7)
    ax.set_xlabel(title, fontsize=8)
    ax.set_ylim(0, 105)


def _pose_panel(ax, results, labels: Sequence[str], dimension: str) -> None:
    title, table, groups, colors, width, x = _bars(results, labels, dimension)
    for k, label in enumerate(labels):
        means = []
        for g in groups:
            vals = [
                r.pose_change_deg
                for r in table[label].get(g, [])
                if r.success and r.pose_change_deg is not None
            ]
            means.append(float(np.mean(vals)) if vals else 0.0)
        ax.bar(x + (k - (len(labels) - 1) / 2) * width, means, width, color=colors[label],
               label=label, edgecolor="black", linewidth=0.4)  # fmt: skip
    ax.set_xticks(x, groups, fontsize=7)
    ax.set_xlabel(title, fontsize=8)


def results_figure(results, labels: Sequence[str], out: Path, title: str = "") -> Path:
    """The paper's Fig. 6 / Fig. 8 layout: success (top) and pose change (bottom) per swept
    dimension, overall last."""
    plt = _pyplot()
    dims = [
        d for d in DIMENSIONS
        if d == "overall" or len({DIMENSIONS[d][1](r) for r in results}) >= 2
    ]  # fmt: skip
    with_pose = any(r.pose_change_deg is not None for r in results)
    rows = 2 if with_pose else 1
    fig, axes = plt.subplots(rows, len(dims), figsize=(3.0 * len(dims), 2.8 * rows), squeeze=False)
    for c, dim in enumerate(dims):
        _success_panel(axes[0][c], results, labels, dim)
        if with_pose:
            _pose_panel(axes[1][c], results, labels, dim)
    axes[0][0].set_ylabel("success rate [%]", fontsize=8)
    if with_pose:
        axes[1][0].set_ylabel("pose change [deg]", fontsize=8)
    # outside the last panel: inside it would hide the bars of the last controller
    axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(
        (title + ": " if title else "")
        + "success solid = fingertip, dotted = enveloping, hatched = joint limit",
        fontsize=9,
    )
    return _save(fig, out)


def torque_figure(results, labels: Sequence[str], out: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(4.0, 1.0 * len(labels) + 2), 3.4))
    x = np.arange(len(labels))
    before, after = [], []
    for label in labels:
        rows = [r for r in results if r.controller == label and r.success]
        before.append(_mean([r.torque_initial for r in rows]))
        after.append(_mean([r.torque_final for r in rows]))
    ax.bar(x - 0.2, before, 0.4, label="initial touch", color="#9ecae1", edgecolor="black")
    ax.bar(x + 0.2, after, 0.4, label="final grasp", color="#08519c", edgecolor="black")
    ax.set_xticks(x, labels)
    ax.set_ylabel("torque magnitude |tau| [N*m]")
    ax.legend(fontsize=8)
    return _save(fig, out)


def _fraction(rows, predicate) -> float:
    return sum(1 for r in rows if predicate(r)) / len(rows) if rows else 0.0


def _mean(values) -> float:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else 0.0


def _save(fig, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    _pyplot().close(fig)
    return out


def write_figures(out_dir: Path, results, labels: Sequence[str]) -> list[Path]:
    """The figures for ``results`` into ``out_dir``; returns the files written.

    When the sweep has MIMO with both the fixed torque ratio and the underactuated baselines,
    ``vs_fixed_ratio.png`` and ``vs_underactuated.png`` show them against MIMO as the paper's
    Fig. 6 and Fig. 8 do; otherwise ``results.png`` shows every controller. ``torque.png`` is
    Fig. 7.
    """
    ftr = [lab for lab in labels if lab.startswith("ftr-")]
    ua = [lab for lab in labels if lab.startswith("ua-")]
    written = []
    if "mimo" in labels and ftr and ua:
        for name, group, title in (
            ("vs_fixed_ratio.png", ftr, "MIMO vs fixed torque ratio (Fig. 6)"),
            ("vs_underactuated.png", ua, "MIMO vs underactuated (Fig. 8)"),
        ):
            chosen = ["mimo", *group]
            subset = [r for r in results if r.controller in chosen]
            written.append(results_figure(subset, chosen, out_dir / name, title))
    else:
        written.append(results_figure(results, labels, out_dir / "results.png"))
    written.append(torque_figure(results, labels, out_dir / "torque.png"))
    return written
