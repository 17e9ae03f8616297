"""The development scenarios (sim/scenarios/dev-*.toml), where all tuning happens, share no
object, location, touch pose or pad friction with the paper's sweeps (the test set), and run
the paper's controller labels on the randomised bench with replicates."""

from __future__ import annotations

import pytest

from seagrip.sim.scenario import SCENARIO_DIR, load_scenario

PAIRS = [("dev-fingertip", "paper-fingertip"), ("dev-envelop", "paper-envelop"),
         ("dev-transition", "paper-transition")]  # fmt: skip


def _objects(scenario) -> set:
    return {(o.shape, o.diameter, o.size_x, o.size_y, o.sides) for o in scenario.objects}


@pytest.mark.parametrize(("dev", "paper"), PAIRS)
def test_development_set_is_disjoint_from_the_test_set(dev, paper):
    path = SCENARIO_DIR / f"{dev}.toml"
    assert path.read_text().startswith(
        "# development set: all tuning happens here; the paper-*.toml sweeps are the test set"
    )
    d, p = load_scenario(path), load_scenario(SCENARIO_DIR / f"{paper}.toml")
    assert d.experiment == p.experiment and d.labels == p.labels
    assert not _objects(d) & _objects(p)
    assert not set(d.locations) & set(p.locations)
    assert not set(d.friction) & set(p.friction)
    if d.experiment != "envelop":  # the enveloping grasps have no touch-pose dimension
        assert not set(d.distal_angles) & set(p.distal_angles)
    assert d.replicates >= 2
    assert d.trials(), "no trials"
