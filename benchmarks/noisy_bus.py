"""Noisy buses: a grasp held for 20 s by the real hardware driver against ``seagrip emulate``
injecting bus faults (default 5 % corrupted and 2 % dropped servo packets, 5 % lost CAN frames).

Starts the emulator as its own process (the stand-in for the servos and the encoder board, with
its threads real-time where permitted) and ``seagripd --driver hardware`` on its ptys with the
production bus timings (the ``[hardware]`` defaults: ``timeout`` 1 ms, ``retries`` 2,
``tick_budget`` 0.75 of a tick; ``safety.stale_ticks`` 10), grasps the big cylinder, then holds
it for ``--seconds`` while this process counts the states it receives. Prints, for the noisy run
(and with ``--clean`` a run without faults): the state rate as a fraction of the loop rate, the
deadlines missed and overruns during the hold, the stale ticks, bus retries, timeouts and CRC
errors the daemon's stats counted, and whether the grasp still holds. The emulator stands in for
hardware that is never descheduled: on a loaded host its own stalls show up as bus timeouts
(the load average is printed before and after).

    .venv/bin/python benchmarks/noisy_bus.py [--seconds 20] [--rate 500] [--clean]
        [--corrupt-rate 0.05] [--drop-rate 0.02] [--encoder-drop-rate 0.05] [--seed 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from seagrip.clients.launch import DaemonProcess
from seagrip.drivers.calibration import dump_calibration
from seagrip.drivers.emulators.process import EmulatorProcess, hardware_config
from seagrip.drivers.hil import mounting_calibration

BUS_COUNTERS = ("retries", "timeouts", "crc_errors", "failures", "lost_writes")


def run(rate: float, seconds: float, faults: dict[str, float], seed: int) -> dict[str, Any]:
    """One run: emulator with ``faults`` (``--drop-rate`` ... values), daemon, grasp, hold."""
    argv = ["--nice", "10", "--realtime", "--seed", str(seed)]
    for flag, value in faults.items():
        argv += [flag, str(value)]
    with tempfile.TemporaryDirectory(prefix="seagrip-noisy-") as tmp:
        calibration = dump_calibration(mounting_calibration(), Path(tmp) / "calibration.toml")
        with EmulatorProcess(argv) as emulator:
            config = Path(tmp) / "seagrip.toml"
            config.write_text(
                hardware_config(emulator.info, calibration)
                + f"\n[recorder]\nenabled = false\n[loop]\nrate_hz = {rate}\n"
            )
            daemon = DaemonProcess(
                "--config", str(config), "--log-level", "WARNING",
                gripper_id="noisy", capture=False,
            )  # fmt: skip
            with daemon, daemon.gripper(timeout=5.0) as g:
                g.wait_state(lambda s: s.phase == "idle" and s.fault is None, timeout=20.0)
                outcome = g.grasp(type="fingertip", controller="mimo").wait(timeout=20.0)
                time.sleep(1.5)  # a fresh stats message after the grasp
                before = g.stats()
                received = [0]
                lock = threading.Lock()

                def count(_state: Any) -> None:
                    with lock:
                        received[0] += 1

                stop = g.on_state(count)
                t0 = time.monotonic()
                time.sleep(seconds)
                stop()
                elapsed = time.monotonic() - t0
                time.sleep(1.2)
                after = g.stats()
                state = g.state()
    bus_before, bus_after = before.get("bus", {}), after.get("bus", {})
    ticks = after["ticks"] - before["ticks"]
    span = after["uptime_s"] - before["uptime_s"]
    return {
        "faults": faults,
        "outcome": outcome,
        "held_at_end": state.phase == "hold" and state.fault is None,
        "fault": state.fault,
        "seconds": round(elapsed, 2),
        "rate_hz": rate,
        "state_rate_hz": round(received[0] / elapsed, 1),
        "state_fraction": round(received[0] / elapsed / rate, 4),
        "tick_rate_hz": round(ticks / span, 1),
        "missed": after["missed"] - before["missed"],
        "overruns": after["overruns"] - before["overruns"],
        "stale_ticks": after.get("stale_ticks", 0) - before.get("stale_ticks", 0),
        **{f"bus_{k}": bus_after.get(k, 0) - bus_before.get(k, 0) for k in BUS_COUNTERS},
        "exec_us": after["exec_us"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="hold time measured [s]")
    parser.add_argument("--rate", type=float, default=500.0, help="control rate [Hz]")
    parser.add_argument("--corrupt-rate", type=float, default=0.05)
    parser.add_argument("--drop-rate", type=float, default=0.02)
    parser.add_argument("--encoder-drop-rate", type=float, default=0.05)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--clean", action="store_true", help="also run without injected faults")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    noisy = {
        "--corrupt-rate": args.corrupt_rate,
        "--drop-rate": args.drop_rate,
        "--encoder-drop-rate": args.encoder_drop_rate,
    }
    print(f"load average before: {os.getloadavg()}", flush=True)
    runs = [noisy] + ([{}] if args.clean else [])
    results = [run(args.rate, args.seconds, faults, args.seed) for faults in runs]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    for r in results:
        name = ", ".join(f"{k[2:]} {v:g}" for k, v in r["faults"].items()) or "no faults"
        print(
            f"{name}: grasp {r['outcome']}, still holding after {r['seconds']:g} s: "
            f"{r['held_at_end']} (fault {r['fault']})"
        )
        print(
            f"  state {r['state_rate_hz']:.1f} Hz of {r['rate_hz']:g} Hz = "
            f"{100 * r['state_fraction']:.1f} % (ticks {r['tick_rate_hz']:.1f} Hz); "
            f"missed deadlines {r['missed']}, overruns {r['overruns']}; "
            f"exec p50/p99/max {r['exec_us']['p50']:.0f}/{r['exec_us']['p99']:.0f}/"
            f"{r['exec_us']['max']:.0f} us (last window)"
        )
        print(f"  stale ticks {r['stale_ticks']}, bus retries {r['bus_retries']}, timeouts "
              f"{r['bus_timeouts']}, CRC errors {r['bus_crc_errors']}, reads given up "
              f"{r['bus_failures']}, lost writes {r['bus_lost_writes']}")  # fmt: skip
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
