"""The client commands of ``seagrip``: status, watch, info, grasp, transition, release, move,
stop, clear-fault, sea, reset (they talk to seagripd over zenoh).

Human output shows angles in degrees (and says so). With ``--json`` every command prints exactly
one JSON object on stdout, ``{"ok": true, ...}`` or ``{"ok": false, "error": {"code",
"message"}}``, in SI units (``watch --json``: one such object per line). Exit status: 0 ok, 1 the
command failed (rejected, no daemon, timeout, a grasp that does not hold), 2 a usage error
(naming the argument).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any, NoReturn

from seagrip.controllers.vocabulary import (
    APERTURE,
    FRICTION,
    GRASP_CONTROLLERS,
    LEASE,
    LOCATION,
    RATIO,
    SPEED,
    TORQUE,
    Controller,
    GraspType,
    Outcome,
    SeaMode,
    plugin_name_problem,
)

from . import protocol
from .client import Event, Gripper, RequestHandle, State
from .errors import ConfigError, NotConnected, RequestRejected, RequestTimeout, SeagripError
from .protocol import Code, F

DEG = 180.0 / math.pi
PASSWORD_ENV = "SEAGRIP_PASSWORD"
USER_ENV = "SEAGRIP_USER"
SHAPES = ("cylinder", "box", "prism")
PAPER_OBJECTS = ("big_cylinder", "big_box", "small_cylinder", "small_box")


# --- help --------------------------------------------------------------------------------------
class HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default (when it has a meaningful one) at the end of its help."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or default == []
            or action.option_strings == []
        ):
            return text
        return f"{text} (default: %(default)s)"


class _UsageError(Exception):
    def __init__(self, parser: argparse.ArgumentParser, message: str):
        self.parser = parser
        super().__init__(message)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of exiting on a usage error."""

    def __init__(self, *args: Any, **kwargs: Any):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise _UsageError(self, message)


# --- human output ------------------------------------------------------------------------------
def _deg(values: Any) -> str:
    if not values:
        return "-"
    return " ".join(f"{v * DEG:7.1f}" for v in values)


def _num(values: Any, fmt: str = "7.3f") -> str:
    if not values:
        return "-"
    return " ".join(format(v, fmt) for v in values)


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e3:.1f} mm"


def format_state(state: State) -> str:
    """The state for people: degrees, mm, N."""
    extra = ""
    if state.request is not None:
        extra += f"  request {state.request}"
    if state.lease is not None:
        extra += f"  lease {state.lease:.2f} s"
    lines = [
        f"phase {state.phase}  controller {state.controller}  seq {state.seq}  t {state.t:.3f} s"
        + extra,
    ]
    if state.aperture is not None or state.grasped is not None:
        force = "-" if state.grip_force is None else f"{state.grip_force:.2f} N"
        lines.append(
            f"aperture {_mm(state.aperture)}  grip force {force}  "
            f"grasped {'yes' if state.grasped else 'no'}"
        )
    lines += [
        "               " + " ".join(f"{n:>7}" for n in protocol.JOINT_NAMES),
        f"q      [deg]   {_deg(state.q)}",
        f"qd   [deg/s]   {_deg(state.qd)}",
        f"tau    [N*m]   {_num(state.tau)}",
        f"motor  [deg]   {_deg(state.motor)}",
        f"pulley [deg]   {_deg(state.pulley)}",
        f"cmd    [deg]   {_deg(state.cmd)}",
        f"sea modes      {' '.join(str(m) for m in state.sea_modes)}",
    ]
    if any(state.limited):
        names = [n for n, x in zip(protocol.JOINT_NAMES, state.limited, strict=False) if x]
        lines.append(f"limited        {' '.join(names)}")
    if state.fault:
        lines.append(f"FAULT          {state.fault.get(F.CODE)}: {state.fault.get(F.MESSAGE)}")
    return "\n".join(lines)


def format_event(event: Event) -> str:
    """One line per event: time, kind, request and details."""
    details = " ".join(f"{k}={_short(v)}" for k, v in event.details.items())
    request = "" if event.request is None else f" [request {event.request}]"
    return f"event {event.t:10.3f} s  {event.kind}{request}  {details}".rstrip()


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list) and all(isinstance(v, float) for v in value):
        return "[" + ",".join(f"{v:.3g}" for v in value) + "]"
    return str(value) if not isinstance(value, dict) else json.dumps(value, sort_keys=True)


