"""The one voice of every ``seagrip`` command: its parser, its result line and its error path.

Every command (the client commands, ``record``, ``dump``, ``foxglove``, ``plot``, ``doctor``)
parses with :class:`Parser` (a usage error names the argument and suggests the nearest spelling),
prints its result through :class:`Output` (one line ``<command>: <outcome>, <details> (request
N)`` for people, exactly one JSON object with ``--json``) and ends in :func:`run`, which turns
every error into one line on stderr (``seagrip <command>: ...``, the endpoint named) or the
``{"ok": false, "error": {...}}`` envelope, exit 1 (2: a usage error without ``--json``).
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import re
import sys
from collections.abc import Callable, Iterable
from typing import Any, NoReturn

from . import protocol
from .errors import ConfigError, NotConnected, RequestRejected, RequestTimeout, SeagripError
from .protocol import Code

PASSWORD_ENV = "SEAGRIP_PASSWORD"
USER_ENV = "SEAGRIP_USER"
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


# --- parsing ------------------------------------------------------------------------------------
class HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default (when it has a meaningful one) at the end of its help."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or "default:" in text
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or default == []
            or action.option_strings == []
        ):
            return text
        return f"{text} (default: %(default)s)"


class UsageError(Exception):
    """A command line argparse refused; ``parser`` is the (sub)parser that refused it."""

    def __init__(self, parser: argparse.ArgumentParser, message: str):
        self.parser = parser
        super().__init__(message)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the nearest spelling of ``word``, or an empty string."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


_INVALID_CHOICE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)$")
_UNRECOGNIZED = re.compile(r"unrecognized arguments: (.*)$")


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises :class:`UsageError` instead of exiting, lists choices by
    their values, and suggests the nearest spelling of a mistyped command, choice or option."""

    def __init__(self, *args: Any, **kwargs: Any):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self._given = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def _all_options(self) -> set[str]:
        """The option strings of this parser and of its subcommands."""
        known = {o for a in self._actions for o in a.option_strings}
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    known |= sub._all_options() if isinstance(sub, Parser) else set()
        return known

    def _unknown_options(self) -> list[str]:
        """The ``--options`` given that this parser (one without subcommands) does not know."""
        if any(isinstance(a, argparse._SubParsersAction) for a in self._actions):
            return []
        known = {o for a in self._actions for o in a.option_strings}
        given = [w.split("=", 1)[0] for w in getattr(self, "_given", []) if w.startswith("--")]
        return [w for w in given if w not in known and not any(k.startswith(w) for k in known)]

    def error(self, message: str) -> NoReturn:
        unknown_options = self._unknown_options()
        if unknown_options and "unrecognized arguments" not in message:
            message = f"unrecognized arguments: {' '.join(unknown_options)}"
        choice = _INVALID_CHOICE.search(message)
        if choice is not None:
            word, listed = choice.group(1), re.findall(r"'([^']*)'", choice.group(2))
            head = message[: choice.start()]
            message = (
                f"{head}invalid choice {word!r}{did_you_mean(word, listed)}; "
                f"choose from {', '.join(listed)}"
            )
        unknown = _UNRECOGNIZED.search(message)
        if unknown is not None:
            words = unknown.group(1).split()
            options = sorted(self._all_options())
            hints = "".join(did_you_mean(w, options) for w in words if w.startswith("--"))
            message += hints
        raise UsageError(self, message)


def common_options() -> argparse.ArgumentParser:
    """The options every command that talks to seagripd takes (a parent parser)."""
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


def endpoints(args: argparse.Namespace) -> list[str]:
    return args.connect or [protocol.DEFAULT_ENDPOINT]


def password(args: argparse.Namespace) -> str | None:
    """The zenoh password: ``--password-file`` or ``$SEAGRIP_PASSWORD``, never the command line."""
    if getattr(args, "password", None) is not None:
        raise ConfigError(
            "--password",
            f"not accepted on the command line (ps shows it to every user); set "
            f"{PASSWORD_ENV} or pass --password-file FILE",
        )
    if getattr(args, "password_file", None):
        try:
            with open(args.password_file, encoding="utf-8") as f:
                return f.readline().rstrip("\r\n")
        except OSError as exc:
            raise ConfigError("--password-file", f"{args.password_file}: {exc.strerror}") from None
    return os.environ.get(PASSWORD_ENV)


