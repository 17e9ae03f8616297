"""The client commands of ``seagrip``: status, watch, info, grasp, transition, release, move,
stop, clear-fault, sea, reset (they talk to seagripd over zenoh).

Human output shows angles in degrees and lengths in mm (and says so); each command ends with one
result line, ``<command>: <outcome>, <details> (request N)``. With ``--json`` every command
prints exactly one JSON object on stdout, ``{"ok": true, ...}`` or ``{"ok": false, "error":
{"code", "message"}}``, in SI units (``watch --json``: one such object per line). Exit status: 0
ok, 1 the command failed (refused, no daemon, timeout, a grasp that does not hold, a pose that
stalled), 2 a usage error (naming the argument).
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from seagrip.controllers.vocabulary import DISTAL_ANGLE

from . import protocol
from .cli_format import (
    aperture_text,
    format_event,
    format_info,
    format_state,
    format_stats,
    newtons,
)
from .cli_parsers import CLIENT_COMMANDS, add_client_commands, interval_deg
from .cli_run import (
    Failure,
    HelpFormatter,
    Parser,
    check_id,
    common_options,
    gripper,
    password,
    result_line,
    run_main,
)
from .client import Gripper
from .errors import ConfigError, RequestRejected, SeagripError
from .handles import RequestHandle, Result
from .messages import Event, State
from .protocol import Code, F


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("seagrip")
    except Exception:  # not installed as a distribution  # noqa: BLE001
        return "unknown"


def _parser(lazy_help: Mapping[str, str] | None = None) -> Parser:
    """The main parser: the client commands, then ``lazy_help`` (name -> one-line help), the
    commands that :mod:`seagrip.clients.cli` runs from their own modules, listed only."""
    parser = Parser(
        prog="seagrip",
        formatter_class=lambda prog: HelpFormatter(prog, max_help_position=24),
        description="Command the seagrip gripper through seagripd, run the simulation, bring up "
        "hardware. Each command has its own --help.",
        epilog="Client commands take --connect EP, --id ID and --json; with --json they print "
        'exactly one JSON object ({"ok": ...}). Exit status: 0 ok, 1 failed, 2 usage error.',
    )
    parser.add_argument("--version", action="version", version=f"seagrip {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_client_commands(sub, common_options())
    for name, line in (lazy_help or {}).items():  # run by their own modules (seagrip NAME --help)
        sub.add_parser(name, help=line)
    return parser


# --- running -----------------------------------------------------------------------------------
def _joint_map(items: list[str], what: str, convert: Callable[[str], Any]) -> dict[int, Any]:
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


def _reset_object(args: argparse.Namespace) -> str | dict[str, Any] | None:
    """``--object NAME`` or the custom table of ``--shape ...``; ConfigError naming the flag."""
    fields = {
        "name": args.name,
        "diameter": args.diameter,
        "size_x": args.size_x,
        "size_y": args.size_y,
        "sides": args.sides,
        "mass": args.mass,
        "yaw_deg": args.yaw_deg,
    }
    given = {k: v for k, v in fields.items() if v is not None}
    if args.shape is None:
        if given:
            flag = "--" + next(iter(given)).replace("_", "-")
            raise ConfigError(flag, "describes a custom object: give --shape too")
        return args.object
    return {"shape": args.shape, "name": args.name or f"custom_{args.shape}", **given}


def _distal_angle(args: argparse.Namespace) -> float:
    """``--distal-angle-deg`` in rad, checked in the unit it was given in."""
    angle = math.radians(args.distal_angle_deg)
    try:
        return DISTAL_ANGLE.check(angle)
    except RequestRejected as exc:
        message = (
            f"--distal-angle-deg: {args.distal_angle_deg:g} outside {interval_deg(DISTAL_ANGLE)}"
            if exc.code == Code.OUT_OF_RANGE
            else f"--distal-angle-deg: must be finite, got {args.distal_angle_deg}"
        )
        raise RequestRejected(exc.code, message, "distal_angle") from None


def _check(args: argparse.Namespace) -> None:
    """Checks that need no daemon: a usage error fails before connecting."""
    for name in ("timeout", "rate", "wait_timeout"):
        value = getattr(args, name, None)
        if value is not None and not value > 0:
            raise ConfigError("--" + name.replace("_", "-"), f"must be positive, got {value:g}")
    if args.command == "sea":
        _sea_request(args)
    if args.command == "reset":
        _reset_object(args)
    password(args)


def _reply_fields(reply: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in reply.items() if k not in (F.V, F.OK)}


def _run(args: argparse.Namespace, g: Gripper, out: Any) -> int:
    cmd = args.command
    if cmd == "status":
        state = g.state(timeout=args.timeout)
        out.ok(format_state(state), state=state.to_dict())
    elif cmd == "info":
        info = g.info(timeout=args.timeout)
        out.ok(format_info(info), info={k: v for k, v in info.items() if k != F.V})
    elif cmd == "watch":
        return _watch(args, g, out)
    elif cmd == "grasp":
        handle = g.grasp(
            type=args.type,
            controller=args.controller,
            ratio=args.ratio,
            torque=args.torque,
            distal_angle=_distal_angle(args),
            timeout=args.timeout,
        )
        return _finish(args, g, out, handle)
    elif cmd == "transition":
        return _finish(args, g, out, g.transition(args.ratio, timeout=args.timeout))
    elif cmd == "release":
        return _finish(args, g, out, g.release(timeout=args.timeout))
    elif cmd == "move":
        return _finish(args, g, out, g.move(args.aperture, args.speed, timeout=args.timeout))
    elif cmd == "reset":
        handle = g.reset(_reset_object(args), args.location, args.friction, timeout=args.timeout)
        return _finish(args, g, out, handle)
    elif cmd in ("stop", "clear-fault"):
        reply = g.stop(args.timeout) if cmd == "stop" else g.clear_fault(args.timeout)
        phase = str(reply.get(F.PHASE))
        out.ok(result_line(cmd, phase, f"tick {reply.get(F.APPLIED_SEQ)}"), **_reply_fields(reply))
    elif cmd == "sea":
        return _sea(args, g, out)
    return 0


def _details(result: Result, state: State | None) -> str:
    """What the result line adds to the outcome: where the hand is, in mm and N."""
    parts = []
    if result.reason:
        parts.append(result.reason)
    if result.joints:
        parts.append(f"{' '.join(result.joints)} short of the pose")
    if result.verb in ("grasp", "transition") and state is not None and result.ok:
        parts.append(f"grip force {newtons(state.grip_force)}")
    aperture = result.aperture if result.aperture is not None else getattr(state, "aperture", None)
    if result.verb != "reset" and aperture is not None:
        parts.append(f"aperture {aperture_text(aperture, getattr(state, 'grasped', None))}")
    if result.verb == "reset" and result.event is not None:
        parts.append(f"hand {result.event.get('hand', '-')}")
    return ", ".join(parts)


def _finish(args: argparse.Namespace, g: Gripper, out: Any, handle: RequestHandle) -> int:
    """Wait (unless --no-wait) for the request's result; print its line, or fail with its code
    (``not_holding``, ``stalled``)."""
    name = args.command
    whose = "grasp " if name == "transition" else ""
    fields = _reply_fields(handle.reply)
    if args.no_wait:
        out.ok(result_line(name, "accepted", "", handle.request, whose), **fields)
        return 0
    result = handle.wait(args.wait_timeout)
    state = _state_after(g, result)
    if F.APERTURE.value in fields:  # a move's reply names the target it uses
        fields["target_aperture"] = fields.pop(F.APERTURE.value)
    fields.update(result.to_dict())
    if result.aperture is None and state is not None and state.aperture is not None:
        fields[F.APERTURE.value] = state.aperture  # where the fingers stopped
    if state is not None:
        fields[F.PHASE.value] = state.phase  # the phase once done, not when it was accepted
    line = result_line(name, result.outcome, _details(result, state), result.request, whose)
    if result.ok:
        out.ok(line, **fields)
        return 0
    fields.pop("request", None)
    raise Failure(result.code or Code.ERROR, line.removeprefix(f"{name}: "), **fields)


def _state_after(g: Gripper, result: Result) -> State | None:
    """The first state of the tick that finished the request, or later (None: none came)."""
    seq = -1 if result.event is None else result.event.seq
    try:
        return g.wait_state(lambda s: s.seq >= seq, timeout=1.0)
    except SeagripError:  # the result stands without it
        return None


def _sea(args: argparse.Namespace, g: Gripper, out: Any) -> int:
    mode_list, setpoints = _sea_request(args)
    reply = g.set_sea(mode_list, setpoints, lease=args.lease, timeout=args.timeout)
    if args.hold > 0:
        end = time.monotonic() + args.hold
        while time.monotonic() < end:
            time.sleep(min(0.1, max(0.0, end - time.monotonic())))
            reply = g.set_sea(mode_list, setpoints, lease=args.lease, timeout=args.timeout)
    text = result_line(
        "sea", "set", f"modes {' '.join(reply[F.SEA_MODES])}, lease {reply[F.LEASE]:.2f} s"
    )
    out.ok(text, **_reply_fields(reply))
    return 0


def _watch(args: argparse.Namespace, g: Gripper, out: Any) -> int:
    kinds = set(args.only or ("state", "event", "stats"))
    items: queue.Queue[tuple[str, Any]] = queue.Queue()
    if "event" in kinds:
        g.on_event(lambda e: items.put(("event", e)))
    if "stats" in kinds:
        g.on_stats(lambda s: items.put(("stats", s)))
    tty = sys.stdout.isatty() and not args.json
    recent: deque[str] = deque(maxlen=10)
    last_stats = ""
    period = 1.0 / args.rate
    start = time.monotonic()
    end = start + args.duration if args.duration > 0 else math.inf
    next_state = start
    last_seq: int | None = None
    count = 0

    def show(kind: str, item: Any) -> None:
        nonlocal count, last_stats
        count += 1
        if args.json:
            data = item.to_dict() if isinstance(item, State | Event) else _reply_fields(item)
            print(json.dumps({"ok": True, kind: data}, sort_keys=True), flush=True)
        elif kind == "state":
            if tty:
                print("\x1b[H\x1b[2J", end="")
                print(format_state(item))
                print(last_stats)
                print("\n".join(recent), flush=True)
            else:
                print(format_state(item) + "\n", flush=True)
        else:
            line = format_event(item) if kind == "event" else format_stats(item)
            if kind == "stats":
                last_stats = line
            else:
                recent.append(line)
            if not tty:
                print(line, flush=True)

    def done() -> bool:
        return (0 < args.count <= count) or time.monotonic() >= end

    while not done():
        now = time.monotonic()
        wait = max(0.0, min(next_state, end) - now) if "state" in kinds else min(end - now, 0.2)
        try:
            show(*items.get(timeout=wait))
            continue
        except queue.Empty:
            pass
        if "state" in kinds and time.monotonic() >= next_state and not done():
            state = g.wait_state(lambda s, last=last_seq: s.seq != last, timeout=args.timeout)
            last_seq = state.seq
            show("state", state)
            next_state = max(next_state + period, time.monotonic())
        elif "state" not in kinds and time.monotonic() - start > args.timeout and count == 0:
            g.state(timeout=args.timeout)  # nothing at all: say whether the daemon is there
    return 0


def main(argv: list[str] | None = None, lazy_help: Mapping[str, str] | None = None) -> int:
    """Run one client command; the exit status (0 ok, 1 failed, 2 usage error). Usage errors
    name the argument; no error shows a traceback. ``lazy_help``: see :func:`_parser`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    return run_main(_parser(lazy_help), argv, _connected)


def _connected(args: argparse.Namespace, out: Any) -> int:
    """The command, once checked, against the daemon the options name."""
    _check(args)
    with gripper(args) as g:
        check_id(args, g)
        return _run(args, g, out)


__all__ = ["CLIENT_COMMANDS", "main"]
