"""``seagrip``: the command-line client.

Client commands (status, watch, info, grasp, ...) talk to seagripd over zenoh. The heavy commands
live with their code and are imported only when called, so the client stays thin:

* ``experiment``, ``sim``  -> :mod:`seagrip.sim.cli`
* ``emulate``, ``calibrate`` -> :mod:`seagrip.drivers.cli`
* ``demo`` -> :mod:`seagrip.clients.demo` (starts seagripd as a subprocess; imports no daemon code)

Each of those modules exposes ``main(argv: list[str]) -> int`` with its own argparse.
"""

from __future__ import annotations

import importlib
import sys

LAZY_COMMANDS: dict[str, str] = {
    "experiment": "seagrip.sim.cli",
    "sim": "seagrip.sim.cli",
    "emulate": "seagrip.drivers.cli",
    "calibrate": "seagrip.drivers.cli",
    "demo": "seagrip.clients.demo",
}


def main(argv: list[str] | None = None) -> int:
    """Run one ``seagrip`` command; its exit status (2: a usage error naming the argument)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in LAZY_COMMANDS:
        module = importlib.import_module(LAZY_COMMANDS[argv[0]])
        try:
            return int(module.main(argv) or 0)
        except SystemExit as exc:  # an argparse usage error (already printed) or --help
            if exc.code is None or isinstance(exc.code, int):
                return exc.code or 0
            print(exc.code, file=sys.stderr)
            return 1
    from . import client_cli

    return int(client_cli.main(argv) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
