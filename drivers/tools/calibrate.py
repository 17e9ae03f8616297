"""``seagrip calibrate [--emulate | --port ... --can-channel ...] --out FILE``: the zero-offset
calibration (springs unloaded) and the spring-stiffness identification, written to the
calibration file."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from seagrip.controllers.errors import SeagripError

from .common import (
    joint_ids,
    tool_parser,
)

CALIBRATION_BUS = {"retries": 3, "timeout": 0.01, "budget": 0.05, "stale_after": 0.05}


def _signs(text: str) -> dict[str, int]:
    value = joint_ids(text)
    for name, sign in value.items():
        if sign not in (1, -1):
            raise argparse.ArgumentTypeError(f"{name}: a motor sign is 1 or -1, got {sign!r}")
    return value


def parser() -> argparse.ArgumentParser:
    p = tool_parser(
        "seagrip calibrate",
        "Calibrate zero offsets and spring stiffness (gripper empty, fingers free); write the "
        "calibration file.",
    )
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--emulate", action="store_true", help="run against fresh emulators (no object)"
    )
    target.add_argument("--port", help="servo bus serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=int, default=4_000_000, help="servo bus baud rate")
    p.add_argument("--servo-model", default="XL430-W250", help="servo model")
    p.add_argument("--servo-ids", type=joint_ids, default=None, help='JSON, e.g. {"p1": 1, ...}')
    p.add_argument("--encoder-ids", type=joint_ids, default=None, help='JSON, e.g. {"p1": 0, ...}')
    p.add_argument("--can-interface", default="socketcan", help="python-can interface")
    p.add_argument("--can-channel", default="can0", help="CAN channel")
    p.add_argument("--can-bitrate", type=int, default=1_000_000, help="CAN bit rate [bit/s]")
    p.add_argument("--motor-sign", type=_signs, default=None, help='JSON, e.g. {"p2": -1}')
    p.add_argument(
        "--skip-stiffness", action="store_true", help="only the zero offsets, not the springs"
    )
    p.add_argument("--out", required=True, help="calibration file to write (.toml or .json)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    return p


def run(args: argparse.Namespace) -> int:
    from ..calibration import (
        Calibration,
        calibrate_zeros,
        dump_calibration,
        identify_stiffness,
        with_stiffness,
        zeros_to_calibration,
    )
    from ..hardware import HardwareDriver

    emulators = None
    options: dict[str, Any] = {
        "servo_model": args.servo_model,
        "servo_ids": args.servo_ids,
        "encoder_ids": args.encoder_ids,
    }
    if args.emulate:
        from ..emulators import Emulators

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
    from seagrip.drivers.mujoco.scene import SceneSpec

    return SceneSpec(obj=None)
