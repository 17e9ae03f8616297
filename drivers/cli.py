"""``seagrip emulate`` and ``seagrip calibrate``.

* ``seagrip emulate [options]`` starts the servo-bus and encoder-board emulators backed by the
  MuJoCo sim, prints ONE JSON line ``{"servo_port": ..., "can_interface": "slcan",
  "can_channel": ..., ...}`` and serves until SIGINT or SIGTERM.
* ``seagrip calibrate [--emulate | --port ... --can-channel ...] --out FILE`` runs the zero-offset
  calibration (springs unloaded) and the spring-stiffness identification and writes the
  calibration file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
from typing import Any

from seagrip.controllers.errors import SeagripError
from seagrip.controllers.vocabulary import JOINT_NAMES

CALIBRATION_BUS = {"retries": 3, "timeout": 0.01, "budget": 0.05, "stale_after": 0.05}


def _ids(text: str) -> dict[str, int]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("expected a JSON object of joint name -> id")
    for name, number in value.items():
        if name not in JOINT_NAMES:
            raise argparse.ArgumentTypeError(f"{name!r}: not a joint; valid: {list(JOINT_NAMES)}")
        if isinstance(number, bool) or not isinstance(number, int):
            raise argparse.ArgumentTypeError(f"{name}: expected an integer, got {number!r}")
    return value


def _signs(text: str) -> dict[str, int]:
    value = _ids(text)
    for name, sign in value.items():
        if sign not in (1, -1):
            raise argparse.ArgumentTypeError(f"{name}: a motor sign is 1 or -1, got {sign!r}")
    return value


def _servo_error(text: str) -> tuple[int, int]:
    try:
        sid, bits = text.split(":")
        return int(sid), int(bits, 0)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected ID:BITS (e.g. 2:0x20), got {text!r}") from exc


def _scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--object", default=None, help="paper object name or 'none' (default big_cylinder)"
    )
    p.add_argument("--location", type=float, default=None, help="object distance from the palm [m]")
    p.add_argument("--friction", type=float, default=None, help="fingertip friction coefficient")
    p.add_argument("--control-period", type=float, default=0.002, help="physics period [s]")
    p.add_argument("--servo-model", default="XL430-W250")
    p.add_argument(
        "--frame-rate", type=float, default=1000.0, help="encoder frames per second [Hz]"
    )


def _emulate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="seagrip emulate",
        description="Start the servo-bus and encoder-board emulators backed by the MuJoCo sim.",
    )
    _scene_args(p)
    p.add_argument("--servo-ids", type=_ids, default=None, help='JSON, e.g. {"p1": 1, ...}')
    p.add_argument("--encoder-ids", type=_ids, default=None, help='JSON, e.g. {"p1": 0, ...}')
    f = p.add_argument_group("fault injection")
    f.add_argument("--drop-rate", type=float, default=0.0, help="servo packets ignored [0..1]")
    f.add_argument("--corrupt-rate", type=float, default=0.0, help="servo replies corrupted [0..1]")
    f.add_argument("--latency-ms", type=float, default=0.0, help="added servo reply latency [ms]")
    f.add_argument(
        "--servo-error",
        type=_servo_error,
        action="append",
        default=[],
        metavar="ID:BITS",
        help="raise Hardware Error Status bits on a servo",
    )
    f.add_argument("--stall-encoder", type=int, action="append", default=[], metavar="ID")
    f.add_argument("--freeze-encoder", type=int, action="append", default=[], metavar="ID")
    f.add_argument("--encoder-drop-rate", type=float, default=0.0, help="CAN frames lost [0..1]")
    f.add_argument("--seed", type=int, default=None)
    p.add_argument("--nice", type=int, default=0, help="raise the priority by this much (root)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run the bus and physics threads SCHED_RR (root; skipped where not permitted)",
    )
    p.add_argument(
        "--exit-with-parent", action="store_true", help="stop when the starting process dies"
    )
    return p


def emulate(args: argparse.Namespace) -> int:
    from seagrip.sim.scene import scene_from_options

    from .emulators import Emulators, EncoderFaults, ServoFaults
    from .emulators.handshake import write_handshake

    for name in ("drop_rate", "corrupt_rate", "encoder_drop_rate"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            print(f"error: --{name.replace('_', '-')}: must be within [0, 1]", file=sys.stderr)
            return 2
    servo_faults = ServoFaults(
        drop_rate=args.drop_rate,
        corrupt_rate=args.corrupt_rate,
        latency=args.latency_ms / 1e3,
        hardware_error=dict(args.servo_error),
        seed=args.seed,
    )
    encoder_faults = EncoderFaults(
        stalled=set(args.stall_encoder),
        frozen=set(args.freeze_encoder),
        drop_rate=args.encoder_drop_rate,
        seed=args.seed,
    )
    sim_kwargs = {
        "scene": scene_from_options(args.object, args.location, args.friction),
        "control_period": args.control_period,
    }
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    sys.setswitchinterval(0.0005)  # the bus threads must answer within a fraction of a tick
    if args.nice:
        # Stand-in for hardware, which is never descheduled: ask for a better share of the CPU.
        with contextlib.suppress(OSError):
            os.nice(-args.nice)
    emulators = Emulators(
        sim_kwargs=sim_kwargs,
        servo_ids=args.servo_ids,
        encoder_ids=args.encoder_ids,
        servo_model=args.servo_model,
        frame_rate=args.frame_rate,
        servo_faults=servo_faults,
        encoder_faults=encoder_faults,
    )
    with emulators:
        if args.realtime:
            # every thread, the main one too: any thread that holds the GIL while descheduled
            # would block the real-time ones behind it (priority inversion)
            _make_realtime([threading.main_thread(), *emulators.threads()])
        info = emulators.describe()
        info["mounting"] = emulators.calibration().summary()["joints"]
        write_handshake(info)
        parent = os.getppid()
        while not stop.wait(0.2):
            if args.exit_with_parent and os.getppid() != parent:
                break  # orphaned (the daemon was killed): do not linger
    return 0


def _make_realtime(threads: list[threading.Thread], priority: int = 10) -> bool:
    """SCHED_RR for the emulator threads: they stand in for hardware, which is never
    descheduled. They block in select/sleep between packets, so they cannot starve the host
    (and the kernel's RT throttling caps them anyway). False where not permitted."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        for t in threads:
            if t.native_id is not None:
                os.sched_setscheduler(t.native_id, os.SCHED_RR, os.sched_param(priority))
    except OSError:
        return False
    return True


def _calibrate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="seagrip calibrate",
        description="Calibrate zero offsets and spring stiffness; write the calibration file.",
    )
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--emulate", action="store_true", help="run against fresh emulators (no object)"
    )
    target.add_argument("--port", help="servo bus serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=int, default=4_000_000)
    p.add_argument("--servo-model", default="XL430-W250")
    p.add_argument("--servo-ids", type=_ids, default=None)
    p.add_argument("--encoder-ids", type=_ids, default=None)
    p.add_argument("--can-interface", default="socketcan")
    p.add_argument("--can-channel", default="can0")
    p.add_argument("--can-bitrate", type=int, default=1_000_000)
    p.add_argument("--motor-sign", type=_signs, default=None, help='JSON, e.g. {"p2": -1}')
    p.add_argument("--skip-stiffness", action="store_true")
    p.add_argument("--out", required=True, help="calibration file to write (.toml or .json)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    return p


def calibrate(args: argparse.Namespace) -> int:
    from .calibration import (
        Calibration,
        calibrate_zeros,
        dump_calibration,
        identify_stiffness,
        with_stiffness,
        zeros_to_calibration,
    )
    from .hardware import HardwareDriver

    emulators = None
    options: dict[str, Any] = {
        "servo_model": args.servo_model,
        "servo_ids": args.servo_ids,
        "encoder_ids": args.encoder_ids,
    }
    if args.emulate:
        from .emulators import Emulators

        sys.setswitchinterval(0.0005)
        emulators = Emulators(
            sim_kwargs={"scene": _empty_scene()},
            servo_model=args.servo_model,
            servo_ids=args.servo_ids,
            encoder_ids=args.encoder_ids,
        ).start()
        # in-process emulators on a shared host: time limits for robustness, not speed (the
        # routine paces itself at 4 ms and is not real-time critical)
        options.update(CALIBRATION_BUS)
        options.update(
            port=emulators.servo_port,
            baud=4_000_000,
            can_interface="slcan",
            can_channel=emulators.can_channel,
            timeout=0.05,
            budget=0.2,
            stale_after=0.1,
        )
    else:
        options.update(CALIBRATION_BUS)
        options.update(
            port=args.port,
            baud=args.baud,
            can_interface=args.can_interface,
            can_channel=args.can_channel,
            can_bitrate=args.can_bitrate,
        )
    try:
        raw = HardwareDriver(calibration=Calibration.identity(args.motor_sign), **options)
        with raw:
            zeros = calibrate_zeros(raw, raw.params)
        cal = zeros_to_calibration(zeros, raw.model.counts_per_rev, 16384, args.motor_sign)
        if not args.skip_stiffness:
            with HardwareDriver(calibration=cal, **options) as drv:
                cal = with_stiffness(cal, identify_stiffness(drv, drv.params))
        path = dump_calibration(cal, args.out)
    except SeagripError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        if emulators is not None:
            emulators.stop()
    summary = cal.summary()
    if emulators is not None:
        summary["truth"] = emulators.calibration().summary()["joints"]
    if args.json:
        print(json.dumps({"path": str(path), **summary}))
    else:
        print(f"wrote {path}")
        for name, j in summary["joints"].items():
            k = j["spring_stiffness"]
            print(f"  {name}: motor_zero {j['motor_zero']:.1f} counts (sign {j['motor_sign']:+d}), "
                  f"pulley_zero {j['pulley_zero']:.1f} counts (sign {j['pulley_sign']:+d}), "
                  f"K_spring {'-' if k is None else f'{k:.3f} N*m/rad'}")  # fmt: skip
    return 0


def _empty_scene():
    from seagrip.sim.scene import SceneSpec

    return SceneSpec(obj=None)


def main(argv: list[str]) -> int:
    """``argv`` starts with the command word (``emulate`` or ``calibrate``); the exit status
    (2 for a usage or config error, which names the argument)."""
    if not argv or argv[0] not in ("emulate", "calibrate"):
        print("usage: seagrip {emulate,calibrate} ...", file=sys.stderr)
        return 2
    command, rest = argv[0], argv[1:]
    parser = _emulate_parser() if command == "emulate" else _calibrate_parser()
    try:
        args = parser.parse_args(rest)
    except SystemExit as exc:  # --help (0), or a usage error naming the argument (2)
        return exc.code if isinstance(exc.code, int) else 2
    if command == "emulate":
        try:
            return emulate(args)
        except SeagripError as exc:
            print(f"seagrip emulate: error: {exc}", file=sys.stderr)
            return 2
    return calibrate(args)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
