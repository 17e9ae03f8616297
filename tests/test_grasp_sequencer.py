"""The grasp sequencer against a scripted joint-space plant: every phase and every outcome.

The plant is :class:`helpers.JointPlant`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers import DT, JointPlant

from seagrip.controllers.base import Proprioception
from seagrip.controllers.errors import ConfigError, InvalidPhase, RequestRejected
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.sea import nominal_open_pose
from seagrip.controllers.sequencer import GraspConfig, GraspSequencer
from seagrip.controllers.touch_geometry import could_hold, enclosed_room, fingers_closed
from seagrip.controllers.underactuated import UnderactuatedGraspSequencer
from seagrip.controllers.vocabulary import GraspRequest, Phase


def run(seq, plant: JointPlant, seconds: float, until=None):
    """Close the loop for ``seconds`` (or until ``until(seq)``); returns all events."""
    events = []
    if seq.phase is Phase.IDLE and seq.outcome is None and seq.touch_q is None:
        seq.reset(plant.sense(), plant.cmd)
    for _ in range(int(round(seconds / DT))):
        cmd = seq.step(plant.sense(), DT)
        plant.step(cmd)
        events += seq.drain_events()
        if until is not None and until(seq):
            break
    return events


def kinds(events, kind):
    return [e.details for e in events if e.kind == kind]


@pytest.mark.parametrize("controller", ["mimo", "torque_ratio"])
def test_fingertip_grasp_reaches_holding_then_release_to_idle(controller):
    plant = JointPlant(object_sum=-0.6, distal_walls=math.radians(30) + 0.02)
    req = GraspRequest("fingertip", controller, ratio=0.4, distal_angle=math.radians(30))
    seq = GraspSequencer(DEFAULT_PARAMS, req)
    events = run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    phases = [d["phase"] for d in kinds(events, "phase")]
    assert phases == ["approach", "squeeze", "hold"]
    assert seq.outcome == "holding" and seq.reason is None
    (touch,) = kinds(events, "touch")
    assert touch["q"][0] + touch["q"][2] == pytest.approx(-0.6, abs=0.02)
    assert touch["q"][1] == pytest.approx(math.radians(30), abs=0.06)
    (done,) = kinds(events, "grasp_done")
    assert done["outcome"] == "holding"
    tau_touch = np.linalg.norm(seq.touch_tau)
    tau_now = np.linalg.norm(plant.sense().tau)
    assert tau_now > 2.0 * tau_touch  # squeezing raised the torques
    run(seq, plant, 0.3)
    seq.request_release()
    events = run(seq, plant, 3.0, until=lambda s: s.phase is Phase.IDLE)
    assert [d["phase"] for d in kinds(events, "phase")] == ["release", "idle"]
    assert seq.outcome == "holding"
    np.testing.assert_allclose(plant.cmd, seq.open_command)


def test_envelop_grasp_wraps_distal_joints_before_touch():
    plant = JointPlant(object_sum=-1.0, distal_walls=0.9)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest("envelop", "torque_ratio", ratio=0.8))
    events = run(seq, plant, 5.0, until=lambda s: s.phase is Phase.HOLD)
    assert seq.outcome == "holding"
    (touch,) = kinds(events, "touch")
    assert touch["q"][1] == pytest.approx(0.9, abs=0.03)  # distal closed onto the object
    assert touch["q"][3] == pytest.approx(0.9, abs=0.03)


def test_no_object_fails_and_opens():
    plant = JointPlant(object_sum=None)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest("fingertip", "mimo"))
    events = run(seq, plant, 5.0, until=lambda s: s.phase is Phase.IDLE and s.outcome)
    assert seq.outcome == "failed"
    assert "nothing" in seq.reason
    (done,) = kinds(events, "grasp_done")
    assert done["outcome"] == "failed" and done["reason"] == seq.reason
    assert [d["phase"] for d in kinds(events, "phase")][-2:] == ["release", "idle"]


def test_approach_timeout():
    plant = JointPlant(object_sum=-0.6)
    cfg = GraspConfig(approach_timeout=0.05)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest(), cfg)
    run(seq, plant, 3.0, until=lambda s: s.phase is Phase.IDLE and s.outcome)
    assert seq.outcome == "timeout"
    assert "no touch" in seq.reason


def test_squeeze_timeout_when_torques_never_settle():
    plant = JointPlant(object_sum=-0.6, distal_walls=0.02)
    cfg = GraspConfig(settle_torque_band=1e-6, settle_angle_band=1e-7, squeeze_timeout=0.6)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest("fingertip", "torque_ratio"), cfg)
    events = run(seq, plant, 4.0, until=lambda s: s.phase is Phase.IDLE and s.outcome)
    assert seq.outcome == "timeout"
    assert "did not settle" in seq.reason
    assert "squeeze" in [d["phase"] for d in kinds(events, "phase")]


def test_object_squeezed_out_fails():
    """A contact that gives way under load (the object slips out): the fingers close."""
    plant = JointPlant(object_sum=-0.6, distal_walls=0.02)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest("fingertip", "torque_ratio"))
    run(seq, plant, 3.0, until=lambda s: s.phase is Phase.SQUEEZE)
    plant.object_sum = None
    plant.distal_walls = None
    run(seq, plant, 3.0, until=lambda s: s.outcome is not None)
    assert seq.outcome == "failed"
    assert "object lost" in seq.reason


def test_abort_stops_in_place_and_release_from_stopped():
    plant = JointPlant(object_sum=-0.6)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest())
    run(seq, plant, 0.1)
    assert seq.phase is Phase.APPROACH
    seq.abort("e-stop")
    assert seq.phase is Phase.STOPPED and seq.outcome == "aborted" and seq.reason == "e-stop"
    held = plant.cmd.copy()
    events = seq.drain_events()
    assert kinds(events, "grasp_done")[0]["outcome"] == "aborted"
    run(seq, plant, 0.2)
    np.testing.assert_allclose(plant.cmd, held, atol=1e-12)
    with pytest.raises(InvalidPhase):
        seq.abort("again")
    with pytest.raises(InvalidPhase):
        seq.request_transition(0.5)
    seq.request_release()
    run(seq, plant, 3.0, until=lambda s: s.phase is Phase.IDLE)
    assert seq.phase is Phase.IDLE


def test_release_during_approach_is_aborted():
    plant = JointPlant(object_sum=-0.6)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest())
    run(seq, plant, 0.1)
    seq.request_release()
    assert seq.outcome == "aborted" and seq.phase is Phase.RELEASE
    with pytest.raises(InvalidPhase):
        seq.request_release()
    run(seq, plant, 3.0, until=lambda s: s.phase is Phase.IDLE)
    with pytest.raises(InvalidPhase):
        seq.request_release()


def test_transition_from_hold_settles_back_to_hold():
    plant = JointPlant(object_sum=-0.6, distal_walls=math.radians(30) + 0.02)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest(distal_angle=math.radians(30)))
    with pytest.raises(InvalidPhase):
        seq.request_transition(0.5)
    run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    with pytest.raises(RequestRejected, match="ratio"):
        seq.request_transition(-1.0)
    assert seq.phase is Phase.HOLD
    plant.distal_walls = 0.75  # the object face the distal links now wrap onto
    seq.request_transition(0.8)
    assert seq.phase is Phase.TRANSITION
    events = run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    (done,) = kinds(events, "grasp_done")
    assert done == {**done, "outcome": "holding", "stage": "transition"}
    assert plant.q[1] == pytest.approx(0.75, abs=0.03)


def test_transition_pulls_at_the_pull_ratio_then_grasps_at_the_requested_one():
    plant = JointPlant(object_sum=-0.6, distal_walls=math.radians(30) + 0.02)
    cfg = GraspConfig(transition_pull_torque=0.25, transition_torque=0.4)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest(distal_angle=math.radians(30)), cfg)
    run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    plant.distal_walls = 0.75  # the object face the distal links now wrap onto
    seq.request_transition(0.5)
    torques = []

    def record(s):
        torques.append(plant.sense().tau)
        return s.phase is Phase.HOLD

    events = run(seq, plant, 6.0, until=record)
    (done,) = kinds(events, "grasp_done")
    assert done["outcome"] == "holding" and done["stage"] == "transition"
    torques = np.array(torques)
    # first the pull-in: distal = proximal (cfg.transition_pull_ratio = 1) at the pull torque
    pulling = np.all(np.abs(torques - 0.25) < 0.02, axis=1)
    assert pulling.sum() * DT > 0.05
    # then the grasp at the requested ratio and the transition torque
    np.testing.assert_allclose(torques[-1], [0.4, 0.2, 0.4, 0.2], atol=0.01)
    assert seq.sea_modes == ("torque",) * 4


def test_underactuated_sequence_uses_proximal_only():
    plant = JointPlant(object_sum=-0.6, distal_walls=0.3)
    seq = UnderactuatedGraspSequencer(
        DEFAULT_PARAMS, GraspRequest("fingertip", "torque_ratio", ratio=0.4), ua_ratio=0.4
    )
    start_cmd = nominal_open_pose(DEFAULT_PARAMS)
    run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    assert seq.outcome == "holding"
    np.testing.assert_allclose(plant.cmd[[1, 3]], start_cmd[[1, 3]])  # distal SEAs untouched
    assert plant.sense().tau[0] == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"type": "pinch"}, "type"),
        ({"controller": "Pid-2"}, "controller"),  # no controller name at all
        ({"controller": "sea"}, "controller"),  # not a grasp controller
        ({"ratio": 0.0}, "ratio"),
        ({"ratio": float("nan")}, "ratio"),
        ({"ratio": True}, "ratio"),
        ({"torque": -0.1}, "torque"),
        ({"torque": "1"}, "torque"),
        ({"distal_angle": 2.0}, "distal_angle"),
    ],
)
def test_request_validation_names_field(kwargs, field):
    with pytest.raises(RequestRejected) as info:
        GraspRequest(**kwargs)
    assert info.value.field == field


def test_sequencer_checks_request_against_params():
    weak = DEFAULT_PARAMS.with_changes(servo=replace(DEFAULT_PARAMS.servo, stall_torque=1.0))
    assert min(weak.max_joint_torque) < 0.9 <= 1.0  # inside the request range, not this servo's
    with pytest.raises(RequestRejected) as info:
        GraspSequencer(weak, GraspRequest(torque=0.9))
    assert info.value.field == "torque" and info.value.code == "out_of_range"


def test_config_from_mapping_names_bad_field():
    cfg = GraspConfig.from_mapping({"squeeze_torque": 0.4, "mimo": {"w": [1, 0.3, 1, 0.5]}})
    assert cfg.squeeze_torque == 0.4
    with pytest.raises(ConfigError) as info:
        GraspConfig.from_mapping({"squeeze_torqe": 0.4})
    assert info.value.field == "grasp.squeeze_torqe"
    with pytest.raises(ConfigError) as info:
        GraspConfig.from_mapping({"touch_dwell": -1})
    assert info.value.field == "grasp.touch_dwell"
    with pytest.raises(ConfigError) as info:
        GraspConfig.from_mapping({"mimo": {"b": [1, 2, 3]}})
    assert info.value.field == "mimo.b"
    for key, bad in (
        ("transition_pull_ratio", 0.0),
        ("transition_pull_ratio", 2.5),
        ("tendon_compliance", -1e-6),
        ("tendon_compliance", 0.01),
        ("transition_pull_time", 0.0),
    ):
        with pytest.raises(ConfigError) as info:
            GraspConfig.from_mapping({key: bad})
        assert info.value.field == f"grasp.{key}"
    assert GraspConfig.from_mapping({"tendon_compliance": 0}).tendon_compliance == 0


def test_fingers_closed_geometry():
    assert not fingers_closed(DEFAULT_PARAMS, np.zeros(4), 0.01)
    assert fingers_closed(DEFAULT_PARAMS, np.array([1.5, 1.6, 1.5, 1.6]), 0.01)
    # proximal -10 deg, distal 20 deg: tips about 41 mm apart (axes at +-20 mm)
    q = np.radians([-10, 20, -10, 20])
    assert not fingers_closed(DEFAULT_PARAMS, q, 0.01)


def test_closed_fingers_can_still_enclose_an_object():
    """Tips that meet in front of the palm can cage an object: the hand is empty only when the
    room the links and the palm enclose is narrower than the smallest specified object."""
    smallest = DEFAULT_PARAMS.smallest_object
    straight = np.radians([5, 0, 5, 0])  # straight fingers crossing: a 22 mm slot between them
    assert fingers_closed(DEFAULT_PARAMS, straight, 0.002)
    assert 0.018 < enclosed_room(DEFAULT_PARAMS, straight) < 0.026
    assert not could_hold(DEFAULT_PARAMS, straight, smallest, 0.002)
    cage = np.radians([-24, 60, -24, 60])  # distal links at 60 deg, tips meeting far out
    assert fingers_closed(DEFAULT_PARAMS, cage, 0.002)
    assert enclosed_room(DEFAULT_PARAMS, cage) > 0.067  # room for the paper's biggest object
    assert could_hold(DEFAULT_PARAMS, cage, smallest, 0.002)
    assert could_hold(DEFAULT_PARAMS, np.radians([-20, 20, -20, 20]), smallest, 0.002)  # open


def test_the_underactuated_hand_is_judged_on_every_pose_its_tendons_allow():
    """The same empty-hand test on the underactuated variant: one pulley per finger measures
    ``q_p + R q_d``, so the test runs on every pose with that sum."""
    seq = UnderactuatedGraspSequencer(DEFAULT_PARAMS, GraspRequest(), ua_ratio=0.4)
    r = DEFAULT_PARAMS.sea.pulley_radius / DEFAULT_PARAMS.proximal.pulley_radius
    excursion = 0.3  # [rad] q_p + 0.4 q_d of each finger
    pulley = [excursion / r, 0.0, excursion / r, 0.0]
    sense = Proprioception(0.0, pulley, pulley, pulley, [0.0] * 4, [0.0] * 4)
    poses = seq._joint_poses(sense)
    assert len(poses) > 1
    for q in poses:
        assert q[0] + 0.4 * q[1] == pytest.approx(excursion)
        assert q[2] + 0.4 * q[3] == pytest.approx(excursion)
    # some of those poses leave room for an object: not empty
    assert seq._could_hold(sense, 0.039)


# [s] of hold: the paper's hold loses 40 % of its squeeze in it (half in 12 s), and a grip lost
# at 0.8 of the hold's grip force is announced after 2.4 s, with 3.6 s left to show it once
HOLD_S = 6.0
GRIP_LOST_FRACTION = 0.8  # (default 0.5, reached after 16 s)


def _hold_torques(hold_torque_gain: float, seconds: float = HOLD_S):
    """A MIMO grasp of the scripted plant, then ``seconds`` of hold: (torques at the start of
    the hold, torques at its end, the events of the hold)."""
    plant = JointPlant(object_sum=-0.6, distal_walls=0.03)
    config = GraspConfig(hold_torque_gain=hold_torque_gain, grip_lost_fraction=GRIP_LOST_FRACTION)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest("fingertip", "mimo"), config)
    run(seq, plant, 5.0, until=lambda s: s.phase is Phase.HOLD)
    start = plant.sense().tau.copy()
    seq.drain_events()
    events = run(seq, plant, seconds, until=lambda s: s.phase is not Phase.HOLD)
    assert seq.phase is Phase.HOLD
    return start, plant.sense().tau, events


def test_the_hold_keeps_the_squeeze_where_the_grasp_put_it():
    start, end, events = _hold_torques(1.0)
    assert np.linalg.norm(end) >= 0.95 * np.linalg.norm(start)
    assert not kinds(events, "grip_lost")


def test_the_papers_hold_winds_the_squeeze_out_and_grip_lost_says_so():
    """With the hold's torque integral off, eq. 2's angle integral regulates the touch pose: the
    squeeze the grasp added past it drains away, and ``grip_lost`` is announced once."""
    start, end, events = _hold_torques(0.0)
    assert np.linalg.norm(end) < 0.65 * np.linalg.norm(start)
    (lost,) = kinds(events, "grip_lost")
    assert lost["grip_force"] < GRIP_LOST_FRACTION * lost["hold_grip_force"]


def test_sea_modes_follow_the_phases():
    """What drives each actuator, tick by tick: SEA modes, or ``mimo`` while MIMO commands."""
    plant = JointPlant(object_sum=-0.6, distal_walls=math.radians(30) + 0.02)
    seq = GraspSequencer(DEFAULT_PARAMS, GraspRequest(distal_angle=math.radians(30)))
    assert seq.sea_modes == ("motor_position",) * 4  # idle: the open pose is held
    seen: dict[Phase, set[tuple[str, ...]]] = {}

    def record(s):
        seen.setdefault(s.phase, set()).add(s.sea_modes)
        return s.phase is Phase.HOLD

    run(seq, plant, 4.0, until=record)
    assert seen[Phase.APPROACH] == {("torque", "pulley_position", "torque", "pulley_position")}
    assert seen[Phase.SQUEEZE] == {("mimo",) * 4}
    assert seq.sea_modes == ("mimo",) * 4
    plant.distal_walls = 0.75
    seq.request_transition(0.8)
    assert seq.sea_modes == ("torque",) * 4  # joint torque control through the SEAs
    run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    assert seq.sea_modes == ("torque",) * 4
    seq.request_release()
    assert seq.sea_modes == ("motor_position",) * 4
    assert isinstance(seq.sea_modes, tuple) and all(type(m) is str for m in seq.sea_modes)
    with pytest.raises(AttributeError):
        seq.sea_modes = ("torque",) * 4  # read-only


def test_sea_modes_of_the_underactuated_variant():
    plant = JointPlant(object_sum=-0.6, distal_walls=0.3)
    seq = UnderactuatedGraspSequencer(
        DEFAULT_PARAMS, GraspRequest("fingertip", "torque_ratio", ratio=0.4), ua_ratio=0.4
    )
    run(seq, plant, 0.05)
    assert seq.phase is Phase.APPROACH
    assert seq.sea_modes == ("torque", "motor_position", "torque", "motor_position")
    run(seq, plant, 4.0, until=lambda s: s.phase is Phase.HOLD)
    assert seq.sea_modes == ("torque", "motor_position", "torque", "motor_position")
