"""``seagrip status|watch|info|grasp|transition|release|stop|sea``: talk to seagripd.

Human output shows angles in degrees (and says so); ``--json`` prints the wire maps unchanged
(SI units: rad, rad/s, N*m). Exit status: 0 ok, 1 rejected or failed grasp, 2 no daemon / timeout.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from typing import Any

from seagrip.controllers.vocabulary import (
    GRASP_CONTROLLERS,
    RATIO,
    TORQUE,
    Controller,
    GraspType,
    Outcome,
    SeaMode,
)

from . import protocol
from .client import Gripper
from .errors import ConfigError, RequestRejected, RequestTimeout, SeagripError
from .protocol import F

DEG = 180.0 / math.pi


def _deg(values: list[float] | None) -> str:
    if values is None:
        return "-"
    return " ".join(f"{v * DEG:7.1f}" for v in values)


def _num(values: list[float] | None, fmt: str = "7.3f") -> str:
    if values is None:
        return "-"
    return " ".join(format(v, fmt) for v in values)


def format_state(state: dict[str, Any]) -> str:
    fault = state.get(F.FAULT)
    lines = [
        f"phase {state.get(F.PHASE)}  controller {state.get(F.CONTROLLER)}  "
        f"seq {state.get(F.SEQ)}  t {state.get(F.T, 0.0):.3f} s"
        + (f"  request {state[F.REQUEST]}" if state.get(F.REQUEST) is not None else "")
        + (f"  lease {state[F.LEASE]:.2f} s" if state.get(F.LEASE) is not None else ""),
        "               " + " ".join(f"{n:>7}" for n in protocol.JOINT_NAMES),
        f"q      [deg]   {_deg(state.get(F.Q))}",
        f"qd   [deg/s]   {_deg(state.get(F.QD))}",
        f"tau    [N*m]   {_num(state.get(F.TAU))}",
        f"motor  [deg]   {_deg(state.get(F.MOTOR))}",
        f"pulley [deg]   {_deg(state.get(F.PULLEY))}",
        f"cmd    [deg]   {_deg(state.get(F.CMD))}",
        f"sea modes      {' '.join(str(m) for m in state.get(F.SEA_MODES) or [])}",
    ]
    if any(state.get(F.LIMITED) or []):
        names = [n for n, x in zip(protocol.JOINT_NAMES, state[F.LIMITED], strict=True) if x]
        lines.append(f"limited        {' '.join(names)}")
    if fault:
        lines.append(f"FAULT          {fault.get(F.CODE)}: {fault.get(F.MESSAGE)}")
    return "\n".join(lines)


def format_info(info: dict[str, Any]) -> str:
    limits = info.get("limits", {})
    lines = [
        f"seagripd {info.get('version')}  protocol v{info.get('protocol')}  id {info.get('id')}",
        f"driver {info.get('driver')}  rate {info.get(F.RATE_HZ)} Hz",
        f"joints {' '.join(info.get('joint_names', []))}",
        f"joint lower [deg]  {_deg(limits.get('joint_lower'))}",
        f"joint upper [deg]  {_deg(limits.get('joint_upper'))}",
        f"torque max [N*m]   {_num(limits.get('torque_max'))}",
        f"lease {limits.get('lease_s')} s (max {limits.get('max_lease_s')} s)",
        f"verbs {' '.join(info.get('verbs', []))}",
    ]
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--id", default=protocol.DEFAULT_ID, help="gripper id (default gripper)")
    common.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        help=f"zenoh endpoint (default {protocol.DEFAULT_ENDPOINT}); repeatable",
    )
    common.add_argument("--zenoh-config", metavar="FILE", help="zenoh JSON5 client config")
    common.add_argument("--user", help="zenoh user (user/password authentication)")
    common.add_argument("--password", help="zenoh password")
    common.add_argument("--timeout", type=float, default=3.0, help="reply timeout [s]")
    common.add_argument("--json", action="store_true", help="print wire maps as JSON (SI units)")

    parser = argparse.ArgumentParser(
        prog="seagrip",
        description="seagripd client",
        epilog=(
            "more commands, each with its own --help: "
            "'seagrip experiment run SCENARIO --out DIR' (paper sweeps in simulation), "
            "'seagrip sim snapshot --out FILE.png', 'seagrip emulate' (servo bus and encoder "
            "emulators), 'seagrip calibrate', 'seagrip demo' (the README's main job)"
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("status", parents=[common], help="print the current state once")
    watch = sub.add_parser("watch", parents=[common], help="live view of the state")
    watch.add_argument("--rate", type=float, default=10.0, help="refresh rate [Hz]")
    watch.add_argument("--count", type=int, default=0, help="stop after N updates (0 = never)")
    sub.add_parser("info", parents=[common], help="daemon, driver, limits, gains")
    grasp = sub.add_parser("grasp", parents=[common], help="start a grasp")
    grasp.add_argument("--type", default=GraspType.FINGERTIP, choices=list(GraspType))
    grasp.add_argument(
        "--controller", default=Controller.MIMO, choices=[str(c) for c in GRASP_CONTROLLERS]
    )
    grasp.add_argument(
        "--ratio", type=float, default=RATIO.default,
        help=f"distal/proximal torque ratio, {RATIO.interval}",
    )  # fmt: skip
    grasp.add_argument("--torque", type=float, help=f"grasp torque, {TORQUE.interval}")
    grasp.add_argument(
        "--distal-angle-deg",
        type=float,
        default=0.0,
        help="initial distal angle [deg] (sent in rad)",
    )
    grasp.add_argument("--no-wait", action="store_true", help="return after the reply")
    grasp.add_argument("--wait-timeout", type=float, default=20.0, help="outcome timeout [s]")
    transition = sub.add_parser(
        "transition", parents=[common], help="fingertip -> enveloping grasp"
    )
    transition.add_argument(
        "--ratio", type=float, default=RATIO.default,
        help=f"distal/proximal torque ratio, {RATIO.interval}",
    )  # fmt: skip
    transition.add_argument("--no-wait", action="store_true", help="return after the reply")
    transition.add_argument("--wait-timeout", type=float, default=20.0, help="outcome timeout [s]")
    sub.add_parser("release", parents=[common], help="open the gripper")
    sub.add_parser("stop", parents=[common], help="e-stop: hold every motor where it is")
    sub.add_parser("clear-fault", parents=[common], help="leave fault/stopped, back to open")
    sea = sub.add_parser(
        "sea",
        parents=[common],
        help="per-actuator SEA modes and setpoints (expire after the lease)",
    )
    sea.add_argument(
        "--mode",
        action="append",
        default=[],
        metavar="JOINT=MODE",
        help="e.g. p1=torque; modes: " + ", ".join(SeaMode),
    )
    sea.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="setpoint in SI: rad for positions, N*m for torque",
    )
    sea.add_argument("--lease", type=float, help="lease [s]")
    sea.add_argument(
        "--hold", type=float, default=0.0, help="keep renewing for this long [s] (streams at 10 Hz)"
    )
    return parser


def _joint_map(items: list[str], what: str, convert) -> dict[int, Any]:
    """``JOINT=VALUE`` items -> {joint index: value}; :class:`ConfigError` naming ``what``."""
    out: dict[int, Any] = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in protocol.JOINT_NAMES or not value:
            raise ConfigError(
                what,
                f"{item!r}: expected JOINT=VALUE with JOINT in {', '.join(protocol.JOINT_NAMES)}",
            )
        try:
            out[protocol.JOINT_NAMES.index(name)] = convert(value)
        except ValueError:
            raise ConfigError(what, f"{item!r}: bad value {value!r}") from None
    return out


def _sea_request(args: argparse.Namespace) -> tuple[list[str | None], list[float | None]]:
    """The modes and setpoints of ``seagrip sea``, one per joint (None: not given)."""
    modes = _joint_map(args.mode, "--mode", str)
    values = _joint_map(args.set, "--set", float)
    return [modes.get(i) for i in range(4)], [values.get(i) for i in range(4)]


# the option behind each field a ConfigError of the client names
_FLAGS = {"id": "--id", "connect": "--connect", "config_file": "--zenoh-config", "user": "--user"}


def _print(args: argparse.Namespace, data: dict[str, Any], human: str) -> None:
    print(json.dumps(data, sort_keys=True) if args.json else human, flush=True)


def _run(args: argparse.Namespace, g: Gripper) -> int:
    cmd = args.command
    if cmd == "status":
        state = g.state(timeout=args.timeout)
        _print(args, state, format_state(state))
    elif cmd == "info":
        info = g.info(timeout=args.timeout)
        _print(args, info, format_info(info))
    elif cmd == "watch":
        return _watch(args, g)
    elif cmd == "grasp":
        handle = g.grasp(
            type=args.type,
            controller=args.controller,
            ratio=args.ratio,
            torque=args.torque,
            distal_angle=math.radians(args.distal_angle_deg),
            timeout=args.timeout,
        )
        if args.no_wait:
            _print(args, handle.reply, f"grasp accepted: request {handle.request}")
            return 0
        outcome = handle.wait(args.wait_timeout)
        event = handle.event or {}
        reason = event.get(F.REASON)
        _print(
            args, event, f"grasp {handle.request}: {outcome}" + (f" ({reason})" if reason else "")
        )
        return 0 if outcome == Outcome.HOLDING else 1
    elif cmd == "transition":
        handle = g.transition(args.ratio, timeout=args.timeout)
        if args.no_wait:
            _print(args, handle.reply, f"transition accepted: request {handle.request}")
            return 0
        outcome = handle.wait(args.wait_timeout)
        reason = handle.reason
        _print(
            args,
            handle.event or {},
            f"transition {handle.request}: {outcome}" + (f" ({reason})" if reason else ""),
        )
        return 0 if outcome == Outcome.HOLDING else 1
    elif cmd in ("release", "stop", "clear-fault"):
        reply = {
            "release": lambda: g.release(timeout=args.timeout),
            "stop": lambda: g.stop(timeout=args.timeout),
            "clear-fault": lambda: g.clear_fault(timeout=args.timeout),
        }[cmd]()
        _print(
            args, reply, f"{cmd}: ok (phase {reply.get(F.PHASE)}, tick {reply.get(F.APPLIED_SEQ)})"
        )
    elif cmd == "sea":
        return _sea(args, g)
    return 0


def _sea(args: argparse.Namespace, g: Gripper) -> int:
    mode_list, setpoints = _sea_request(args)
    reply = g.set_sea(mode_list, setpoints, lease=args.lease, timeout=args.timeout)
    _print(args, reply, f"sea: ok, modes {' '.join(reply[F.SEA_MODES])}, lease {reply[F.LEASE]} s")
    if args.hold > 0:
        end = threading.Event()
        timer = threading.Timer(args.hold, end.set)
        timer.start()
        try:
            while not end.wait(0.1):
                g.set_sea(mode_list, setpoints, lease=args.lease, timeout=args.timeout)
        finally:
            timer.cancel()
    return 0


def _watch(args: argparse.Namespace, g: Gripper) -> int:
    period = 1.0 / max(args.rate, 0.1)
    count = 0
    tty = sys.stdout.isatty() and not args.json
    last_seq = None
    while args.count <= 0 or count < args.count:
        state = g.wait_state(lambda s, last=last_seq: s.get(F.SEQ) != last, timeout=args.timeout)
        last_seq = state.get(F.SEQ)
        if tty:
            print("\x1b[H\x1b[2J", end="")
        _print(args, state, format_state(state) + ("" if tty else "\n"))
        count += 1
        threading.Event().wait(period)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one client command; the exit status (0 ok, 1 rejected or failed, 2 usage error, no
    daemon or timeout). Usage errors name the argument (argparse's message)."""
    try:
        args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    except SystemExit as exc:  # --help (0), or a usage error already printed (2)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        if args.command == "sea":
            _sea_request(args)  # a malformed JOINT=VALUE fails before connecting
        with Gripper(
            args.id,
            connect=args.connect or [protocol.DEFAULT_ENDPOINT],
            timeout=args.timeout,
            config_file=args.zenoh_config,
            user=args.user,
            password=args.password,
        ) as g:
            return _run(args, g)
    except RequestRejected as exc:
        print(f"seagrip {args.command}: rejected: {exc}", file=sys.stderr)
        return 1
    except RequestTimeout as exc:
        print(f"seagrip {args.command}: timeout: {exc} (is seagripd running?)", file=sys.stderr)
        return 2
    except ConfigError as exc:
        flag = _FLAGS.get(exc.field, exc.field)
        print(f"seagrip {args.command}: error: argument {flag}: {exc.reason}", file=sys.stderr)
        return 2
    except SeagripError as exc:
        print(f"seagrip {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
