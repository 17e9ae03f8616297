"""``seagrip emulate``: the servo-bus and encoder-board emulators backed by the MuJoCo sim, on
ptys; prints ONE JSON line ``{"servo_port": ..., "can_interface": "slcan", "can_channel": ...,
...}`` and serves until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading

from .common import (
    joint_ids,
    tool_parser,
)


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
    p.add_argument("--servo-model", default="XL430-W250", help="control table of every servo")
    p.add_argument(
        "--frame-rate", type=float, default=1000.0, help="encoder frames per second [Hz]"
    )


def parser() -> argparse.ArgumentParser:
    p = tool_parser(
        "seagrip emulate",
        "Start the servo-bus and encoder-board emulators backed by the MuJoCo sim; print one "
        "JSON line with their ports; serve until SIGINT or SIGTERM.",
    )
    _scene_args(p)
    p.add_argument("--servo-ids", type=joint_ids, default=None, help='JSON, e.g. {"p1": 1, ...}')
    p.add_argument("--encoder-ids", type=joint_ids, default=None, help='JSON, e.g. {"p1": 0, ...}')
    for bus, what in (("servo", "servo bus"), ("can", "encoder board's slcan")):
        p.add_argument(
            f"--{bus}-link", default=None, metavar="PATH",
            help=f"a symlink to the {what} pty, owned by the emulator and printed as its "
            "path: an emulator started again with the same link comes back on the same path "
            "(a replug)",
        )  # fmt: skip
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
    for flag, what in (("stall", "stops sending frames"), ("freeze", "repeats its last frame")):
        f.add_argument(
            f"--{flag}-encoder", type=int, action="append", default=[], metavar="ID",
            help=f"this encoder {what} (repeatable)",
        )  # fmt: skip
    f.add_argument("--encoder-drop-rate", type=float, default=0.0, help="CAN frames lost [0..1]")
    f.add_argument("--seed", type=int, default=None, help="seed of the fault injection")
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


def run(args: argparse.Namespace) -> int:
    from seagrip.drivers.mujoco.scene import scene_from_options

    from ..emulators import Emulators, EncoderFaults, ServoFaults
    from ..emulators.handshake import write_handshake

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
        servo_link=args.servo_link,
        can_link=args.can_link,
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
