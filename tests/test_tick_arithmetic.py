"""The per-tick arithmetic on plain floats against straightforward numpy references.

The tick's controllers, filter, limits and the sim driver's sensor model compute on lists of
floats (four scalars: numpy's per-call overhead dominated). Each reference below is the plain
numpy formulation of the same law; on random inputs the results must be equal (the same IEEE
operations in the same order: no tolerance), and bad arguments raise the project's ConfigError.
The float entry points (``step_floats``, ``read_floats``, ``write_floats``, readings of tuples)
must give what the array ones give, and the touch test what its straightforward form gives.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from seagrip.controllers.base import Proprioception
from seagrip.controllers.errors import ConfigError
from seagrip.controllers.mimo import MimoController, MimoGains, gain_matrices
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.safety import SafetyLimits
from seagrip.controllers.sea import SeaModel
from seagrip.controllers.sea_modes import SeaGains, SeaModes
from seagrip.controllers.sensing import ProprioceptionFilter
from seagrip.controllers.torque_ratio import (
    JointTorqueController,
    TorqueRatioController,
    ratio_targets,
)
from seagrip.controllers.vocabulary import JOINT_NAMES, SeaMode

MODEL = SeaModel(DEFAULT_PARAMS)
DT = 0.002


def _sense(rng, t=0.0) -> Proprioception:
    motor = rng.uniform(-0.5, 2.0, 4)
    pulley = motor - rng.uniform(-0.05, 0.4, 4)
    q = MODEL.joint_angle(pulley)
    return Proprioception(
        t, motor, pulley, q, rng.normal(0, 0.5, 4), MODEL.joint_torque(motor, pulley)
    )


# --- references: the numpy formulation of each law ---------------------------------------------
class FilterReference:
    def __init__(self, cutoff_hz=40.0):
        self.cutoff, self.last_t, self.last_q, self.qd = cutoff_hz, None, None, np.zeros(4)

    def update(self, t, motor, pulley):
        q = MODEL.joint_angle(pulley)
        tau = MODEL.joint_torque(motor, pulley)
        if self.last_t is not None and t > self.last_t:
            dt = t - self.last_t
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * dt)
            self.qd = self.qd + alpha * ((q - self.last_q) / dt - self.qd)
        self.last_t, self.last_q = t, q
        return q, self.qd.copy(), tau


class SeaModesReference:
    def __init__(self):
        self.g = SeaGains()
        servo = MODEL.params.servo
        self.low, self.high = servo.min_angle, servo.max_angle
        self.modes = [SeaMode.MOTOR_POSITION] * 4
        self.sp, self.integral, self.last = np.zeros(4), np.zeros(4), None
        self.rebase = np.ones(4, dtype=bool)

    def set(self, i, mode, sp):
        if mode is not self.modes[i]:
            self.modes[i] = mode
            self.rebase[i] = True
        self.sp[i] = sp

    def reset(self, cmd):
        self.last = np.array(cmd, dtype=float)
        self.rebase[:] = True

    def step(self, sense, dt):
        g = self.g
        is_p = np.array([m is SeaMode.PULLEY_POSITION for m in self.modes])
        is_t = np.array([m is SeaMode.TORQUE for m in self.modes])
        kp = np.where(is_p, g.pulley_kp, np.where(is_t, g.torque_kp, 0.0))
        ki = np.where(is_p, g.pulley_ki, np.where(is_t, g.torque_ki, 0.0))
        inv = 1.0 / MODEL.torque_per_deflection
        base = np.where(is_t, sense.pulley + self.sp * inv, self.sp)
        error = np.where(is_p, self.sp - sense.pulley, is_t * (self.sp - sense.tau) * inv)
        proportional = base + kp * error
        start = np.where(ki > 0, self.last - proportional, 0.0)
        self.integral = np.where(self.rebase, start, self.integral)
        self.rebase[:] = False
        step = g.max_command_rate * dt
        low = np.maximum(self.last - step, self.low)
        high = np.minimum(self.last + step, self.high)
        integral = self.integral + ki * error * dt
        wanted = proportional + integral
        windup = ((wanted > high) & (error > 0)) | ((wanted < low) & (error < 0))
        self.integral = np.where(windup, self.integral, integral)
        self.last = np.minimum(np.maximum(proportional + self.integral, low), high)
        return self.last.copy()


def limits_reference(limits, cmd, sense, last, dt, slew=True):
    """The limits in order with min()/max() (what SafetyLimits.apply did before its fast path)."""
    out, limited, reasons = [], [], []
    step = limits.max_motor_speed * dt
    for i, name in enumerate(JOINT_NAMES):
        c = float(cmd[i])
        if not math.isfinite(c):
            c = float(last[i])
            reasons.append(f"non_finite:{name}")
        if slew and min(max(c, last[i] - step), last[i] + step) != c:
            c = float(min(max(c, last[i] - step), last[i] + step))
            reasons.append(f"slew:{name}")
        if sense.q[i] > limits.joint_upper[i] and min(c, max(last[i], sense.motor[i])) != c:
            c = float(min(c, max(last[i], sense.motor[i])))
            reasons.append(f"joint:{name}")
        cap = sense.pulley[i] + limits.max_deflection[i]
        if c > cap:
            c = float(cap)
            reasons.append(f"torque:{name}")
        ranged = float(min(max(c, limits.motor_min[i]), limits.motor_max[i]))
        if ranged != c:
            c = ranged
            reasons.append(f"range:{name}")
        out.append(c)
        limited.append(not abs(c - float(cmd[i])) <= 1e-12)
    return np.array(out), np.array(limited), tuple(reasons)


class MimoReference:
    def __init__(self, q_des, tau_des):
        self.g = gains = MimoGains()
        servo = MODEL.params.servo
        self.low, self.high = servo.min_angle, servo.max_angle
        self.kp, self.ki = gain_matrices(gains.baselines, gains.weights)
        self.stacked = np.vstack([self.kp, self.ki])
        self.q_des, self.tau_des = np.array(q_des, float), np.array(tau_des, float)
        self.ff = MODEL.pulley_angle(self.q_des)

    def reset(self, sense, cmd):
        self.elapsed, self.tau_start = 0.0, sense.tau.copy()
        self.span, self.last = self.tau_des - self.tau_start, np.array(cmd, float)
        e = np.concatenate([self.q_des - sense.q, self.tau_start - sense.tau])
        self.integral = self.last - (self.ff + self.kp @ e)

    def step(self, sense, dt):
        self.elapsed += dt
        frac = min(self.elapsed / self.g.ramp_time, 1.0)
        e = np.concatenate([self.q_des - sense.q, self.tau_start + frac * self.span - sense.tau])
        terms = self.stacked @ e
        base, increment = self.ff + terms[:4], terms[4:] * dt
        step = self.g.max_command_rate * dt
        low = np.maximum(self.last - step, self.low)
        high = np.minimum(self.last + step, self.high)
        wanted = base + self.integral + increment
        held = ((wanted > high) & (increment > 0)) | ((wanted < low) & (increment < 0))
        self.integral = np.where(held, self.integral, self.integral + increment)
        self.last = np.minimum(np.maximum(base + self.integral, low), high)
        return self.last.copy()


# --- the comparisons ---------------------------------------------------------------------------
def test_filter_matches_reference():
    rng = np.random.default_rng(1)
    flt, ref = ProprioceptionFilter(MODEL), FilterReference()
    t = 0.0
    for _ in range(500):
        t += DT * rng.choice([1.0, 1.0, 0.5, 0.0])  # a repeated timestamp keeps the velocity
        motor = rng.uniform(-0.5, 2.0, 4)
        pulley = motor - rng.uniform(-0.05, 0.4, 4)
        sense = flt.update(t, motor, pulley)
        q, qd, tau = ref.update(t, motor, pulley)
        np.testing.assert_array_equal(sense.q, q)
        np.testing.assert_array_equal(sense.qd, qd)
        np.testing.assert_array_equal(sense.tau, tau)
        assert sense.motor is motor and sense.pulley is pulley  # float arrays pass through
        lists = flt.lists
        assert [lists[2], lists[3], lists[4]] == [q.tolist(), qd.tolist(), tau.tolist()]


def test_sea_modes_match_reference_across_mode_switches():
    rng = np.random.default_rng(2)
    modes, ref = SeaModes(MODEL), SeaModesReference()
    start = rng.uniform(0.0, 1.0, 4)
    sense = _sense(rng)
    modes.reset(sense, start)
    ref.reset(start)
    for k in range(3000):
        if k % 150 == 0:  # new modes and setpoints, some kept
            for i in range(4):
                mode = list(SeaMode)[rng.integers(3)]
                sp = {SeaMode.TORQUE: rng.uniform(-0.5, 1.0)}.get(mode, rng.uniform(-0.6, 2.3))
                modes.set(i, mode, sp)
                ref.set(i, mode, sp)
        sense = _sense(rng, k * DT)
        np.testing.assert_array_equal(modes.step(sense, DT), ref.step(sense, DT))
    np.testing.assert_array_equal(modes.setpoints, ref.sp)


def test_safety_limits_match_reference_with_every_limit_hit():
    rng = np.random.default_rng(3)
    limits = SafetyLimits(DEFAULT_PARAMS, MODEL, np.full(4, -0.8), np.full(4, 2.5))
    upper = np.asarray(DEFAULT_PARAMS.joint_upper)
    for k in range(5000):
        sense = _sense(rng)
        if k % 3 == 0:  # joints flexed beyond their upper limits
            q = upper + rng.uniform(-0.1, 0.2, 4)
            sense = sense._replace(q=q)
        last = rng.uniform(-0.9, 2.6, 4)
        cmd = last + rng.normal(0, 0.02, 4) * rng.choice([0.1, 1.0, 10.0])
        cmd[rng.random(4) < 0.05] = rng.choice([np.nan, np.inf, -np.inf])
        slew = bool(rng.random() < 0.8)
        out = limits.apply(cmd, sense, last, DT, slew=slew)
        expected = limits_reference(limits, cmd, sense, last, DT, slew)
        np.testing.assert_array_equal(out.cmd, expected[0])
        np.testing.assert_array_equal(out.limited, expected[1])
        assert out.reasons == expected[2]


def test_mimo_matches_reference():
    rng = np.random.default_rng(4)
    q_des, tau_des = rng.uniform(0.0, 0.8, 4), np.full(4, 0.9)
    ctrl, ref = MimoController(MODEL, q_des, tau_des), MimoReference(q_des, tau_des)
    sense = _sense(rng)
    cmd = sense.motor.copy()
    ctrl.reset(sense, cmd)
    ref.reset(sense, cmd)
    np.testing.assert_array_equal(ctrl.integral, ref.integral)
    for k in range(2000):
        sense = _sense(rng, k * DT)
        np.testing.assert_array_equal(ctrl.step(sense, DT), ref.step(sense, DT))
        np.testing.assert_array_equal(ctrl.integral, ref.integral)


def test_mimo_float_step_matches_reference():
    rng = np.random.default_rng(14)
    q_des, tau_des = rng.uniform(0.0, 0.8, 4), np.full(4, 0.9)
    ctrl, ref = MimoController(MODEL, q_des, tau_des), MimoReference(q_des, tau_des)
    sense = _sense(rng)
    with pytest.raises(ConfigError):
        ctrl.step_floats((sense.motor.tolist(),) * 5, DT)  # before reset
    _same_float_steps(ctrl, ref, sense, rng, 2000)


def _same_float_steps(floats, arrays, sense, rng, ticks: int) -> None:
    """``floats.step_floats`` on lists gives exactly ``arrays.step`` on arrays, tick by tick."""
    floats.reset(sense, sense.motor)
    arrays.reset(sense, sense.motor)
    for k in range(ticks):
        sense = _sense(rng, k * DT)
        lists = tuple(x.tolist() for x in sense[1:])
        assert floats.step_floats(lists, DT) == arrays.step(sense, DT).tolist()


def test_mimo_product_dot_is_matmul():
    """MimoController takes ``[Kp; Ki] e`` with ``ndarray.dot`` (less overhead than ``@``):
    the same BLAS routine, the same values."""
    rng = np.random.default_rng(17)
    stacked = MimoController(MODEL, np.zeros(4), np.full(4, 0.9))._stacked
    for _ in range(20000):
        e = rng.normal(0.0, float(rng.choice([1e-3, 0.1, 1.0, 10.0])), 8)
        assert stacked.dot(e).tolist() == (stacked @ e).tolist()


def test_joint_torque_float_step_is_the_array_step():
    rng = np.random.default_rng(15)
    sense = _sense(rng)
    arrays, floats = (TorqueRatioController(MODEL, 0.4, 0.3, ramp_time=0.2) for _ in range(2))
    _same_float_steps(floats, arrays, sense, rng, 300)


def test_joint_torque_setpoints_ramp_like_the_reference():
    ctrl = TorqueRatioController(MODEL, 0.4, 0.3, ramp_time=0.2)
    rng = np.random.default_rng(5)
    sense = _sense(rng)
    ctrl.reset(sense, sense.motor)
    start, target = sense.tau.copy(), np.array(ratio_targets(0.4, 0.3))
    elapsed = 0.0
    for _ in range(150):
        ctrl.step(_sense(rng), DT)
        elapsed += DT
        s = min(elapsed / 0.2, 1.0)
        np.testing.assert_array_equal(ctrl.setpoints, start + s * (target - start))
    np.testing.assert_array_equal(ctrl.modes.setpoints, start + 1.0 * (target - start))


def test_sim_driver_reading_is_the_numpy_sensor_model():
    from seagrip.drivers.mujoco.driver import SimDriver
    from seagrip.drivers.mujoco.scene import SceneSpec

    for noise, variant in ((False, "sea"), (True, "sea"), (True, "underactuated")):
        scene = SceneSpec(variant=variant, ua_ratio=0.4 if variant == "underactuated" else None)
        with SimDriver(scene, seed=7, noise=noise) as drv:
            rng = np.random.default_rng(7)  # the driver's noise stream, replayed
            m, d = drv.mj_model, drv.mj_data
            motor_ids = [m.joint(f"motor_{n}").qposadr[0] for n in JOINT_NAMES]
            tendons = [
                next((k for k in range(m.ntendon) if m.tendon(k).name == f"tendon_{n}"), -1)
                for n in JOINT_NAMES
            ]
            for k in range(300):
                drv.write(drv.open_pose_motor() + 0.5 * min(k / 100, 1.0))
                motor = d.qpos[motor_ids]
                length = np.array([d.ten_length[t] if t >= 0 else 0.0 for t in tendons])
                pulley = motor - np.maximum(0.0, length) / DEFAULT_PARAMS.sea.pulley_radius
                mq = 2 * np.pi / DEFAULT_PARAMS.servo.counts_per_rev
                pq = 2 * np.pi / DEFAULT_PARAMS.sea.encoder_counts_per_rev
                if noise:
                    motor = motor + rng.normal(0.0, 0.5 * mq, size=4)
                    pulley = pulley + rng.normal(0.0, 0.5 * pq, size=4)
                reading = drv.read()
                np.testing.assert_array_equal(reading.motor, np.rint(motor * (1.0 / mq)) * mq)
                np.testing.assert_array_equal(reading.pulley, np.rint(pulley * (1.0 / pq)) * pq)


def test_sim_driver_float_io_is_the_array_io():
    from seagrip.drivers.errors import DriverError
    from seagrip.drivers.mujoco.driver import SimDriver

    with SimDriver(seed=3, noise=True) as arrays, SimDriver(seed=3, noise=True) as floats:
        for k in range(200):
            a, f = arrays.read(), floats.read_floats()
            assert type(f.motor) is tuple and type(f.pulley) is tuple
            assert (a.t, a.motor.tolist(), a.pulley.tolist(), a.status) == (
                f.t,
                list(f.motor),
                list(f.pulley),
                f.status,
            )
            cmd = arrays.open_pose_motor() + 0.4 * min(k / 80, 1.0)
            arrays.write(cmd)
            floats.write_floats(cmd.tolist())
        assert arrays.mj_data.qpos.tolist() == floats.mj_data.qpos.tolist()
        for bad in ([math.nan, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0, 0.0], [0.0] * 3):
            with pytest.raises(DriverError):
                floats.write_floats(bad)


def test_supervisor_takes_readings_of_tuples_and_of_arrays_alike():
    """A MIMO grasp through the supervisor, one fed the sim's tuples and one the same values as
    arrays; beside them a sequencer stepped with Proprioception arrays (``step``) where the
    supervisor's runs on lists (``step_floats``): the same commands, states and events."""
    from seagrip.controllers.sequencer import GraspSequencer
    from seagrip.controllers.supervisor import Supervisor
    from seagrip.controllers.vocabulary import Controller, GraspRequest, GraspType
    from seagrip.drivers.mujoco.driver import SimDriver

    request = GraspRequest(GraspType.FINGERTIP, Controller.MIMO)
    with SimDriver(seed=4, noise=True, control_period=DT) as drv:
        low, high = drv.motor_limits
        sups = [
            Supervisor(drv.params, low, high, DT, open_pose=drv.open_pose_motor()) for _ in range(2)
        ]
        start = drv.read()
        for sup in sups:
            sup.start(start, 0.0)
            assert sup.apply(request, 0.0).ok
        twin = GraspSequencer(drv.params, request, sups[0].grasp_config)
        twin.reset(sups[0].sense, sups[0].last_cmd)
        for k in range(1, 1500):
            reading = drv.read_floats()
            arrays = reading._replace(
                motor=np.array(reading.motor), pulley=np.array(reading.pulley)
            )
            a, b = sups[0].step(reading, k * DT), sups[1].step(arrays, k * DT)
            assert a.command.tolist() == b.command.tolist()
            assert a.state == b.state and a.events == b.events
            if sups[0].sequencer is not None:
                assert twin.step(sups[0].sense, DT).tolist() == sups[0].sequencer._last_cmd
            drv.write_floats(a.command.tolist())
        assert sups[0].phase == "hold"


