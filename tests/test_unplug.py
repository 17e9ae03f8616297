"""Unplug and replug: ``seagrip emulate`` as its own process on stable paths (``--servo-link``,
``--can-link``, as udev's ``/dev/serial/by-id`` names are), ``seagripd --driver hardware`` on
them. Killing the emulator (what a USB unplug looks like to the host) faults the daemon with
``driver_error`` within a second, and the daemon stays up; ``clear_fault`` is refused while the
devices are gone, and recovers once they are back (a new emulator on the same links). Three
times in a row; then SIGTERM after an unplug exits 0 with no traceback.

Below, the same at the driver level: every OS error of a bus that went away, at read, write,
close and reopen, is a :class:`DeviceNotConnected`.
"""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest
from helpers import deployed_daemon

from seagrip.clients.errors import RequestRejected
from seagrip.controllers.errors import DriverTimeout
from seagrip.drivers.calibration import dump_calibration
from seagrip.drivers.emulators import Emulators
from seagrip.drivers.emulators.process import EmulatorProcess, hardware_config
from seagrip.drivers.errors import DeviceNotConnected
from seagrip.drivers.hardware import HardwareDriver
from seagrip.drivers.hil import HIL_BUS_DEFAULTS, mounting_calibration

# emulated rigs (an emulator process in real time beside a daemon, both at raised priority):
# one at a time, not one on each of the two cores
pytestmark = pytest.mark.xdist_group("rig")

RIG_BUS = {**HIL_BUS_DEFAULTS, "tick_budget": 0.05}  # shared cores: generous time limits


def unplug(emulator: EmulatorProcess) -> None:
    """SIGKILL the emulator (no clean-up of its own: the links dangle, as device nodes go)."""
    os.killpg(emulator.proc.pid, signal.SIGKILL)
    emulator.stop()


def wait_stats(g, predicate, timeout: float = 3.0) -> dict:
    """The first stats map (published once a second) that satisfies ``predicate``."""
    end = time.monotonic() + timeout
    while True:
        stats = g.stats()
        if predicate(stats):
            return stats
        assert time.monotonic() < end, stats
        time.sleep(0.1)


def test_unplug_three_times_the_daemon_faults_stays_up_recovers_and_exits_cleanly(tmp_path):
    links = ["--servo-link", str(tmp_path / "servo"), "--can-link", str(tmp_path / "can")]
    emulator = EmulatorProcess([*links, "--object", "none"]).start()
    assert emulator.info["servo_port"] == str(tmp_path / "servo")
    assert os.readlink(tmp_path / "servo") == emulator.info["servo_pty"]
    calibration = dump_calibration(mounting_calibration(), tmp_path / "calibration.toml")
    config = tmp_path / "seagrip.toml"
    config.write_text(
        hardware_config(emulator.info, calibration, **RIG_BUS)
        + f"\n[recorder]\ndir = {json.dumps(str(tmp_path))}\n"
    )
    daemon = deployed_daemon("--config", str(config), gripper_id="unplug")
    try:
        with daemon, daemon.gripper(timeout=3.0) as g:
            g.wait_state(lambda s: s.phase == "idle" and s.fault is None, timeout=10.0)
            for round_ in range(3):
                unplugged = time.monotonic()
                unplug(emulator)
                state = g.wait_state(lambda s: s.fault is not None, timeout=1.0)
                assert time.monotonic() - unplugged < 1.0
                assert state.fault["code"] == "driver_error", state.fault
                assert "connect it again" in state.fault["message"], state.fault
                time.sleep(0.2)
                assert daemon.proc.poll() is None  # up, and publishing
                assert g.state(max_age=0.5).phase == "fault"
                with pytest.raises(RequestRejected) as refused:
                    g.clear_fault()  # the devices are still gone
                assert refused.value.code == "fault_persists"
                if round_ == 2:
                    break
                emulator = EmulatorProcess([*links, "--object", "none"]).start()  # replug
                reply = g.clear_fault()
                assert reply["ok"] and reply["phase"] == "idle", reply
                applied = reply["applied_seq"]
                state = g.wait_state(lambda s, seq=applied: s.seq > seq, timeout=2.0)
                assert state.fault is None and state.phase == "idle"
                # no jump: the first command after the recovery is what the servos held
                assert np.max(np.abs(np.subtract(state.cmd, state.motor))) < 0.05
                stats = wait_stats(g, lambda s, n=round_ + 1: s["bus"]["reopens"] == n)
                assert stats["stale_ticks"] >= 0 and stats["bus"]["transactions"] > 0
            assert daemon.stop() == 0  # SIGTERM with the devices gone
            text = daemon.output(200_000)
        assert "Traceback" not in text, text
        assert text.count("fault: driver_error") == 3, text
    finally:
        emulator.stop()


# --- the driver, on in-process emulators --------------------------------------------------------
def first_reading(drv: HardwareDriver, timeout: float = 5.0):
    """A reading from a working bus: emulator threads in this process, on a loaded host, can
    miss a tick's time limit (DriverTimeout) now and then; that is not what is tested here."""
    end = time.monotonic() + timeout
    while True:
        try:
            return drv.read()
        except DriverTimeout:
            if time.monotonic() > end:
                raise


def test_a_bus_that_went_away_is_a_typed_error_everywhere_and_reopens():
    emu = Emulators(sim_kwargs={"scene": None}).start()
    drv = HardwareDriver(
        port=emu.servo_port, can_interface="slcan", can_channel=emu.can_channel,
        calibration=emu.calibration(), **RIG_BUS,
    )  # fmt: skip
    drv.open()
    try:
        first_reading(drv)
        emu.stop()  # both ptys close: the adapters are gone
        with pytest.raises(DeviceNotConnected, match="connect it again"):
            drv.read()
        with pytest.raises(DeviceNotConnected, match="connect it again"):
            drv.write(drv.held_command())
        with pytest.raises(DeviceNotConnected):
            drv.clear_faults()  # the paths are gone: reopening fails, typed
        with pytest.raises(DeviceNotConnected):
            drv.read()
    finally:
        drv.close()  # no exception: what cannot be done is logged
    assert not drv.is_open
