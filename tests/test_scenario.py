"""Scenario files: the built-in sweeps and the rejection of malformed files (field named)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from seagrip.clients.errors import ConfigError
from seagrip.sim.nuisance import NuisanceConfig
from seagrip.sim.scenario import (
    SCENARIO_DIR,
    load_scenario,
    parse_controller,
    parse_scenario,
    resolve_scenario,
)


def test_paper_fingertip_is_the_360_trial_sweep_in_5_replicates():
    sc = resolve_scenario("paper-fingertip")
    assert sc.replicates == 5 and sc.nuisance == NuisanceConfig()  # the paper bench, randomised
    assert len(sc.trials()) == 1800
    trials = sc.trials(replicates=1)
    assert len(trials) == 360
    by_label: dict[str, int] = {}
    for t in trials:
        by_label[t.controller.label] = by_label.get(t.controller.label, 0) + 1
    assert by_label == {
        "mimo": 72, "ftr-0.3": 72, "ftr-0.4": 72, "ftr-0.5": 72,
        "ua-0.3": 24, "ua-0.4": 24, "ua-0.5": 24,
    }  # fmt: skip
    assert {t.obj.name for t in trials} == {
        "big_cylinder", "big_box", "small_cylinder", "small_box"
    }  # fmt: skip
    assert {t.location for t in trials} == {0.10, 0.12, 0.14}
    assert {t.friction for t in trials} == {1.2, 0.4}
    mimo_angles = {
        round(math.degrees(t.distal_angle)) for t in trials if t.controller.kind == "mimo"
    }
    assert mimo_angles == {0, 30, 60}
    assert all(t.distal_angle is None for t in trials if t.controller.kind == "ua")
    assert len({t.seed for t in trials}) == 360  # every trial its own noise seed
    assert [t.index for t in trials] == list(range(360))


def test_paper_envelop_and_transition():
    env = resolve_scenario("paper-envelop")
    assert len(env.trials()) == 40 and len(env.trials(replicates=1)) == 8
    assert env.experiment == "envelop"
    assert {t.location for t in env.trials()} == {0.06, 0.08}
    tr = resolve_scenario("paper-transition")
    assert len(tr.trials(replicates=1)) == 18 and tr.labels == ["mimo-then-0.5"]
    assert {t.friction for t in tr.trials()} == {0.4}
    assert {t.replicate for t in tr.trials()} == set(range(5))


def test_every_shipped_example_parses():
    for path in SCENARIO_DIR.glob("*.toml"):
        assert load_scenario(path).trials()


def test_seed_changes_the_seeds_only():
    sc = resolve_scenario("paper-envelop")
    a, b = sc.trials(0), sc.trials(7)
    assert [t.seed for t in a] != [t.seed for t in b]
    assert [t.nuisance.seed for t in a] != [t.nuisance.seed for t in b]
    assert [(t.obj, t.location) for t in a] == [(t.obj, t.location) for t in b]
    assert sc.trials(3) == sc.trials(3)  # same seed, same draws


def test_common_random_numbers_across_controllers_and_touch_poses():
    """Every controller and touch pose of one condition and replicate meets the same bench;
    each replicate and each condition its own."""
    sc = resolve_scenario("paper-fingertip")
    trials = sc.trials(replicates=2)
    by_cell: dict[tuple, set] = {}
    for t in trials:
        cell = (t.obj.name, t.location, t.friction, t.replicate)
        by_cell.setdefault(cell, set()).add(t.nuisance)
    assert len(by_cell) == 4 * 3 * 2 * 2
    assert all(len(draws) == 1 for draws in by_cell.values())  # 7 controllers x touch poses
    seeds = [next(iter(d)).seed for d in by_cell.values()]
    assert len(set(seeds)) == len(seeds)  # every condition and replicate its own draw
    assert len({t.seed for t in trials}) == len(trials)  # sensor noise: every trial its own
    first = sc.trials(replicates=1)
    assert trials[: len(first)] == first  # replicate 0 is the one-replicate sweep


def test_ideal_trials_have_no_nuisance():
    sc = resolve_scenario("paper-envelop")
    ideal = sc.trials(ideal=True)
    assert all(t.nuisance is None for t in ideal)
    assert [t.seed for t in ideal] == [t.seed for t in sc.trials()]
    assert sc.nuisance_description(ideal=True) == "ideal"
    assert sc.nuisance_description()["placement_lateral_mm"] == 3.0


def test_replicates_argument_is_checked():
    sc = resolve_scenario("paper-envelop")
    for bad in (0, -1, 1.5, True, 10_000):
        with pytest.raises(ConfigError) as info:
            sc.trials(replicates=bad)
        assert info.value.field == "replicates"


GOOD = """
experiment = "fingertip"
controllers = ["mimo", "ftr-0.4", "ua-0.4"]

