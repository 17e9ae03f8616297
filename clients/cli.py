"""``seagrip``: the command-line client.

Client commands (status, watch, info, grasp, ...) talk to seagripd over zenoh. The heavy commands
live with their code and are imported only when called, so the client stays thin:

* ``experiment``, ``sim``, ``tune``  -> :mod:`seagrip.sim.cli`
* ``emulate``, ``calibrate``, ``scan``, ``servo`` -> :mod:`seagrip.drivers.cli`
* ``demo`` -> :mod:`seagrip.clients.demo` (starts seagripd as a subprocess; imports no daemon code)
* ``record``, ``dump`` -> :mod:`seagrip.clients.record_cli` (MCAP recordings; needs mcap)
* ``foxglove`` -> :mod:`seagrip.clients.foxglove_bridge` (live view; the foxglove extra)
* ``plot`` -> :mod:`seagrip.clients.recording_plot` (a figure of a recording; matplotlib)
* ``doctor`` -> :mod:`seagrip.clients.doctor` (what a first run needs)

Each of those modules exposes ``main(argv: list[str]) -> int`` with its own argparse.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import NamedTuple


class LazyCommand(NamedTuple):
    """A command whose code lives in its own module, imported only when it runs."""

    module: str  # exposes main(argv: list[str]) -> int with its own argparse
    help: str  # its line in the main help (which must not import the module)


# the one table of those commands
LAZY_COMMANDS: dict[str, LazyCommand] = {
    "experiment": LazyCommand(
        "seagrip.sim.cli", "run a paper sweep or a scenario file in simulation"
    ),
    "sim": LazyCommand(
        "seagrip.sim.cli", "simulation tools: snapshot of a scene or of a running daemon"
    ),
    "tune": LazyCommand("seagrip.sim.cli", "tune controller gains in simulation"),
    "emulate": LazyCommand(
        "seagrip.drivers.cli", "servo-bus and encoder-board emulators on ptys, backed by the sim"
    ),
    "calibrate": LazyCommand(
        "seagrip.drivers.cli", "zero offsets and spring stiffness -> calibration file"
    ),
    "scan": LazyCommand(
        "seagrip.drivers.cli", "find the servos on a bus: model, id and firmware at each baud rate"
    ),
    "servo": LazyCommand("seagrip.drivers.cli", "servo bring-up: set-id, set-baud, status, reboot"),
    "demo": LazyCommand("seagrip.clients.demo", "the main job on the MuJoCo sim, end to end"),
    "record": LazyCommand(
        "seagrip.clients.record_cli", "record state, events and stats to an MCAP file"
    ),
    "dump": LazyCommand(
        "seagrip.clients.record_cli", "save the daemon's flight recorder to an MCAP file"
    ),
    "foxglove": LazyCommand("seagrip.clients.foxglove_bridge", "live view in Foxglove"),
    "plot": LazyCommand("seagrip.clients.recording_plot", "a figure of a recording"),
    "doctor": LazyCommand(
        "seagrip.clients.doctor", "check what a first run needs, one line per check with its fix"
    ),
}

SIGPIPE_STATUS = 141  # 128 + SIGPIPE, what a shell shows for a command ended by SIGPIPE


def main(argv: list[str] | None = None) -> int:
    """Run one ``seagrip`` command; its exit status (2: a usage error naming the argument).
    A closed stdout (``seagrip watch --json | head``) ends it quietly."""
    try:
        return _main(argv)
    except BrokenPipeError:
        # the reader went away: no traceback, and no second error when Python flushes stdout
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return SIGPIPE_STATUS


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:  # `seagrip` alone: the command list
        argv = ["--help"]
    if argv and argv[0] in LAZY_COMMANDS:
        module = importlib.import_module(LAZY_COMMANDS[argv[0]].module)
        try:
            return int(module.main(argv) or 0)
        except SystemExit as exc:  # an argparse usage error (already printed) or --help
            if exc.code is None or isinstance(exc.code, int):
                return exc.code or 0
            print(exc.code, file=sys.stderr)
            return 1
    from . import client_cli

    lazy_help = {name: command.help for name, command in LAZY_COMMANDS.items()}
    return int(client_cli.main(argv, lazy_help) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
