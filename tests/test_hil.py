"""Hardware-in-the-loop: ``seagrip emulate`` as a real subprocess, ``seagripd --driver hil``
grasping the big cylinder exactly as ``seagripd --sim`` does, and ``seagrip calibrate`` finding
the emulated mounting and spring rate."""

from __future__ import annotations

import io
import json
import signal
import subprocess
import sys
import time
from contextlib import redirect_stdout

import can
import numpy as np
import pytest
from helpers import deployed_daemon

from seagrip.drivers import cli
from seagrip.drivers.calibration import load_calibration
from seagrip.drivers.dynamixel.bus import ServoBus
from seagrip.drivers.emulators.handshake import read_handshake
from seagrip.drivers.emulators.process import EmulatorProcess
from seagrip.drivers.encoders import unpack_frame
from seagrip.drivers.errors import DeviceNotConnected, DriverConfigError
from seagrip.drivers.registry import make_driver

# emulated rigs (an emulator process in real time beside a daemon, both at raised priority):
# one at a time, not one on each of the two cores
pytestmark = pytest.mark.xdist_group("rig")


def test_emulate_prints_one_json_line_serves_and_stops_on_sigterm():
    with EmulatorProcess(["--object", "none"]) as emulator:
        info, proc = emulator.info, emulator.proc
        assert info["can_interface"] == "slcan"
        assert info["servo_port"].startswith("/dev/pts/")
        assert info["can_channel"].startswith("/dev/pts/")
        with ServoBus(info["servo_port"], 4_000_000, timeout=0.05, budget=0.5) as bus:
            assert bus.ping(info["servo_ids"]["d2"]) == (1060, 45)  # an XL430-W250
        bus = can.Bus(interface="slcan", channel=info["can_channel"], sleep_after_open=0)
        try:
            msg = None
            end = time.monotonic() + 5
            while msg is None and time.monotonic() < end:
                msg = bus.recv(timeout=0.5)
            assert msg is not None
            assert unpack_frame(msg.arbitration_id, bytes(msg.data)).encoder_id in range(4)
        finally:
            bus.shutdown()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert proc.stdout.read() == ""  # exactly one line


def _python(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


@pytest.mark.parametrize(
    ("code", "timeout", "message"),
    [
        ("print('starting up')", 10.0, "printed 'starting up', not its JSON line"),
        ("print('[1, 2]')", 10.0, "not its JSON line"),
        ("raise SystemExit(3)", 10.0, "exited with status 3 before its JSON line"),
        ("import time; time.sleep(30)", 0.5, "no JSON line within 0.5 s"),
    ],
)
def test_handshake_failures_are_device_errors(code, timeout, message):
    proc = _python(code)
    try:
        with pytest.raises(DeviceNotConnected) as err:
            read_handshake(proc, timeout)
        assert message in str(err.value)
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()


def test_handshake_reads_the_line_a_writer_prints():
    proc = _python(
        "from seagrip.drivers.emulators.handshake import write_handshake\n"
        "write_handshake({'servo_port': '/dev/pts/9', 'can_interface': 'slcan'})\n"
        "import time; time.sleep(5)"
    )
    try:
        assert read_handshake(proc, 20.0) == {"servo_port": "/dev/pts/9", "can_interface": "slcan"}
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()


def test_emulate_usage_errors_name_the_argument(capsys):
    assert cli.main(["emulate", "--frame-rate", "fast"]) == 2
    assert "--frame-rate" in capsys.readouterr().err
    assert cli.main(["emulate", "--object", "none", "--frame-rate", "0"]) == 2
    assert "frame_rate" in capsys.readouterr().err
    assert cli.main(["calibrate", "--emulate"]) == 2  # --out is required
    assert "--out" in capsys.readouterr().err


def grasp_big_cylinder(*daemon_args: str) -> dict:
    with (
        deployed_daemon(*daemon_args, gripper_id=f"hil{time.monotonic_ns()}") as daemon,
        daemon.gripper(timeout=3.0) as g,
    ):
        g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
        driver = g.info()["driver"]
        outcome = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0).wait(timeout=20.0)
        state = g.state()
        time.sleep(0.5)
        held = g.state()
        return {"driver": driver, "outcome": outcome, "state": state, "held": held}