def _segment_distance_reference(s1, s2) -> float:
    """The touch test's segment distance as first written (min/max, a closure per call)."""
    (p1, p2), (p3, p4) = s1, s2

    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    if orient(p3, p4, p1) * orient(p3, p4, p2) < 0 and orient(p1, p2, p3) * orient(p1, p2, p4) < 0:
        return 0.0

    def point(p, a, b):
        ax, ay = b[0] - a[0], b[1] - a[1]
        px, py = p[0] - a[0], p[1] - a[1]
        length2 = ax * ax + ay * ay
        s = 0.0 if length2 == 0 else min(max((px * ax + py * ay) / length2, 0.0), 1.0)
        return math.hypot(px - s * ax, py - s * ay)

    return min(point(p1, p3, p4), point(p2, p3, p4), point(p3, p1, p2), point(p4, p1, p2))


def test_touch_test_matches_reference():
    from seagrip.controllers import touch_geometry as tg

    rng = np.random.default_rng(16)
    for k in range(20000):
        q = rng.uniform(-0.5, 2.0, 4).tolist()
        gap = float(rng.choice([0.0, 0.002, 0.01]))
        f1, f2 = tg.finger_segments(DEFAULT_PARAMS, q)
        limit = gap + DEFAULT_PARAMS.geometry.link_width
        pairs = ((f1[1], f2[1]), (f1[0], f2[1]), (f1[1], f2[0]), (f1[0], f2[0]))
        expected = any(_segment_distance_reference(a, b) < limit for a, b in pairs)
        assert tg.fingers_closed(DEFAULT_PARAMS, q, gap) == expected
        # segments whose bounding boxes are about the limit apart: the shortcut's edge
        (x1, y1), (x2, y2) = f1[1]
        off = limit + float(rng.choice([0.0, 1e-12, -1e-12, 1e-9, 2e-9, 1e-6]))
        shifted = tuple((x + max(x1, x2) - min(x1, x2) + off, y) for x, y in f1[1])
        if k % 2:
            shifted = tuple((y, x) for x, y in shifted)
            seg = tuple((y, x) for x, y in f1[1])
        else:
            seg = f1[1]
        expected = _segment_distance_reference(seg, shifted) < limit
        assert tg._segments_within(seg, shifted, limit) == expected
        assert tg._segment_distance(seg, shifted) == _segment_distance_reference(seg, shifted)


