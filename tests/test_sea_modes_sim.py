"""The three SEA modes on the real MuJoCo model."""

import numpy as np
import pytest

from seagrip.controllers.vocabulary import SeaMode


def test_pulley_position_mode_settles_within_2_percent(sim_loop):
    loop = sim_loop(obj=None)
    q_target = np.array([-0.3, 0.4, -0.5, 0.25])  # fingers apart: no self-contact
    targets = loop.model.pulley_angle(q_target)
    start = loop.sense.pulley.copy()
    loop.sea([SeaMode.PULLEY_POSITION] * 4, targets)
    sense = loop.run(2.0)
    step = np.abs(targets - start)
    assert np.all(np.abs(sense.pulley - targets) <= 0.02 * step), (sense.pulley, targets)
    np.testing.assert_allclose(
        loop.driver.evaluator.joint_angles(), q_target, atol=0.02 * step.max() * 1.5
    )


def test_torque_mode_holds_target_against_blocked_joint(sim_loop):
    loop = sim_loop(obj=None)
    # straight proximal links; the distal joints curl in until the fingertips block each other
    loop.sea([SeaMode.PULLEY_POSITION, SeaMode.TORQUE] * 2, [0.0, 0.2, 0.0, 0.2])
    loop.run(2.0)
    q_blocked = loop.driver.evaluator.joint_angles()
    sense = loop.run(0.5)
    np.testing.assert_allclose(loop.driver.evaluator.joint_angles(), q_blocked, atol=1e-3)
    assert loop.driver.evaluator.contacts(), "the joints must be blocked by contact"
    distal = [1, 3]
    assert np.all(np.abs(np.array(sense.tau)[distal] - 0.2) <= 0.05 * 0.2), sense.tau
    true_tau = loop.driver.evaluator.tendon_forces() * loop.model.joint_pulley_radius
    assert np.all(np.abs(true_tau[distal] - 0.2) <= 0.05 * 0.2), true_tau


def test_motor_position_mode_tracks_step(sim_loop):
    loop = sim_loop(obj=None)
    target = np.array(loop.driver.open_pose_motor()) + 0.3
    loop.sea([SeaMode.MOTOR_POSITION] * 4, target)
    sense = loop.run(1.0)
    np.testing.assert_allclose(sense.motor, target, atol=0.01)


@pytest.mark.parametrize(
    "first,second",
    [
        (SeaMode.TORQUE, SeaMode.PULLEY_POSITION),
        (SeaMode.PULLEY_POSITION, SeaMode.TORQUE),
        (SeaMode.TORQUE, SeaMode.MOTOR_POSITION),
        (SeaMode.MOTOR_POSITION, SeaMode.TORQUE),
    ],
)
def test_mode_switch_mid_motion_has_no_command_jump(sim_loop, first, second):
    loop = sim_loop(obj=None)
    setpoint = {
        SeaMode.TORQUE: lambda: np.full(4, 0.2),
        SeaMode.PULLEY_POSITION: lambda: loop.model.pulley_angle(np.full(4, 0.2)),
        SeaMode.MOTOR_POSITION: lambda: np.array(loop.driver.open_pose_motor()) + 1.0,
    }
    loop.sea([first] * 4, setpoint[first]())
    loop.run(0.15)
    assert np.max(np.abs(loop.sense.qd)) > 0.2, "the switch must happen mid-motion"
    before = np.array(loop.commands[-1])
    loop.sea([second] * 4, setpoint[second]())
    loop.run(0.002)
    first_after = np.array(loop.commands[-1])
    # bumpless: the first command after the switch continues from the last one
    max_step = loop.supervisor.modes.gains.max_command_rate * loop.driver.control_period
    assert np.all(np.abs(first_after - before) <= max_step + 1e-12)
    loop.run(0.5)
    steps = np.abs(np.diff(np.array(loop.commands), axis=0))
    assert steps.max() <= max_step + 1e-12


def test_hold_current_switches_without_moving(sim_loop):
    loop = sim_loop(obj=None)
    loop.sea([SeaMode.TORQUE] * 4, np.full(4, 0.1))
    loop.run(0.5)
    q_before = loop.sense.q.copy()
    loop.sea([SeaMode.PULLEY_POSITION] * 4)  # hold what each measures
    loop.run(0.5)
    np.testing.assert_allclose(loop.sense.q, q_before, atol=0.02)


def test_slack_tendon_measures_zero_torque(sim_loop):
    loop = sim_loop(obj=None)
    slack = np.array(loop.driver.open_pose_motor()) - 0.2  # motor well behind the taut point
    loop.sea([SeaMode.MOTOR_POSITION] * 4, slack)
    sense = loop.run(0.5)
    assert np.all(loop.driver.evaluator.tendon_forces() == 0.0)
    # zero up to the sensors' quantisation (one servo count + one encoder count)
    quantum = 2 * np.pi / 4096 + 2 * np.pi / 16384
    assert np.all(np.abs(sense.tau) <= loop.model.torque_per_deflection * quantum)
