"""The experiment runner end to end on the real MuJoCo sim: trials, scoring, outputs, CLI."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from seagrip.drivers.mujoco.objects import PAPER_OBJECTS, ObjectSpec
from seagrip.sim.cli import main as sim_main
from seagrip.sim.experiment import CSV_FIELDS, ControllerLabel, TrialSpec, run_trial
from seagrip.sim.scoring import KINDS

SMALL = """
name = "small"
experiment = "fingertip"
controllers = ["mimo", "ftr-0.5", "ua-0.4"]

[[objects]]
name = "big_cylinder"

[sweep]
locations = [0.12]
distal_angles_deg = [0]
friction = [1.2]
"""


def test_small_scenario_end_to_end(tmp_path: Path, capsys):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL)
    out = tmp_path / "out"
    # in this process: a pool gives the rows of one process (tests/test_executor.py)
    code = sim_main(
        ["experiment", "run", str(scenario), "--out", str(out), "--jobs", "1", "--seed", "5"]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert "3/3" in captured.err  # the progress bar, on stderr
    assert "mimo" in captured.out and "ftr-0.5" in captured.out

    with open(out / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == CSV_FIELDS
    assert [r["controller"] for r in rows] == ["mimo", "ftr-0.5", "ua-0.4"]
    for r in rows:
        assert r["object"] == "big_cylinder" and float(r["location_mm"]) == 120.0
        assert r["kind"] in KINDS
        assert float(r["sim_s"]) > 0.5
        assert r["replicate"] == "0" and r["held"] in ("True", "False")
    assert rows[2]["distal_angle_deg"] == ""  # not a dimension of the underactuated variant
    # the randomised bench by default: every controller of the one condition drew the same
    # nuisances (one nuisance seed), each trial its own sensor-noise seed
    assert {r["nz_seed"] for r in rows} == {rows[0]["nz_seed"]} and rows[0]["nz_seed"]
    assert len({r["seed"] for r in rows}) == 3
    assert {r["nz_lateral_mm"] for r in rows} == {rows[0]["nz_lateral_mm"]}

    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) == {"mimo", "ftr-0.5", "ua-0.4"}
    for entry in summary["controllers"].values():
        assert set(entry) >= {
            "trials", "success_rate", "outcomes", "pose_change_deg_mean",
            "torque_initial_mean", "torque_final_mean",
        }  # fmt: skip
        assert set(entry["outcomes"]) == set(KINDS)
        assert sum(entry["outcomes"].values()) == pytest.approx(1.0)
        assert entry["trials"] == 1
    assert summary["wall_s"] > 0 and summary["sim_s"] > 1.0
    assert summary["replicates"] == 1
    assert {c["b"] for c in summary["comparisons"]} == {"ftr-0.5", "ua-0.4"}
    mimo = summary["controllers"]["mimo"]
    assert mimo["success_rate"] == 1.0 and mimo["pose_change_deg_mean"] < 3.0
    assert mimo["torque_final_mean"] > 2 * mimo["torque_initial_mean"]

    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "torque.png" in figures and "vs_fixed_ratio.png" in figures
    for name in figures:
        assert (out / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_scenario_fails_before_any_trial(tmp_path: Path, capsys):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(SMALL.replace("friction = [1.2]", "friction = [12]"))
    out = tmp_path / "out"
    code = sim_main(["experiment", "run", str(scenario), "--out", str(out)])
    assert code == 1
    err = capsys.readouterr().err
    assert "sweep.friction[0]" in err and err.count("\n") == 1  # one clear line
    assert not out.exists()


@pytest.mark.parametrize("distal_deg", [0, 60])
def test_trial_without_object_fails_cleanly(distal_deg):
    """An empty hand: the sequencer reports it and the score agrees. At 60 deg the tips meet
    in front of room for an object; the distal joints yield, the links fold, and the hand is
    found empty within a second."""
    spec = TrialSpec(
        0, "fingertip", ControllerLabel("mimo", "mimo"), PAPER_OBJECTS["small_box"], 0.2,
        math.radians(distal_deg), 1.2, 1,
    )  # fmt: skip
    result = run_trial(spec)
    assert not result.success and result.kind == "failed"
    assert result.outcome == "failed" and "nothing held" in result.reason
    assert result.gave_up and not result.gave_up_while_held
    assert result.sim_s < 2.0


def test_prism_object_mimo_trial_holds_near_the_touch_pose():
    hexagon = ObjectSpec("hexagon", "prism", diameter=0.055, sides=6, mass=0.1)
    spec = TrialSpec(
        0, "fingertip", ControllerLabel("mimo", "mimo"), hexagon, 0.12, math.radians(30), 1.2, 2
    )
    result = run_trial(spec)
    assert result.success, result
    assert result.pose_change_deg < 3.0
    assert result.torque_final > 2 * result.torque_initial
