"""``seagrip tune`` on a tiny development scenario: the study, its resumption, its outputs, the
gains file in its three homes, the objective's order, and the refusal to tune on the test set."""

from __future__ import annotations

import csv
import math
import multiprocessing
import os
import signal
import time
import tomllib
from pathlib import Path

import pytest
from helpers import deployed_daemon, tiny_scenario

from seagrip.clients.errors import NotConnected
from seagrip.controllers.errors import ConfigError
from seagrip.controllers.sequencer import GraspConfig
from seagrip.sim.cli import main as sim_main
from seagrip.sim.gains import apply_gains, gains_table, gains_toml, load_gains
from seagrip.sim.scenario import parse_scenario, resolve_scenario
from seagrip.sim.tune import (
    GROUPS,
    Score,
    best_trial,
    candidate,
    conflicts_with_test_set,
    search_space,
    torque_violation,
)

pytest.importorskip("optuna")

# 2 MIMO trials (and one baseline, which tune leaves out) on conditions not in the paper's sweeps
TINY = tiny_scenario("tiny-dev", ["mimo", "ftr-0.4"])


def csv_rows(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A study of budget 2, then resumed to 3; returns (scenario file, study directory, the
    first run's rows)."""
    root = tmp_path_factory.mktemp("tune")
    scenario = root / "tiny-dev.toml"
    scenario.write_text(TINY)
    out = root / "study"
    args = ["tune", str(scenario), "--out", str(out), "--quiet", "--seed", "2"]
    assert sim_main([*args, "--budget", "2"]) == 0
    first = csv_rows(out / "evaluations.csv")
    assert sim_main([*args, "--budget", "3"]) == 0  # resumes: one more evaluation
    return scenario, out, first


def test_a_study_runs_resumes_and_writes_its_outputs(study):
    scenario, out, first = study
    rows = csv_rows(out / "evaluations.csv")
    assert [int(r["evaluation"]) for r in rows] == [0, 1, 2]
    assert rows[:2] == first  # the resumed study kept what it had
    names = [p.name for p in search_space(GraspConfig())]
    start = rows[0]
    for p in search_space(GraspConfig()):  # evaluation 0 is the hand-scaled configuration
        assert float(start[p.name]) == pytest.approx(p.value(GraspConfig()))
    for r in rows:
        assert int(r["trials"]) == 2  # the MIMO trials only
        assert 0 <= float(r["success_ci95_low"]) <= float(r["success_rate"])
        assert float(r["success_rate"]) <= float(r["success_ci95_high"]) <= 1
        assert set(names) <= set(r)
    assert float(start["torque_violation"]) == pytest.approx(-0.1)  # the reference itself
    assert start["feasible"] == "True"
    assert (out / "study.db").is_file()


def test_best_toml_is_the_best_feasible_evaluation(study):
    _, out, _ = study
    rows = csv_rows(out / "evaluations.csv")
    feasible = [r for r in rows if r["feasible"] == "True"]
    best = min(feasible, key=lambda r: (float(r["objective"]), int(r["evaluation"])))
    data = tomllib.loads((out / "best.toml").read_text())
    assert set(data) == {"grasp"}
    grasp = data["grasp"]
    mimo = grasp["mimo"]
    assert len(mimo["b"]) == 6 and len(mimo["w"]) == 4
    assert mimo["b"] == [float(best[f"mimo.b{i}"]) for i in range(1, 7)]  # exactly, not rounded
    assert mimo["w"] == [1.0, float(best["mimo.w2"]), 1.0, float(best["mimo.w4"])]
    assert mimo["ramp_time"] == float(best["mimo.ramp_time"])
    for name in GROUPS["thresholds"]:
        assert grasp[name] == float(best[name])
    assert f"evaluation {best['evaluation']}," in (out / "best.toml").read_text()


def trial_rows(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv_rows(out / "trials.csv")]


def test_best_toml_loads_in_a_scenario_the_daemon_and_gains(study, tmp_path: Path):
    scenario, out, _ = study
    best = out / "best.toml"
    expected = apply_gains(GraspConfig(), load_gains(best))

    # 1. a scenario file's [grasp]
    data = tomllib.loads(TINY)
    data["grasp"] = tomllib.loads(best.read_text())["grasp"]
    assert parse_scenario(data).grasp == expected

    # 2. seagripd's config: the file as it is (a real daemon: it starts and serves) ...
    with deployed_daemon("--config", str(best), gripper_id="tuned") as daemon:
        assert daemon.info["id"] == "tuned"
    # ... and it does read the table: a broken [grasp.mimo] stops it, named
    broken = tmp_path / "broken.toml"
    broken.write_text(best.read_text().replace("b = [", "b = [1.0, "))
    with pytest.raises(NotConnected) as info:
        deployed_daemon("--config", str(broken)).start()
    assert "mimo.b: expected 6 numbers" in str(info.value)

    # 3. experiment run --gains: the same rows as the scenario file that holds the table
    with_table = tmp_path / "with-table.toml"
    with_table.write_text(TINY + "\n" + best.read_text())
    assert resolve_scenario(str(with_table)).grasp == expected
    common = ["--no-figures", "--quiet", "--seed", "1"]
    run = ["experiment", "run"]
    assert sim_main([*run, str(scenario), "--out", str(tmp_path / "a"), "--gains", str(best),
                     *common]) == 0  # fmt: skip
    assert sim_main([*run, str(with_table), "--out", str(tmp_path / "b"), *common]) == 0
    assert trial_rows(tmp_path / "a") == trial_rows(tmp_path / "b")
    assert (tmp_path / "a" / "gains.toml").read_text() == best.read_text()  # kept beside


def test_gains_change_what_they_name_and_nothing_else(tmp_path: Path):
    scenario = tmp_path / "tiny-dev.toml"
    scenario.write_text(TINY)
    stiff = tmp_path / "stiff.toml"
    b = [2 * v for v in GraspConfig().mimo.baselines]
    stiff.write_text(gains_toml({"mimo": {"b": b}}))
    common = ["--no-figures", "--quiet", "--seed", "1"]
    run = ["experiment", "run", str(scenario)]
    assert sim_main([*run, "--out", str(tmp_path / "plain"), *common]) == 0
    assert sim_main([*run, "--out", str(tmp_path / "stiff"), "--gains", str(stiff), *common]) == 0
    plain, tuned = trial_rows(tmp_path / "plain"), trial_rows(tmp_path / "stiff")
    mimo = [k for k, r in enumerate(plain) if r["controller"] == "mimo"]
    ftr = [k for k, r in enumerate(plain) if r["controller"] != "mimo"]
    assert all(plain[k] != tuned[k] for k in mimo)  # the MIMO gains changed MIMO's trials ...
    assert all(plain[k] == tuned[k] for k in ftr)  # ... and not the fixed ratio's


def test_a_killed_study_resumes_where_it_stopped(tmp_path: Path):
    scenario = tmp_path / "tiny-dev.toml"
    scenario.write_text(TINY)
    out = tmp_path / "study"
    args = ["tune", str(scenario), "--out", str(out), "--quiet", "--params", "mimo"]
    # a forked copy of this process runs the study (optuna and the sim already imported: it
    # starts at once) until it is killed
    proc = multiprocessing.get_context("fork").Process(
        target=sim_main, args=([*args, "--budget", "50"],), daemon=True
    )
    proc.start()
    try:
        deadline = time.monotonic() + 60
        while not (out / "evaluations.csv").exists() or len(csv_rows(out / "evaluations.csv")) < 2:
            assert proc.is_alive() and time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # mid-evaluation, most likely: no clean-up at all
        proc.join()
    assert proc.exitcode == -signal.SIGKILL
    kept = csv_rows(out / "evaluations.csv")
    assert sim_main([*args, "--budget", str(len(kept) + 2)]) == 0
    rows = csv_rows(out / "evaluations.csv")
    assert len(rows) == len(kept) + 2 and rows[: len(kept)] == kept
    numbers = [int(r["evaluation"]) for r in rows]
    assert numbers == sorted(numbers) and numbers[0] == 0  # the start ran once, first


def test_a_study_of_other_settings_is_not_resumed(study, capsys):
    scenario, out, _ = study
    before = (out / "evaluations.csv").read_text()
    code = sim_main(["tune", str(scenario), "--out", str(out), "--quiet", "--budget", "5"])
    assert code == 1  # the default seed (0), not the study's 2
    assert "--out: " in capsys.readouterr().err
    code = sim_main(
        ["tune", str(scenario), "--out", str(out), "--quiet", "--budget", "5", "--seed", "2",
         "--params", "mimo"]
    )  # fmt: skip
    assert code == 1
    assert (out / "evaluations.csv").read_text() == before


def test_the_test_set_is_refused_unless_allowed(tmp_path: Path, capsys):
    code = sim_main(["tune", "paper-fingertip", "--budget", "1", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 1 and "test set" in err and "--allow-test-set" in err
    assert not (tmp_path / "x").exists()
    # a file of its own name, sharing one condition with the paper's fingertip sweep
    leak = tmp_path / "leak.toml"
    leak.write_text(
        TINY.replace('name = "cyl"\nshape = "cylinder"\ndiameter = 0.056', 'name = "big_cylinder"')
        .replace("[0.11]", "[0.12]").replace("[15, 45]", "[0, 15]").replace("[0.9]", "[1.2]")
    )  # fmt: skip
    conflicts = conflicts_with_test_set(resolve_scenario(str(leak)), str(leak))
    assert conflicts == ["big_cylinder at 120 mm, touch 0 deg, friction 1.2 is a condition of "
                         "paper-fingertip"]  # fmt: skip
    assert sim_main(["tune", str(leak), "--budget", "1", "--out", str(tmp_path / "y")]) == 1
    assert "big_cylinder at 120 mm" in capsys.readouterr().err
    code = sim_main(
        ["tune", str(leak), "--budget", "1", "--out", str(tmp_path / "y"), "--allow-test-set",
         "--quiet", "--params", "touch_band"]
    )  # fmt: skip
    assert code == 0
    assert "WARNING" in capsys.readouterr().err
    assert "WARNING: tuned on conditions" in (tmp_path / "y" / "best.toml").read_text()


def test_the_development_scenarios_do_not_meet_the_test_set():
    from seagrip.sim.scenario import SCENARIO_DIR

    dev = sorted(SCENARIO_DIR.glob("dev-*.toml"))
    for path in dev:
        assert conflicts_with_test_set(resolve_scenario(str(path)), str(path)) == [], path


def test_bad_tune_arguments_name_their_option(tmp_path: Path, capsys):
    scenario = tmp_path / "tiny-dev.toml"
    scenario.write_text(TINY)
    base = ["tune", str(scenario), "--out", str(tmp_path / "s"), "--quiet"]
    for extra, option in (
        (["--budget", "0"], "--budget"),
        (["--budget", "2", "--params", "mimo.b7"], "--params"),
        (["--budget", "2", "--torque-tolerance", "0"], "--torque-tolerance"),
        (["--budget", "2", "--executor", "ray", "--ray-address", "nonsense"], "--ray-address"),
        (["--budget", "2", "--gains", str(tmp_path / "missing.toml")], "--gains"),
    ):
        assert sim_main(base + extra) == 1, extra
        assert f"error: {option}" in capsys.readouterr().err, extra
    no_mimo = tmp_path / "no-mimo.toml"
    no_mimo.write_text(TINY.replace('["mimo", "ftr-0.4"]', '["ftr-0.4"]'))
    assert sim_main(["tune", str(no_mimo), "--out", str(tmp_path / "n"), "--budget", "1"]) == 1
    assert "no MIMO controller" in capsys.readouterr().err


def test_the_torque_target_can_be_the_baselines_or_a_number(tmp_path: Path, capsys):
    scenario = tmp_path / "tiny-dev.toml"
    scenario.write_text(TINY)
    tune = ["tune", str(scenario), "--budget", "2", "--quiet", "--params", "mimo"]
    out = tmp_path / "baselines"
    assert sim_main([*tune, "--out", str(out), "--torque-target", "baselines"]) == 0
    rows = csv_rows(out / "evaluations.csv")
    # the reference: the ftr-0.4 trials' mean final torque, on the same seeds as experiment run
    run = ["experiment", "run", str(scenario), "--only", "ftr-0.4", "--no-figures", "--quiet"]
    assert sim_main([*run, "--out", str(tmp_path / "ftr")]) == 0
    held = [r for r in csv_rows(tmp_path / "ftr" / "trials.csv") if r["success"] == "True"]
    expected = sum(float(r["torque_final"]) for r in held) / len(held)
    for r in rows:
        assert float(r["torque_reference"]) == pytest.approx(expected)
        if not r["torque_final_mean"]:  # a candidate with no success has no final torque
            continue
        violation = abs(float(r["torque_final_mean"]) / expected - 1) - 0.1
        assert float(r["torque_violation"]) == pytest.approx(violation)
    assert "the fixed-ratio baselines (ftr-0.4; 2/2 held)" in (out / "best.toml").read_text()

    out = tmp_path / "given"
    assert sim_main([*tune, "--out", str(out), "--torque-target", "0.7"]) == 0
    assert {r["torque_reference"] for r in csv_rows(out / "evaluations.csv")} == {"0.7"}
    capsys.readouterr()
    for bad in ("firm", "-1", "nan", "50"):
        assert sim_main([*tune, "--out", str(tmp_path / "bad"), "--torque-target", bad]) == 1
        assert "error: --torque-target: " in capsys.readouterr().err, bad
    no_ftr = tmp_path / "no-ftr.toml"
    no_ftr.write_text(TINY.replace('["mimo", "ftr-0.4"]', '["mimo"]'))
    code = sim_main(["tune", str(no_ftr), "--out", str(tmp_path / "n"), "--budget", "1",
                     "--torque-target", "baselines"])  # fmt: skip
    assert code == 1 and "no fixed-ratio baseline" in capsys.readouterr().err


# --- the parts ------------------------------------------------------------------------------


def test_the_search_space_holds_its_start_and_respects_the_structure():
    base = GraspConfig()
    space = search_space(base)
    assert [p.name for p in space] == [*GROUPS["mimo"], *GROUPS["thresholds"]]
    assert "mimo.w1" not in GROUPS["mimo"] and "mimo.w3" not in GROUPS["mimo"]
    for p in space:
        assert 0 < p.low < p.value(base) < p.high, p
    assert {p.name: p.high for p in space}["mimo.w2"] == 1.0  # at most the own-joint weight
    assert [p.name for p in search_space(base, ["touch_band", "mimo"])][0] == "touch_band"
    with pytest.raises(ConfigError) as info:
        search_space(base, ["squeeze_torque"])
    assert info.value.field == "params"
    values = {p.name: p.high for p in space}
    tuned = candidate(base, values)
    assert tuned.mimo.baselines == tuple(values[f"mimo.b{i}"] for i in range(1, 7))
    assert tuned.mimo.weights == (1.0, values["mimo.w2"], 1.0, values["mimo.w4"])
    assert tuned.touch_band == values["touch_band"] and tuned.squeeze_torque == base.squeeze_torque


def test_one_more_success_outweighs_any_pose_change():
    n = 8
    worse = Score(trials=n, successes=6, pose_change_deg=0.0, torque_final=1.0)
    better = Score(trials=n, successes=7, pose_change_deg=1e6, torque_final=1.0)
    assert better.objective < worse.objective
    assert Score(n, 7, 0.5, 1.0).objective < Score(n, 7, 2.0, 1.0).objective
    assert Score(n, 0, None, None).objective > Score(n, 1, 1e6, 1.0).objective
    assert torque_violation(1.05, 1.0, 0.1) < 0 < torque_violation(1.2, 1.0, 0.1)
    assert torque_violation(None, 1.0, 0.1) > 0


def test_the_best_trial_is_feasible_first():
    class Trial:
        def __init__(self, number, value, violation):
            self.number, self.value = number, value
            self.user_attrs = {"torque_violation": violation}

    trials = [Trial(0, 0.5, -0.1), Trial(1, 0.1, 0.3), Trial(2, 0.4, -0.05), Trial(3, 0.4, 0.0)]
    assert best_trial(trials).number == 2
    assert best_trial([Trial(0, 0.1, 0.3), Trial(1, 0.5, 0.05)]).number == 1  # least violating


def test_gains_files_are_validated_naming_the_field(tmp_path: Path):
    def load(text: str) -> ConfigError:
        path = tmp_path / "g.toml"
        path.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_gains(path)
        return info.value

    assert load("[grasp.mimo]\nb = [1, 2, 3, 4, 5]\n").field == "grasp.mimo.b"
    assert load("[grasp.mimo]\nw = [1, 2, 0, 4]\n").field == "grasp.mimo.w[2]"
    assert load("[grasp]\ntouch_band = -1.0\n").field == "grasp.touch_band"
    assert load("[grasp]\nsqueze_torque = 0.5\n").field == "grasp.squeze_torque"
    assert load("[loop]\nrate_hz = 500.0\n").field == "loop"
    assert load("title = 'x'\n").field == "title"
    assert load("[grasp]\n").field == "grasp"
    assert load("[grasp\n").field == "gains"
    with pytest.raises(ConfigError) as info:
        load_gains(tmp_path / "absent.toml")
    assert info.value.field == "gains"


def test_a_gains_table_round_trips_exactly(tmp_path: Path):
    base = GraspConfig()
    tuned = candidate(base, {"mimo.b1": 0.1234567890123, "mimo.w2": 1e-5, "touch_band": 0.0031})
    path = tmp_path / "g.toml"
    path.write_text(gains_toml(gains_table(tuned, ["touch_band"]), ["a comment", ""]))
    assert path.read_text().startswith("# a comment\n#\n[grasp]\n")
    table = load_gains(path)
    assert apply_gains(base, table) == tuned
    # applied over another base, only the file's keys change
    other = GraspConfig(squeeze_torque=0.7, touch_dwell=0.08)
    over = apply_gains(other, table)
    assert over.squeeze_torque == 0.7 and over.touch_dwell == 0.08
    assert over.touch_band == 0.0031 and over.mimo.baselines[0] == 0.1234567890123
    assert math.isclose(over.mimo.weights[1], 1e-5)
