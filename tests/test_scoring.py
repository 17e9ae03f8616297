"""Ground-truth scoring on the real MuJoCo model: the limit watch and the kinds of final state."""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
import pytest

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.shell import run_tick, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import (
    JOINT_NAMES,
    Controller,
    GraspRequest,
    GraspType,
    Phase,
)
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
from seagrip.drivers.mujoco.scene import SceneSpec
from seagrip.sim.scoring import (
    KINDS,
    LimitWatch,
    ScoringConfig,
    joint_limit_torques,
    score_grasp,
    smallest_width,
    success_of,
)

PRELOAD = [  # [N*m] what each joint's extension spring presses into its open stop
    DEFAULT_PARAMS.joint(i).extension_stiffness
    * (DEFAULT_PARAMS.joint(i).lower - DEFAULT_PARAMS.joint(i).extension_rest)
    for i in range(4)
]


def _hold_open(driver: SimDriver, ticks: int, push: dict[str, float] | None = None) -> None:
    """Command the open pose for ``ticks`` control periods, with external joint torques [N*m]
    (``push``: + flexes) standing in for an object's push."""
    m, d = driver.mj_model, driver.mj_data
    d.qfrc_applied[:] = 0.0
    for name, tau in (push or {}).items():
        d.qfrc_applied[m.joint(name).dofadr[0]] = tau
    for _ in range(ticks):
        driver.write(driver.open_pose_motor())


def test_open_stops_carry_only_the_spring_preload_and_do_not_count():
    with SimDriver(SceneSpec(obj=None), control_period=0.004) as driver:
        watch = LimitWatch(driver.params)
        for _ in range(50):
            _hold_open(driver, 1)
            watch.observe(driver.evaluator)
        tau = joint_limit_torques(driver.evaluator)
    np.testing.assert_allclose(tau, PRELOAD, rtol=0.01)  # slack tendons: the spring only
    assert not watch.bore and watch.joints == ()


def test_a_distal_pushed_into_its_open_stop_bears_on_the_limit():
    with SimDriver(SceneSpec(obj=None), control_period=0.004) as driver:
        watch = LimitWatch(driver.params)
        for _ in range(25):  # 0.1 s: the object's push, beyond the preload, into the 0 stop
            _hold_open(driver, 1, {"d1": -0.05})
            watch.observe(driver.evaluator)
        tau = joint_limit_torques(driver.evaluator)
    assert tau[1] == pytest.approx(PRELOAD[1] + 0.05, rel=0.02)
    assert watch.bore and watch.joints == ("d1",)
    assert watch.peak_excess[1] >= 0.05  # (the step of the push overshoots at first)


def test_an_impact_shorter_than_the_time_filter_does_not_count():
    cfg = ScoringConfig()
    with SimDriver(SceneSpec(obj=None), control_period=0.004) as driver:
        watch = LimitWatch(driver.params, cfg)
        ticks = int(cfg.min_limit_time / driver.control_period) - 2
        for push in [{"d2": -0.2}] * ticks + [{}] * 25:
            _hold_open(driver, 1, push)
            watch.observe(driver.evaluator)
    assert watch.peak_excess[3] > cfg.min_limit_torque  # it was loaded, briefly
    assert not watch.bore


def test_a_joint_driven_onto_its_flexed_stop_bears_on_the_limit():
    upper = DEFAULT_PARAMS.joint(3).upper
    with SimDriver(SceneSpec(obj=None), control_period=0.004) as driver:
        watch = LimitWatch(driver.params)
        for _ in range(150):
            _hold_open(driver, 1, {"d2": 0.2})
            watch.observe(driver.evaluator)
        q = driver.evaluator.joint_angles()
        tau = joint_limit_torques(driver.evaluator)
    assert q[3] == pytest.approx(upper, abs=0.02) and tau[3] < -0.05  # the stop pushes back
    assert watch.joints == ("d2",)


