"""What the bench tools (``emulate``, ``calibrate``, ``scan``, ``servo``) share: the help format,
argument types, the ``--json`` result line and the bus they open."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from seagrip.controllers.errors import SeagripError
from seagrip.controllers.vocabulary import JOINT_NAMES


class HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default (when it has a meaningful one) at the end of its help.

    The same rule as :class:`seagrip.clients.cli_run.HelpFormatter` (drivers may not import
    clients): a help that says its default, and a default of None, False or [], add nothing."""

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


def tool_parser(prog: str, description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=HelpFormatter
    )


def joint_ids(text: str) -> dict[str, int]:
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


def emit(args: argparse.Namespace, command: str, human: str, **fields: Any) -> int:
    if args.json:
        print(json.dumps({"ok": True, **fields}, sort_keys=True))
    else:
        print(human)
    return 0


def fail(args: argparse.Namespace, command: str, code: str, message: str) -> int:
    if getattr(args, "json", False):
        print(json.dumps({"ok": False, "error": {"code": code, "message": message}}))
    else:
        print(f"seagrip {command}: {message}", file=sys.stderr)
    return 1


def error_code(exc: SeagripError) -> str:
    """``error.code`` of a bus failure."""
    from ..errors import BusFault, DeviceNotConnected, DriverTimeout

    for kind, code in (
        (DriverTimeout, "timeout"),
        (DeviceNotConnected, "not_connected"),
        (BusFault, "bus_fault"),
    ):
        if isinstance(exc, kind):
            return code
    return "error"


FACTORY_BAUD = 57_600  # [baud] what a new X-series servo ships with (and id 1)


SCAN_BUS = {"timeout": 0.02, "retries": 1, "budget": 0.1}  # bench tools: robust, not fast


def all_bauds() -> list[int]:
    """[baud] every rate a supported servo model can be set to, the factory one first."""
    from ..dynamixel.tables import MODELS

    rates = sorted({b for m in MODELS.values() for b in m.baud_rates})
    return sorted(rates, key=lambda b: (b != FACTORY_BAUD, rates.index(b)))


def baud_arg(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a baud rate or 'auto', got {text!r}") from None
    if value not in all_bauds():
        raise argparse.ArgumentTypeError(f"{value}: not one of {all_bauds()}")
    return value


def servo_id_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer id, got {text!r}") from None
    if not 0 <= value <= 252:
        raise argparse.ArgumentTypeError(f"{value}: a servo id is 0..252")
    return value


def add_bus_args(p: argparse.ArgumentParser, baud_help: str) -> None:
    p.add_argument("--port", required=True, help="servo bus serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=baud_arg, default=None, metavar="BAUD|auto", help=baud_help)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def open_bus(port: str, baud: int):
    from ..dynamixel.bus import ServoBus

    bus = ServoBus(port, baud, low_latency=True, **SCAN_BUS)
    bus.open()
    return bus


def model_name(number: int) -> str:
    from ..dynamixel.tables import MODELS_BY_NUMBER

    found = MODELS_BY_NUMBER.get(number)
    return found.name if found else f"unknown model {number}"


def hardware_error(bus, sid: int, number: int) -> str:
    from ..dynamixel.tables import MODELS_BY_NUMBER, describe_hardware_error
    from ..errors import DriverError

    model = MODELS_BY_NUMBER.get(number)
    if model is None:
        return "unreadable (unknown model)"
    try:
        return describe_hardware_error(bus.read_item(sid, model.table["hardware_error_status"]))
    except DriverError:
        return "unreadable"
