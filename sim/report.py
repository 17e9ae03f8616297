"""Figures of a sweep (matplotlib, Agg: PNG at 200 dpi and PDF) in the style of the paper's
Fig. 6-8, their captions (``README.md`` beside them), and the console summary.

* ``success.png``: per controller, the success rate split into the kinds of final state
  (fingertip solid, enveloping dotted, joint limit hatched, as in the paper), the trials held
  but not a success (caged; in envelop and transition sweeps also the grasps that did not
  envelop) as an open bar above it, the 95 % Wilson interval of the success rate as a whisker,
  the number of trials under each bar, and the paper's rate as a red diamond where the sweep
  covers the paper's conditions.
* ``pose_change.png``: per controller, the pose change of the successful trials [deg] on a log
  axis (so that a fraction of a degree is as readable as 80): the median with its interquartile
  range as a whisker, the mean as a cross with its value written beside it, the paper's mean as
  a red diamond.
* ``vs_fixed_ratio.png`` / ``vs_underactuated.png`` (Fig. 6 and 8; ``results.png`` for other
  sweeps): the same two rates for each swept dimension (object, location, touch pose, friction)
  and overall, with whiskers, the trials per bar under each group (``n=24/8`` when the
  controllers' counts differ) and the paper's values on the overall panels.
* ``torque.png`` (Fig. 7): torque magnitude at the touch and at the end of the successful
  trials, the mean with its 95 % interval and its value, so that rates can be read at matched
  torque (the paper gives no number for its Fig. 7).

Every title starts with the scenario's name; the controllers are named for a reader (``MIMO``,
``fixed ratio 0.3``, ``underactuated 0.3``), and ``README.md`` explains every label, mark and
interval. :data:`FIGURES` is the list of figures; a stage with a figure of its own (the
disturbance stage) adds its entry there.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from seagrip.controllers.statistics import Z95, percentile, wilson_interval

from .disturbance_figure import CAPTION as DISTURBANCE_CAPTION
from .disturbance_figure import draw_disturbance, has_disturbance
from .paper_results import angle_text, experiment_of, paper_values
from .scoring import SUCCESS_KINDS

DIMENSIONS: dict[str, tuple[str, Callable]] = {
    "object": ("object", lambda r: r.object.replace("_", "\n")),
    "location": ("object location [mm]", lambda r: f"{r.location_mm:g}"),
    "touch_pose": ("initial distal angle [deg]", lambda r: angle_text(r.distal_angle_deg)),
    "friction": ("fingertip friction", lambda r: f"{r.friction:g}"),
    "overall": ("overall", lambda r: "all"),
}
KIND_STYLE = {
    "fingertip": {"hatch": "", "alpha": 1.0},
    "enveloping": {"hatch": "..", "alpha": 0.55},
    "joint_limit": {"hatch": "//", "alpha": 0.55},
}
HELD_STYLE = {"fill": False, "linestyle": ":", "linewidth": 0.8}
PAPER_STYLE = {"marker": "D", "color": "red", "markersize": 5, "linestyle": "none", "zorder": 5}
MIN_POSE_DEG = 0.01  # [deg] floor of the log axis (a change below it is drawn at it)


def display_name(label: str) -> str:
    """A controller label for a reader: ``mimo`` -> ``MIMO``, ``ftr-0.3`` -> ``fixed ratio
    0.3``, ``ua-0.3`` -> ``underactuated 0.3``, ``mimo-then-0.5`` -> ``MIMO, then ratio 0.5``."""
    kind, _, rest = label.partition("-")
    if kind == "mimo" and rest.startswith("then-"):
        return f"MIMO, then ratio {rest.removeprefix('then-')}"
    names = {"mimo": "MIMO", "ftr": "fixed ratio", "ua": "underactuated"}
    return f"{names.get(kind, kind)} {rest}".strip() if kind in names else label


def _tick(label: str) -> str:
    """The display name on two lines (``fixed ratio`` over ``0.3``) for an axis tick."""
    name = display_name(label)
    head, _, last = name.rpartition(" ")
    return f"{head}\n{last}" if head and last[:1].isdigit() else name


def label_meaning(label: str) -> str:
    """What a controller label stands for, in a sentence (the captions' legend)."""
    kind, _, rest = label.partition("-")
    if kind == "mimo" and rest.startswith("then-"):
        ratio = rest.removeprefix("then-")
        return (
            f"the MIMO grasping controller's fingertip grasp, then the transition to an "
            f"enveloping grasp with distal/proximal torque ratio {ratio}"
        )
    if kind == "mimo":
        return "the paper's MIMO grasping controller (all four joints, one controller)"
    if kind == "ftr":
        return (
            f"the fixed torque ratio controller: each distal joint gets {rest} times its "
            "proximal joint's torque"
        )
    if kind == "ua":
        return (
            f"the physically underactuated variant of the gripper: one tendon per finger, "
            f"pulley ratio {rest} (distal/proximal), no control of the touch pose"
        )
    return "a controller of the scenario file"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colors(labels: Sequence[str]) -> dict[str, tuple]:
    cmap = _pyplot().get_cmap("tab10")
    return {label: cmap(i % 10) for i, label in enumerate(labels)}


def _success_kinds(rows) -> tuple[str, ...]:
    experiment = experiment_of(rows) or "fingertip"
    return SUCCESS_KINDS[experiment]


def _rate_bars(ax, xs, groups: Sequence[list], width: float, color) -> None:
    """Stacked success bars at ``xs`` (one per list of rows in ``groups``) with their Wilson
    whiskers, the held-only part open above them."""
    keep = [k for k, rows in enumerate(groups) if rows]
    if not keep:
        return
    xs = np.asarray(xs, dtype=float)[keep]
    groups = [groups[k] for k in keep]
    n = np.array([len(rows) for rows in groups], dtype=float)
    kinds = _success_kinds([r for rows in groups for r in rows])
    bottom = np.zeros(len(groups))
    for kind, style in KIND_STYLE.items():
        if kind not in kinds:
            continue
        frac = np.array([sum(1 for r in rows if r.kind == kind) for rows in groups]) / n
        ax.bar(xs, frac * 100, width, bottom=bottom * 100, color=color, alpha=style["alpha"],
               hatch=style["hatch"], edgecolor="black", linewidth=0.4)  # fmt: skip
        bottom += frac
    held_only = (
        np.array(
            [sum(1 for r in rows if r.kind != "failed" and r.kind not in kinds) for rows in groups]
        )
        / n
    )
    if held_only.any():
        ax.bar(xs, held_only * 100, width, bottom=bottom * 100, edgecolor=color, **HELD_STYLE)
    wins = [sum(1 for r in rows if r.success) for rows in groups]
    bounds = np.array([wilson_interval(w, int(m)) for w, m in zip(wins, n, strict=True)])
    rate = np.array(wins) / n
    ax.errorbar(xs, rate * 100, yerr=[(rate - bounds[:, 0]) * 100, (bounds[:, 1] - rate) * 100],
                fmt="none", ecolor="black", elinewidth=0.8, capsize=2)  # fmt: skip


def _pose_values(rows) -> list[float]:
    return sorted(
        max(r.pose_change_deg, MIN_POSE_DEG)
        for r in rows
        if r.success and r.pose_change_deg is not None
    )


def _pose_marks(ax, xs, groups: Sequence[list], width: float, color, *, annotate: bool) -> None:
    """Median bars with interquartile whiskers and the means as crosses (log axis), at ``xs``
    (one per list of rows in ``groups``); ``annotate`` writes each mean beside its cross."""
    stats = []
    for x, rows in zip(xs, groups, strict=True):
        values = _pose_values(rows)
        if values:
            q1, median, q3 = (percentile(values, q) for q in (25.0, 50.0, 75.0))
            stats.append((x, q1, median, q3, float(np.mean(values))))
    if not stats:
        return
    x, q1, median, q3, mean = (np.array(col) for col in zip(*stats, strict=True))
    ax.bar(x, median - MIN_POSE_DEG / 10, width, bottom=MIN_POSE_DEG / 10, color=color,
           edgecolor="black", linewidth=0.4)  # fmt: skip
    ax.errorbar(x, median, yerr=[median - q1, q3 - median], fmt="none", ecolor="black",
                elinewidth=0.8, capsize=2)  # fmt: skip
    ax.plot(x, mean, marker="x", color="black", markersize=4, linestyle="none")
    if annotate:
        for xi, m in zip(x, mean, strict=True):
            ax.annotate(f"{m:.2g}", (xi, m), xytext=(5, 0), textcoords="offset points",
                        ha="left", va="center", fontsize=6)  # fmt: skip


def _log_pose_axis(ax, values: Sequence[float] = ()) -> None:
    """A log axis of pose changes [deg] from the decade below the smallest value drawn (not a
    fixed 0.01 deg) to the decade above the largest."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0))
    ax.yaxis.set_minor_locator(NullLocator())  # decades only (minor log ticks cost seconds)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))  # 0.1, 1, 10, not 10^-1
    low = min(values) if values else 1.0
    high = max(values) if values else 100.0
    bottom = max(MIN_POSE_DEG, 10 ** math.floor(math.log10(max(low, MIN_POSE_DEG))))
    ax.set_ylim(bottom, 10 ** math.ceil(math.log10(max(high * 1.5, bottom * 10))))
    ax.grid(axis="y", which="major", linewidth=0.3, alpha=0.6)


def _title(title: str | None, text: str) -> str:
    return f"{title}: {text}" if title else text


def _groups(rows, key: Callable) -> tuple[dict[str, list], list[str]]:
    table: dict[str, list] = defaultdict(list)
    order: list[str] = []
    for r in rows:
        g = key(r)
        if g not in order:
            order.append(g)
        table[g].append(r)
    return table, order


def _by_label(results, labels: Sequence[str]) -> dict[str, list]:
    table: dict[str, list] = {label: [] for label in labels}
    for r in results:
        if r.controller in table:
            table[r.controller].append(r)
    return table


def _per_controller(plt, results, labels: Sequence[str], draw: Callable, paper: dict[str, float]):
    """A figure with a column per controller: ``draw(ax, k, rows, colour)`` at each, and the
    paper's value (``paper[label]``, in the axis' units) as a red diamond where it has one.
    Returns the figure, its axes and the rows by label."""
    table, colors = _by_label(results, labels), _colors(labels)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.15 * len(labels) + 2.5), 3.6))
    for k, label in enumerate(labels):
        draw(ax, k, table[label], colors[label])
        if label in paper:
            ax.plot([k], [paper[label]], **PAPER_STYLE)
    return fig, ax, table


def _side_legend(ax, **kwargs: Any) -> None:
    """The legend beside the axes, on the right."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), **kwargs)