def format_stats(stats: dict[str, Any]) -> str:
    """Loop statistics on one line."""
    period = stats.get(F.PERIOD_US) or {}
    lateness = stats.get(F.LATENESS_US) or {}
    return (
        f"stats rate {stats.get(F.MEASURED_RATE_HZ, 0.0):.1f}/{stats.get(F.RATE_HZ)} Hz  "
        f"period p99 {period.get('p99', 0.0):.0f} us  "
        f"lateness p99 {lateness.get('p99', 0.0):.0f} us  "
        f"overruns {stats.get(F.OVERRUNS)}  missed {stats.get(F.MISSED)}  "
        f"requests {stats.get(F.REQUESTS)} (rejected {stats.get(F.REJECTED)})  "
        f"uptime {stats.get(F.UPTIME_S, 0.0):.0f} s"
    )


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
    for c in info.get("controllers", []):
        broken = "" if c.get("ok", True) else f"  BROKEN: {c.get('error')}"
        lines.append(f"controller {c.get('name')} ({c.get('origin')}){broken}")
    return "\n".join(lines)


def _controller_name(text: str) -> str:
    """A built-in or plugin controller's name (the daemon says whether it is installed)."""
    if text in map(str, GRASP_CONTROLLERS) or plugin_name_problem(text) is None:
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is not {' or '.join(map(str, GRASP_CONTROLLERS))} or a plugin controller's "
        "name ([a-z][a-z0-9_]*)"
    )


# --- the parser --------------------------------------------------------------------------------
def _version() -> str:
    try:
        from importlib.metadata import version

        return version("seagrip")
    except Exception:  # not installed as a distribution  # noqa: BLE001
        return "unknown"


def common_options() -> argparse.ArgumentParser:
    """The options every client command takes (a parent parser)."""
    common = Parser(add_help=False)
    c = common.add_argument_group("connection")
    c.add_argument("--id", default=protocol.DEFAULT_ID, help="gripper id")
    c.add_argument(
        "--connect",
        action="append",
        metavar="EP",
        help=f"zenoh endpoint of seagripd, repeatable (default: {protocol.DEFAULT_ENDPOINT})",
    )
    c.add_argument("--zenoh-config", metavar="FILE", help="zenoh JSON5 client config (TLS, ...)")
    c.add_argument("--user", help=f"zenoh user for user/password authentication (or ${USER_ENV})")
    c.add_argument(
        "--password-file",
        metavar="FILE",
        help=f"file whose first line is the zenoh password (or set ${PASSWORD_ENV})",
    )
    c.add_argument("--password", help=argparse.SUPPRESS)  # refused: ps shows arguments
    c.add_argument("--timeout", type=float, default=3.0, help="reply timeout [s]")
    common.add_argument(
        "--json", action="store_true", help="print one JSON object (SI units) on stdout"
    )
    return common


def _add_wait(p: argparse.ArgumentParser, what: str, default: float) -> None:
    p.add_argument("--no-wait", action="store_true", help=f"return after the reply, not {what}")
    p.add_argument(
        "--wait-timeout", type=float, default=default, help=f"longest wait for {what} [s]"
    )