def gripper(args: argparse.Namespace, telemetry: bool = True):  # -> Gripper
    """A :class:`~seagrip.clients.client.Gripper` from the common options (not yet open; the
    client is imported here, so zenoh loads on use). telemetry: as the Gripper's."""
    from .client import Gripper

    return Gripper(
        args.id,
        connect=endpoints(args),
        timeout=args.timeout,
        config_file=args.zenoh_config,
        user=args.user or os.environ.get(USER_ENV),
        password=password(args),
        telemetry=telemetry,
    )


def check_id(args: argparse.Namespace, g: Any) -> None:
    """A gripper id that liveliness does not show, while others are there, is an error now
    (with the ids that are there); when none shows, the command finds out itself."""
    ids = g.grippers(timeout=min(args.timeout, 1.0))
    if ids and args.id not in ids:
        where = ", ".join(endpoints(args))
        raise Failure(
            Code.UNKNOWN_ID,
            f"no gripper {args.id!r} at {where}; grippers there: {', '.join(ids)} (pass --id)"
            + did_you_mean(args.id, ids),
            error={"ids": ids},
        )


# --- output -------------------------------------------------------------------------------------
def result_line(
    command: str, outcome: str, details: str = "", request: int | None = None, whose: str = ""
) -> str:
    """The one shape of a command's result: ``<command>: <outcome>[, <details>] [(request N)]``
    (``whose``: ``grasp `` for a transition, which carries its grasp's id)."""
    text = f"{command}: {outcome.replace('_', ' ')}"
    if details:
        text += f", {details}"
    if request is not None:
        text += f" ({whose}request {request})"
    return text


class Output:
    """Prints a command's result: for people one line (or a block), with ``--json`` exactly one
    JSON object ``{"ok": ..., ...}``."""

    def __init__(self, json_mode: bool):
        self.json = json_mode

    def ok(self, human: str, **fields: Any) -> None:
        if self.json:
            print(json.dumps({"ok": True, **fields}, sort_keys=True, default=str), flush=True)
        else:
            print(human, flush=True)

    def fail(
        self, command: str, code: str, message: str, error: dict | None = None, **fields: Any
    ) -> None:
        """``error``: more fields of the error object (e.g. ``ids``)."""
        if self.json:
            error = {"code": str(code), "message": message, **(error or {})}
            body = {"ok": False, "error": error, **fields}
            print(json.dumps(body, sort_keys=True, default=str), flush=True)
        else:
            print(f"seagrip {command}: {message}", file=sys.stderr, flush=True)


class Failure(SeagripError):
    """A command that ran and did not do what was asked: its ``code`` and more JSON fields."""

    def __init__(self, code: str, message: str, error: dict | None = None, **fields: Any):
        self.code = str(code)
        self.error = error or {}
        self.fields = fields
        super().__init__(message)


# the CLI's spelling of the wire's names, in messages from the daemon and the client
_CLI_WORDS = {
    r"\bclear_fault first\b": "seagrip clear-fault first",
    r"\bclear_fault\b": "clear-fault",
    r"\brequest_transition\b": "transition",
    r"\brequest_release\b": "release",
}


def cli_spelling(message: str) -> str:
    """``message`` with the wire's verb and field names as the CLI spells them."""
    for pattern, word in _CLI_WORDS.items():
        message = re.sub(pattern, word, message)
    return message


def not_connected(args: argparse.Namespace, exc: NotConnected) -> str:
    """The no-daemon message, naming the endpoint and the option that changes it."""
    text = str(exc)
    if "no gripper" in text:
        return text if "--id" in text else text + " (pass --id)"
    if any(w in text for w in ("liveliness token went away", "is not open", "accepts TCP")):
        return text  # the endpoint is right: the message says what else is wrong
    refused = " (or it refused these credentials)" if "credentials" in text else ""
    return (
        f"no seagripd answers at {', '.join(endpoints(args))}{refused}: start seagripd, or "
        "pass --connect with the endpoint it listens on"
    )


