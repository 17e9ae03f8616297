"""``seagrip scan --port P``: ping every id at each supported baud rate and list the servos
(model, id, firmware, hardware alert)."""

from __future__ import annotations

import argparse

from .common import (
    add_bus_args,
    all_bauds,
    emit,
    hardware_error,
    model_name,
    open_bus,
    tool_parser,
)


def parser() -> argparse.ArgumentParser:
    p = tool_parser(
        "seagrip scan",
        "Find the servos on a bus: at each supported baud rate, ping every id (one broadcast "
        "ping reaches ids 0-252) and list the model, id, firmware and any hardware alert.",
    )
    add_bus_args(p, "scan only this baud rate (default: every supported one)")
    p.add_argument(
        "--window",
        type=float,
        default=None,
        metavar="S",
        help="how long to collect answers at each baud [s] (default: enough for id 252)",
    )
    return p


def run(args: argparse.Namespace) -> int:
    bauds = [args.baud] if args.baud else all_bauds()
    servos = []
    bus = open_bus(args.port, bauds[0])
    try:
        for baud in bauds:
            bus.set_baudrate(baud)
            # every id answers in turn: wire time of 253 status packets + ~3 ms per id
            window = args.window if args.window else 253 * 14 * 10 / baud + 0.8
            for sid, (number, firmware, alert) in sorted(bus.broadcast_ping(window).items()):
                entry = {
                    "id": sid,
                    "baud": baud,
                    "model": model_name(number),
                    "model_number": number,
                    "firmware": firmware,
                    "alert": alert,
                    "hardware_error": None,
                }
                if alert:
                    entry["hardware_error"] = hardware_error(bus, sid, number)
                servos.append(entry)
    finally:
        bus.close()
    lines = [f"{len(servos)} servo(s) on {args.port} (bauds {', '.join(map(str, bauds))})"]
    for e in servos:
        alert = f"  ALERT: {e['hardware_error']}" if e["alert"] else ""
        lines.append(
            f"  id {e['id']:3d}  {e['baud']:>7} baud  {e['model']:<12} "
            f"(model {e['model_number']})  firmware {e['firmware']}{alert}"
        )
    return emit(args, "scan", "\n".join(lines), port=args.port, bauds=bauds, servos=servos)