def add_client_commands(sub: Any, common: argparse.ArgumentParser) -> None:
    """The client commands, as subparsers of ``sub``."""

    def add(name: str, summary: str, description: str = "") -> argparse.ArgumentParser:
        return sub.add_parser(
            name, parents=[common], help=summary, description=description or summary + "."
        )

    add("status", "print the current state once", "Print one state sample of the gripper.")
    watch = add(
        "watch",
        "live view of the state, events and loop stats",
        "Show the state (refreshed at --rate), every event and the loop statistics as they "
        'arrive. With --json: one JSON object per line, {"ok": true, "state"|"event"|'
        '"stats": {...}}.',
    )
    watch.add_argument("--rate", type=float, default=10.0, help="state refresh rate [Hz]")
    watch.add_argument(
        "--count", type=int, default=0, help="stop after this many updates (0: never)"
    )
    watch.add_argument(
        "--duration", type=float, default=0.0, help="stop after this long [s] (0: never)"
    )
    watch.add_argument(
        "--only",
        action="append",
        choices=("state", "event", "stats"),
        help="show only these kinds (repeatable; default: all three)",
    )
    add("info", "daemon, driver, limits, gains", "Print the daemon's info: driver, limits, gains.")
    grasp = add(
        "grasp",
        "grasp what is between the fingers",
        "Start a grasp and wait for its outcome (exit 1 unless it holds).",
    )
    grasp.add_argument(
        "--type", default=GraspType.FINGERTIP, choices=list(GraspType), help="grasp type"
    )
    grasp.add_argument(
        "--controller",
        default=Controller.MIMO,
        type=_controller_name,
        metavar="NAME",
        help=f"squeeze controller: {' | '.join(map(str, GRASP_CONTROLLERS))} or a plugin "
        "controller the daemon has installed (`seagrip info` lists them; default mimo)",
    )
    grasp.add_argument(
        "--ratio",
        type=float,
        default=RATIO.default,
        help=f"distal/proximal torque ratio, {RATIO.interval}",
    )
    grasp.add_argument(
        "--torque",
        type=float,
        help=f"grasp torque, {TORQUE.interval} (default: the daemon's configured one)",
    )
    grasp.add_argument(
        "--distal-angle-deg", type=float, default=0.0, help="distal angle at touch [deg]"
    )
    _add_wait(grasp, "the outcome", 20.0)
    transition = add(
        "transition",
        "fingertip -> enveloping grasp",
        "From a held fingertip grasp to an enveloping one; wait for its outcome.",
    )
    transition.add_argument(
        "--ratio",
        type=float,
        default=RATIO.default,
        help=f"distal/proximal torque ratio, {RATIO.interval}",
    )
    _add_wait(transition, "the outcome", 20.0)
    release = add(
        "release",
        "open the hand",
        "Open the hand and wait until it is open. In idle with nothing to release it changes "
        "nothing and succeeds.",
    )
    _add_wait(release, "the open pose", 15.0)
    move = add(
        "move",
        "pre-shape the opening before a grasp",
        "Move the open hand to an aperture (distance between the fingertip pads), in idle.",
    )
    move.add_argument(
        "--aperture",
        type=float,
        required=True,
        metavar="M",
        help=f"target aperture, {APERTURE.interval}",
    )
    move.add_argument(
        "--speed", type=float, default=SPEED.default, metavar="M/S", help=f"{SPEED.interval}"
    )
    _add_wait(move, "the pose", 15.0)
    add("stop", "e-stop: hold every motor where it is", "E-stop: every motor holds its angle.")
    add(
        "clear-fault",
        "leave fault or stopped, back to open",
        "Leave fault or stopped for idle; the hand then moves to its open pose.",
    )
    sea = add(
        "sea",
        "per-actuator SEA modes and setpoints (expire after the lease)",
        "Set SEA modes and setpoints per actuator; they expire after the lease unless renewed "
        "(--hold renews them).",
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
    sea.add_argument("--lease", type=float, help=f"lease, {LEASE.interval} (default: the daemon's)")
    sea.add_argument(
        "--hold", type=float, default=0.0, help="keep renewing for this long [s], at 10 Hz"
    )
    reset = add(
        "reset",
        "set the simulated scene up again (sim driver only)",
        "Restore the simulated scene or set up another: a paper object or a custom shape (as "
        "in scenario files), its location and the pad friction. Sim driver only, in idle. "
        "What is not given stays as it is.",
    )
    what = reset.add_mutually_exclusive_group()
    what.add_argument(
        "--object", metavar="NAME", help=f"a paper object ({', '.join(PAPER_OBJECTS)}) or none"
    )
    what.add_argument("--shape", choices=SHAPES, help="a custom object of this shape")
    custom = reset.add_argument_group("custom shape (with --shape)")
    custom.add_argument("--name", help="its name")
    custom.add_argument("--diameter", type=float, metavar="M", help="cylinder or prism [m]")
    custom.add_argument("--size-x", type=float, metavar="M", help="box width [m]")
    custom.add_argument("--size-y", type=float, metavar="M", help="box depth [m]")
    custom.add_argument("--sides", type=int, help="prism side count")
    custom.add_argument("--mass", type=float, metavar="KG", help="mass [kg]")
    custom.add_argument("--yaw-deg", type=float, help="yaw [deg]")
    reset.add_argument(
        "--location", type=float, metavar="M", help=f"object centre from the palm, "
        f"{LOCATION.interval}",
    )  # fmt: skip
    reset.add_argument("--friction", type=float, metavar="MU", help=f"pad friction, "
                       f"{FRICTION.interval}")  # fmt: skip
    _add_wait(reset, "the new scene", 15.0)


CLIENT_COMMANDS = (
    "status",
    "watch",
    "info",
    "grasp",
    "transition",
    "release",
    "move",
    "stop",
    "clear-fault",
    "sea",
    "reset",
)


def _parser(lazy_help: Mapping[str, str] | None = None) -> Parser:
    """The main parser: the client commands, then ``lazy_help`` (name -> one-line help), the
    commands that :mod:`seagrip.clients.cli` runs from their own modules, listed only."""
    parser = Parser(
        prog="seagrip",
        formatter_class=lambda prog: HelpFormatter(prog, max_help_position=16),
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


def password(args: argparse.Namespace) -> str | None:
    if args.password is not None:
        raise ConfigError(
            "--password",
            f"not accepted on the command line (ps shows it to every user); set "
            f"{PASSWORD_ENV} or pass --password-file FILE",
        )
    if args.password_file:
        try:
            with open(args.password_file, encoding="utf-8") as f:
                return f.readline().rstrip("\r\n")
        except OSError as exc:
            raise ConfigError("--password-file", f"{args.password_file}: {exc.strerror}") from None
    return os.environ.get(PASSWORD_ENV)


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


class Output:
    """Prints the one JSON object of a command (or, for humans, its text)."""

    def __init__(self, json_mode: bool):
        self.json = json_mode

    def ok(self, human: str, **fields: Any) -> None:
        if self.json:
            print(json.dumps({"ok": True, **fields}, sort_keys=True), flush=True)
        else:
            print(human, flush=True)

    def fail(
        self, command: str, code: str, message: str, error: dict | None = None, **fields: Any
    ) -> None:
        """``error``: more fields of the error object (e.g. ``ids``)."""
        if self.json:
            error = {"code": str(code), "message": message, **(error or {})}
            print(json.dumps({"ok": False, "error": error, **fields}, sort_keys=True), flush=True)
        else:
            print(f"seagrip {command}: {message}", file=sys.stderr, flush=True)


def _reply_fields(reply: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in reply.items() if k not in (F.V, F.OK)}


def _event_dict(event: Event | None) -> dict[str, Any] | None:
    return None if event is None else event.to_dict()


def _run(args: argparse.Namespace, g: Gripper, out: Output) -> int:
    cmd = args.command
    if cmd == "status":
        state = g.state(timeout=args.timeout)
        out.ok(format_state(state), state=state.to_dict())
    elif cmd == "info":
        info = g.info(timeout=args.timeout)
        out.ok(format_info(info), info={k: v for k, v in info.items() if k != F.V})
    elif cmd == "watch":
        return _watch(args, g, out)
    elif cmd in ("grasp", "transition"):
        if cmd == "grasp":
            handle = g.grasp(
                type=args.type,
                controller=args.controller,
                ratio=args.ratio,
                torque=args.torque,
                distal_angle=math.radians(args.distal_angle_deg),
                timeout=args.timeout,
            )
        else:
            handle = g.transition(args.ratio, timeout=args.timeout)
        if args.no_wait:
            out.ok(f"{cmd} accepted: request {handle.request}", **_reply_fields(handle.reply))
            return 0
        outcome = handle.wait(args.wait_timeout)
        reason = handle.reason
        text = f"{cmd} {handle.request}: {outcome}" + (f" ({reason})" if reason else "")
        fields = {"request": handle.request, "outcome": outcome, "event": _event_dict(handle.event)}
        if outcome == Outcome.HOLDING:
            out.ok(text, **fields)
            return 0
        out.fail(cmd, Code.NOT_HOLDING, text, **fields)
        return 1
    elif cmd == "release":
        handle = g.release(timeout=args.timeout)
        if handle.already_open:
            out.ok("release: already open, nothing to do", **_reply_fields(handle.reply))
            return 0
        return _finish(args, out, handle, "open")
    elif cmd == "move":
        handle = g.move(args.aperture, args.speed, timeout=args.timeout)
        target = handle.aperture if handle.aperture is not None else args.aperture
        return _finish(args, out, handle, f"aperture {target * 1e3:.1f} mm")
    elif cmd == "reset":
        handle = g.reset(_reset_object(args), args.location, args.friction, timeout=args.timeout)
        return _finish(args, out, handle, "scene set up")
    elif cmd in ("stop", "clear-fault"):
        reply = g.stop(args.timeout) if cmd == "stop" else g.clear_fault(args.timeout)
        text = f"{cmd}: ok (phase {reply.get(F.PHASE)}, tick {reply.get(F.APPLIED_SEQ)})"
        out.ok(text, **_reply_fields(reply))
    elif cmd == "sea":
        return _sea(args, g, out)
    return 0


def _finish(args: argparse.Namespace, out: Output, handle: RequestHandle, done: str) -> int:
    """Wait (unless --no-wait) for the event that completes ``handle``; print the result."""
    name = args.command
    fields = _reply_fields(handle.reply)
    if args.no_wait:
        out.ok(f"{name}: accepted (request {handle.request})", **fields)
        return 0
    event = handle.wait(args.wait_timeout)
    out.ok(f"{name}: {done} (request {handle.request})", **fields, event=_event_dict(event))
    return 0


def _sea(args: argparse.Namespace, g: Gripper, out: Output) -> int:
    mode_list, setpoints = _sea_request(args)
    reply = g.set_sea(mode_list, setpoints, lease=args.lease, timeout=args.timeout)
    if args.hold > 0:
        end = time.monotonic() + args.hold
        while time.monotonic() < end:
            time.sleep(min(0.1, max(0.0, end - time.monotonic())))
            reply = g.set_sea(mode_list, setpoints, lease=args.lease, timeout=args.timeout)
    text = f"sea: ok, modes {' '.join(reply[F.SEA_MODES])}, lease {reply[F.LEASE]} s"
    out.ok(text, **_reply_fields(reply))
    return 0


def _watch(args: argparse.Namespace, g: Gripper, out: Output) -> int:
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


# the option behind each field a ConfigError of the client names
_FLAGS = {"id": "--id", "connect": "--connect", "config_file": "--zenoh-config", "user": "--user"}


def _endpoints(args: argparse.Namespace) -> list[str]:
    return args.connect or [protocol.DEFAULT_ENDPOINT]


def _usage(parser: argparse.ArgumentParser, message: str, json_mode: bool) -> int:
    """A usage error: exit 2 as command-line tools do; with ``--json`` the envelope's contract,
    ``{"ok": false, ...}`` and exit 1."""
    parser.print_usage(sys.stderr)
    print(f"{parser.prog}: error: {message}", file=sys.stderr)
    if json_mode:
        Output(True).fail(parser.prog, Code.USAGE, message)
        return 1
    return 2


def main(argv: list[str] | None = None, lazy_help: Mapping[str, str] | None = None) -> int:
    """Run one client command; the exit status (0 ok, 1 failed, 2 usage error). Usage errors
    name the argument; no error shows a traceback. ``lazy_help``: see :func:`_parser`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    json_mode = "--json" in argv
    parser = _parser(lazy_help)
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        return _usage(exc.parser, str(exc), json_mode)
    except SystemExit as exc:  # --help or --version (already printed)
        return exc.code if isinstance(exc.code, int) else 0
    cmd = args.command
    out = Output(args.json)
    sub = parser._subparsers._group_actions[0].choices[cmd]  # type: ignore[union-attr]
    try:
        _check(args)
        with Gripper(
            args.id,
            connect=_endpoints(args),
            timeout=args.timeout,
            config_file=args.zenoh_config,
            user=args.user or os.environ.get(USER_ENV),
            password=password(args),
        ) as g:
            _check_id(args, g)
            return _run(args, g, out)
    except ConfigError as exc:
        flag = _FLAGS.get(exc.field, exc.field)
        return _usage(sub, f"argument {flag}: {exc.reason}", args.json)
    except _Failure as exc:
        out.fail(cmd, exc.code, str(exc), **exc.fields)
        return 1
    except NotConnected as exc:
        out.fail(cmd, Code.NOT_CONNECTED, _not_connected(args, exc))
        return 1
    except RequestRejected as exc:
        out.fail(cmd, exc.code, f"rejected: {exc.code}: {exc.message}")
        return 1
    except RequestTimeout as exc:
        out.fail(cmd, Code.TIMEOUT, str(exc))  # the message says what happened
        return 1
    except SeagripError as exc:
        out.fail(cmd, Code.ERROR, str(exc))
        return 1
    except KeyboardInterrupt:
        return 130


class _Failure(SeagripError):
    def __init__(self, code: str, message: str, **fields: Any):
        self.code = code
        self.fields = fields
        super().__init__(message)


def _not_connected(args: argparse.Namespace, exc: NotConnected) -> str:
    text = str(exc)
    if "no gripper" in text:
        return text + " (pass --id)"
    if "liveliness token went away" in text or "accepts TCP" in text:  # the endpoint is right
        return text
    refused = " (or it refused these credentials)" if "credentials" in text else ""
    return (
        f"no seagripd answers at {', '.join(_endpoints(args))}{refused}: start seagripd, or "
        "pass --connect with the endpoint it listens on"
    )


def _check_id(args: argparse.Namespace, g: Gripper) -> None:
    """A gripper id that liveliness does not show, while others are there, is an error now
    (with the ids that are there); when none shows, the command finds out itself."""
    ids = g.grippers(timeout=min(args.timeout, 1.0))
    if ids and args.id not in ids:
        where = ", ".join(_endpoints(args))
        raise _Failure(
            Code.UNKNOWN_ID,
            f"no gripper {args.id!r} at {where}; grippers there: {', '.join(ids)} (pass --id)",
            error={"ids": ids},
        )