@contextmanager
def _grasp(controller: str, obj: str, location: float, angle_deg: float, grasp: GraspType):
    """One real grasp through the supervisor, squeeze and a 0.3 s hold; gives (evaluator, true
    joint angles at the touch, the limit watch, the sequencer still holds) with the scene open."""
    scene = SceneSpec(obj=PAPER_OBJECTS[obj], location=location, friction=1.2)
    with SimDriver(scene, control_period=0.004, seed=3, noise=True) as driver:
        low, high = driver.motor_limits
        sup = Supervisor(DEFAULT_PARAMS, low, high, driver.control_period,
                         open_pose=driver.open_pose_motor())  # fmt: skip
        now = 0.0
        start_from_driver(sup, driver, now)
        kind = Controller.MIMO if controller == "mimo" else Controller.TORQUE_RATIO
        ratio = 0.5 if controller == "mimo" else float(controller.split("-")[1])
        reply = sup.apply(GraspRequest(grasp, kind, ratio, None, math.radians(angle_deg)), now)
        assert reply.ok, reply
        ev, watch, touch_q, held_since = driver.evaluator, LimitWatch(DEFAULT_PARAMS), None, None
        while now < 8.0:
            now += driver.control_period
            state = run_tick(sup, driver, now).state
            if touch_q is None and state.phase == Phase.SQUEEZE:
                touch_q = ev.joint_angles()
            if touch_q is not None:
                watch.observe(ev)
            if state.phase == Phase.HOLD:
                held_since = now if held_since is None else held_since
                if now - held_since >= 0.3:
                    break
            elif state.phase in (Phase.RELEASE, Phase.IDLE, Phase.FAULT):
                break
        yield ev, touch_q, watch, sup.phase is Phase.HOLD


def test_a_fingertip_hold_succeeds_in_the_fingertip_experiment_only():
    with _grasp("mimo", "big_cylinder", 0.12, 30, GraspType.FINGERTIP) as grasp:
        ev, touch_q, watch, holding = grasp
        width = smallest_width(PAPER_OBJECTS["big_cylinder"])
        tip = score_grasp(ev, DEFAULT_PARAMS, touch_q, None, width,
                          experiment="fingertip", bore_on_limit=watch.bore)  # fmt: skip
        trans = score_grasp(ev, DEFAULT_PARAMS, touch_q, None, width,
                            experiment="transition", bore_on_limit=watch.bore)  # fmt: skip
        # ground truth alone judges: the sequencer's own view does not enter the score
        assert holding
        with pytest.raises(ConfigError, match="experiment"):
            score_grasp(ev, DEFAULT_PARAMS, touch_q, experiment="pinch")
    assert (tip.kind, tip.success, tip.held) == ("fingertip", True, True)
    assert tip.pose_change_deg is not None and tip.pose_change_deg < 5.0
    assert (trans.kind, trans.success, trans.held) == ("fingertip", False, True)


def test_a_zero_degree_touch_squeezed_against_the_distal_stops_is_a_joint_limit():
    """A low distal ratio cannot hold the far object's push: the 0-deg distal stops take it."""
    with _grasp("ftr-0.3", "big_cylinder", 0.14, 0, GraspType.FINGERTIP) as grasp:
        ev, touch_q, watch, holding = grasp
        score = score_grasp(ev, DEFAULT_PARAMS, touch_q, None, 0.067,
                            bore_on_limit=watch.bore)  # fmt: skip
    assert set(watch.joints) == {"d1", "d2"}
    assert (score.kind, score.success) == ("joint_limit", True)


def test_an_enveloping_grasp_succeeds_in_the_envelop_experiment():
    with _grasp("ftr-0.3", "big_box", 0.06, 0, GraspType.ENVELOP) as grasp:
        ev, touch_q, watch, holding = grasp
        score = score_grasp(ev, DEFAULT_PARAMS, touch_q, None, 0.057,
                            experiment="envelop", bore_on_limit=watch.bore)  # fmt: skip
    assert (score.kind, score.success, score.held) == ("enveloping", True, True)


def test_success_rules_per_experiment():
    assert KINDS == ("fingertip", "enveloping", "joint_limit", "caged", "failed")
    assert [success_of("fingertip", k) for k in KINDS] == [True, True, True, False, False]
    for experiment in ("envelop", "transition"):
        assert [success_of(experiment, k) for k in KINDS] == [False, True, False, False, False]
    with pytest.raises(ConfigError, match="kind"):
        success_of("fingertip", "pinched")
    assert len(JOINT_NAMES) == len(PRELOAD) == 4