def success_figure(results, labels: Sequence[str], out: Path, title: str | None = None) -> Path:
    """``success.png``: per-controller success with whiskers, n and the paper's rates."""
    plt = _pyplot()
    paper, _ = paper_values(results, labels)
    fig, ax, table = _per_controller(
        plt, results, labels,
        lambda ax, k, rows, colour: _rate_bars(ax, [k], [rows], 0.7, colour),
        {label: rate * 100 for label, rate in paper.items()},
    )  # fmt: skip
    ticks = [f"{_tick(label)}\nn={len(table[label])}" for label in labels]
    ax.set_xticks(range(len(labels)), ticks, fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate [%]")
    handles = _kind_handles(plt, results)
    if paper:
        handles.append(plt.Line2D([], [], label="paper", **PAPER_STYLE))
    _side_legend(ax, handles=handles)
    ax.set_title(_title(title, "success rate, whisker = 95 % Wilson interval"), fontsize=9)
    return _save(fig, out)


def pose_figure(results, labels: Sequence[str], out: Path, title: str | None = None) -> Path:
    """``pose_change.png``: median, interquartile range and mean of the pose change [deg]."""
    plt = _pyplot()
    _, paper = paper_values(results, labels)
    fig, ax, table = _per_controller(
        plt, results, labels,
        lambda ax, k, rows, colour: _pose_marks(ax, [k], [rows], 0.7, colour, annotate=True),
        paper,
    )  # fmt: skip
    ax.set_xticks(range(len(labels)), [_tick(label) for label in labels], fontsize=8)
    _log_pose_axis(ax, [v for rows in table.values() for v in _pose_values(rows)])
    ax.set_ylabel("pose change [deg] (log)")
    handles = [
        plt.Rectangle((0, 0), 1, 1, facecolor="grey", edgecolor="black",
                      label="median, whisker = IQR"),
        plt.Line2D([], [], marker="x", color="black", linestyle="none", label="mean (its value)"),
    ]  # fmt: skip
    if paper:
        handles.append(plt.Line2D([], [], label="paper (mean)", **PAPER_STYLE))
    _side_legend(ax, handles=handles)
    ax.set_title(_title(title, "pose change of the successful trials"), fontsize=9)
    return _save(fig, out)


def results_figure(results, labels: Sequence[str], out: Path, title: str = "") -> Path:
    """The paper's Fig. 6 / Fig. 8 layout: success (top) and pose change (bottom, log axis) per
    swept dimension, overall last; the key to the bars in a legend below the panels."""
    plt = _pyplot()
    dims = [
        d for d in DIMENSIONS
        if d == "overall" or len({DIMENSIONS[d][1](r) for r in results}) >= 2
    ]  # fmt: skip
    with_pose = any(r.pose_change_deg is not None for r in results)
    rows = 2 if with_pose else 1
    fig, axes = plt.subplots(rows, len(dims), figsize=(3.0 * len(dims), 2.8 * rows + 0.9),
                             squeeze=False)  # fmt: skip
    table, colors = _by_label(results, labels), _colors(labels)
    width = 0.8 / max(len(labels), 1)
    paper_success, paper_pose = paper_values(results, labels)
    poses = [v for rows_ in table.values() for v in _pose_values(rows_)]
    for c, dim in enumerate(dims):
        name, key = DIMENSIONS[dim]
        _, groups = _groups(results, key)
        x = np.arange(len(groups))
        counts: list[list[int]] = [[] for _ in groups]
        for k, label in enumerate(labels):
            by_group, _ = _groups(table[label], key)
            cells = [by_group.get(group, []) for group in groups]
            for g, cell in enumerate(cells):
                if cell and len(cell) not in counts[g]:
                    counts[g].append(len(cell))
            xs = x + (k - (len(labels) - 1) / 2) * width
            _rate_bars(axes[0][c], xs, cells, width, colors[label])
            if with_pose:
                _pose_marks(axes[1][c], xs, cells, width, colors[label], annotate=False)
            if dim == "overall" and label in paper_success:
                axes[0][c].plot(xs, [paper_success[label] * 100], **PAPER_STYLE)
            if dim == "overall" and with_pose and label in paper_pose:
                axes[1][c].plot(xs, [paper_pose[label]], **PAPER_STYLE)
        ticks = [f"{g}\nn={'/'.join(map(str, m))}" for g, m in zip(groups, counts, strict=True)]
        axes[0][c].set_xticks(x, ticks, fontsize=7)
        for r in range(1, rows):
            axes[r][c].set_xticks(x, groups, fontsize=7)
        axes[rows - 1][c].set_xlabel(name, fontsize=8)
        axes[0][c].set_ylim(0, 105)
        if with_pose:
            _log_pose_axis(axes[1][c], poses)
    axes[0][0].set_ylabel("success rate [%]", fontsize=8)
    if with_pose:
        axes[1][0].set_ylabel("pose change [deg] (log)", fontsize=8)
    handles = [
        plt.Rectangle((0, 0), 1, 1, color=colors[label], label=display_name(label))
        for label in labels
    ]
    handles += _kind_handles(plt, results)
    if paper_success or paper_pose:
        handles.append(plt.Line2D([], [], label="paper", **PAPER_STYLE))
    fig.legend(handles=handles, fontsize=7, loc="lower center", ncol=min(len(handles), 5),
               frameon=False)  # fmt: skip
    fig.suptitle(title or "success and pose change per swept dimension", fontsize=9)
    return _save(fig, out, rect=(0, 0.06 if len(handles) <= 5 else 0.1, 1, 1))


def _kind_handles(plt, results) -> list:
    """The key to the stacked bars: the kinds of success, held only."""
    handles = [
        plt.Rectangle((0, 0), 1, 1, facecolor="grey", alpha=s["alpha"], hatch=s["hatch"],
                      edgecolor="black", label=kind.replace("_", " "))
        for kind, s in KIND_STYLE.items()
        if kind in _success_kinds(results)
    ]  # fmt: skip
    handles.append(plt.Rectangle((0, 0), 1, 1, edgecolor="grey", label="held, not a success",
                                 **HELD_STYLE))  # fmt: skip
    return handles


def _mean_ci(values: Sequence[float]) -> tuple[float, float, float] | None:
    """Mean and its 95 % interval (normal approximation, sample standard deviation)."""
    if not values:
        return None
    mean = float(np.mean(values))
    if len(values) < 2:
        return mean, mean, mean
    half = Z95 * float(np.std(values, ddof=1)) / math.sqrt(len(values))
    return mean, mean - half, mean + half


def torque_figure(results, labels: Sequence[str], out: Path, title: str | None = None) -> Path:
    """``torque.png`` (Fig. 7): mean torque magnitude at touch and at the end of the successful
    trials, with 95 % intervals of the means and their values."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(labels) + 3.0), 3.6))
    x = np.arange(len(labels))
    table = _by_label(results, labels)
    for offset, attr, name, colour in (
        (-0.2, "torque_initial", "initial touch", "#9ecae1"),
        (0.2, "torque_final", "final grasp", "#08519c"),
    ):
        stats = [
            _mean_ci([getattr(r, attr) for r in table[label]
                      if r.success and getattr(r, attr) is not None])
            for label in labels
        ]  # fmt: skip
        means = np.array([m[0] if m else 0.0 for m in stats])
        lows = np.array([m[0] - m[1] if m else 0.0 for m in stats])
        highs = np.array([m[2] - m[0] if m else 0.0 for m in stats])
        bars = ax.bar(x + offset, means, 0.4, label=name, color=colour, edgecolor="black",
                      linewidth=0.4, yerr=[lows, highs], capsize=2,
                      error_kw={"elinewidth": 0.8})  # fmt: skip
        ax.bar_label(bars, labels=[f"{m:.2f}" if m else "" for m in means], fontsize=6,
                     padding=3)  # fmt: skip
        top = float(np.max(means + highs)) if len(means) else 0.1
        ax.set_ylim(0, max(ax.get_ylim()[1], top * 1.2, 0.1))
    wins = [sum(1 for r in table[label] if r.success) for label in labels]
    ticks = [f"{_tick(label)}\nn={n}" for label, n in zip(labels, wins, strict=True)]
    ax.set_xticks(x, ticks, fontsize=8)
    ax.set_ylabel("torque magnitude |tau| [N*m]")
    _side_legend(ax, title="mean, whisker = 95 % CI", title_fontsize=7)
    ax.set_title(_title(title, "torque magnitude of the successful trials"), fontsize=9)
    return _save(fig, out)


DPI = 200  # [dots per inch] of the PNGs (a PDF beside each)


def _save(fig, out: Path, rect: tuple[float, float, float, float] = (0, 0, 1, 1)) -> Path:
    """Save ``out`` (PNG, 200 dpi) and the same figure as PDF beside it; returns ``out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=rect)
    fig.savefig(out, dpi=DPI)
    fig.savefig(out.with_suffix(".pdf"))
    _pyplot().close(fig)
    return out


