"""``seagrip emulate``, ``seagrip calibrate``, ``seagrip scan`` and ``seagrip servo``.

* ``seagrip emulate [options]`` starts the servo-bus and encoder-board emulators backed by the
  MuJoCo sim, prints ONE JSON line ``{"servo_port": ..., "can_interface": "slcan",
  "can_channel": ..., ...}`` and serves until SIGINT or SIGTERM.
* ``seagrip calibrate [--emulate | --port ... --can-channel ...] --out FILE`` runs the zero-offset
  calibration (springs unloaded) and the spring-stiffness identification and writes the
  calibration file.
* ``seagrip scan --port P`` pings every id at each supported baud rate and lists the servos
  (model, id, firmware, hardware alert).
* ``seagrip servo set-id|set-baud|status|reboot --port P --id N ...``: bring-up of one servo.

Every command takes ``--json``: one JSON object on stdout, ``{"ok": true, ...}`` or ``{"ok":
false, "error": {"code", "message"}}``; exit status 0 ok, 1 failed, 2 usage error.
"""

from __future__ import annotations

import argparse
import json
import sys

from seagrip.controllers.errors import SeagripError


def main(argv: list[str]) -> int:
    """``argv`` starts with the command word (``emulate``, ``calibrate``, ``scan`` or
    ``servo``); the exit status (2 for a usage or config error, which names the argument)."""
    from .tools import calibrate, emulate, scan, servo

    tools = {"emulate": emulate, "calibrate": calibrate, "scan": scan, "servo": servo}
    parsers = {name: tool.parser for name, tool in tools.items()}
    if not argv or argv[0] not in parsers:
        print(f"usage: seagrip {{{','.join(parsers)}}} ...", file=sys.stderr)
        return 2
    command, rest = argv[0], argv[1:]
    parser = parsers[command]()
    try:
        args = parser.parse_args(rest)
    except SystemExit as exc:  # --help (0), or a usage error naming the argument (2)
        return exc.code if isinstance(exc.code, int) else 2
    if command in ("scan", "servo"):
        return _bench(command, args)
    if command == "emulate":
        try:
            return emulate.run(args)
        except SeagripError as exc:
            print(f"seagrip emulate: error: {exc}", file=sys.stderr)
            return 2
    return calibrate.run(args)


def _bench(command: str, args: argparse.Namespace) -> int:
    """Run ``scan`` or ``servo``: a bad argument is exit 2 naming it, a bus failure exit 1."""
    from seagrip.controllers.errors import ConfigError

    from .tools import scan, servo
    from .tools.common import error_code, fail

    try:
        return (scan.run if command == "scan" else servo.run)(args)
    except ConfigError as exc:
        if args.json:
            error = {"code": "usage", "message": str(exc)}
            print(json.dumps({"ok": False, "error": error}))
        print(f"seagrip {command}: error: argument {exc.field}: {exc.reason}", file=sys.stderr)
        return 2
    except SeagripError as exc:
        return fail(args, command, error_code(exc), str(exc))


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
