"""Driver time per tick over the pty emulators: sync read + sync write + encoder frames.

Starts ``seagrip emulate`` in its own process (the stand-in for the servos and the encoder
board, as real devices are outside the host process), opens the real HardwareDriver on its ptys
and runs ticks at a fixed rate, timing each part:

* read: one sync read (4 servos x 8 bytes: goal echo + present position) + draining the CAN frames
* write: one sync write of 4 goal positions

and prints p50 / p99 / max, next to the wire-time lower bound of the same servo-bus traffic at
1 and 4 Mbaud (a pty has no baud rate: over it only software and scheduling cost time).

    python benchmarks/bus_overhead.py [--ticks 5000] [--rate 500] [--frame-rate 1000] [--realtime]

The emulator process always runs its threads SCHED_RR (it stands in for hardware, which is never
descheduled); ``--realtime`` puts the driver's thread at a real-time priority too, as a deployed
daemon would run (systemd ``CPUSchedulingPolicy=rr``).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from seagrip.controllers.statistics import format_summary, summarize
from seagrip.controllers.vocabulary import JOINT_NAMES
from seagrip.drivers.dynamixel import protocol2 as p2
from seagrip.drivers.emulators.process import EmulatorProcess
from seagrip.drivers.errors import DriverError
from seagrip.drivers.hardware import ECHO_ADDRESS, ECHO_SIZE, HardwareDriver
from seagrip.drivers.hil import HIL_BUS_DEFAULTS, mounting_calibration

BITS_PER_BYTE = 10  # 8N1
CAN_FRAME_BITS = 44 + 8 * 4 + 3  # standard id, 4 data bytes, interframe space (no stuff bits)


def wire_bytes(n_servos: int = 4, read_size: int = ECHO_SIZE) -> dict[str, int]:
    ids = list(range(1, n_servos + 1))
    sync_read = len(p2.sync_read(ECHO_ADDRESS, read_size, ids))
    statuses = n_servos * len(p2.encode_status(1, 0, bytes(read_size)))
    sync_write = len(p2.sync_write(116, 4, {i: bytes(4) for i in ids}))
    return {"sync_read": sync_read, "statuses": statuses, "sync_write": sync_write}


def percentiles(samples: list[float]) -> str:
    """p50 / p99 / max of durations [s], in us."""
    return format_summary(summarize(samples, scale=1e6), width=8)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--rate", type=float, default=500.0, help="tick rate [Hz]")
    parser.add_argument("--frame-rate", type=float, default=1000.0, help="encoder frames/s/encoder")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="run this (the daemon's) thread SCHED_RR too, as a deployed daemon would be (root)",
    )
    args = parser.parse_args(argv)
    if args.realtime:
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(20))
            print("driver thread: SCHED_RR priority 20")
        except OSError as exc:
            print(f"driver thread: SCHED_RR not permitted ({exc}); normal priority")

    wb = wire_bytes()
    total = sum(wb.values())
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}"
    )
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print(f"servo bus per tick: sync read {wb['sync_read']} B + 4 statuses {wb['statuses']} B "
          f"+ sync write {wb['sync_write']} B = {total} B")  # fmt: skip
    for baud in (1_000_000, 4_000_000):
        wire = total * BITS_PER_BYTE / baud * 1e6
        print(f"  wire-time lower bound at {baud / 1e6:g} Mbaud: {wire:.0f} us (return delay 0)")
    frames = 4 * args.frame_rate / args.rate
    print(f"CAN per tick at 1 Mbit/s: {frames:g} frames x ~{CAN_FRAME_BITS} bit"
          f" = {frames * CAN_FRAME_BITS:.0f} us on a separate, parallel bus")  # fmt: skip

    emulator = EmulatorProcess(
        ["--object", "none", "--frame-rate", str(args.frame_rate), "--nice", "10", "--realtime",
         "--exit-with-parent"],
    )  # fmt: skip
    with emulator:
        info = emulator.info
        drv = HardwareDriver(
            port=info["servo_port"], can_interface="slcan", can_channel=info["can_channel"],
            calibration=mounting_calibration(), **HIL_BUS_DEFAULTS,
        )  # fmt: skip
        servo_ids = [drv.servo_ids[name] for name in JOINT_NAMES]
        period = 1.0 / args.rate
        t_sync_read, t_poll, t_write, t_tick = [], [], [], []
        failures = 0
        with drv:
            cmd = np.array(drv.read().motor)
            next_t = time.perf_counter()
            for k in range(args.ticks):
                next_t += period
                while True:
                    delay = next_t - time.perf_counter()
                    if delay <= 0:
                        break
                    if delay > 0.0003:
                        time.sleep(delay - 0.0002)
                t0 = time.perf_counter()
                try:
                    drv.bus.sync_read(ECHO_ADDRESS, ECHO_SIZE, servo_ids)
                except DriverError:
                    failures += 1
                t1 = time.perf_counter()
                drv.encoders.poll()
                drv.encoders.reading()
                t2 = time.perf_counter()
                drv.write(cmd + 0.05 * np.sin(2 * np.pi * k * period))
                t3 = time.perf_counter()
                t_sync_read.append(t1 - t0)
                t_poll.append(t2 - t1)
                t_write.append(t3 - t2)
                t_tick.append(t3 - t0)
            # the same through the public interface (read = sync read + frames + checks)
            t_driver, cpu_driver = [], []
            for _ in range(min(args.ticks, 2000)):
                next_t = time.perf_counter() + period
                t0, c0 = time.perf_counter(), time.process_time()
                try:
                    drv.read()
                except DriverError:
                    failures += 1
                drv.write(cmd)
                t_driver.append(time.perf_counter() - t0)
                cpu_driver.append(time.process_time() - c0)
                while time.perf_counter() < next_t:
                    time.sleep(0.0002)
        print(f"ticks: {args.ticks} at {args.rate:g} Hz, encoder frames {args.frame_rate:g} Hz x 4;"
              f" bus retries {drv.bus.stats.retries}, failed transactions {failures}")  # fmt: skip
        print(f"  sync read (4 servos):   {percentiles(t_sync_read)}")
        print(f"  encoder frames (slcan): {percentiles(t_poll)}")
        print(f"  sync write (4 servos):  {percentiles(t_write)}")
        print(f"  per tick (sum):         {percentiles(t_tick)}")
        print(f"  driver.read()+write():  {percentiles(t_driver)}")
        print(f"    of which driver CPU:  {percentiles(cpu_driver)}  (process time, 1 ms resolution"
              " on some kernels)")  # fmt: skip
        print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