@dataclass(frozen=True)
class Figure:
    """One figure of a sweep: its file, what draws it, whether the sweep has it, its caption."""

    name: str
    draw: Callable[..., Path]  # (results, labels, out, title) -> out
    applies: Callable[[Sequence, Sequence[str]], bool]
    caption: str


def _has_baselines(results, labels: Sequence[str]) -> bool:
    return (
        "mimo" in labels
        and any(x.startswith("ftr-") for x in labels)
        and any(x.startswith("ua-") for x in labels)
    )


def _against(prefix: str, caption: str) -> Callable[..., Path]:
    def draw(results, labels, out, title):
        chosen = ["mimo", *[x for x in labels if x.startswith(prefix)]]
        subset = [r for r in results if r.controller in chosen]
        return results_figure(subset, chosen, out, _title(title, caption))

    return draw


_SUCCESS_CAPTION = (
    "Success rate per controller. The bar stacks the kinds of successful final state: "
    "fingertip grasp (solid), enveloping grasp (dotted), a grasp that ended on a joint limit "
    "(hatched); the open bar above is the trials that held the object without being a success "
    "(caged, or not enveloped where the experiment asks for an enveloping grasp). The whisker "
    "is the 95 % Wilson score interval of the success rate, n the trials under the bar; a red "
    "diamond is the paper's rate, shown where the sweep covers exactly the paper's conditions."
)
_POSE_CAPTION = (
    "Pose change of the successful trials [deg], log axis: how far the object turned and moved "
    "while the hand closed (the paper's metric). Bar = median, whisker = interquartile range, "
    "x = mean with its value; red diamond = the paper's mean where the sweep is the paper's."
)
_RESULTS_CAPTION = (
    "The success rate (top) and the pose change of the successes (bottom, log axis) for each "
    "swept dimension: object, object location [mm from the palm], initial distal angle [deg] "
    "(n/a: the underactuated variant cannot set it), fingertip friction, and overall; n = "
    "trials per bar (n=24/8 when the controllers' counts differ). Bars and whiskers as in "
    "success.png and pose_change.png; the paper's values are on the overall panels."
)
_TORQUE_CAPTION = (
    "Torque magnitude |tau| [N*m] (the norm of the four joint torques) of the successful trials "
    "at the initial touch and at the end of the grasp: mean, whisker = its 95 % interval "
    "(normal approximation), value written above; n = successful trials. Success and pose "
    "change compare at the torque each controller reached. The paper's Fig. 7 gives no "
    "numbers (only that the levels are similar), so no paper mark is drawn."
)
FIGURES: list[Figure] = [
    Figure("success.png", lambda res, lab, out, t: success_figure(res, lab, out, t),
           lambda res, lab: True, _SUCCESS_CAPTION),
    Figure("pose_change.png", lambda res, lab, out, t: pose_figure(res, lab, out, t),
           lambda res, lab: True, _POSE_CAPTION),
    Figure("vs_fixed_ratio.png", _against("ftr-", "MIMO vs fixed torque ratio (Fig. 6)"),
           _has_baselines, "The paper's Fig. 6: MIMO against the fixed torque ratio controllers. "
           + _RESULTS_CAPTION),
    Figure("vs_underactuated.png", _against("ua-", "MIMO vs underactuated (Fig. 8)"),
           _has_baselines, "The paper's Fig. 8: MIMO against the underactuated variant. "
           + _RESULTS_CAPTION),
    Figure("results.png", lambda res, lab, out, t: results_figure(res, lab, out, t or ""),
           lambda res, lab: not _has_baselines(res, lab), _RESULTS_CAPTION),
    Figure("torque.png", lambda res, lab, out, t: torque_figure(res, lab, out, t),
           lambda res, lab: True, _TORQUE_CAPTION),
    Figure("disturbance.png", draw_disturbance, has_disturbance, DISTURBANCE_CAPTION),
]  # fmt: skip


