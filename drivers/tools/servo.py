"""``seagrip servo set-id|set-baud|status|reboot --port P --id N ...``: bring-up of one servo."""

from __future__ import annotations

import argparse
import contextlib
import time

from .common import (
    FACTORY_BAUD,
    HelpFormatter,
    add_bus_args,
    all_bauds,
    emit,
    model_name,
    open_bus,
    servo_id_arg,
    tool_parser,
)


def parser() -> argparse.ArgumentParser:
    p = tool_parser("seagrip servo", "Bring-up of one servo on the bus (Protocol 2.0).")
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    baud_help = "the servo's baud rate now, or auto: find it (default: auto)"

    def add(name: str, summary: str, description: str) -> argparse.ArgumentParser:
        q = sub.add_parser(
            name, help=summary, description=description, formatter_class=HelpFormatter
        )
        add_bus_args(q, baud_help)
        q.add_argument("--id", type=servo_id_arg, default=1, help="the servo's id now (factory: 1)")
        return q

    set_id = add(
        "set-id",
        "give a servo another id",
        "Change a servo's id (EEPROM; torque goes off). Refused if the new id is taken. Connect "
        "new servos one at a time: they all ship as id 1 at 57600 baud.",
    )
    set_id.add_argument("--new-id", type=servo_id_arg, required=True, help="the id to give it")
    set_baud = add(
        "set-baud",
        "change a servo's baud rate",
        "Change a servo's baud rate (EEPROM; torque goes off). The driver wants 4000000.",
    )
    set_baud.add_argument("--new-baud", type=int, required=True, help="the baud rate to set")
    add(
        "status",
        "model, firmware, torque, hardware error, temperature, voltage",
        "Read a servo's id, model, firmware, baud rate, torque, Hardware Error Status, "
        "temperature and input voltage.",
    )
    add(
        "reboot",
        "reboot a servo (clears a latched hardware error)",
        "Reboot a servo: clears a latched hardware error (fix its cause first). Torque is off "
        "afterwards; seagripd sets the servo up again when it opens the bus.",
    )
    return p


def _locate(bus, sid: int, baud: int | None) -> tuple[int, int, int]:
    """(baud, model number, firmware) of servo ``sid``: at ``baud``, or at the first supported
    rate it answers (``baud`` None). Raises DriverTimeout naming what was tried."""
    from ..errors import DriverTimeout

    tried = [baud] if baud else all_bauds()
    for rate in tried:
        bus.set_baudrate(rate)
        try:
            number, firmware = bus.ping(sid)
            return rate, number, firmware
        except DriverTimeout:
            continue
    rates = ", ".join(map(str, tried))
    raise DriverTimeout(
        f"no servo answers as id {sid} on {bus.port} at {rates} baud; "
        f"`seagrip scan --port {bus.port}` lists what is there"
    )


def _model(number: int):
    from ..dynamixel.tables import MODELS_BY_NUMBER
    from ..errors import DriverConfigError

    model = MODELS_BY_NUMBER.get(number)
    if model is None:
        raise DriverConfigError("--id", f"model number {number} has no control table here")
    return model


def run(args: argparse.Namespace) -> int:
    from ..dynamixel.tables import describe_hardware_error
    from ..errors import DriverConfigError, DriverTimeout

    bus = open_bus(args.port, args.baud or FACTORY_BAUD)
    try:
        baud, number, firmware = _locate(bus, args.id, args.baud)
        model = _model(number)
        t = model.table
        found = {"id": args.id, "baud": baud, "model": model.name, "firmware": firmware}
        if args.action == "set-id":
            if args.new_id == args.id:
                return emit(args, "servo", f"id {args.id}: unchanged", **found)
            try:  # at any rate: it would collide once both run at the same one
                other, taken, _ = _locate(bus, args.new_id, None)
            except DriverTimeout:
                taken = None
            if taken is not None:
                raise DriverConfigError(
                    "--new-id",
                    f"id {args.new_id} is taken by a {model_name(taken)} at {other} baud",
                )
            bus.set_baudrate(baud)
            bus.write_item(args.id, t["torque_enable"], 0)
            with contextlib.suppress(DriverTimeout):  # some firmware answers as the new id
                bus.write_item(args.id, t["id"], args.new_id)
            bus.ping(args.new_id)
            text = f"id {args.id} -> {args.new_id} ({model.name} at {baud} baud)"
            return emit(args, "servo", text, **found, new_id=args.new_id)
        if args.action == "set-baud":
            if args.new_baud not in model.baud_rates:
                raise DriverConfigError(
                    "--new-baud",
                    f"{args.new_baud}: a {model.name} supports {list(model.baud_rates)}",
                )
            bus.write_item(args.id, t["torque_enable"], 0)
            with contextlib.suppress(DriverTimeout):
                bus.write_item(args.id, t["baud_rate"], model.baud_rates[args.new_baud])
            bus.set_baudrate(args.new_baud)
            bus.ping(args.id)
            text = f"id {args.id}: {baud} -> {args.new_baud} baud ({model.name})"
            return emit(args, "servo", text, **found, new_baud=args.new_baud)
        if args.action == "reboot":
            bus.reboot(args.id)
            time.sleep(0.1)
            bus.ping(args.id)
            error = bus.read_item(args.id, t["hardware_error_status"])
            text = f"id {args.id}: rebooted; hardware error {describe_hardware_error(error)}"
            return emit(args, "servo", text, **found, hardware_error=describe_hardware_error(error))
        # status
        error = bus.read_item(args.id, t["hardware_error_status"])
        status = {
            **found,
            "model_number": number,
            "torque": bool(bus.read_item(args.id, t["torque_enable"])),
            "hardware_error": describe_hardware_error(error),
            "hardware_error_bits": error,
            "temperature_c": bus.read_item(args.id, t["present_temperature"]),
            "input_voltage_v": bus.read_item(args.id, t["present_input_voltage"]) / 10,
            "operating_mode": bus.read_item(args.id, t["operating_mode"]),
        }
        text = (
            f"id {args.id}: {model.name} (model {number}), firmware {firmware}, {baud} baud\n"
            f"  torque {'on' if status['torque'] else 'off'}, hardware error "
            f"{status['hardware_error']}, {status['temperature_c']} C, "
            f"{status['input_voltage_v']:.1f} V"
        )
        return emit(args, "servo", text, **status)
    finally:
        bus.close()
