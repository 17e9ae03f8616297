"""Controllers from other packages, pip-installed and registered only through the
``seagrip.controllers`` entry point, with nothing of seagrip changed: the tutorial's example
(examples/pd_squeeze) in a sweep beside MIMO and in a real seagripd; plugins that raise, return
bad commands or fail to import (tests/plugins/faulty) fault into a hold, become error rows, or
are listed broken while the daemon runs on."""

from __future__ import annotations

import csv
import json
import time

import pytest
from helpers import deployed_daemon, tiny_scenario
from ray_head import job_pythonpath, shared_head

from seagrip.clients.errors import RequestRejected
from seagrip.controllers.vocabulary import Controller

pytestmark = pytest.mark.xdist_group("ray")  # Ray clusters: one at a time

RATE = 500.0  # [Hz]


SCENARIO = """
experiment = "fingertip"
controllers = ["mimo", "pd_squeeze", "raise_in_step", "nan_command"]

[[objects]]
name = "big_cylinder"

[sweep]
locations = [0.11]
distal_angles_deg = [0, 30]
friction = [1.2, 0.6]

[grasp.pd_squeeze]
stiffness = 0.5
ratio = 0.6

[grasp.raise_in_step]
after = 20
"""


def test_a_plugin_sweeps_beside_mimo_and_a_failing_one_is_error_rows(installed_plugins, tmp_path):
    from seagrip.sim.cli import main

    scenario = tmp_path / "mine.toml"
    scenario.write_text(SCENARIO)
    out = tmp_path / "out"
    args = ["experiment", "run", str(scenario), "--out", str(out), "--jobs", "2"]
    assert main([*args, "--no-figures", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    mine = summary["controllers"]["pd_squeeze"]
    assert mine["trials"] == 4 and mine["errors"] == 0
    low, high = mine["success_ci95"]
    assert 0.0 <= low <= mine["success_rate"] <= high <= 1.0
    assert mine["success_rate"] > 0.5  # it grasps: the plugin ran the squeeze and the hold
    pairs = {c["b"]: c for c in summary["comparisons"] if c["a"] == "mimo"}
    assert pairs["pd_squeeze"]["pairs"] == 4 and 0.0 <= pairs["pd_squeeze"]["p_value"] <= 1.0
    for name in ("raise_in_step", "nan_command"):
        failing = summary["controllers"][name]
        assert failing["trials"] == 4 and failing["errors"] == 4 and failing["success_rate"] == 0
        assert pairs[name]["pairs"] == 4  # the sweep went on, and they pair like any other
    with open(out / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 16
    for row in rows:
        if row["controller"] in ("raise_in_step", "nan_command"):
            assert row["error"].startswith("controller_error: ")
            assert f"controller '{row['controller']}'" in row["error"]
            assert row["success"] == "False"
        else:
            assert row["error"] == ""
    errors = {r["controller"]: r["error"] for r in rows if r["error"]}
    assert "step raised RuntimeError: deliberate failure" in errors["raise_in_step"]
    assert "step returned a non-finite command" in errors["nan_command"]


def test_a_scenario_refuses_a_bad_plugin_table_or_a_broken_plugin(installed_plugins, tmp_path):
    from seagrip.controllers.errors import ConfigError
    from seagrip.sim.scenario import load_scenario

    bad_table = SCENARIO.replace("stiffness = 0.5", "stiffness = -1.0")
    (tmp_path / "a.toml").write_text(bad_table)
    with pytest.raises(ConfigError) as err:
        load_scenario(tmp_path / "a.toml")
    assert err.value.field == "grasp.pd_squeeze.stiffness"
    broken = SCENARIO.replace('"nan_command"]', '"broken_import"]')
    (tmp_path / "b.toml").write_text(broken)
    with pytest.raises(ConfigError) as err:
        load_scenario(tmp_path / "b.toml")
    assert err.value.field == "controllers[3]" and "ModuleNotFoundError" in err.value.reason
    unknown = SCENARIO.replace('"nan_command"]', '"mylab_pd"]')
    (tmp_path / "c.toml").write_text(unknown)
    with pytest.raises(ConfigError, match="installed plugin controller .*pd_squeeze"):
        load_scenario(tmp_path / "c.toml")


DAEMON_CONFIG = """
[grasp.pd_squeeze]
stiffness = 0.5

[grasp.raise_in_step]
after = 100
"""


@pytest.fixture(scope="module")
def plugin_daemon(installed_plugins, tmp_path_factory):
    config = tmp_path_factory.mktemp("plugin_daemon") / "seagripd.toml"
    config.write_text(DAEMON_CONFIG)
    env = {"PYTHONPATH": str(installed_plugins)}
    args = ("--config", str(config), "--rate", str(RATE))
    with deployed_daemon(*args, gripper_id="plugins", env=env) as d:
        yield d


def test_seagripd_lists_plugins_with_their_origin_and_the_broken_one(plugin_daemon):
    with plugin_daemon.gripper(timeout=3.0) as g:
        listed = {c["name"]: c for c in g.info()["controllers"]}
    assert listed["mimo"] == {"name": "mimo", "origin": "built-in", "ok": True}
    assert listed["pd_squeeze"]["origin"] == "seagrip-pd-squeeze 0.1.0"
    assert listed["pd_squeeze"]["ok"] and listed["raise_in_step"]["ok"]
    broken = listed["broken_import"]
    assert not broken["ok"] and "ModuleNotFoundError" in broken["error"]
    assert broken["origin"] == "seagrip-faulty-plugins 0.1.0"
    assert "controller plugin broken_import (seagrip-faulty-plugins 0.1.0) skipped" in (
        plugin_daemon.output()
    )


def test_seagrip_info_lists_the_controllers_and_grasp_names_what_is_installed(
    plugin_daemon, capsys
):
    from seagrip.clients.cli import main

    where = ["--connect", plugin_daemon.endpoint, "--id", plugin_daemon.gripper_id]
    assert main(["info", *where]) == 0
    out = capsys.readouterr().out
    assert "controller mimo (built-in)" in out
    assert "controller pd_squeeze (seagrip-pd-squeeze 0.1.0)" in out
    assert "controller broken_import (seagrip-faulty-plugins 0.1.0)  BROKEN: " in out
    assert main(["grasp", "--controller", "mylab_pd", "--json", *where]) == 1
    reply = json.loads(capsys.readouterr().out)
    assert reply["error"]["code"] == "out_of_range"
    assert "is not one of mimo, torque_ratio, " in reply["error"]["message"]


def test_seagripd_grasps_with_a_plugin_and_refuses_unknown_or_broken_ones(plugin_daemon):
    with plugin_daemon.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
        with pytest.raises(RequestRejected) as err:
            g.grasp(controller="mylab_pd")
        assert err.value.code == "out_of_range"
        assert "'mylab_pd' is not one of mimo, torque_ratio, " in err.value.message
        assert "pd_squeeze" in err.value.message and "broken_import" not in err.value.message
        with pytest.raises(RequestRejected) as err:
            g.grasp(controller="broken_import")
        assert err.value.code == "controller_error" and "ModuleNotFoundError" in err.value.message
        g.reset(object="big_cylinder", location=0.12).wait(timeout=10.0)  # as at start
        handle = g.grasp(type="fingertip", controller="pd_squeeze", distal_angle=0.5)
        assert handle.wait(timeout=20.0) == "holding", handle.events
        held = g.wait_state(lambda s: s["phase"] == "hold", timeout=3.0)
        assert held["controller"] == "pd_squeeze" and held["sea_modes"] == ["pd_squeeze"] * 4
        assert min(held["tau"][0], held["tau"][2]) > 0.3  # squeezing at its configured torque
        g.release()
        g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)


def test_a_plugin_that_raises_faults_into_a_hold_and_the_loop_stays_on_rate(plugin_daemon):
    with plugin_daemon.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle" and s["controller"] == "open", timeout=10.0)
        g.reset(object="big_cylinder", location=0.12).wait(timeout=10.0)  # as at start
        before = g.stats(timeout=3.0)["measured_rate_hz"]
        handle = g.grasp(type="fingertip", controller="raise_in_step")
        assert handle.wait(timeout=20.0) == "aborted"
        faulted = g.wait_state(lambda s: s["phase"] == "fault", timeout=3.0)
        assert faulted["fault"]["code"] == "controller_error"
        assert (
            "controller 'raise_in_step': step raised RuntimeError" in (faulted["fault"]["message"])
        )
        assert faulted["controller"] == Controller.HALTED.value  # every motor held
        time.sleep(0.3)  # held: the motors stay where they were, the fingers keep pressing
        later = g.wait_state(lambda s: s["seq"] > faulted["seq"] + 100, timeout=3.0)
        assert later["phase"] == "fault" and later["cmd"] == faulted["cmd"]
        assert min(later["tau"][0], later["tau"][2]) > 0.05
        # on rate: the 1 s windows after the fault as fast as the one before the grasp (the
        # best of three, as a ratio: the machine is shared and its load swings)
        windows, seen = [], g.stats(timeout=3.0)["uptime_s"]
        deadline = time.monotonic() + 8.0
        while len(windows) < 3 and time.monotonic() < deadline:
            stats = g.stats()
            if stats["uptime_s"] > seen + 0.5:  # a new window
                seen = stats["uptime_s"]
                windows.append(stats["measured_rate_hz"])
            time.sleep(0.05)
        assert g.state()["phase"] == "fault"  # still halted, and ticking
        assert max(windows) > 0.75 * before, (before, windows)
        g.clear_fault()
        g.wait_state(lambda s: s["phase"] == "idle", timeout=5.0)


TUNE_SCENARIO = tiny_scenario(
    "tiny-plugin-dev",
    ["mimo", "pd_squeeze"],
    """\
[grasp.pd_squeeze]
stiffness = 0.4
ki = 12
ramp_time = 0.3
[grasp.pd_squeeze.tune]
stiffness = [0.05, 2.0]
""",
)


def test_seagrip_tune_tunes_a_plugin_over_its_config_keys(installed_plugins, tmp_path, capsys):
    import tomllib

    from seagrip.controllers.sequencer import GraspConfig
    from seagrip.sim.cli import main
    from seagrip.sim.gains import apply_gains, load_gains

    scenario = tmp_path / "tiny.toml"
    scenario.write_text(TUNE_SCENARIO)
    out = tmp_path / "study"
    args = ["tune", str(scenario), "--out", str(out), "--quiet", "--controller", "pd_squeeze"]
    tuned_at = ["--torque-target", "mimo", "--bounds", "pd_squeeze.ki=4:30"]
    assert main([*args, "--budget", "3", *tuned_at]) == 0
    with open(out / "evaluations.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    names = ("pd_squeeze.stiffness", "pd_squeeze.ki", "pd_squeeze.ramp_time")
    assert [float(rows[0][n]) for n in names] == [0.4, 12.0, 0.3]  # the start first
    for r in rows:
        assert int(r["trials"]) == 2  # its own trials, not MIMO's
        assert 0.05 <= float(r["pd_squeeze.stiffness"]) <= 2.0  # the table's bounds
        assert 4 <= int(r["pd_squeeze.ki"]) <= 30 and "." not in r["pd_squeeze.ki"]  # an int
        assert 0.3 / 4 <= float(r["pd_squeeze.ramp_time"]) <= 0.3 * 4  # no bounds: /4..x4
    text = (out / "best.toml").read_text()
    assert "2 pd_squeeze trials each" in text
    assert "torque matched to" in text and ": MIMO (mimo; " in text  # MIMO's final torque
    best = tomllib.loads(text)["grasp"]["pd_squeeze"]
    chosen = next(r for r in rows if f"evaluation {r['evaluation']}," in text)
    assert best["stiffness"] == float(chosen["pd_squeeze.stiffness"])
    assert best["ki"] == int(chosen["pd_squeeze.ki"])
    assert best["tune"] == {"stiffness": [0.05, 2.0]}  # kept for the next study
    tuned = apply_gains(GraspConfig(), load_gains(out / "best.toml"))
    assert tuned.plugins["pd_squeeze"]["stiffness"] == best["stiffness"]
    capsys.readouterr()

    bad = [
        (["--bounds", "pd_squeeze.stiffness=1:3"], "must hold the start value 0.4"),
        (["--bounds", "pd_squeeze.ki=4:300"], "pd_squeeze.ki = 300 (a bound) is refused"),
        (["--bounds", "pd_squeeze.kq=1:2"], "'pd_squeeze.kq' is not tuned here"),
        (["--bounds", "ki=4"], "is not NAME=LOW:HIGH"),
        (["--controller", "ftr"], "--controller: 'ftr' is neither mimo nor a plugin controller"),
        (["--torque-target", "baselines"], "has no fixed-ratio baseline (ftr-R) to match"),
    ]
    for extra, message in bad:
        assert main([*args, "--budget", "1", "--out", str(tmp_path / "x"), *extra]) == 1
        assert message in capsys.readouterr().err


@pytest.mark.slow
def test_ray_workers_need_the_plugin_and_the_version_check_says_so(
    installed_plugins, request, monkeypatch
):
    """A cluster whose workers lack the plugins is refused, naming them; workers that have
    them (the same site on their PYTHONPATH) run the plugin's trial and give the row it gives
    here. One head (the session's, its nodes without plugins) serves both: the second job's
    runtime environment puts the site on its workers' PYTHONPATH."""
    pytest.importorskip("ray")
    from seagrip.controllers.errors import ConfigError
    from seagrip.sim.executor import open_executor
    from seagrip.sim.experiment import RunnerConfig, run_trial
    from seagrip.sim.scenario import parse_scenario

    address = shared_head(request)
    with pytest.raises(ConfigError) as err:
        open_executor("ray", jobs=1, ray_address=address).close()
    message = str(err.value)
    assert err.value.field == "executor"
    assert "plugin 'pd_squeeze' (seagrip-pd-squeeze 0.1.0) is not installed there" in message
    assert "install the same plugin controllers on every node" in message

    data = {
        "experiment": "fingertip", "controllers": ["pd_squeeze"],
        "objects": [{"name": "big_cylinder"}],
        "sweep": {"locations": [0.12], "distal_angles_deg": [30], "friction": [1.2]},
    }  # fmt: skip
    scenario = parse_scenario(data)
    config = RunnerConfig(grasp=scenario.grasp)
    spec = scenario.trials()[0]
    here = run_trial(spec, config)
    for name, value in job_pythonpath(installed_plugins).items():
        monkeypatch.setenv(name, value)
    with open_executor("ray", jobs=1, ray_address=address) as executor:
        (there,) = executor.map([spec], config)
    assert there.success and there.controller == "pd_squeeze"
    assert {**there.row(), "wall_s": 0} == {**here.row(), "wall_s": 0}
