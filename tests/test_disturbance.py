"""The disturbance stage on the real MuJoCo sim: reruns from the held state, the figures a
trial records, the [disturbance] table's validation, and the summary's statistics."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from helpers import Row

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.shell import run_for, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import GraspRequest, Phase
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
from seagrip.drivers.mujoco.scene import SceneSpec
from seagrip.sim.cli import main as sim_main
from seagrip.sim.disturbance import METRICS, DisturbanceConfig, Held, held_copy, push
from seagrip.sim.summary import comparisons, summarize
from seagrip.sim.trial import ControllerLabel, RunnerConfig, TrialSpec

QUICK = DisturbanceConfig(max_force=8.0, max_torque=0.3, torque_rate=0.05)


def _held_mimo_grasp(driver: SimDriver) -> Held:
    """A MIMO fingertip grasp of the big cylinder, held 0.5 s."""
    spec = TrialSpec(
        0, "fingertip", ControllerLabel("mimo", "mimo"), PAPER_OBJECTS["big_cylinder"], 0.12,
        math.radians(30), 1.2, 1,
    )  # fmt: skip
    cfg = RunnerConfig()
    low, high = driver.motor_limits
    sup = Supervisor(DEFAULT_PARAMS, low, high, driver.control_period, grasp=cfg.grasp,
                     open_pose=driver.open_pose_motor())  # fmt: skip
    start_from_driver(sup, driver, 0.0)
    assert sup.apply(GraspRequest("fingertip", "mimo", 0.5, None, spec.distal_angle), 0.0).ok
    held_since = []

    def held_half_a_second(out, now):
        if out.state.phase == Phase.HOLD and not held_since:
            held_since.append(now)
        return bool(held_since) and now - held_since[0] >= 0.5

    run = run_for(sup, driver, 8.0, until=held_half_a_second)
    assert sup.phase is Phase.HOLD
    return Held(driver, sup, run.now, cfg.scoring)


def test_a_rerun_from_the_held_state_is_the_trial_itself_pushed():
    scene = SceneSpec(obj=PAPER_OBJECTS["big_cylinder"], location=0.12, friction=1.2)
    with SimDriver(scene, control_period=0.004, seed=3, noise=True) as driver:
        run = _held_mimo_grasp(driver)
        t_held = driver.evaluator.time
        pose = driver.evaluator.object_pose().copy()
        again = push(held_copy(run), "lateral+", QUICK)
        assert driver.evaluator.time == t_held  # the held trial itself did not move on
        assert (driver.evaluator.object_pose() == pose).all()
        other_way = push(held_copy(run), "lateral-", QUICK)
        original = push(run, "lateral+", QUICK)  # the held trial itself, pushed
    assert again == original  # the same physics, sensing noise and controller state
    # MIMO's angle integral holds the object in place against a few newtons across the pads
    assert again.moved is not None and again.moved > 2.0
    assert other_way.moved is not None and other_way.moved > 2.0


def test_the_disturbance_table_is_validated_key_by_key():
    assert DisturbanceConfig.from_mapping({"force_rate": 2.0}).force_rate == 2.0
    for table, where in (
        ({"force_rat": 1.0}, "disturbance.force_rat"),
        ({"max_force": -1.0}, "disturbance.max_force"),
        ({"max_force": "big"}, "disturbance.max_force"),
        ({"moved_mm": 90.0}, "disturbance.moved_mm"),
    ):
        with pytest.raises(ConfigError) as info:
            DisturbanceConfig.from_mapping(table)
        assert info.value.field == where


def test_summary_medians_iqr_and_paired_wilcoxon():
    rows = []
    for k in range(6):
        loads = dict.fromkeys(METRICS, 1.0 + k)
        at = 100.0 + k  # [mm]
        rows.append(Row("mimo", location_mm=at, disturbance={**loads, "lateral_5mm_N": 10.0 + k}))
        rows.append(Row("ftr-0.4", location_mm=at, disturbance={**loads, "lateral_5mm_N": 1.0}))
    rows.append(Row("ftr-0.4", location_mm=99.0, success=False, kind="failed", held=False))
    summary = summarize(rows, ["mimo", "ftr-0.4"])
    lateral = summary["mimo"]["disturbance"]["lateral_5mm_N"]
    assert lateral == {"median": 12.5, "iqr": [11.25, 13.75], "n": 6}
    assert summary["ftr-0.4"]["disturbance"]["lateral_5mm_N"]["n"] == 6  # successes only
    (entry,) = comparisons(rows, ["mimo", "ftr-0.4"])
    moved = entry["disturbance"]["lateral_5mm_N"]
    assert moved["pairs"] == 6 and moved["median_ratio"] == 12.5
    assert moved["p_value"] == pytest.approx(2 / 64)  # all six pairs one way: exact
    assert entry["disturbance"]["pullout_loss_N"]["p_value"] == 1.0  # no pair differs


def test_the_cli_runs_the_stage_and_writes_its_columns_and_figure(tmp_path: Path):
    scenario = tmp_path / "push.toml"
    scenario.write_text(
        'name = "push"\nexperiment = "fingertip"\ncontrollers = ["mimo", "ftr-0.4"]\n'
        '[[objects]]\nname = "big_cylinder"\n'
        "[sweep]\nlocations = [0.12]\ndistal_angles_deg = [30]\nfriction = [1.2]\n"
        # short ramps (1 s each): the stage runs and writes its figures, whatever they are
        "[disturbance]\nmax_force = 4.0\nforce_rate = 4.0\nmax_torque = 0.1\ntorque_rate = 0.1\n"
    )
    out = tmp_path / "out"
    assert sim_main(["experiment", "run", str(scenario), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "trials.csv").read_text().splitlines()))
    assert all(float(r["lateral_5mm_N"]) > 0 for r in rows if r["success"] == "True")
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]["mimo"]["disturbance"]) == set(METRICS)
    assert "figures/disturbance.png" in summary["figures"]
    assert "disturbance.png" in (out / "figures" / "README.md").read_text()
