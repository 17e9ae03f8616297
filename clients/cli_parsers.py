"""The parsers of the client commands of ``seagrip`` (status, watch, info, grasp, transition,
release, move, stop, clear-fault, sea, reset), one function per command. Ranges shown in the
help are the daemon's own (the vocabulary's), in the units the option takes.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from seagrip.controllers.vocabulary import (
    APERTURE,
    DISTAL_ANGLE,
    FRICTION,
    GRASP_CONTROLLERS,
    LEASE,
    LOCATION,
    RATIO,
    SPEED,
    TORQUE,
    Controller,
    GraspType,
    Number,
    SeaMode,
    plugin_name_problem,
)

from .cli_format import DEG

SHAPES = ("cylinder", "box", "prism")
PAPER_OBJECTS = ("big_cylinder", "big_box", "small_cylinder", "small_box")


def interval_deg(number: Number) -> str:
    """``[0, 90] deg`` of a field the daemon takes in rad."""
    return f"[{number.low * DEG:g}, {number.high * DEG:g}] deg"


def _add_wait(p: argparse.ArgumentParser, what: str, default: float) -> None:
    p.add_argument("--no-wait", action="store_true", help=f"return after the reply, not {what}")
    p.add_argument(
        "--wait-timeout", type=float, default=default, help=f"longest wait for {what} [s]"
    )


def add_watch(watch: argparse.ArgumentParser) -> None:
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


def add_grasp(grasp: argparse.ArgumentParser) -> None:
    grasp.add_argument(
        "--type",
        default=GraspType.FINGERTIP.value,
        choices=[t.value for t in GraspType],
        help="grasp type",
    )
    grasp.add_argument(
        "--controller",
        default=Controller.MIMO.value,
        type=_controller_name,
        metavar="NAME",
        help=f"squeeze controller: {' | '.join(map(str, GRASP_CONTROLLERS))} or a plugin "
        "controller the daemon has installed (seagrip info lists them; default mimo)",
    )
    _add_ratio(grasp)
    grasp.add_argument(
        "--torque",
        type=float,
        metavar="N*M",
        help=f"grasp torque, {TORQUE.interval} (default: the daemon's configured one)",
    )
    grasp.add_argument(
        "--distal-angle-deg",
        type=float,
        default=0.0,
        metavar="DEG",
        help=f"distal joint angle at touch, {interval_deg(DISTAL_ANGLE)} (the paper: 0, 30, 60)",
    )
    _add_wait(grasp, "the outcome", 20.0)


def _controller_name(text: str) -> str:
    """A built-in or plugin controller's name (the daemon says whether it is installed)."""
    if text in map(str, GRASP_CONTROLLERS) or plugin_name_problem(text) is None:
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is not {' or '.join(map(str, GRASP_CONTROLLERS))} or a plugin controller's "
        "name ([a-z][a-z0-9_]*)"
    )


def _add_ratio(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ratio",
        type=float,
        default=RATIO.default,
        help=f"distal/proximal torque ratio, {RATIO.interval}",
    )


def add_transition(transition: argparse.ArgumentParser) -> None:
    _add_ratio(transition)
    _add_wait(transition, "the outcome", 20.0)


def add_release(release: argparse.ArgumentParser) -> None:
    _add_wait(release, "the open pose", 15.0)


def add_move(move: argparse.ArgumentParser) -> None:
    move.add_argument(
        "--aperture",
        type=float,
        required=True,
        metavar="M",
        help=f"target aperture (between the fingertip pads), {APERTURE.interval}",
    )
    move.add_argument(
        "--speed", type=float, default=SPEED.default, metavar="M/S", help=f"{SPEED.interval}"
    )
    _add_wait(move, "the pose", 15.0)


def add_sea(sea: argparse.ArgumentParser) -> None:
    sea.add_argument(
        "--mode",
        action="append",
        default=[],
        metavar="JOINT=MODE",
        help="e.g. p1=torque; modes: " + ", ".join(m.value for m in SeaMode),
    )
    sea.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="setpoint in SI: rad for positions, N*m for torque",
    )
    sea.add_argument(
        "--lease", type=float, metavar="S", help=f"lease, {LEASE.interval} (default: the daemon's)"
    )
    sea.add_argument(
        "--hold", type=float, default=0.0, metavar="S", help="keep renewing for this long [s], "
        "at 10 Hz",
    )  # fmt: skip


def add_reset(reset: argparse.ArgumentParser) -> None:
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
    custom.add_argument("--yaw-deg", type=float, metavar="DEG", help="yaw [deg]")
    reset.add_argument(
        "--location", type=float, metavar="M", help=f"object centre from the palm, "
        f"{LOCATION.interval}",
    )  # fmt: skip
    reset.add_argument("--friction", type=float, metavar="MU", help=f"pad friction, "
                       f"{FRICTION.interval}")  # fmt: skip
    _add_wait(reset, "the new scene", 15.0)


def _nothing(_: argparse.ArgumentParser) -> None:
    pass


# name -> (one-line summary, description, options)
CLIENT_COMMANDS: dict[str, tuple[str, str, Callable[[argparse.ArgumentParser], None]]] = {
    "status": ("print the current state once", "Print one state sample of the gripper.", _nothing),
    "watch": (
        "live view of the state, events and loop stats",
        "Show the state (refreshed at --rate), every event and the loop statistics as they "
        'arrive. With --json: one JSON object per line, {"ok": true, "state"|"event"|'
        '"stats": {...}}.',
        add_watch,
    ),
    "info": (
        "daemon, driver, limits, gains",
        "Print the daemon's info: driver, limits, gains.",
        _nothing,
    ),
    "grasp": (
        "grasp what is between the fingers",
        "Start a grasp and wait for its outcome (exit 1 unless it holds).",
        add_grasp,
    ),
    "transition": (
        "fingertip -> enveloping grasp",
        "From a held fingertip grasp to an enveloping one; wait for its outcome (exit 1 unless "
        "it holds).",
        add_transition,
    ),
    "release": (
        "open the hand",
        "Open the hand and wait until it is open (exit 1, stalled, if something stops the "
        "fingers short). In idle with nothing to release it changes nothing and succeeds.",
        add_release,
    ),
    "move": (
        "pre-shape the opening before a grasp",
        "Move the open hand to an aperture (distance between the fingertip pads), in idle. "
        "Exit 1, stalled, if an object stops the fingers short of it.",
        add_move,
    ),
    "stop": (
        "e-stop: hold every motor where it is",
        "E-stop: every motor holds its angle.",
        _nothing,
    ),
    "clear-fault": (
        "leave fault or stopped, back to open",
        "Leave fault or stopped for idle; the hand then moves to its open pose.",
        _nothing,
    ),
    "sea": (
        "per-actuator SEA modes and setpoints (expire after the lease)",
        "Set SEA modes and setpoints per actuator; they expire after the lease unless renewed "
        "(--hold renews them).",
        add_sea,
    ),
    "reset": (
        "set the simulated scene up again (sim driver only)",
        "Restore the simulated scene or set up another: a paper object or a custom shape (as "
        "in scenario files), its location and the pad friction. Sim driver only, in idle. "
        "What is not given stays as it is.",
        add_reset,
    ),
}


def add_client_commands(sub: Any, common: argparse.ArgumentParser) -> None:
    """The client commands, as subparsers of ``sub``."""
    for name, (summary, description, options) in CLIENT_COMMANDS.items():
        options(sub.add_parser(name, parents=[common], help=summary, description=description))


__all__ = ["CLIENT_COMMANDS", "PAPER_OBJECTS", "SHAPES", "add_client_commands", "interval_deg"]