def test_rounding_trick_is_rint():
    from seagrip.drivers.mujoco.driver import _ROUND

    x = np.concatenate(
        [np.random.default_rng(8).uniform(-3e4, 3e4, 100_000), np.arange(-2000, 2000) + 0.5]
    )
    rounded = [v + _ROUND - _ROUND for v in x.tolist()]
    np.testing.assert_array_equal(rounded, np.rint(x))
    assert math.isnan(math.nan + _ROUND - _ROUND) and math.inf + _ROUND - _ROUND == math.inf


# --- the error root ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call",
    [
        lambda: ProprioceptionFilter(MODEL, velocity_cutoff_hz=0.0),
        lambda: ProprioceptionFilter(MODEL).update(0.0, [0.0] * 3, [0.0] * 4),
        lambda: ProprioceptionFilter(MODEL).update(0.0, ["x"] * 4, [0.0] * 4),
        lambda: ProprioceptionFilter(MODEL).proprioception(),
        lambda: SeaModes(MODEL).set(0, "no_such_mode", 0.0),
        lambda: SeaModes(MODEL).set(4, SeaMode.TORQUE, 0.0),
        lambda: SeaModes(MODEL).set(0, SeaMode.TORQUE, math.nan),
        lambda: SeaModes(MODEL).set(0, SeaMode.TORQUE, "0.1"),
        lambda: SeaModes(MODEL).set_all([SeaMode.TORQUE] * 3, [0.0] * 4),
        lambda: SeaModes(MODEL).reset(None, [0.0] * 5),
        lambda: MimoController(MODEL, [0.0] * 3, [0.5] * 4),
        lambda: MimoController(MODEL, [0.0] * 4, ["a"] * 4),
        lambda: gain_matrices((1.0, 2.0), (1.0,) * 4),
        lambda: JointTorqueController(MODEL, [0.3, None, 0.3]),
        lambda: JointTorqueController(MODEL, [0.3, None, math.inf, None]),
        lambda: JointTorqueController(MODEL, [0.3] * 4).set_targets([None, "x", None, None]),
        lambda: TorqueRatioController(MODEL, "strong", 0.5),
        lambda: SafetyLimits(DEFAULT_PARAMS, MODEL, np.zeros(3), np.ones(4)),
    ],
)
def test_bad_arguments_raise_config_error(call):
    with pytest.raises(ConfigError):
        call()
