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
import contextlib
import json
import os
import signal
import sys
import threading
import time
from typing import Any

from seagrip.controllers.errors import SeagripError
from seagrip.controllers.vocabulary import JOINT_NAMES

CALIBRATION_BUS = {"retries": 3, "timeout": 0.01, "budget": 0.05, "stale_after": 0.05}
FACTORY_BAUD = 57_600  # [baud] what a new X-series servo ships with (and id 1)


class HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default (when it has a meaningful one) at the end of its help."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or default in (None, False, [], argparse.SUPPRESS)
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


def _parser(prog: str, description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=HelpFormatter
    )


def _ids(text: str) -> dict[str, int]:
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


def _signs(text: str) -> dict[str, int]:
    value = _ids(text)
    for name, sign in value.items():
        if sign not in (1, -1):
            raise argparse.ArgumentTypeError(f"{name}: a motor sign is 1 or -1, got {sign!r}")
    return value


def _servo_error(text: str) -> tuple[int, int]:
    try:
        sid, bits = text.split(":")
        return int(sid), int(bits, 0)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected ID:BITS (e.g. 2:0x20), got {text!r}") from exc


def _scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--object", default=None, help="paper object name or 'none' (default big_cylinder)"
    )
    p.add_argument("--location", type=float, default=None, help="object distance from the palm [m]")
    p.add_argument("--friction", type=float, default=None, help="fingertip friction coefficient")
    p.add_argument("--control-period", type=float, default=0.002, help="physics period [s]")
    p.add_argument("--servo-model", default="XL430-W250", help="control table of every servo")
    p.add_argument(
        "--frame-rate", type=float, default=1000.0, help="encoder frames per second [Hz]"
    )


def _emulate_parser() -> argparse.ArgumentParser:
    p = _parser(
        "seagrip emulate",
        "Start the servo-bus and encoder-board emulators backed by the MuJoCo sim; print one "
        "JSON line with their ports; serve until SIGINT or SIGTERM.",
    )
    _scene_args(p)
    p.add_argument("--servo-ids", type=_ids, default=None, help='JSON, e.g. {"p1": 1, ...}')
    p.add_argument("--encoder-ids", type=_ids, default=None, help='JSON, e.g. {"p1": 0, ...}')
    for bus, what in (("servo", "servo bus"), ("can", "encoder board's slcan")):
        p.add_argument(
            f"--{bus}-link", default=None, metavar="PATH",
            help=f"a symlink to the {what} pty, owned by the emulator and printed as its "
            "path: an emulator started again with the same link comes back on the same path "
            "(a replug)",
        )  # fmt: skip
    f = p.add_argument_group("fault injection")
    f.add_argument("--drop-rate", type=float, default=0.0, help="servo packets ignored [0..1]")
    f.add_argument("--corrupt-rate", type=float, default=0.0, help="servo replies corrupted [0..1]")
    f.add_argument("--latency-ms", type=float, default=0.0, help="added servo reply latency [ms]")
    f.add_argument(
        "--servo-error",
        type=_servo_error,
        action="append",
        default=[],
        metavar="ID:BITS",
        help="raise Hardware Error Status bits on a servo",
    )
    for flag, what in (("stall", "stops sending frames"), ("freeze", "repeats its last frame")):
        f.add_argument(
            f"--{flag}-encoder", type=int, action="append", default=[], metavar="ID",
            help=f"this encoder {what} (repeatable)",
        )  # fmt: skip
    f.add_argument("--encoder-drop-rate", type=float, default=0.0, help="CAN frames lost [0..1]")
    f.add_argument("--seed", type=int, default=None, help="seed of the fault injection")
    p.add_argument("--nice", type=int, default=0, help="raise the priority by this much (root)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run the bus and physics threads SCHED_RR (root; skipped where not permitted)",
    )
    p.add_argument(
        "--exit-with-parent", action="store_true", help="stop when the starting process dies"
    )
    return p


