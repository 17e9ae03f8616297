"""Statistics of a sweep: Wilson intervals, the exact McNemar test, pairing, and the figures."""

from __future__ import annotations

import math
import random
import struct
from dataclasses import replace
from pathlib import Path

import pytest
from helpers import Row

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.statistics import mcnemar_exact, wilson_interval
from seagrip.sim.console_summary import console_summary
from seagrip.sim.paper_results import paper_values
from seagrip.sim.report import write_figures
from seagrip.sim.scenario import resolve_scenario
from seagrip.sim.summary import comparisons, summarize


def _failed(row: Row) -> Row:
    return replace(row, success=False, held=False, kind="failed")


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [  # Newcombe (1998), Statistics in Medicine 17:857, Table II, method 3 (score interval)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_matches_the_published_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


def test_wilson_interval_edges_and_bad_counts():
    z2 = 1.959963984540054**2
    assert wilson_interval(0, 10) == (0.0, pytest.approx(z2 / (10 + z2)))
    assert wilson_interval(10, 10) == (pytest.approx(10 / (10 + z2)), 1.0)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(66, 72)  # the paper's 91.67 % on 72 trials
    assert lo < 66 / 72 < hi and (round(lo, 4), round(hi, 4)) == (0.8299, 0.9612)
    with pytest.raises(ConfigError, match="successes"):
        wilson_interval(5, 4)
    with pytest.raises(ConfigError, match="trials"):
        wilson_interval(1, -3)


def test_mcnemar_exact_against_hand_computation():
    # 12 discordant pairs, 10 to 2: 2 * (C(12,0) + C(12,1) + C(12,2)) / 2**12 = 158 / 4096
    assert mcnemar_exact(10, 2) == pytest.approx(158 / 4096) == pytest.approx(0.0386, abs=1e-4)
    assert mcnemar_exact(2, 10) == mcnemar_exact(10, 2)
    assert mcnemar_exact(0, 0) == 1.0 and mcnemar_exact(3, 3) == 1.0
    assert mcnemar_exact(6, 0) == pytest.approx(2 / 64)
    with pytest.raises(ConfigError, match="a_only"):
        mcnemar_exact(-1, 2)


def _sweep() -> list[Row]:
    """mimo and ftr-0.4 over 2 objects x 3 angles x 2 replicates; ua-0.4 over the cells."""
    rows = []
    for obj in ("big_box", "small_box"):
        for rep in (0, 1):
            for angle in (0.0, 30.0, 60.0):
                base = Row("mimo", obj, distal_angle_deg=angle, replicate=rep)
                fails = (obj, rep, angle) == ("big_box", 0, 60.0)  # mimo's one failure
                rows.append(_failed(base) if fails else base)
                ftr = replace(base, controller="ftr-0.4", pose_change_deg=40.0, torque_final=0.7)
                rows.append(ftr if angle == 30.0 else _failed(ftr))  # ftr: only 30 deg holds
            ua = Row("ua-0.4", obj, distal_angle_deg=None, replicate=rep, kind="enveloping")
            rows.append(ua if obj == "big_box" else _failed(ua))
    return rows


def test_summary_of_each_controller():
    rows = _sweep()
    rows[0] = replace(rows[0], pose_change_deg=0.5)
    summary = summarize(rows, ["mimo", "ftr-0.4", "ua-0.4"])
    mimo = summary["mimo"]
    assert mimo["trials"] == 12 and mimo["success_rate"] == pytest.approx(11 / 12)
    assert mimo["success_ci95"] == list(wilson_interval(11, 12))
    assert mimo["outcomes"] == {
        "fingertip": pytest.approx(11 / 12), "enveloping": 0.0, "joint_limit": 0.0,
        "caged": 0.0, "failed": pytest.approx(1 / 12),
    }  # fmt: skip
    assert mimo["pose_change_deg_mean"] == pytest.approx((0.5 + 10 * 1.0) / 11)
    assert mimo["pose_change_deg_median"] == 1.0 and mimo["pose_change_deg_iqr"] == [1.0, 1.0]
    assert mimo["torque_final_mean"] == 1.0
    ftr = summary["ftr-0.4"]
    assert ftr["success_rate"] == pytest.approx(4 / 12) and ftr["torque_final_mean"] == 0.7
    assert summary["ua-0.4"]["outcomes"]["enveloping"] == 0.5
    for entry in summary.values():
        assert sum(entry["outcomes"].values()) == pytest.approx(1.0)


def test_held_and_caged_are_reported_apart_from_success():
    rows = [
        Row("mimo-then-0.5", experiment="transition", kind="enveloping"),
        Row("mimo-then-0.5", experiment="transition", kind="fingertip", success=False),
        Row("mimo-then-0.5", experiment="transition", kind="caged", success=False),
        _failed(Row("mimo-then-0.5", experiment="transition")),
    ]
    entry = summarize(rows, ["mimo-then-0.5"])["mimo-then-0.5"]
    assert entry["success_rate"] == 0.25 and entry["held_rate"] == 0.75
    assert entry["held_ci95"] == list(wilson_interval(3, 4))
    assert entry["outcomes"]["caged"] == 0.25
    assert entry["pose_change_deg_iqr"] == [1.0, 1.0]  # of the one success
    with pytest.raises(ConfigError, match="kind"):
        summarize([Row("mimo", kind="pinched")], ["mimo"])


def test_give_ups_and_the_transition_counts_per_label():
    rows = [
        _failed(Row("mimo-then-0.5", experiment="transition", gave_up=True)),
        _failed(Row("mimo-then-0.5", experiment="transition", gave_up=True,
                    gave_up_while_held=True, held_before_transition=True)),
        Row("mimo-then-0.5", experiment="transition", kind="enveloping",
            held_before_transition=True),
        Row("mimo-then-0.5", experiment="transition", kind="enveloping",
            held_before_transition=False),
    ]  # fmt: skip
    entry = summarize(rows, ["mimo-then-0.5"])["mimo-then-0.5"]
    assert entry["gave_up"] == 0.5 and entry["gave_up_while_held"] == 0.25
    # of the three that reached the transition, two were held; one of those two enveloped
    assert entry["held_before_transition"] == pytest.approx(2 / 3)
    assert entry["enveloped_given_held"] == 0.5
    # trials.csv spells the booleans as text
    csv_rows = [replace(r, gave_up=str(r.gave_up)) for r in rows]
    assert summarize(csv_rows, ["mimo-then-0.5"])["mimo-then-0.5"]["gave_up"] == 0.5
    assert "held_before_transition" not in summarize([Row("mimo")], ["mimo"])["mimo"]


def test_interquartile_range_interpolates_like_numpy():
    rows = [Row("mimo", pose_change_deg=float(v), replicate=i) for i, v in enumerate([1, 2, 3, 4])]
    entry = summarize(rows, ["mimo"])["mimo"]
    assert entry["pose_change_deg_median"] == 2.5 and entry["pose_change_deg_iqr"] == [1.75, 3.25]


def test_paired_comparisons_per_trial_and_per_cell():
    found = {c["b"]: c for c in comparisons(_sweep(), ["mimo", "ftr-0.4", "ua-0.4"])}
    ftr = found["ftr-0.4"]
    # per trial: 12 pairs; mimo alone holds at 0 deg (4) and at 60 deg (3 of 4), never ftr alone
    assert (ftr["unit"], ftr["pairs"], ftr["a_only"], ftr["b_only"]) == ("trial", 12, 7, 0)
    assert ftr["p_value"] == pytest.approx(mcnemar_exact(7, 0))
    assert ftr["a_torque_final_mean"] == 1.0 and ftr["b_torque_final_mean"] == 0.7
    assert ftr["unpaired"] == 0
    ua = found["ua-0.4"]
    # per cell (object x replicate), one mimo touch pose per cell, rotating 0, 30, 60, 0 deg over
    # the sorted cells: the big box ties (mimo 0 and 30 deg hold, so does ua), the small box's two
    # cells go to mimo (60 and 0 deg hold, ua fails); mimo's 60-deg failure is not drawn
    assert (ua["unit"], ua["pairs"], ua["a_only"], ua["b_only"]) == ("cell", 4, 2, 0)
    assert ua["a_success_rate"] == 1.0 and ua["b_success_rate"] == 0.5
    assert ua["p_value"] == pytest.approx(mcnemar_exact(2, 0))
    assert ua["unpaired"] == 12 - 4  # the touch poses not drawn


def test_pairs_need_the_same_conditions_and_replicate():
    rows = [Row("mimo", replicate=0), _failed(Row("ftr-0.3", replicate=1))]
    assert comparisons(rows, ["mimo", "ftr-0.3"]) == []  # no common conditions: no entry
    rows += [_failed(Row("ftr-0.3", replicate=0)), Row("mimo", object="small_box")]
    (entry,) = comparisons(rows, ["mimo", "ftr-0.3"])
    assert (entry["pairs"], entry["a_only"], entry["unpaired"]) == (1, 1, 2)
    assert comparisons(rows, ["ftr-0.3"]) == []  # no reference
    with pytest.raises(ConfigError, match="pairing is ambiguous"):
        comparisons([Row("mimo"), Row("mimo"), Row("ftr-0.3")], ["mimo", "ftr-0.3"])


def _paper_rows(success_every: int) -> list[Row]:
    rows = []
    for s in resolve_scenario("paper-fingertip").trials():
        angle = None if s.distal_angle is None else round(math.degrees(s.distal_angle), 3)
        row = Row(s.controller.label, s.obj.name, round(s.location * 1000, 3), angle, s.friction,
                  pose_change_deg=0.3 if s.controller.label == "mimo" else 30.0)  # fmt: skip
        rows.append(row if s.index % success_every else _failed(row))
    return rows


def test_paper_values_only_where_the_sweep_is_the_papers():
    rows = _paper_rows(5)
    labels = list(dict.fromkeys(r.controller for r in rows))
    success, pose = paper_values(rows, labels)
    assert success["mimo"] == 0.9167 and success["ua-0.5"] == 0.875 and len(success) == 7
    assert pose == {"mimo": 9.96, "ftr-0.3": 41.55, "ftr-0.4": 31.93, "ftr-0.5": 81.14}
    other = [r for r in rows if r.location_mm != 140.0]  # not the paper's sweep any more
    assert paper_values(other, labels) == ({}, {})


def test_write_figures_on_the_paper_sweep(tmp_path: Path):
    rows = _paper_rows(4)
    labels = list(dict.fromkeys(r.controller for r in rows))
    paths = write_figures(tmp_path / "figures", rows, labels, title="paper-fingertip")
    names = [p.name for p in paths]
    assert names == [
        "success.png", "pose_change.png", "vs_fixed_ratio.png", "vs_underactuated.png",
        "torque.png", "README.md",
    ]  # fmt: skip
    for p in paths[:-1]:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
        width, height = struct.unpack(">II", data[16:24])
        assert width >= 1000 and height >= 600  # 200 dpi, not 90
        assert p.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
    captions = paths[-1].read_text()
    for name in names[:-1]:
        assert f"## {name}" in captions
    for label in labels:  # every label explained, ftr-0.3 and ua-0.3 included
        assert f"(`{label}`)" in captions
    assert "fixed torque ratio controller" in captions and "underactuated" in captions
    assert "Wilson" in captions and "paper" in captions


def test_the_console_summary_fits_100_columns_with_units_and_the_papers_values():
    rows = _paper_rows(4)
    labels = list(dict.fromkeys(r.controller for r in rows))
    summary = {
        "controllers": summarize(rows, labels),
        "comparisons": [
            {"a": "mimo", "b": "ftr-0.3", "pairs": 216, "a_only": 40, "b_only": 9, "p_value": 1e-5}
        ],
        "wall_s": 1.0,
        "sim_s": 2.0,
        "trials": len(rows),
        "jobs": 2,
    }
    text = console_summary(summary, paper_values(rows, labels))
    assert max(len(line) for line in text.splitlines()) <= 100, text
    assert "[%]" in text and "[deg]" in text and "[N*m]" in text
    mimo = next(line for line in text.splitlines() if line.startswith("MIMO "))
    assert "91.7" in mimo  # the paper's rate beside the result
    pose = [line for line in text.splitlines() if line.startswith("MIMO ")][1]
    assert "9.96" in pose


def test_the_per_cell_pairing_does_not_favour_either_side_when_both_are_equal():
    """Both controllers succeed with 0.9, independently: the test must reject at about its
    nominal 5 % (a cell scored by its fraction of successful poses rejected in about 70 %)."""
    trials = []  # (succeeded, failed) of each trial of a sweep, built once
    for cell in range(120):
        obj, rep = f"object{cell % 8}", cell // 8
        for angle in (0.0, 30.0, 60.0):
            row = Row("mimo", obj, distal_angle_deg=angle, replicate=rep)
            trials.append((row, _failed(row)))
        ua = Row("ua-0.4", obj, distal_angle_deg=None, replicate=rep)
        trials.append((ua, _failed(ua)))
    rng = random.Random(1)
    rejected = 0
    sweeps = 200
    for _ in range(sweeps):
        rows = [held if rng.random() < 0.9 else failed for held, failed in trials]
        (entry,) = comparisons(rows, ["mimo", "ua-0.4"])
        rejected += entry["p_value"] < 0.05
    assert rejected / sweeps <= 0.08
