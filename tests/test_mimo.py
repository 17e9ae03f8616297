"""The MIMO grasping controller: eq. 3-4 entry by entry, and eq. 2 in closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import DT, JointPlant

from seagrip.clients.errors import ConfigError
from seagrip.controllers.base import Proprioception
from seagrip.controllers.mimo import (
    PAPER_BASELINES,
    PAPER_WEIGHTS,
    MimoController,
    MimoGains,
    gain_matrices,
    tendon_stretch,
)
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.sea import SeaModel
from seagrip.controllers.sequencer import GraspConfig


def paper_matrices(b, w):
    """Eq. 3 and 4 typed in from the paper, row by row."""
    b1, b2, b3, b4, b5, b6 = b
    w1, w2, w3, w4 = w
    kp = [
        [w1*b1, w2*b2, w2*b1, w2*b2, w3*b3, w4*b4, w4*b3, w4*b4],
        [w2*b1, w1*b2, w2*b1, w2*b2, w4*b3, w3*b4, w4*b3, w4*b4],
        [w2*b1, w2*b2, w1*b1, w2*b2, w4*b3, w4*b4, w3*b3, w4*b4],
        [w2*b1, w2*b2, w2*b1, w1*b2, w4*b3, w4*b4, w4*b3, w3*b4],
    ]  # fmt: skip
    ki = [
        [w1*b5, w2*b6, w2*b5, w2*b6, 0, 0, 0, 0],
        [w2*b5, w1*b6, w2*b5, w2*b6, 0, 0, 0, 0],
        [w2*b5, w2*b6, w1*b5, w2*b6, 0, 0, 0, 0],
        [w2*b5, w2*b6, w2*b5, w1*b6, 0, 0, 0, 0],
    ]  # fmt: skip
    return np.array(kp), np.array(ki)


@pytest.mark.parametrize(
    ("b", "w"),
    [
        (PAPER_BASELINES, PAPER_WEIGHTS),
        ((1.1, 2.3, 3.7, 5.3, 7.1, 11.3), (1.3, 0.17, 2.9, 0.41)),  # all distinct: no aliasing
    ],
)
def test_gain_matrices_match_eq_3_and_4_entry_by_entry(b, w):
    kp, ki = gain_matrices(b, w)
    want_kp, want_ki = paper_matrices(b, w)
    assert kp.shape == (4, 8) and ki.shape == (4, 8)
    for i in range(4):
        for j in range(8):
            assert kp[i, j] == pytest.approx(want_kp[i, j], rel=1e-12), (i, j)
            assert ki[i, j] == pytest.approx(want_ki[i, j], rel=1e-12), (i, j)
    assert np.all(kp != 0)  # Kp: all entries non-zero
    assert np.all(ki[:, :4] != 0) and np.all(ki[:, 4:] == 0)  # Ki = [K 0]


def test_gains_validate_and_load_from_config():
    g = MimoGains.from_mapping({"b": [1, 2, 3, 4, 5, 6], "w": [1, 0.3, 1, 0.5], "ramp_time": 0.2})
    assert g.baselines == (1, 2, 3, 4, 5, 6) and g.ramp_time == 0.2
    for section, field in [
        ({"b": [1, 2, 3]}, "mimo.b"),
        ({"w": [1, 0.3, 1, 0.0]}, "mimo.w[3]"),
        ({"w": [1, 0.3, 1, "x"]}, "mimo.w[3]"),
        ({"ramp_time": -1}, "mimo.ramp_time"),
        ({"gain": 1}, "mimo.gain"),
    ]:
        with pytest.raises(ConfigError) as info:
            MimoGains.from_mapping(section)
        assert info.value.field == field


def _sense(model: SeaModel, motor, pulley, t=0.0) -> Proprioception:
    motor, pulley = np.asarray(motor, float), np.asarray(pulley, float)
    q = model.joint_angle(pulley)
    return Proprioception(t, motor, pulley, q, np.zeros(4), model.joint_torque(motor, pulley))


def test_first_command_equals_last_and_feedforward_is_the_touch_pose():
    model = SeaModel(DEFAULT_PARAMS)
    q_touch = np.array([0.1, 0.5, 0.12, 0.48])
    pulley = model.pulley_angle(q_touch)
    motor = pulley + 0.05
    ctrl = MimoController(model, q_touch, np.full(4, 1.0))
    sense = _sense(model, motor, pulley)
    ctrl.reset(sense, motor)
    # c(0) is the command already sent: the ramp starts at the measured torques (e = 0)
    np.testing.assert_allclose(ctrl.step(sense, 0.0), motor, atol=1e-12)
    np.testing.assert_allclose(ctrl.error, 0.0, atol=1e-12)


def test_joints_held_torque_rises_to_the_proportional_steady_state():
    """Joints clamped at the touch pose (a rigid object in a rigid vice): with e_q = 0 the
    integral is idle and eq. 2 is a pure P loop on torque: it rises and settles below tau_des
    (the steady-state error the paper relies on)."""
    model = SeaModel(DEFAULT_PARAMS)
    q = np.array([0.05, 0.6, 0.05, 0.6])
    pulley = model.pulley_angle(q)
    motor = pulley + 0.05  # a light touch torque
    gains = MimoGains(ramp_time=0.2)
    tau_des = np.full(4, 1.0)
    ctrl = MimoController(model, q, tau_des, gains)
    sense = _sense(model, motor, pulley)
    ctrl.reset(sense, motor)
    tau_start = sense.tau.copy()
    history = []
    for k in range(1500):
        cmd = ctrl.step(sense, DT)
        motor = motor + (cmd - motor) * DT / 0.02  # the servo follows with a 20 ms lag
        sense = _sense(model, motor, pulley, t=(k + 1) * DT)
        history.append(sense.tau.copy())
    history = np.array(history)
    assert np.all(np.diff(history, axis=0) > -1e-6)  # monotone, no overshoot
    final = history[-1]
    assert np.all(final > tau_start + 0.3)
    assert np.all(final < tau_des)  # proportional only: steady-state error remains
    # steady state of c = pulley(q) + Kp_tau (tau_des - tau) + I0 with tau = k (c - pulley)
    k = model.torque_per_deflection
    kp_tau = ctrl.kp[:, 4:]
    i0 = ctrl.integral
    expected = np.linalg.solve(np.eye(4) / k[:, None] + kp_tau, kp_tau @ tau_des + i0)
    np.testing.assert_allclose(final, expected, atol=2e-3)


def test_coupled_plant_angle_error_integrates_to_zero_while_torque_rises():
    """The scripted plant couples the fingers through an object that slides sideways freely:
    unequal torques move it. Started off the reference pose, the controller must bring the
    joint angles back to the reference exactly (integral action) while squeezing."""
    plant = JointPlant(object_sum=-0.2, distal_walls=0.5 + 0.02, contact_stiffness=400.0)
    plant.q = np.array([-0.05, 0.5, -0.15, 0.5])  # the object sits off-centre at first
    model = SeaModel(DEFAULT_PARAMS)
    plant.motor = plant.model.pulley_angle(plant.q) + 0.1
    plant.cmd = plant.motor.copy()
    for _ in range(200):  # settle against the object under a light, unequal load
        plant.step(plant.cmd)
    q_des = np.array([-0.1, 0.5 + 0.02, -0.1, 0.5 + 0.02])
    ctrl = MimoController(model, q_des, np.full(4, 0.8), MimoGains(ramp_time=0.3))
    sense = plant.sense()
    tau0 = np.linalg.norm(sense.tau)
    ctrl.reset(sense, plant.cmd)
    errors = []
    for _ in range(int(4.0 / DT)):
        plant.step(ctrl.step(sense, DT))
        sense = plant.sense()
        errors.append(np.abs(ctrl.error[:4]).max())
    assert max(errors[:200]) > 0.02  # it really started off the reference
    assert errors[-1] < 2e-3  # ... and the angle error integrated away
    assert np.linalg.norm(sense.tau) > 2.0 * tau0  # while the squeeze raised the torques


def test_anti_windup_at_the_command_limit():
    model = SeaModel(DEFAULT_PARAMS)
    q = np.array([0.3, 0.3, 0.3, 0.3])
    pulley = model.pulley_angle(q)
    gains = MimoGains(motor_max=0.3)  # the limit sits just above the current command
    ctrl = MimoController(model, q + 0.3, np.full(4, 1.0), gains)  # unreachable pose
    motor = pulley.copy()
    sense = _sense(model, motor, pulley)
    ctrl.reset(sense, motor)
    for _ in range(2000):
        motor = ctrl.step(sense, DT)
    assert np.all(np.array(motor) <= 0.3 + 1e-12)
    wound = ctrl.integral.copy()
    for _ in range(2000):
        ctrl.step(sense, DT)
    np.testing.assert_allclose(ctrl.integral, wound, atol=1e-9)  # stopped integrating
    # the reference comes back below: the command leaves the limit at once (no unwinding)
    ctrl.set_reference(q_des=q - 0.1, tau_des=sense.tau)
    leaving = [ctrl.step(sense, DT) for _ in range(20)]
    assert np.all(np.array(leaving[-1]) < 0.3 - 0.05)


class StretchyPlant(JointPlant):
    """The scripted plant with tendons that stretch ``compliance`` [m/N] between the SEA pulley
    and the joint: spring and cable in series, so the pulley reads ahead of the joint under
    tension."""

    def __init__(self, compliance: float, **kwargs):
        super().__init__(**kwargs)
        sea = self.params.sea
        self._a = compliance * sea.spring_stiffness / sea.pulley_radius**2  # cable / spring

    def pulley(self) -> np.ndarray:
        unstretched = self.model.pulley_angle(self.q)
        stretched = (unstretched + self._a * self.motor) / (1 + self._a)
        return np.where(self.motor > unstretched, stretched, unstretched)


def test_tendon_stretch_maps_torque_to_the_angle_reading():
    model = SeaModel(DEFAULT_PARAMS)
    k = tendon_stretch(model, 5e-6)
    np.testing.assert_allclose(k, 5e-6 / 0.008**2)  # every joint pulley: 8 mm
    ctrl = MimoController(model, np.zeros(4), np.ones(4), tendon_compliance=5e-6)
    np.testing.assert_allclose(
        ctrl.corrected_angles(np.full(4, 0.5), np.full(4, 0.64)), 0.5 - 0.05, atol=1e-12
    )
    assert np.all(tendon_stretch(model, 0.0) == 0.0)
    for bad in (-1e-6, float("nan"), "5e-6"):
        with pytest.raises(ConfigError) as info:
            tendon_stretch(model, bad)
        assert info.value.field == "tendon_compliance"


@pytest.mark.parametrize("corrected", [False, True])
def test_stretching_tendons_bleed_the_squeeze_unless_corrected(corrected):
    """With stretching tendons the pulleys read the joints further flexed the harder they pull;
    the angle integral, regulating the readings, then winds the squeeze back to the touch
    torque. Fed back corrected for the stretch, the squeeze holds."""
    compliance = 5e-6
    plant = StretchyPlant(compliance, object_sum=-0.2, distal_walls=0.52, contact_stiffness=400.0)
    plant.q = np.array([-0.1, 0.5, -0.1, 0.5])
    plant.motor = plant.model.pulley_angle(plant.q) + 0.1
    plant.cmd = plant.motor.copy()
    for _ in range(300):  # a light touch
        plant.step(plant.cmd)
    model = SeaModel(DEFAULT_PARAMS)
    assumed = compliance if corrected else 0.0
    sense = plant.sense()
    q_des = sense.q - tendon_stretch(model, assumed) * sense.tau  # the touch pose
    ctrl = MimoController(model, q_des, np.full(4, 0.8), MimoGains(ramp_time=0.3), assumed)
    ctrl.reset(sense, plant.cmd)
    norms = []
    for _ in range(int(4.0 / DT)):  # uncorrected, half the peak is gone after 3.1 s
        plant.step(ctrl.step(sense, DT))
        sense = plant.sense()
        norms.append(np.linalg.norm(sense.tau))
    peak, final = max(norms), norms[-1]
    assert peak > 0.8
    if corrected:
        assert final > 0.9 * peak
    else:
        assert final < 0.5 * peak


def test_a_yielding_pose_drags_its_reference_bumplessly():
    """With ``yield_band``, joints moved further than the band off the reference (an object
    slipping away under a pose that admits no equilibrium) drag it along, and the command goes
    on from the last one; without it (the paper's eq. 2) the reference stays."""
    model = SeaModel(DEFAULT_PARAMS)
    q_touch = np.array([0.1, 0.5, 0.12, 0.48])
    pulley = model.pulley_angle(q_touch)
    motor = pulley + 0.05
    moved = model.pulley_angle(q_touch + np.array([0.1, 0.0, 0.1, 0.0]))  # proximal closed on
    commands = {}
    for band in (None, 0.03):
        ctrl = MimoController(model, q_touch, np.full(4, 1.0), MimoGains(yield_band=band))
        ctrl.reset(_sense(model, motor, pulley), motor)
        ctrl.step(_sense(model, motor, pulley), 0.0)
        commands[band] = ctrl.step(_sense(model, motor, moved), 0.0)
        if band is None:
            np.testing.assert_allclose(ctrl.q_des, q_touch)
        else:
            np.testing.assert_allclose(np.array(ctrl.q_des)[[0, 2]], q_touch[[0, 2]] + 0.1 - 0.03)
            np.testing.assert_allclose(np.array(ctrl.q_des)[[1, 3]], q_touch[[1, 3]])
    # bumpless: the tick that drags the reference commands what eq. 2 would have
    np.testing.assert_allclose(commands[0.03], commands[None], atol=1e-12)
    with pytest.raises(ConfigError, match="yield_band"):
        MimoGains(yield_band=-0.01)
    assert MimoGains.from_mapping({"yield_band": 0.04}).yield_band == 0.04
    # the sequencer's MIMO is eq. 2 unless a [grasp.mimo] table sets a band; another key of
    # the table keeps the band of the base it is applied over
    assert GraspConfig().mimo.yield_band is None
    banded = GraspConfig.from_mapping({"mimo": {"yield_band": 0.03}}).mimo
    assert MimoGains.from_mapping({"ramp_time": 0.3}, base=banded).yield_band == 0.03
