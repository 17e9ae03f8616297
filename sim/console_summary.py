"""The sweep's summary as console text: rates, pose change and torque beside the paper's values,
the paired comparisons and the run's cost, in at most 100 columns."""

from __future__ import annotations

import textwrap

from .report import display_name

CONSOLE_WIDTH = 100  # [columns] the console summary fits a 100-column terminal


def console_summary(
    summary: dict, paper: tuple[dict[str, float], dict[str, float]] = ({}, {})
) -> str:
    """The summary for the console, at most 100 columns: rates [%] with their 95 % Wilson
    intervals, pose change [deg] and torque [N*m] of the successes, the paper's values beside
    them (``paper``: the success rates and mean pose changes of
    :func:`seagrip.sim.paper_results.paper_values`), then the paired comparisons and the run's
    cost."""
    paper_success, paper_pose = paper

    def pct(value: float | None) -> str:
        return "-" if value is None else f"{value * 100:.1f}"

    def num(value: float | None, spec: str = ".2f") -> str:
        return "-" if value is None else format(value, spec)

    rows = [
        "rates [%] of the trials (success judged by ground truth, CI: 95 % Wilson interval)",
        f"{'controller':<22}{'n':>6}{'success':>9}{'CI':>13}{'paper':>7}{'held':>7}"
        f"{'tip':>6}{'env':>6}{'limit':>6}{'caged':>6}",
    ]
    for label, c in summary["controllers"].items():
        o = c["outcomes"]
        lo, hi = c.get("success_ci95") or (None, None)
        ci = f"{pct(lo)}-{pct(hi)}"
        rows.append(
            f"{display_name(label):<22.22}{c['trials']:>6}{pct(c['success_rate']):>9}{ci:>13}"
            f"{pct(paper_success.get(label)):>7}{pct(c.get('held_rate', c['success_rate'])):>7}"
            f"{pct(o['fingertip']):>6}{pct(o['enveloping']):>6}{pct(o['joint_limit']):>6}"
            f"{pct(o.get('caged', 0.0)):>6}"
        )
    rows += [
        "",
        "the successful trials: pose change [deg] and torque magnitude |tau| [N*m]",
        f"{'controller':<22}{'pose mean':>10}{'median':>8}{'paper':>7}"
        f"{'|tau| touch':>13}{'|tau| end':>11}",
    ]
    for label, c in summary["controllers"].items():
        rows.append(
            f"{display_name(label):<22.22}{num(c['pose_change_deg_mean']):>10}"
            f"{num(c.get('pose_change_deg_median')):>8}{num(paper_pose.get(label)):>7}"
            f"{num(c['torque_initial_mean'], '.3f'):>13}{num(c['torque_final_mean'], '.3f'):>11}"
        )
    comparisons = summary.get("comparisons", [])
    if comparisons:
        rows += ["", "paired comparisons (exact McNemar test on the discordant pairs)"]
    for comp in comparisons:
        rows += textwrap.wrap(
            f"{comp['a']} vs {comp['b']}: {comp['pairs']} pairs, {comp['a_only']} "
            f"{comp['a']}-only, {comp['b_only']} {comp['b']}-only, p = {comp['p_value']:.3g}",
            CONSOLE_WIDTH,
            subsequent_indent="  ",
        )
    rows.append(
        f"wall {summary['wall_s']:.1f} s for {summary['sim_s']:.1f} s simulated "
        f"({summary['trials']} trials, {summary['jobs']} jobs)"
    )
    return "\n".join(rows)
