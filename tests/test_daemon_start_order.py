"""The start order: every device locked before any is touched, everything that can fail checked
before the first byte goes to a device, zenoh bound before the driver opens, and a failed start
never changes what the servos hold. Real ``seagrip emulate`` (its own process: servo bus on a
pty, the encoder board over slcan on a pty) and real ``seagripd --driver hardware`` processes.

* A second daemon whose config names the running daemon's CAN channel (but another servo port)
  exits 1 naming the busy adapter; the running daemon stays in hold without a fault.
* A second daemon on the running daemon's zenoh endpoint exits 1 at once naming the endpoint,
  without opening its driver (it would have stopped at the servo port's lock otherwise).
* A start with a CAN channel that does not exist, or a listen endpoint that cannot be resolved,
  exits non-zero and leaves servo torque off, as it was.
"""

from __future__ import annotations

import json
import os
import subprocess
import time

import pytest
from helpers import UNIT_NICE, deployed_daemon

from seagrip.clients.launch import free_port, seagripd_command
from seagrip.drivers.calibration import dump_calibration
from seagrip.drivers.dynamixel.bus import ServoBus
from seagrip.drivers.dynamixel.tables import XL430_W250
from seagrip.drivers.emulators.process import EmulatorProcess, hardware_config
from seagrip.drivers.hil import HIL_BUS_DEFAULTS, mounting_calibration

# emulated rigs (an emulator process in real time beside a daemon, both at raised priority):
# one at a time, not one on each of the two cores
pytestmark = pytest.mark.xdist_group("rig")

RIG_BUS = {**HIL_BUS_DEFAULTS, "tick_budget": 0.05}
STALE_TICKS = 250  # 0.5 s at 500 Hz of stale readings before a fault (the default: 10)
EXIT_WITHIN_S = 30.0  # [s] a refused start (the interpreter and its imports on a busy host)


@pytest.fixture(scope="module")
def emulator():
    """One standalone emulator for the module: its servos and encoders outlive every daemon."""
    with EmulatorProcess(["--nice", "10", "--realtime"]) as emulator:
        yield emulator


@pytest.fixture
def rig(emulator, tmp_path):
    """The module's emulator with servo torque off (as a fresh one has it: a test that leaves a
    grasp held does not hand it to the next) and a function writing a hardware daemon config for
    it, with ``[hardware]`` keys replaced."""
    calibration = dump_calibration(mounting_calibration(), tmp_path / "calibration.toml")

    def config(**hardware) -> str:
        info = {**emulator.info, **{k: v for k, v in hardware.items() if k in emulator.info}}
        info["servo_port"] = hardware.pop("port", info["servo_port"])
        path = tmp_path / f"seagrip-{len(list(tmp_path.glob('seagrip-*')))}.toml"
        path.write_text(
            hardware_config(info, calibration, **RIG_BUS)
            + f"\n[recorder]\ndir = {json.dumps(str(tmp_path))}\n"
            # a loaded host stalls the emulator (nice 10) for tens of ms: the faults this test
            # looks for (a second daemon on the adapter) last, a host stall does not
            + f"[safety]\nstale_ticks = {STALE_TICKS}\n"
            + "[loop]\nmin_rate_fraction = 0.0\n"  # nor a loop slowed by the host's load
        )
        return str(path)

    set_torque(emulator, 0)
    yield emulator, config
    set_torque(emulator, 0)


def set_torque(emulator, value: int) -> None:
    info = emulator.info
    with ServoBus(info["servo_port"], 4_000_000, timeout=0.05, budget=0.5) as bus:
        item = XL430_W250.table["torque_enable"]
        for sid in info["servo_ids"].values():
            bus.write_item(sid, item, value)


def torque(emulator) -> list[int]:
    info = emulator.info
    with ServoBus(info["servo_port"], 4_000_000, timeout=0.05, budget=0.5) as bus:
        item = XL430_W250.table["torque_enable"]
        return [bus.read_item(i, item) for i in info["servo_ids"].values()]


