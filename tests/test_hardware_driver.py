"""The real HardwareDriver over real ptys against the byte-level emulators (servo bus speaking
Protocol 2.0, encoder board speaking slcan), backed by the MuJoCo sim stepping in real time.

Each injected fault is retried (dropped or corrupted servo packets) or reported (lost sync
write, hardware error, stalled encoder, a bus that stays silent), and none leaves a stale goal in
effect: after every fault the servo's goal is the last command written.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import pytest

from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.safety import SafetyConfig
from seagrip.controllers.shell import apply_request, run_tick, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import ClearFaultRequest
from seagrip.drivers.emulators import Emulators, EncoderFaults, ServoFaults
from seagrip.drivers.errors import DriverConfigError, DriverError, DriverTimeout
from seagrip.drivers.hardware import HardwareDriver
from seagrip.drivers.registry import make_driver

MOTOR_Q = 2 * math.pi / 4096
PULLEY_Q = 2 * math.pi / 16384
# Emulators in threads of this process on a shared 2-core host: generous time limits (the tests
# check behaviour; benchmarks/bus_overhead.py measures time).
BUS = {"timeout": 0.05, "budget": 0.25, "retries": 2, "stale_after": 0.1}


@pytest.fixture
def rig():
    servo_faults, encoder_faults = ServoFaults(seed=5), EncoderFaults(seed=5)
    emu = Emulators(servo_faults=servo_faults, encoder_faults=encoder_faults).start()
    cfg = {
        "port": emu.servo_port,
        "can_interface": "slcan",
        "can_channel": emu.can_channel,
        "calibration": emu.calibration(),
        **BUS,
    }
    drv = make_driver("hardware", cfg)
    try:
        yield emu, drv
    finally:
        drv.close()
        emu.stop()


def settle(drv, cmd, seconds=0.3, period=0.004):
    reading = None
    for _ in range(int(seconds / period)):
        drv.write(cmd)
        time.sleep(period)
        reading = drv.read()
    return reading


def wait_encoders(drv, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r = drv.read()
        if r.status.ok:
            return r
        time.sleep(0.005)
    raise AssertionError(f"encoders never became fresh: {r.status}")


def goal_counts(emu, name):
    with emu.servo_bus.lock:
        return emu.servo_bus.servos[emu.servo_ids[name]].get("goal_position")


def test_open_sets_up_servos_and_close_turns_torque_off(rig):
    emu, drv = rig
    assert isinstance(drv, HardwareDriver)
    drv.open()
    for servo in emu.servo_bus.servos.values():
        assert servo.get("return_delay_time") == 0
        assert servo.get("operating_mode") == 3
        assert servo.torque_enabled
        assert servo.get("profile_velocity") == round(6.0 / servo.model.velocity_unit)
        assert [servo.get(f"indirect_address_{k}") for k in (1, 4, 5, 8)] == [116, 119, 132, 135]
        lo, hi = servo.get("min_position_limit"), servo.get("max_position_limit")
        limits = DEFAULT_PARAMS.servo.min_angle, DEFAULT_PARAMS.servo.max_angle
        assert (lo, hi) == tuple(round(2048 + a / MOTOR_Q) for a in limits)
    drv.close()
    assert not any(s.torque_enabled for s in emu.servo_bus.servos.values())


def test_read_matches_the_sim_and_write_moves_it(rig):
    emu, drv = rig
    drv.open()
    r = wait_encoders(drv)
    truth = emu.sim.read()
    np.testing.assert_allclose(r.motor, truth.motor, atol=1.5 * MOTOR_Q)
    np.testing.assert_allclose(r.pulley, truth.pulley, atol=1.5 * PULLEY_Q)
    target = emu.sim.open_pose_motor() + np.array([0.2, 0.3, 0.25, 0.1])
    r = settle(drv, target, seconds=0.5)
    np.testing.assert_allclose(r.motor, target, atol=0.01)  # servo stiffness vs spring load
    np.testing.assert_allclose(r.motor, emu.sim.read().motor, atol=2.5 * MOTOR_Q)
    assert r.status.ok, r.status
    assert drv.bus.stats.failures == 0


def test_dropped_and_corrupted_packets_are_retried(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    retries = drv.bus.stats.retries
    emu.servo_bus.faults.drop_next(1)
    assert drv.read().status.ok
    emu.servo_bus.faults.corrupt_next(1)
    assert drv.read().status.ok
    assert drv.bus.stats.retries == retries + 2
    assert drv.bus.stats.timeouts >= 1 and drv.bus.stats.corrupt >= 1


def test_a_lost_sync_write_is_reported_and_never_left_in_effect(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    base = np.array(emu.sim.open_pose_motor())
    drv.write(base + 0.05)
    drv.read()
    emu.servo_bus.faults.drop_next(1)  # the next packet is the sync write
    drv.write(base + 0.10)
    r = drv.read()
    # one lost broadcast: reported and counted, the reading itself is fresh
    assert r.status.ok, r.status
    assert any("goal not applied" in f for f in r.status.faults), r.status.faults
    assert drv.counters()["lost_writes"] == 1
    drv.write(base + 0.15)  # the next tick's write repairs it
    r = drv.read()
    assert r.status.ok and not r.status.faults, r.status
    expected = emu.mounting.motor_counts(0, base[0] + 0.15)
    assert goal_counts(emu, "p1") == expected
    np.testing.assert_allclose(drv.held_command(), base + 0.15, atol=MOTOR_Q)
    # two in a row: the servos do not follow their commands, the reading is stale
    for step in (0.20, 0.25):
        emu.servo_bus.faults.drop_next(1)
        drv.write(base + step)
        r = drv.read()
    assert r.status.stale == (True, True, True, True), r.status
    drv.write(base + 0.3)
    assert drv.read().status.ok


def test_added_latency_within_the_attempt_time_only_slows_the_tick(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    retries = drv.bus.stats.retries
    emu.servo_bus.faults.latency = 0.005
    t0 = time.perf_counter()
    assert drv.read().status.ok
    assert time.perf_counter() - t0 >= 0.005
    emu.servo_bus.faults.latency = 0.0
    assert drv.bus.stats.retries == retries


def test_a_silent_bus_raises_timeout_and_the_next_write_wins(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    base = np.array(emu.sim.open_pose_motor())
    emu.servo_bus.faults.latency = 0.5  # far beyond the 250 ms budget
    with pytest.raises(DriverTimeout, match="sync read"):
        drv.read()
    emu.servo_bus.faults.latency = 0.0
    time.sleep(2.0)  # let the late answers come and go
    drv.write(base + 0.2)
    r = drv.read()
    assert r.status.ok, r.status
    assert goal_counts(emu, "d2") == emu.mounting.motor_counts(3, base[3] + 0.2)


def test_servo_hardware_error_is_decoded_and_cleared_by_reboot(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    emu.servo_bus.raise_hardware_error(emu.servo_ids["d1"], 0x20)  # overload
    r = drv.read()
    assert not r.status.ok and r.status.stale == (False, True, False, False)
    assert "d1: servo hardware error: overload (torque off)" in r.status.faults
    assert not emu.servo_bus.servos[2].torque_enabled
    drv.clear_faults()
    assert emu.servo_bus.servos[2].torque_enabled
    r = drv.read()
    assert r.status.ok, r.status


def test_stalled_encoder_is_reported_stale(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    emu.encoder_board.faults.stalled.add(emu.encoder_ids["p2"])
    drv.read()  # drain the frames already on their way
    time.sleep(0.4)
    r = drv.read()
    assert r.status.stale == (False, False, True, False)
    assert any(f.startswith("p2: encoder stale") for f in r.status.faults)
    emu.encoder_board.faults.stalled.clear()
    assert wait_encoders(drv).status.ok


def test_wrong_servo_model_is_refused_on_open(rig):
    emu, _ = rig
    drv = HardwareDriver(
        port=emu.servo_port, can_interface="slcan", can_channel=emu.can_channel,
        servo_model="XM430-W350", **BUS,
    )  # fmt: skip
    with pytest.raises(DriverConfigError, match=r"servo_ids\.p1: id 1 is model number 1060"):
        drv.open()
    assert not drv.is_open


@pytest.mark.parametrize(
    "cfg,field",
    [
        ({}, "port"),
        ({"port": "/dev/null", "protocol": 1}, "protocol"),
        ({"port": "/dev/null", "baud": 12345}, "baud"),
        ({"port": "/dev/null", "servo_ids": {"p1": 1, "d1": 2, "p2": 3}}, "servo_ids"),
        ({"port": "/dev/null", "servo_ids": {"p1": 1, "d1": 1, "p2": 3, "d2": 4}}, "servo_ids"),
        ({"port": "/dev/null", "encoder_ids": {"p1": 0, "d1": "x", "p2": 2, "d2": 3}},
         "encoder_ids.d1"),
        ({"port": "/dev/null", "servo_model": "AX-12"}, "servo_model"),
        ({"port": "/dev/null", "operating_mode": "pwm"}, "operating_mode"),
        ({"port": "/dev/null", "bogus": 1}, "bogus"),
        ({"port": "/dev/null", "tick_budget": -0.001}, "tick_budget"),
        ({"port": "/dev/null", "control_period": "fast"}, "hardware.control_period"),
        ({"port": "/dev/null", "reboot_on_alert": "yes"}, "hardware.reboot_on_alert"),
    ],
)  # fmt: skip
def test_bad_config_names_the_field(cfg, field):
    with pytest.raises(DriverConfigError) as info:
        make_driver("hardware", cfg)
    assert info.value.field == field


def test_missing_port_fails_to_open_cleanly(tmp_path):
    drv = HardwareDriver(port=str(tmp_path / "ttyUSB9"), can_interface="virtual", can_channel="x")
    with pytest.raises(DriverError, match="ttyUSB9"):
        drv.open()
    assert not drv.is_open


# --- the calibration file -------------------------------------------------------------------------
GOOD_CALIBRATION = """\
version = 1
source = "bench"
[joints.p1]
motor_zero = 2048.0
motor_sign = 1
pulley_zero = 5000.5
pulley_sign = -1
spring_stiffness = 2.9
[joints.d1]
motor_zero = 1000
pulley_zero = 0
[joints.p2]
motor_zero = 2048.0
pulley_zero = 16000
[joints.d2]
motor_zero = 3000
motor_sign = -1
pulley_zero = 1
"""


def test_calibration_round_trips_through_toml_and_json(tmp_path):
    from seagrip.drivers.calibration import dump_calibration, load_calibration

    src = tmp_path / "cal.toml"
    src.write_text(GOOD_CALIBRATION)
    cal = load_calibration(src)
    assert cal.joint("p1").pulley_sign == -1 and cal.joint("d2").motor_sign == -1
    assert cal.joint("p1").spring_stiffness == 2.9 and cal.stiffness() is None
    for name in ("again.toml", "again.json"):
        again = load_calibration(dump_calibration(cal, tmp_path / name))
        assert again.joints == cal.joints


@pytest.mark.parametrize(
    "edit,field",
    [
        (lambda t: t.replace("[joints.d2]\nmotor_zero = 3000\nmotor_sign = -1\npulley_zero = 1\n",
                             ""), "calibration.joints.d2"),
        (lambda t: t.replace("motor_sign = 1", "motor_sign = 2"),
         "calibration.joints.p1.motor_sign"),
        (lambda t: t.replace("motor_zero = 1000", 'motor_zero = "1000"'),
         "calibration.joints.d1.motor_zero"),
        (lambda t: t.replace("pulley_zero = 0\n", ""), "calibration.joints.d1.pulley_zero"),
        (lambda t: t.replace("spring_stiffness = 2.9", "spring_stiffness = 900.0"),
         "calibration.joints.p1.spring_stiffness"),
        (lambda t: t.replace("spring_stiffness = 2.9", "stiffnes = 2.9"),
         "calibration.joints.p1.stiffnes"),
        (lambda t: t.replace("version = 1", "version = 7"), "calibration.version"),
        (lambda t: t + "[joints.p3]\nmotor_zero = 1\npulley_zero = 1\n", "calibration.joints"),
        (lambda t: t + "[[[", "calibration"),
    ],
)  # fmt: skip
def test_bad_calibration_files_name_the_field(tmp_path, edit, field):
    from seagrip.clients.errors import ConfigError

    path = tmp_path / "cal.toml"
    path.write_text(edit(GOOD_CALIBRATION))
    with pytest.raises(ConfigError) as info:
        HardwareDriver(port="/dev/null", calibration=str(path))
    assert info.value.field == field


def test_missing_calibration_file_is_a_config_error(tmp_path):
    from seagrip.clients.errors import ConfigError

    with pytest.raises(ConfigError, match="cannot read"):
        HardwareDriver(port="/dev/null", calibration=str(tmp_path / "nope.toml"))


def test_xm430_servos_work_too():
    with Emulators(servo_model="XM430-W350", sim_kwargs={"scene": None}) as emu:
        drv = HardwareDriver(
            port=emu.servo_port, can_interface="slcan", can_channel=emu.can_channel,
            servo_model="XM430-W350", calibration=emu.calibration(), **BUS,
        )  # fmt: skip
        with drv:
            r = wait_encoders(drv)
            np.testing.assert_allclose(r.motor, emu.sim.read().motor, atol=2.5 * MOTOR_Q)
            assert drv.servo_item("p1", "present_current") == 0  # the XM430 has current sensing
        assert not any(s.torque_enabled for s in emu.servo_bus.servos.values())


# --- hardware alerts: at start, and cleared by clear_fault through the supervisor -----------------
def test_an_alert_at_start_is_cleared_by_a_reboot_or_refused_with_what_to_do(rig, caplog):
    emu, drv = rig
    emu.servo_bus.raise_hardware_error(emu.servo_ids["p2"], 0x20)  # overload, torque off
    with caplog.at_level(logging.WARNING, logger="seagrip.drivers.hardware"):
        drv.open()
    assert "servo 3 (p2): latched hardware error (overload): rebooting it" in caplog.text
    assert drv.counters()["reboots"] == 1
    assert emu.servo_bus.servos[3].torque_enabled and emu.servo_bus.servos[3].hardware_error == 0
    assert wait_encoders(drv).status.ok
    drv.close()

    emu.servo_bus.raise_hardware_error(emu.servo_ids["p2"], 0x20)
    strict = HardwareDriver(
        port=emu.servo_port, can_interface="slcan", can_channel=emu.can_channel,
        calibration=emu.calibration(), reboot_on_alert=False, **BUS,
    )  # fmt: skip
    with pytest.raises(DriverError) as refused:
        strict.open()
    text = str(refused.value)
    assert "servo 3 (p2): latched hardware error (overload)" in text
    assert "seagrip servo reboot --port" in text and "reboot_on_alert = true" in text
    assert not strict.is_open

    emu.servo_bus.faults.hardware_error[3] = 0x20  # a cause that stays: a reboot cannot help
    with pytest.raises(DriverError, match=r"servo 3 \(p2\): .*still latched after a reboot"):
        drv.open()
    assert not drv.is_open


def test_overload_then_clear_fault_recovers_without_a_restart(rig):
    emu, drv = rig
    drv.open()
    wait_encoders(drv)
    low, high = drv.motor_limits
    supervisor = Supervisor(
        drv.params,
        low,
        high,
        0.002,
        SafetyConfig(stale_ticks=3),
        open_pose=emu.sim.open_pose_motor(),
    )
    start_from_driver(supervisor, drv, 0.0)
    now = 0.0

    def tick(n: int):
        nonlocal now
        out = None
        for _ in range(n):
            now += 0.002
            out = run_tick(supervisor, drv, now)
            time.sleep(0.002)
        return out.state

    tick(50)
    emu.servo_bus.raise_hardware_error(emu.servo_ids["d1"], 0x20)
    state = tick(10)
    assert state.phase == "fault" and state.fault["code"] == "stale_reading", state.fault
    assert "d1: servo hardware error: overload (torque off)" in state.fault["message"]
    assert not emu.servo_bus.servos[2].torque_enabled
    held = state.cmd
    reply = apply_request(supervisor, drv, ClearFaultRequest(), now)
    assert reply.ok, reply  # no good reading needed first: the reboot gives one
    assert emu.servo_bus.servos[2].torque_enabled and drv.counters()["reboots"] == 1
    state = tick(1)
    assert state.phase == "idle" and state.fault is None
    step = np.max(np.abs(np.subtract(state.cmd, held)))
    assert step < 0.05, (state.cmd, held)  # from what the servos hold: no jump
    state = tick(100)
    assert state.phase == "idle" and state.fault is None
