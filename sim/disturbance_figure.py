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
    "disturbance.png: after the hold, each held object pushed by a ramped load through its "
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


def write_disturbance_figures(
    fig_dir: Path, summary: dict, labels: Sequence[str], formats: Sequence[str] = ("png", "pdf")
) -> list[Path]:
    """The figure in every format of ``formats`` into ``fig_dir``, and its caption appended to
    ``fig_dir/README.md``; nothing when no controller has disturbance figures."""
    if not any(c.get("disturbance") for c in summary["controllers"].values()):
        return []
    fig_dir = Path(fig_dir)
    paths = [disturbance_figure(summary, labels, fig_dir / f"disturbance.{f}") for f in formats]
    readme = fig_dir / "README.md"
    with open(readme, "a") as fh:
        fh.write(f"\n- {CAPTION}\n")
    return paths


__all__ = ["CAPTION", "disturbance_figure", "write_disturbance_figures"]