def captions(results, labels: Sequence[str], names: Sequence[str], title: str | None) -> str:
    """``README.md`` of a figure directory: each figure's caption, then every label."""
    by_name = {f.name: f for f in FIGURES}
    lines = [f"# Figures of {title or 'the sweep'}", ""]
    lines += [
        "Each figure is a PNG (200 dpi) with a PDF of the same name beside it. Rates are over "
        "trials judged by the simulator's ground truth.",
        "",
    ]
    for name in names:
        lines += [f"## {name}", "", by_name[name].caption, ""]
    lines += ["## Labels", ""]
    for label in labels:
        lines.append(f"* **{display_name(label)}** (`{label}`): {label_meaning(label)}.")
    lines += [
        "* **n**: the trials under a bar (for pose change and torque: the successful ones).",
        "* **95 % Wilson interval**: the score interval of a binomial rate; **IQR**: the 25th "
        "to 75th percentile.",
        "* **paper**: the values of Chen & Ciocarlie (IROS 2018), section VI.",
        "",
    ]
    return "\n".join(lines)


def write_figures(
    fig_dir: Path,
    results,
    labels: Sequence[str],
    summary: dict | None = None,
    title: str | None = None,
) -> list[Path]:
    """The figures of ``results`` into ``fig_dir`` (PNG and PDF each) and their captions
    (``README.md``); returns the PNGs, then ``README.md``.

    ``title``: the scenario's name, at the start of every title. ``summary``: accepted for the
    callers that have it; every figure is drawn from ``results`` (the same numbers, computed
    by :func:`~seagrip.sim.summary.summarize`). When the sweep has MIMO with both the fixed
    torque ratio and the underactuated baselines, ``vs_fixed_ratio.png`` and
    ``vs_underactuated.png`` show them against MIMO as the paper's Fig. 6 and Fig. 8 do;
    otherwise ``results.png`` shows every controller.
    """
    del summary  # the figures recompute from the rows, so they cannot disagree with them
    fig_dir = Path(fig_dir)
    labels = [label for label in labels if any(r.controller == label for r in results)]
    written = [
        figure.draw(results, labels, fig_dir / figure.name, title)
        for figure in FIGURES
        if figure.applies(results, labels)
    ]
    readme = fig_dir / "README.md"
    readme.write_text(captions(results, labels, [p.name for p in written], title))
    return [*written, readme]
