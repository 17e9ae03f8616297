"""Bus errors within the tick budget.

* ``ServoBus`` with a deadline (the tick's): no attempt waits past it, and no retry starts that
  could not finish before it; without one, the same corrupt reply is retried.
* A servo reporting a CRC error in the instruction it got is retried like a corrupt reply.
* Through the supervisor (the real hardware driver on in-process emulators): a CRC error that
  the retries cannot fix within the tick is a bad reading like a timeout — the tick runs on the
  last good reading, counted (``readings.bad_ticks``, the driver's ``crc_errors``), and only
  ``safety.stale_ticks`` of them in a row fault.

Timing figures come from ``benchmarks/noisy_bus.py``; these tests check behaviour.
"""

from __future__ import annotations

import time

import pytest

from seagrip.controllers.safety import SafetyConfig
from seagrip.controllers.shell import run_tick, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.drivers.dynamixel.bus import CorruptReply, ServoBus
from seagrip.drivers.dynamixel.tables import XL430_W250
from seagrip.drivers.emulators import Emulators, ServoBusEmulator, ServoFaults
from seagrip.drivers.errors import BusFault, DriverTimeout
from seagrip.drivers.hardware import HardwareDriver


@pytest.fixture
def chain():
    emu = ServoBusEmulator({1: "XL430-W250", 2: "XL430-W250"}, faults=ServoFaults(seed=3))
    with emu, ServoBus(emu.port, 4_000_000, timeout=0.05, budget=0.5, retries=3) as bus:
        for sid in (1, 2):
            bus.write_item(sid, XL430_W250.table["return_delay_time"], 0)
        yield emu, bus


def test_no_attempt_waits_past_the_deadline(chain):
    emu, bus = chain
    emu.faults.latency = 0.2  # every reply comes 200 ms late
    start = time.perf_counter()
    with pytest.raises(DriverTimeout, match="after 1 attempt"):
        bus.sync_read(132, 4, [1, 2], deadline=start + 0.005)
    assert time.perf_counter() - start < 0.1  # not the 50 ms attempt, nor the 500 ms budget
    assert bus.stats.retries == 0
    emu.faults.latency = 0.0
    time.sleep(0.5)  # the late replies come and are drained by the next transaction
    assert bus.sync_read(132, 4, [1, 2])


def test_a_retry_starts_only_if_it_can_finish_before_the_deadline(chain):
    emu, bus = chain
    emu.faults.corrupt_next(1)
    assert bus.sync_read(132, 4, [1, 2])  # no deadline: the budget allows a retry
    assert bus.stats.retries == 1 and bus.stats.crc_errors == 1
    # a deadline already as good as spent: the corrupt reply is not retried (on a loaded host
    # the deadline may pass before the reply comes: then it is a timeout, not retried either)
    emu.faults.corrupt_next(1)
    with pytest.raises(DriverTimeout) as failed:
        bus.sync_read(132, 4, [1, 2], deadline=time.perf_counter() + bus.wire_time(60))
    if isinstance(failed.value, CorruptReply):
        assert isinstance(failed.value, BusFault)
    assert bus.stats.retries == 1 and bus.stats.failures == 1


def test_a_crc_error_the_servo_reports_is_retried(chain):
    emu, bus = chain
    emu.faults.corrupt_request_next(1)  # noise on the request: the servo's CRC check fails
    assert bus.read(1, 132, 4)
    assert bus.stats.retries == 1 and bus.stats.crc_errors == 1
    assert emu.bad_packets == 1


def test_crc_errors_get_the_grace_of_timeouts_and_are_counted():
    emu = Emulators(sim_kwargs={"scene": None}).start()
    drv = HardwareDriver(
        port=emu.servo_port, can_interface="slcan", can_channel=emu.can_channel,
        calibration=emu.calibration(), timeout=0.05, budget=0.25, retries=2, stale_after=0.1,
    )  # fmt: skip
    try:
        drv.open()
        low, high = drv.motor_limits
        supervisor = Supervisor(drv.params, low, high, 0.002, SafetyConfig(stale_ticks=3))
        # the encoders need a moment after open
        start_from_driver(supervisor, drv, 0.0, attempts=200, between=lambda: time.sleep(0.01))
        now = 0.0

        def tick(corrupt: int = 0):
            nonlocal now
            now += 0.002
            emu.servo_bus.faults.corrupt_next(corrupt)
            state = run_tick(supervisor, drv, now).state
            time.sleep(0.002)
            return state

        for _ in range(20):
            tick()
        crc = drv.counters()["crc_errors"]
        for _ in range(2):  # every attempt of the read corrupt: the tick runs on the last reading
            state = tick(corrupt=3 * 4)
            assert state.phase == "idle" and state.fault is None
        assert supervisor.readings.bad_ticks == 2
        assert drv.counters()["crc_errors"] >= crc + 2
        assert tick().fault is None  # one good reading resets the count
        for _ in range(3):
            state = tick(corrupt=3 * 4)
        assert state.phase == "fault" and state.fault["code"] == "stale_reading", state.fault
        assert "CRC" in state.fault["message"]
        assert supervisor.readings.bad_ticks == 5
    finally:
        drv.close()
        emu.stop()