[[objects]]
name = "hexagon"
shape = "prism"
sides = 6
diameter = 0.05
mass = 0.1
yaw_deg = 10.0

[[objects]]
name = "small_box"

[sweep]
locations = [0.10, 0.12]
distal_angles_deg = [0, 30]
friction = [1.0]

replicates = 2

[nuisance]
placement_lateral_mm = 5.0
latency_ticks = 0

[grasp]
squeeze_torque = 0.4
"""


def test_good_file(tmp_path: Path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD)
    sc = load_scenario(path)
    assert sc.name == "mine"
    assert sc.objects[0].shape == "prism" and sc.objects[0].yaw == pytest.approx(math.radians(10))
    assert sc.grasp.squeeze_torque == 0.4
    per_replicate = 2 * 2 * 2 * 2 + 2 * 2 * 1  # mimo+ftr x obj x loc x angle, ua
    assert sc.replicates == 2 and len(sc.trials()) == 2 * per_replicate
    assert len(sc.trials(replicates=1)) == per_replicate
    # the [nuisance] keys over the paper bench's defaults
    assert sc.nuisance.placement_lateral_mm == 5.0 and sc.nuisance.latency_ticks == 0
    assert sc.nuisance.yaw_deg == NuisanceConfig().yaw_deg
    assert all(abs(t.nuisance.lateral) <= 0.005 for t in sc.trials())


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('experiment = "fingertip"', 'experiment = "pinch"', "experiment"),
        ('controllers = ["mimo", "ftr-0.4", "ua-0.4"]', 'controllers = ["mimo", "pid"]',
         "controllers[1]"),
        ('"ftr-0.4"', '"ftr-x"', "controllers[1]"),
        ('"ftr-0.4"', '"ftr-9"', "controllers[1]"),
        ('"ftr-0.4"', '"mimo"', "controllers[1]"),
        ('"ftr-0.4"', '"mimo-then-0.5"', "controllers[1]"),
        ("controllers = [", "controlers = [", "controlers"),
        ('shape = "prism"', 'shape = "sphere"', "objects[0].shape"),
        ("diameter = 0.05", "diameter = -0.05", "objects[0].diameter"),
        ("sides = 6", "sides = 2", "objects[0].sides"),
        ("mass = 0.1", 'mass = "heavy"', "objects[0].mass"),
        ("yaw_deg = 10.0", "yaw = 10.0", "objects[0].yaw"),
        ('name = "small_box"', 'name = "hexagon"\nshape = "cylinder"\ndiameter = 0.04',
         "objects[1].name"),
        ('name = "small_box"', 'name = "tiny_box"', "objects[1].shape"),
        ("locations = [0.10, 0.12]", "locations = [0.10, 0.5]", "sweep.locations[1]"),
        ("locations = [0.10, 0.12]", "locations = []", "sweep.locations"),
        ("locations = [0.10, 0.12]", 'locations = ["near"]', "sweep.locations[0]"),
        ("friction = [1.0]", "friction = [1.0]\nspeed = [1]", "sweep.speed"),
        ("friction = [1.0]", "", "sweep.friction"),
        ("distal_angles_deg = [0, 30]", "distal_angles_deg = [0, 120]",
         "sweep.distal_angles_deg[1]"),
        ("squeeze_torque = 0.4", "squeeze_torque = -0.4", "grasp.squeeze_torque"),
        ("squeeze_torque = 0.4", "squeeze = 0.4", "grasp.squeeze"),
        ("[sweep]", "[sweeps]", "sweeps"),
        ("replicates = 2", "replicates = 0", "sweep.replicates"),
        ("replicates = 2", "replicates = 2.5", "sweep.replicates"),
        ("replicates = 2", 'replicates = "5"', "sweep.replicates"),
        ("latency_ticks = 0", "latency_ticks = 0.5", "nuisance.latency_ticks"),
        ("latency_ticks = 0", "latency_ticks = 9", "nuisance.latency_ticks"),
        ("latency_ticks = 0", "latency = 1", "nuisance.latency"),
        ("placement_lateral_mm = 5.0", "placement_lateral_mm = -1.0",
         "nuisance.placement_lateral_mm"),
        ("placement_lateral_mm = 5.0", 'placement_lateral_mm = "5"',
         "nuisance.placement_lateral_mm"),
        ("placement_lateral_mm = 5.0", "pad_compliance = 0.001", "nuisance.pad_compliance"),
        ("placement_lateral_mm = 5.0", "friction_spread = true", "nuisance.friction_spread"),
        ("locations = [0.10, 0.12]", "locations = [0.10, 0.199]", "nuisance.placement_depth_mm"),
        ("friction = [1.0]", "friction = [2.9]", "nuisance.friction_spread"),
        ('experiment = "fingertip"', 'experiment = "fingertip"\nseed = -3', "seed"),
    ],
)  # fmt: skip
def test_malformed_files_are_rejected_naming_the_field(tmp_path: Path, old, new, field):
    assert old in GOOD
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.field == field, str(info.value)
    assert str(info.value).startswith(field)


def test_not_toml_and_missing_file(tmp_path: Path):
    path = tmp_path / "broken.toml"
    path.write_text("experiment = [\n")
    with pytest.raises(ConfigError, match="not valid TOML") as info:
        load_scenario(path)
    assert info.value.field == "scenario"
    with pytest.raises(ConfigError) as info:
        resolve_scenario(str(tmp_path / "nope.toml"))
    assert "neither a built-in" in str(info.value)


def test_a_nuisance_that_is_not_a_table():
    data = {"experiment": "fingertip", "controllers": ["mimo"], "objects": [{"name": "big_box"}],
            "sweep": {"locations": [0.1], "friction": [1.0]}, "nuisance": 3}  # fmt: skip
    with pytest.raises(ConfigError) as info:
        parse_scenario(data)
    assert info.value.field == "nuisance"


def test_missing_sections():
    with pytest.raises(ConfigError) as info:
        parse_scenario({"experiment": "fingertip", "controllers": ["mimo"]})
    assert info.value.field == "objects"
    with pytest.raises(ConfigError) as info:
        parse_scenario(
            {"experiment": "fingertip", "controllers": ["mimo"], "objects": [{"name": "big_box"}]}
        )
    assert info.value.field == "sweep"


def test_controller_labels():
    assert parse_controller("ua-0.3", "c", "fingertip").ratio == 0.3
    assert parse_controller("mimo-then-0.7", "c", "transition").kind == "transition"
    assert parse_controller("mimo-paper", "c", "fingertip").kind == "mimo-paper"
    with pytest.raises(ConfigError, match="mimo-then-R"):
        parse_controller("mimo-paper", "c", "transition")
    with pytest.raises(ConfigError):
        parse_controller("ua-0.3", "c", "envelop")
    with pytest.raises(ConfigError):
        parse_controller(3, "c", "fingertip")