def emulate(args: argparse.Namespace) -> int:
    from seagrip.drivers.mujoco.scene import scene_from_options

    from .emulators import Emulators, EncoderFaults, ServoFaults
    from .emulators.handshake import write_handshake

    for name in ("drop_rate", "corrupt_rate", "encoder_drop_rate"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            print(f"error: --{name.replace('_', '-')}: must be within [0, 1]", file=sys.stderr)
            return 2
    servo_faults = ServoFaults(
        drop_rate=args.drop_rate,
        corrupt_rate=args.corrupt_rate,
        latency=args.latency_ms / 1e3,
        hardware_error=dict(args.servo_error),
        seed=args.seed,
    )
    encoder_faults = EncoderFaults(
        stalled=set(args.stall_encoder),
        frozen=set(args.freeze_encoder),
        drop_rate=args.encoder_drop_rate,
        seed=args.seed,
    )
    sim_kwargs = {
        "scene": scene_from_options(args.object, args.location, args.friction),
        "control_period": args.control_period,
    }
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    sys.setswitchinterval(0.0005)  # the bus threads must answer within a fraction of a tick
    if args.nice:
        # Stand-in for hardware, which is never descheduled: ask for a better share of the CPU.
        with contextlib.suppress(OSError):
            os.nice(-args.nice)
    emulators = Emulators(
        sim_kwargs=sim_kwargs,
        servo_ids=args.servo_ids,
        encoder_ids=args.encoder_ids,
        servo_model=args.servo_model,
        frame_rate=args.frame_rate,
        servo_faults=servo_faults,
        encoder_faults=encoder_faults,
        servo_link=args.servo_link,
        can_link=args.can_link,
    )
    with emulators:
        if args.realtime:
            # every thread, the main one too: any thread that holds the GIL while descheduled
            # would block the real-time ones behind it (priority inversion)
            _make_realtime([threading.main_thread(), *emulators.threads()])
        info = emulators.describe()
        info["mounting"] = emulators.calibration().summary()["joints"]
        write_handshake(info)
        parent = os.getppid()
        while not stop.wait(0.2):
            if args.exit_with_parent and os.getppid() != parent:
                break  # orphaned (the daemon was killed): do not linger
    return 0


def _make_realtime(threads: list[threading.Thread], priority: int = 10) -> bool:
    """SCHED_RR for the emulator threads: they stand in for hardware, which is never
    descheduled. They block in select/sleep between packets, so they cannot starve the host
    (and the kernel's RT throttling caps them anyway). False where not permitted."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    try:
        for t in threads:
            if t.native_id is not None:
                os.sched_setscheduler(t.native_id, os.SCHED_RR, os.sched_param(priority))
    except OSError:
        return False
    return True


def _calibrate_parser() -> argparse.ArgumentParser:
    p = _parser(
        "seagrip calibrate",
        "Calibrate zero offsets and spring stiffness (gripper empty, fingers free); write the "
        "calibration file.",
    )
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--emulate", action="store_true", help="run against fresh emulators (no object)"
    )
    target.add_argument("--port", help="servo bus serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=int, default=4_000_000, help="servo bus baud rate")
    p.add_argument("--servo-model", default="XL430-W250", help="servo model")
    p.add_argument("--servo-ids", type=_ids, default=None, help='JSON, e.g. {"p1": 1, ...}')
    p.add_argument("--encoder-ids", type=_ids, default=None, help='JSON, e.g. {"p1": 0, ...}')
    p.add_argument("--can-interface", default="socketcan", help="python-can interface")
    p.add_argument("--can-channel", default="can0", help="CAN channel")
    p.add_argument("--can-bitrate", type=int, default=1_000_000, help="CAN bit rate [bit/s]")
    p.add_argument("--motor-sign", type=_signs, default=None, help='JSON, e.g. {"p2": -1}')
    p.add_argument(
        "--skip-stiffness", action="store_true", help="only the zero offsets, not the springs"
    )
    p.add_argument("--out", required=True, help="calibration file to write (.toml or .json)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    return p


def calibrate(args: argparse.Namespace) -> int:
    from .calibration import (
        Calibration,
        calibrate_zeros,
        dump_calibration,
        identify_stiffness,
        with_stiffness,
        zeros_to_calibration,
    )
    from .hardware import HardwareDriver

    emulators = None
    options: dict[str, Any] = {
        "servo_model": args.servo_model,
        "servo_ids": args.servo_ids,
        "encoder_ids": args.encoder_ids,
    }
    if args.emulate:
        from .emulators import Emulators

        sys.setswitchinterval(0.0005)
        emulators = Emulators(
            sim_kwargs={"scene": _empty_scene()},
            servo_model=args.servo_model,
            servo_ids=args.servo_ids,
            encoder_ids=args.encoder_ids,
        ).start()
        # in-process emulators on a shared host: time limits for robustness, not speed (the
        # routine paces itself at 4 ms and is not real-time critical)
        options.update(CALIBRATION_BUS)
        options.update(
            port=emulators.servo_port,
            baud=4_000_000,
            can_interface="slcan",
            can_channel=emulators.can_channel,
            timeout=0.05,
            budget=0.2,
            stale_after=0.1,
        )
    else:
        options.update(CALIBRATION_BUS)
        options.update(
            port=args.port,
            baud=args.baud,
            can_interface=args.can_interface,
            can_channel=args.can_channel,
            can_bitrate=args.can_bitrate,
        )
    try:
        raw = HardwareDriver(calibration=Calibration.identity(args.motor_sign), **options)
        with raw:
            zeros = calibrate_zeros(raw, raw.params)
        cal = zeros_to_calibration(zeros, raw.model.counts_per_rev, 16384, args.motor_sign)
        if not args.skip_stiffness:
            with HardwareDriver(calibration=cal, **options) as drv:
                cal = with_stiffness(cal, identify_stiffness(drv, drv.params))
        path = dump_calibration(cal, args.out)
    except SeagripError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        if emulators is not None:
            emulators.stop()
    summary = cal.summary()
    if emulators is not None:
        summary["truth"] = emulators.calibration().summary()["joints"]
    if args.json:
        print(json.dumps({"path": str(path), **summary}))
    else:
        print(f"wrote {path}")
        for name, j in summary["joints"].items():
            k = j["spring_stiffness"]
            print(f"  {name}: motor_zero {j['motor_zero']:.1f} counts (sign {j['motor_sign']:+d}), "
                  f"pulley_zero {j['pulley_zero']:.1f} counts (sign {j['pulley_sign']:+d}), "
                  f"K_spring {'-' if k is None else f'{k:.3f} N*m/rad'}")  # fmt: skip
    return 0


def _empty_scene():
    from seagrip.drivers.mujoco.scene import SceneSpec

    return SceneSpec(obj=None)


# --- servo bring-up: scan, set-id, set-baud, status, reboot -------------------------------------
SCAN_BUS = {"timeout": 0.02, "retries": 1, "budget": 0.1}  # bench tools: robust, not fast


def _all_bauds() -> list[int]:
    """[baud] every rate a supported servo model can be set to, the factory one first."""
    from .dynamixel.tables import MODELS

    rates = sorted({b for m in MODELS.values() for b in m.baud_rates})
    return sorted(rates, key=lambda b: (b != FACTORY_BAUD, rates.index(b)))


def _baud(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a baud rate or 'auto', got {text!r}") from None
    if value not in _all_bauds():
        raise argparse.ArgumentTypeError(f"{value}: not one of {_all_bauds()}")
    return value


def _servo_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer id, got {text!r}") from None
    if not 0 <= value <= 252:
        raise argparse.ArgumentTypeError(f"{value}: a servo id is 0..252")
    return value


def _bus_args(p: argparse.ArgumentParser, baud_help: str) -> None:
    p.add_argument("--port", required=True, help="servo bus serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=_baud, default=None, metavar="BAUD|auto", help=baud_help)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _scan_parser() -> argparse.ArgumentParser:
    p = _parser(
        "seagrip scan",
        "Find the servos on a bus: at each supported baud rate, ping every id (one broadcast "
        "ping reaches ids 0-252) and list the model, id, firmware and any hardware alert.",
    )
    _bus_args(p, "scan only this baud rate (default: every supported one)")
    p.add_argument(
        "--window",
        type=float,
        default=None,
        metavar="S",
        help="how long to collect answers at each baud [s] (default: enough for id 252)",
    )
    return p


def _servo_parser() -> argparse.ArgumentParser:
    p = _parser("seagrip servo", "Bring-up of one servo on the bus (Protocol 2.0).")
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    baud_help = "the servo's baud rate now, or auto: find it (default: auto)"

    def add(name: str, summary: str, description: str) -> argparse.ArgumentParser:
        q = sub.add_parser(
            name, help=summary, description=description, formatter_class=HelpFormatter
        )
        _bus_args(q, baud_help)
        q.add_argument("--id", type=_servo_id, default=1, help="the servo's id now (factory: 1)")
        return q

    set_id = add(
        "set-id",
        "give a servo another id",
        "Change a servo's id (EEPROM; torque goes off). Refused if the new id is taken. Connect "
        "new servos one at a time: they all ship as id 1 at 57600 baud.",
    )
    set_id.add_argument("--new-id", type=_servo_id, required=True, help="the id to give it")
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


def _emit(args: argparse.Namespace, command: str, human: str, **fields: Any) -> int:
    if args.json:
        print(json.dumps({"ok": True, **fields}, sort_keys=True))
    else:
        print(human)
    return 0


def _fail(args: argparse.Namespace, command: str, code: str, message: str) -> int:
    if getattr(args, "json", False):
        print(json.dumps({"ok": False, "error": {"code": code, "message": message}}))
    else:
        print(f"seagrip {command}: {message}", file=sys.stderr)
    return 1


def _open_bus(port: str, baud: int):
    from .dynamixel.bus import ServoBus

    bus = ServoBus(port, baud, low_latency=True, **SCAN_BUS)
    bus.open()
    return bus


def _model_name(number: int) -> str:
    from .dynamixel.tables import MODELS_BY_NUMBER

    found = MODELS_BY_NUMBER.get(number)
    return found.name if found else f"unknown model {number}"


def scan(args: argparse.Namespace) -> int:
    bauds = [args.baud] if args.baud else _all_bauds()
    servos = []
    bus = _open_bus(args.port, bauds[0])
    try:
        for baud in bauds:
            bus.set_baudrate(baud)
            # every id answers in turn: wire time of 253 status packets + ~3 ms per id
            window = args.window if args.window else 253 * 14 * 10 / baud + 0.8
            for sid, (number, firmware, alert) in sorted(bus.broadcast_ping(window).items()):
                entry = {
                    "id": sid,
                    "baud": baud,
                    "model": _model_name(number),
                    "model_number": number,
                    "firmware": firmware,
                    "alert": alert,
                    "hardware_error": None,
                }
                if alert:
                    entry["hardware_error"] = _hardware_error(bus, sid, number)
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
    return _emit(args, "scan", "\n".join(lines), port=args.port, bauds=bauds, servos=servos)


def _hardware_error(bus, sid: int, number: int) -> str:
    from .dynamixel.tables import MODELS_BY_NUMBER, describe_hardware_error
    from .errors import DriverError

    model = MODELS_BY_NUMBER.get(number)
    if model is None:
        return "unreadable (unknown model)"
    try:
        return describe_hardware_error(bus.read_item(sid, model.table["hardware_error_status"]))
    except DriverError:
        return "unreadable"


def _locate(bus, sid: int, baud: int | None) -> tuple[int, int, int]:
    """(baud, model number, firmware) of servo ``sid``: at ``baud``, or at the first supported
    rate it answers (``baud`` None). Raises DriverTimeout naming what was tried."""
    from .errors import DriverTimeout

    tried = [baud] if baud else _all_bauds()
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
    from .dynamixel.tables import MODELS_BY_NUMBER
    from .errors import DriverConfigError

    model = MODELS_BY_NUMBER.get(number)
    if model is None:
        raise DriverConfigError("--id", f"model number {number} has no control table here")
    return model


def servo(args: argparse.Namespace) -> int:
    from .dynamixel.tables import describe_hardware_error
    from .errors import DriverConfigError, DriverTimeout

    bus = _open_bus(args.port, args.baud or FACTORY_BAUD)
    try:
        baud, number, firmware = _locate(bus, args.id, args.baud)
        model = _model(number)
        t = model.table
        found = {"id": args.id, "baud": baud, "model": model.name, "firmware": firmware}
        if args.action == "set-id":
            if args.new_id == args.id:
                return _emit(args, "servo", f"id {args.id}: unchanged", **found)
            try:  # at any rate: it would collide once both run at the same one
                other, taken, _ = _locate(bus, args.new_id, None)
            except DriverTimeout:
                taken = None
            if taken is not None:
                raise DriverConfigError(
                    "--new-id",
                    f"id {args.new_id} is taken by a {_model_name(taken)} at {other} baud",
                )
            bus.set_baudrate(baud)
            bus.write_item(args.id, t["torque_enable"], 0)
            with contextlib.suppress(DriverTimeout):  # some firmware answers as the new id
                bus.write_item(args.id, t["id"], args.new_id)
            bus.ping(args.new_id)
            text = f"id {args.id} -> {args.new_id} ({model.name} at {baud} baud)"
            return _emit(args, "servo", text, **found, new_id=args.new_id)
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
            return _emit(args, "servo", text, **found, new_baud=args.new_baud)
        if args.action == "reboot":
            bus.reboot(args.id)
            time.sleep(0.1)
            bus.ping(args.id)
            error = bus.read_item(args.id, t["hardware_error_status"])
            text = f"id {args.id}: rebooted; hardware error {describe_hardware_error(error)}"
            return _emit(
                args, "servo", text, **found, hardware_error=describe_hardware_error(error)
            )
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
        return _emit(args, "servo", text, **status)
    finally:
        bus.close()


def main(argv: list[str]) -> int:
    """``argv`` starts with the command word (``emulate``, ``calibrate``, ``scan`` or
    ``servo``); the exit status (2 for a usage or config error, which names the argument)."""
    parsers = {
        "emulate": _emulate_parser,
        "calibrate": _calibrate_parser,
        "scan": _scan_parser,
        "servo": _servo_parser,
    }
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
            return emulate(args)
        except SeagripError as exc:
            print(f"seagrip emulate: error: {exc}", file=sys.stderr)
            return 2
    return calibrate(args)


def _bench(command: str, args: argparse.Namespace) -> int:
    """Run ``scan`` or ``servo``: a bad argument is exit 2 naming it, a bus failure exit 1."""
    from seagrip.controllers.errors import ConfigError

    try:
        return scan(args) if command == "scan" else servo(args)
    except ConfigError as exc:
        if args.json:
            error = {"code": "usage", "message": str(exc)}
            print(json.dumps({"ok": False, "error": error}))
        print(f"seagrip {command}: error: argument {exc.field}: {exc.reason}", file=sys.stderr)
        return 2
    except SeagripError as exc:
        return _fail(args, command, _code(exc), str(exc))


def _code(exc: SeagripError) -> str:
    """``error.code`` of a bus failure."""
    from .errors import BusFault, DeviceNotConnected, DriverTimeout

    for kind, code in (
        (DriverTimeout, "timeout"),
        (DeviceNotConnected, "not_connected"),
        (BusFault, "bus_fault"),
    ):
        if isinstance(exc, kind):
            return code
    return "error"


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