# the option behind each field a ConfigError of the client names
_FLAGS = {"id": "--id", "connect": "--connect", "config_file": "--zenoh-config", "user": "--user"}


def usage(parser: argparse.ArgumentParser, message: str, json_mode: bool) -> int:
    """A usage error: exit 2 as command-line tools do; with ``--json`` the envelope's contract,
    ``{"ok": false, ...}`` and exit 1."""
    parser.print_usage(sys.stderr)
    print(f"{parser.prog}: error: {message}", file=sys.stderr)
    if json_mode:
        Output(True).fail(parser.prog.removeprefix("seagrip "), Code.USAGE, message)
        return EXIT_FAILED
    return EXIT_USAGE


def parse(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace | int:
    """``parser.parse_args(argv)``, or the exit status of a usage error, ``--help`` or
    ``--version`` (already printed)."""
    try:
        return parser.parse_args(argv)
    except UsageError as exc:
        return usage(exc.parser, str(exc), "--json" in argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_OK


def run(
    command: str,
    args: argparse.Namespace,
    body: Callable[[Output], int],
    parser: argparse.ArgumentParser | None = None,
) -> int:
    """Run ``body(out)``; every error becomes one line on stderr (or the JSON envelope) and its
    exit status. ``parser``: the command's parser, for usage errors (a :class:`ConfigError`)."""
    json_mode = bool(getattr(args, "json", False))
    out = Output(json_mode)
    try:
        return int(body(out) or 0)
    except ConfigError as exc:
        flag = _FLAGS.get(exc.field, exc.field)
        if not flag.startswith("--"):
            flag = "--" + flag.replace("_", "-")
        message = f"argument {flag}: {exc.reason}"
        if parser is None:
            out.fail(command, Code.USAGE, message)
            return EXIT_FAILED if json_mode else EXIT_USAGE
        return usage(parser, message, json_mode)
    except Failure as exc:
        out.fail(command, exc.code, cli_spelling(str(exc)), exc.error, **exc.fields)
    except NotConnected as exc:
        out.fail(command, Code.NOT_CONNECTED, not_connected(args, exc))
    except RequestRejected as exc:
        out.fail(command, exc.code, f"refused: {exc.code}: {cli_spelling(exc.message)}")
    except RequestTimeout as exc:
        out.fail(command, Code.TIMEOUT, cli_spelling(str(exc)))
    except SeagripError as exc:
        out.fail(command, Code.ERROR, cli_spelling(str(exc)))
    except OSError as exc:  # a file to read or write
        where = f"{exc.filename}: " if exc.filename else ""
        out.fail(command, Code.ERROR, f"{where}{exc.strerror or exc}")
    except KeyboardInterrupt:
        return 130
    return EXIT_FAILED


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The subparser of ``command`` (the parser itself when it has no subcommands)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            return action.choices[command]
    return parser


def run_main(
    parser: argparse.ArgumentParser,
    argv: list[str],
    body: Callable[[argparse.Namespace, Output], int],
) -> int:
    """The one ``main`` of every command: parse ``argv`` (a usage error, ``--help``: their exit
    status), then :func:`run` ``body(args, out)`` with the command's own (sub)parser for usage
    errors found later."""
    args = parse(parser, argv)
    if isinstance(args, int):
        return args
    command = getattr(args, "command", None) or parser.prog.split()[-1]
    return run(command, args, lambda out: body(args, out), _subparser(parser, command))


__all__ = [
    "EXIT_FAILED",
    "EXIT_OK",
    "EXIT_USAGE",
    "Failure",
    "HelpFormatter",
    "Output",
    "Parser",
    "UsageError",
    "check_id",
    "cli_spelling",
    "common_options",
    "did_you_mean",
    "endpoints",
    "gripper",
    "not_connected",
    "parse",
    "password",
    "result_line",
    "run",
    "run_main",
    "usage",
]
