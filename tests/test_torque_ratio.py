"""Fixed torque ratio and joint torque control: on the scripted plant and on the MuJoCo sim."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import DT, JointPlant

from seagrip.controllers.base import Proprioception
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.sea import SeaModel, nominal_open_pose
from seagrip.controllers.sensing import ProprioceptionFilter
from seagrip.controllers.torque_ratio import (
    JointTorqueController,
    ProximalTorqueController,
    TorqueRatioController,
    ratio_targets,
)


def run(ctrl, plant: JointPlant, seconds: float) -> np.ndarray:
    sense = plant.sense()
    ctrl.reset(sense, plant.cmd)
    for _ in range(int(seconds / DT)):
        plant.step(ctrl.step(sense, DT))
        sense = plant.sense()
    return np.array(sense.tau)


def test_ratio_targets():
    assert ratio_targets(0.5, 0.4) == pytest.approx([0.5, 0.2, 0.5, 0.2])


@pytest.mark.parametrize("ratio", [0.3, 0.5, 1.0])
def test_distal_torque_is_ratio_times_proximal_against_an_object(ratio):
    plant = JointPlant(object_sum=-0.2, distal_walls=0.3)
    tau = run(TorqueRatioController(SeaModel(DEFAULT_PARAMS), 0.4, ratio), plant, 2.0)
    np.testing.assert_allclose(tau[[0, 2]], 0.4, atol=0.01)
    np.testing.assert_allclose(tau[[1, 3]], ratio * 0.4, atol=0.01)


def test_ratio_change_is_ramped_and_bumpless():
    plant = JointPlant(object_sum=-0.2, distal_walls=0.3)
    ctrl = TorqueRatioController(SeaModel(DEFAULT_PARAMS), 0.4, 0.3, ramp_time=0.2)
    run(ctrl, plant, 1.5)
    before = plant.cmd.copy()
    ctrl.set_ratio(0.8)
    np.testing.assert_allclose(ctrl.setpoints, ratio_targets(0.4, 0.3), atol=1e-9)
    first = np.array(ctrl.step(plant.sense(), DT))
    assert np.max(np.abs(first - before)) < DEFAULT_PARAMS.servo.max_speed * DT + 1e-9
    sense = plant.sense()
    for _ in range(int(1.5 / DT)):
        plant.step(ctrl.step(sense, DT))
        sense = plant.sense()
    np.testing.assert_allclose(np.array(sense.tau)[[1, 3]], 0.32, atol=0.01)


@pytest.mark.parametrize(
    ("ratio", "start"),
    [(1.0, [0.4, 0.4, 0.3, 0.3]), (0.5, [0.7, 0.35, 0.6, 0.3])],
)
def test_start_at_ratio_lowers_the_larger_torque_of_each_finger(ratio, start):
    """Taking over a grasp (the transition after MIMO): the setpoints start from the measured
    torques with the ratio already holding, never above what is measured."""
    model = SeaModel(DEFAULT_PARAMS)
    q = np.array([0.1, 0.5, 0.1, 0.5])
    pulley = model.pulley_angle(q)
    measured = np.array([0.7, 0.4, 0.6, 0.3])
    motor = pulley + measured / model.torque_per_deflection
    sense = Proprioception(0.0, motor, pulley, q, np.zeros(4), model.joint_torque(motor, pulley))
    plain = TorqueRatioController(model, 0.3, ratio, ramp_time=0.3)
    plain.reset(sense, motor)
    np.testing.assert_allclose(plain.setpoints, measured, atol=1e-9)
    ctrl = TorqueRatioController(model, 0.3, ratio, ramp_time=0.3, start_at_ratio=True)
    ctrl.reset(sense, motor)
    np.testing.assert_allclose(ctrl.setpoints, start, atol=1e-9)
    first = ctrl.step(sense, DT)
    assert np.max(np.abs(first - motor)) < DEFAULT_PARAMS.servo.max_speed * DT  # bumpless
    for _ in range(200):
        ctrl.step(sense, DT)
    np.testing.assert_allclose(ctrl.setpoints, ratio_targets(0.3, ratio), atol=1e-9)


def test_joint_torque_control_holds_untargeted_actuators():
    plant = JointPlant(object_sum=-0.2, distal_walls=0.3)
    ctrl = JointTorqueController(SeaModel(DEFAULT_PARAMS), [0.3, None, 0.3, None])
    start = plant.cmd.copy()
    run(ctrl, plant, 1.0)
    np.testing.assert_allclose(plant.cmd[[1, 3]], start[[1, 3]])
    targets = np.array(ctrl.targets)
    np.testing.assert_allclose(targets[[0, 2]], 0.3)
    assert np.all(np.isnan(targets[[1, 3]]))


def test_on_the_mujoco_sim_torque_ratio_reaches_its_torques():
    """The real MuJoCo model with the big cylinder between the fingers."""
    from seagrip.drivers.mujoco.driver import SimDriver
    from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
    from seagrip.drivers.mujoco.scene import SceneSpec

    model = SeaModel(DEFAULT_PARAMS)
    sensing = ProprioceptionFilter(model)
    scene = SceneSpec(obj=PAPER_OBJECTS["big_cylinder"], location=0.12, friction=1.2)
    with SimDriver(scene, seed=3, noise=True) as driver:
        np.testing.assert_allclose(driver.open_pose_motor(), nominal_open_pose(DEFAULT_PARAMS))
        ctrl = TorqueRatioController(model, 0.3, 0.5)
        reading = driver.read()
        sense = sensing.update(reading.t, reading.motor, reading.pulley)
        ctrl.reset(sense, driver.open_pose_motor())
        taus = []
        for _ in range(int(1.5 / DT)):
            driver.write(ctrl.step(sense, DT))
            reading = driver.read()
            sense = sensing.update(reading.t, reading.motor, reading.pulley)
            taus.append(sense.tau)
        tau = np.mean(taus[-100:], axis=0)
        np.testing.assert_allclose(tau, [0.3, 0.15, 0.3, 0.15], atol=0.02)
        touched = {c.geom1 for c in driver.evaluator.contacts()} | {
            c.geom2 for c in driver.evaluator.contacts()
        }
        assert "object_geom" in touched


def test_proximal_torque_controller_on_the_underactuated_sim():
    from seagrip.drivers.mujoco.driver import SimDriver
    from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
    from seagrip.drivers.mujoco.scene import SceneSpec

    model = SeaModel(DEFAULT_PARAMS)
    sensing = ProprioceptionFilter(model)
    scene = SceneSpec(
        obj=PAPER_OBJECTS["big_box"], location=0.12, variant="underactuated", ua_ratio=0.4
    )
    with SimDriver(scene, seed=3) as driver:
        ctrl = ProximalTorqueController(model, 0.4)
        reading = driver.read()
        sense = sensing.update(reading.t, reading.motor, reading.pulley)
        open_cmd = driver.open_pose_motor()
        ctrl.reset(sense, open_cmd)
        for _ in range(int(1.5 / DT)):
            cmd = ctrl.step(sense, DT)
            driver.write(cmd)
            reading = driver.read()
            sense = sensing.update(reading.t, reading.motor, reading.pulley)
        cmd, open_cmd, tau = np.array(cmd), np.array(open_cmd), np.array(sense.tau)
        np.testing.assert_allclose(cmd[[1, 3]], open_cmd[[1, 3]])
        np.testing.assert_allclose(tau[[0, 2]], 0.4, atol=0.02)
        # the single tendon gives the distal joint ua_ratio x the proximal tension torque
        force = driver.evaluator.tendon_forces()
        assert force[1] == 0 and force[3] == 0
        np.testing.assert_allclose(force[[0, 2]] * DEFAULT_PARAMS.proximal.pulley_radius, 0.4,
                                   atol=0.03)  # fmt: skip