def launch(config: str, *args: str) -> subprocess.Popen:
    """``seagripd --config CONFIG ARGS`` that is expected to stop by itself (:func:`finish`)."""
    return subprocess.Popen(
        seagripd_command("--config", config, *args, nice=UNIT_NICE),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc: subprocess.Popen) -> subprocess.CompletedProcess:
    """Its exit status and output once it stopped (killed after EXIT_WITHIN_S: a failure)."""
    try:
        out, err = proc.communicate(timeout=EXIT_WITHIN_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"seagripd still running after {EXIT_WITHIN_S:g} s: {err}") from None
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def start(config: str, *args: str) -> subprocess.CompletedProcess:
    return finish(launch(config, *args))


def test_a_second_daemon_on_the_same_can_channel_or_endpoint_stops_and_the_first_holds(rig):
    emulator, config = rig
    first = deployed_daemon("--config", config(), gripper_id="first")
    with first, first.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s.phase == "idle" and s.fault is None, timeout=10.0)
        assert g.grasp(type="fingertip").wait(timeout=20.0) == "holding", first.output(3000)
        # two second daemons side by side (neither reaches what the other would lock):
        # another servo port (a pty nobody serves) with the first daemon's CAN channel, and
        # the first daemon's zenoh endpoint (and devices), refused before the driver opens
        master, slave = os.openpty()
        try:
            other_port = os.ttyname(slave)
            can_busy = launch(config(port=other_port), "--listen", f"tcp/127.0.0.1:{free_port()}")
            endpoint_busy = launch(config(), "--listen", first.endpoint)
            done, same_endpoint = finish(can_busy), finish(endpoint_busy)
        finally:
            os.close(master)
            os.close(slave)
        assert done.returncode == 1, done
        message = done.stderr.strip().splitlines()[-1]
        assert "CAN slcan:" in message and "in use by another process" in message, done.stderr
        assert "Traceback" not in done.stderr
        done = same_endpoint
        assert done.returncode == 1, done
        message = done.stderr.strip().splitlines()[-1]
        assert f"zenoh endpoint {first.endpoint} is busy" in message, done.stderr
        assert "servo bus" not in done.stderr and ".rs" not in done.stderr
        assert "on_shutdown" not in done.stderr
        # the first daemon never noticed
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            state = g.state()
            assert state.phase == "hold" and state.fault is None and state.grasped, (
                state.fault,
                first.output(3000),
            )
            time.sleep(0.05)
        assert "fault" not in first.output(100_000)


def eeprom_return_delay(emulator, value: int | None = None) -> list[int]:
    """Every servo's Return Delay Time (an EEPROM item the driver's set-up writes to 0), after
    writing ``value`` to all of them (torque off) if given."""
    info = emulator.info
    item = XL430_W250.table["return_delay_time"]
    with ServoBus(info["servo_port"], 4_000_000, timeout=0.05, budget=0.5) as bus:
        if value is not None:
            for sid in info["servo_ids"].values():
                bus.write_item(sid, item, value)
        return [bus.read_item(sid, item) for sid in info["servo_ids"].values()]


@pytest.mark.parametrize(
    "broken",
    [
        pytest.param({"can_channel": "/dev/seagrip-no-such-adapter"}, id="missing-can-channel"),
        pytest.param({"listen": "tcp/no-such-host.invalid:7447"}, id="unresolvable-endpoint"),
        pytest.param({"credentials": "/nonexistent/seagrip-credentials.txt"}, id="credentials"),
    ],
)
def test_a_start_that_fails_leaves_the_servos_untouched(rig, broken, tmp_path):
    emulator, config = rig
    assert torque(emulator) == [0, 0, 0, 0]
    assert eeprom_return_delay(emulator, 7) == [7, 7, 7, 7]  # what a set-up would rewrite
    listen = broken.pop("listen", f"tcp/127.0.0.1:{free_port()}")
    args = ["--listen", listen]
    if "credentials" in broken:
        zenoh_file = tmp_path / "zenoh.json5"
        usrpwd = json.dumps({"dictionary_file": broken.pop("credentials")})
        zenoh_file.write_text(f"{{ transport: {{ auth: {{ usrpwd: {usrpwd} }} }} }}")
        args += ["--zenoh-config", str(zenoh_file)]
    done = start(config(**broken), *args)
    assert done.returncode != 0, done
    assert "Traceback" not in done.stderr and ".rs:" not in done.stderr, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert any(w in last for w in ("no-such-adapter", "no-such-host", "seagrip-credentials")), last
    assert torque(emulator) == [0, 0, 0, 0]
    assert eeprom_return_delay(emulator) == [7, 7, 7, 7]  # not one byte was written
