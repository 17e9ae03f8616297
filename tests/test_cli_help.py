"""Every ``seagrip`` command and subcommand answers --help with a description; the main help
lists every command; the options of the client and bench commands show their defaults."""

from __future__ import annotations

import argparse
import re

import pytest

from seagrip.clients.cli import LAZY_COMMANDS, main
from seagrip.clients.client_cli import CLIENT_COMMANDS


def help_text(capsys, *args: str) -> str:
    assert main([*args, "--help"]) == 0, args
    out = capsys.readouterr().out
    assert out.startswith("usage:"), out
    return out


def subcommands(text: str) -> list[str]:
    """The choices of a subcommand argument, from the usage line."""
    usage = text.split("\n\n")[0]
    found = re.search(r"\{([a-z0-9,-]+)\}", usage)
    return found.group(1).split(",") if found else []


def test_the_main_help_lists_every_command(capsys):
    text = help_text(capsys)
    for name in (*CLIENT_COMMANDS, *LAZY_COMMANDS):
        assert re.search(rf"^\s+{re.escape(name)}\s+\S", text, re.M) or re.search(
            rf"^\s+{re.escape(name)}\n\s+\S", text, re.M
        ), name


@pytest.mark.parametrize("command", [*CLIENT_COMMANDS, *LAZY_COMMANDS])
def test_every_command_has_a_help_with_a_description(capsys, command):
    text = help_text(capsys, command)
    body = text.split("\n\n")
    assert len(body) >= 3 and body[1].strip() and not body[1].startswith(" "), text
    for sub in subcommands(text):
        sub_text = help_text(capsys, command, sub)
        assert sub_text.split("\n\n")[1].strip(), (command, sub)


def _parsers() -> list[argparse.ArgumentParser]:
    from seagrip.clients import doctor, foxglove_bridge, record_cli, recording_plot
    from seagrip.clients.client_cli import _parser
    from seagrip.drivers.tools import calibrate, emulate, scan, servo

    out = []
    todo = [
        _parser(),
        record_cli._parser(),
        foxglove_bridge._parser(),
        doctor._parser(),
        recording_plot._parser(),
        emulate.parser(),
        calibrate.parser(),
        scan.parser(),
        servo.parser(),
    ]
    while todo:
        p = todo.pop()
        out.append(p)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    return out


def test_options_show_their_defaults():
    missing = []
    for parser in _parsers():
        text = parser.format_help()
        for action in parser._actions:
            default = action.default
            if (
                not action.option_strings
                or action.help == argparse.SUPPRESS
                or default in (None, False, [], argparse.SUPPRESS)
            ):
                continue
            assert action.help, f"{parser.prog} {action.option_strings[0]}: no help"
            if f"default: {default}" not in " ".join(text.split()):
                missing.append(f"{parser.prog} {action.option_strings[0]}")
    assert missing == []


@pytest.mark.parametrize("command", ["foxglove", "record", "dump", "plot", "doctor", "grasp"])
def test_no_markup_in_the_help(capsys, command):
    text = help_text(capsys, command)
    assert "``" not in text and ":mod:" not in text and ":class:" not in text, text
