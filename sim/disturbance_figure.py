"""The disturbance stage's figure: the loads each controller's grasps take, direction by direction.

One panel per figure of :data:`~seagrip.sim.disturbance.METRICS`: per controller label the
median over its successful trials (a dot) with the interquartile range (whiskers) on a log axis,
``n`` under each label, and for every comparison with MIMO the median ratio and the Wilcoxon
p-value in the panel. Drawn from ``summary.json``'s numbers, so the figure cannot disagree with
them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .disturbance import METRICS

TITLES = {
    "pullout_loss_N": ("pull-out: load at loss", "N"),
    "lateral_5mm_N": ("lateral: load that moves it 5 mm", "N"),
    "lateral_loss_N": ("lateral: load at loss", "N"),
    "torque_5deg_Nm": ("torque: load that turns it 5 deg", "N*m"),
    "torque_loss_Nm": ("torque: load at loss", "N*m"),
}
CAPTION = (
    "After the hold, each held object pushed by a ramped load through its "
    "centre, one direction per rerun from the same held state (pull-out along the fingers, "
    "lateral both ways, torque about the grasp plane's normal both ways; for two ways the "
    "weaker). Per controller: median over its successful trials (dot), interquartile range "
    "(whiskers), n under the label; log axis. Ratios and p-values: MIMO against each label, "
    "median of the per-pair ratios, exact two-sided Wilcoxon signed-rank test."
)


def disturbance_figure(summary: dict, labels: Sequence[str], out: Path, dpi: int = 200) -> Path:
    """Draw the figure into ``out`` (PNG, or PDF by its suffix); returns ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    controllers = summary["controllers"]
    shown = [lab for lab in labels if controllers.get(lab, {}).get("disturbance")]
    versus = {c["b"]: c.get("disturbance", {}) for c in summary.get("comparisons", [])}
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 4.2))
    for ax, name in zip(axes, METRICS, strict=True):
        title, unit = TITLES[name]
        ticks = []
        for x, label in enumerate(shown):
            stats = controllers[label]["disturbance"].get(name)
            if stats is None:
                ticks.append(f"{label}\nn=0")
                continue
            low, high = stats["iqr"]
            median = stats["median"]
            ax.errorbar(
                [x], [median], yerr=[[median - low], [high - median]], fmt="o",
                color="C0" if label == "mimo" else "C1", capsize=4,
            )  # fmt: skip
            ticks.append(f"{label}\nn={stats['n']}")
        ax.set_xticks(range(len(shown)), ticks, fontsize=7)
        ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
        ax.set_ylabel(unit)
        notes = []
        for label in shown:
            entry = versus.get(label, {}).get(name)
            if entry and entry["median_ratio"] is not None:
                notes.append(f"{label}: x{entry['median_ratio']:.2g}, p={entry['p_value']:.2g}")
        if notes:
            ax.text(0.02, 0.02, "MIMO vs\n" + "\n".join(notes), transform=ax.transAxes,
                    fontsize=6, va="bottom")  # fmt: skip
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{summary.get('scenario', '')}: loads a held grasp takes (median, IQR)")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def has_disturbance(results, labels: Sequence[str]) -> bool:
    """Whether any trial of ``results`` went through the disturbance stage."""
    return any(getattr(r, "disturbance", None) for r in results)


def draw_disturbance(results, labels: Sequence[str], out: Path, title: str | None) -> Path:
    """The figure of ``results`` into ``out`` (PNG, and a PDF beside it); the numbers are
    :func:`~seagrip.sim.summary.summarize`'s and :func:`~seagrip.sim.summary.comparisons`'."""
    from .summary import comparisons, summarize

    summary = {
        "scenario": title or "",
        "controllers": summarize(results, labels),
        "comparisons": comparisons(results, labels),
    }
    out = disturbance_figure(summary, labels, Path(out))
    disturbance_figure(summary, labels, Path(out).with_suffix(".pdf"))
    return out


__all__ = ["CAPTION", "disturbance_figure", "draw_disturbance", "has_disturbance"]
