"""The fingertip-to-enveloping transition on the real MuJoCo model: after a MIMO fingertip grasp,
joint torque control first pulls the object in at the top of the paper's ratio range, then grasps
it at the requested ratio; the object ends on the proximal links (scored from ground truth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seagrip.controllers.sequencer import GraspConfig
from seagrip.drivers.mujoco.objects import ObjectSpec
from seagrip.sim.experiment import ControllerLabel, RunnerConfig, TrialSpec, run_trial
from seagrip.sim.scenario import parse_scenario

CYLINDER = ObjectSpec("cylinder_62", "cylinder", diameter=0.062, mass=0.13)
THEN_HALF = ControllerLabel("mimo-then-0.5", "transition", 0.5)


def transition_trial(config: GraspConfig, seed: int = 0):
    spec = TrialSpec(0, "transition", THEN_HALF, CYLINDER, 0.122, math.radians(20), 0.5, seed)
    return run_trial(spec, RunnerConfig(grasp=config))


@pytest.mark.parametrize("seed", [0, 1])
def test_transition_pulls_the_object_onto_the_proximal_links(seed):
    result = transition_trial(GraspConfig(), seed)
    assert result.outcome == "holding"
    assert result.kind == "enveloping" and result.success
    # it ends under the requested ratio at the transition torque: |(T, 0.5 T, T, 0.5 T)|
    cfg = GraspConfig()
    want = np.linalg.norm([1, 0.5, 1, 0.5]) * cfg.transition_torque
    assert result.torque_final == pytest.approx(want, rel=0.05)


def test_a_single_ratio_of_one_half_curls_the_distal_links_over_it_instead():
    """The same trial with no pull-in stage (pull ratio = the requested 0.5): the distal links
    curl over the object and it stays on them, a fingertip grasp."""
    result = transition_trial(GraspConfig(transition_pull_ratio=0.5))
    assert result.outcome == "holding"
    assert result.kind == "fingertip" and not result.success


def test_transition_envelops_on_the_randomised_bench():
    scenario = parse_scenario(
        {
            "experiment": "transition",
            "controllers": ["mimo-then-0.5"],
            "objects": [{"name": "c62", "shape": "cylinder", "diameter": 0.062, "mass": 0.13}],
            "sweep": {"locations": [0.11], "distal_angles_deg": [20], "friction": [0.5],
                      "replicates": 3},
            "grasp": {"tendon_compliance": 5e-6},
        }
    )  # fmt: skip
    kinds = [run_trial(s, RunnerConfig(grasp=scenario.grasp)).kind for s in scenario.trials()]
    assert kinds == ["enveloping"] * 3


BOX = ObjectSpec("box_52x60", "box", size_x=0.052, size_y=0.060, mass=0.14)


def test_a_pull_in_that_stops_on_the_open_stops_regrasps_and_envelops():
    """The far box: the pull-in ends with both proximal joints on their open stops, the object
    short of the proximal links, and a grasp at 0.5 from there pushes it back out. The ratchet
    opens, grasps it again where it now is, pulls again, and envelops it."""
    spec = TrialSpec(0, "transition", THEN_HALF, BOX, 0.137, math.radians(40), 0.5, 3)
    without = run_trial(spec, RunnerConfig(grasp=GraspConfig(transition_regrasps=0)))
    assert without.held_before_transition and without.kind != "enveloping"
    ratchet = run_trial(spec, RunnerConfig(grasp=GraspConfig()))
    assert ratchet.held_before_transition and ratchet.kind == "enveloping" and ratchet.success
    assert not ratchet.gave_up