@pytest.mark.slow
def test_hil_grasps_the_big_cylinder_as_the_sim_driver_does():
    sim = grasp_big_cylinder("--sim")
    hil = grasp_big_cylinder("--driver", "hil")  # no other argument needed
    assert sim["outcome"] == "holding", (sim["outcome"], sim["state"]["fault"])
    assert hil["driver"] == "hil"
    assert hil["outcome"] == "holding", (hil["outcome"], hil["state"]["fault"])
    assert hil["held"]["phase"] == "hold" and hil["held"]["fault"] is None
    np.testing.assert_allclose(hil["state"]["q"], sim["state"]["q"], atol=0.02)
    np.testing.assert_allclose(hil["state"]["tau"], sim["state"]["tau"], atol=0.03)
    assert min(hil["held"]["tau"]) > 0.2  # still squeezing half a second later


@pytest.mark.slow
def test_hil_grasp_holds_on_a_lossy_bus(tmp_path):
    config = tmp_path / "seagrip.toml"
    config.write_text(
        'driver = "hil"\n[hil]\ndrop_rate = 0.02\ncorrupt_rate = 0.02\n'
        "encoder_drop_rate = 0.05\nseed = 7\n"
    )
    hil = grasp_big_cylinder("--config", str(config))
    assert hil["outcome"] == "holding", (hil["outcome"], hil["state"]["fault"])
    assert hil["held"]["phase"] == "hold" and hil["held"]["fault"] is None


@pytest.mark.slow
def test_calibrate_finds_the_emulated_mounting_and_spring_rate(tmp_path):
    out = io.StringIO()
    path = tmp_path / "calibration.toml"
    with redirect_stdout(out):
        assert cli.main(["calibrate", "--emulate", "--out", str(path), "--json"]) == 0
    result = json.loads(out.getvalue())
    cal = load_calibration(path)
    for name, truth in result["truth"].items():
        found = cal.joint(name)
        assert found.motor_sign == truth["motor_sign"]
        assert found.pulley_sign == truth["pulley_sign"]
        assert abs(found.motor_zero - truth["motor_zero"]) <= 2.0  # [counts] of 4096
        assert abs(found.pulley_zero - truth["pulley_zero"]) <= 8.0  # [counts] of 16384
        assert found.spring_stiffness == pytest.approx(3.0, rel=0.05)  # params: 3.0 N*m/rad


@pytest.mark.parametrize(
    "cfg,field",
    [
        ({"emulator": "fpga"}, "emulator"),
        ({"port": "/dev/ttyUSB0"}, "port"),
        ({"object": "teapot"}, "object"),
        ({"calibration": "cal.toml"}, "calibration"),
        ({"drop_rate": 2}, "drop_rate"),
        ({"latency_ms": -1}, "latency_ms"),
    ],
)
def test_hil_config_errors_name_the_field(cfg, field):
    with pytest.raises(DriverConfigError) as info:
        make_driver("hil", cfg)
    assert info.value.field == field


def test_hil_thread_mode_calibrates_and_exposes_emulators_and_ground_truth():
    drv = make_driver("hil", {"emulator": "thread", "object": "none", "calibrate": True})
    with drv:
        assert drv.calibration.source == "hil calibrate"
        truth = drv.emulators.calibration()
        for name in ("p1", "d1", "p2", "d2"):
            found, true = drv.calibration.joint(name), truth.joint(name)
            assert abs(found.motor_zero - true.motor_zero) <= 2.0
            assert abs(found.pulley_zero - true.pulley_zero) <= 8.0
            assert found.pulley_sign == true.pulley_sign
        r = drv.read()
        assert r.status.ok, r.status
        assert drv.evaluator.joint_angles().shape == (4,)  # ground truth for scoring
        sensed = drv.emulators.sim.read()
        np.testing.assert_allclose(r.pulley, sensed.pulley, atol=3e-3)
        np.testing.assert_allclose(r.motor, sensed.motor, atol=3e-3)
        assert drv.emulators.servo_bus.received > 0
    assert drv.emulators is None  # stopped with the driver


def test_hil_clear_faults_starts_new_emulators_when_they_went_away():
    drv = make_driver("hil", {"emulator": "thread", "object": "none"})
    with drv:
        old = drv.emulators
        old.stop()  # what the emulator process dying looks like to the driver
        with pytest.raises(DeviceNotConnected, match="connect it again"):
            drv.read()
        drv.clear_faults()  # a "replug": new emulators, a fresh scene, the same driver
        assert drv.emulators is not old and drv.counters()["reopens"] == 1
        end = time.monotonic() + 2.0
        while not (r := drv.read()).status.ok and time.monotonic() < end:
            time.sleep(0.01)
        assert r.status.ok, r.status
