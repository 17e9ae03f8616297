"""``seagrip record`` and ``seagrip dump``: MCAP recordings of a gripper.

    seagrip record --out F.mcap [--seconds S] [--no-stats]   # live: state, events, stats
    seagrip dump --last S --out F.mcap                       # the daemon's flight recorder

Both take the client options of every command (``--connect EP``, ``--id ID``, ``--user``,
``--password-file``, ``--zenoh-config``, ``--timeout``, ``--json``) and end like every command:
one result line, or one line on stderr naming the endpoint (exit 1). The recording format is
:mod:`seagrip.clients.recording`'s. Imports zenoh, msgpack and mcap only.
"""

from __future__ import annotations

import argparse
import contextlib
import queue
import signal
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from . import protocol
from .cli_run import Output, Parser, check_id, common_options, gripper, result_line, run_main
from .errors import ConfigError, RequestRejected
from .protocol import F


def open_session(args: argparse.Namespace) -> zenoh.Session:
    """A zenoh client session from the client options (:func:`cli_run.common_options`: the
    password comes from ``$SEAGRIP_PASSWORD`` or ``--password-file``, never the command line).
    Raises :class:`NotConnected` naming the endpoint when nothing answers there."""
    return gripper(args).open().session


def _parser() -> Parser:
    common = common_options()
    parser = Parser(prog="seagrip", description="MCAP recordings of a gripper")
    sub = parser.add_subparsers(dest="command", required=True)
    record = sub.add_parser(
        "record",
        parents=[common],
        help="record state, events and stats live to an MCAP file",
        description="Record the daemon's state, events and stats, live, into an MCAP file "
        "(JSON channels with JSON schemas, as Foxglove plots them).",
    )
    record.add_argument("--out", required=True, metavar="F.mcap", help="the recording")
    record.add_argument(
        "--seconds",
        type=float,
        default=0.0,
        metavar="S",
        help="stop after this long [s] (0: at Ctrl-C)",
    )
    record.add_argument("--no-stats", action="store_true", help="leave out the stats channel")
    dump = sub.add_parser(
        "dump",
        parents=[common],
        help="save the daemon's flight recorder as an MCAP file",
        description="Save the daemon's flight recorder (every tick's state and every event of "
        "the last seconds) as an MCAP file.",
    )
    dump.add_argument(
        "--last", type=float, default=None, metavar="S", help="the last S seconds (default: all)"
    )
    dump.add_argument("--out", required=True, metavar="F.mcap", help="the recording")
    return parser


def record(args: argparse.Namespace, out: Output) -> int:
    """Subscribe and write until ``--seconds`` pass (or SIGINT/SIGTERM); print a summary."""
    from .recording import RecordingWriter

    if args.seconds < 0:
        raise ConfigError("--seconds", f"{args.seconds:g} must be >= 0")
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    stop = threading.Event()
    with contextlib.ExitStack() as stack:
        g = stack.enter_context(gripper(args, telemetry=False))  # the raw maps, below
        check_id(args, g)
        info = g.info(timeout=args.timeout)
        session = g.session
        kinds = ["state", "event"] + ([] if args.no_stats else ["stats"])
        for kind in kinds:
            session.declare_subscriber(
                protocol.key(args.id, kind),
                lambda sample, kind=kind: inbox.put((kind, sample.payload.to_bytes())),
            )
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous = signal.signal(sig, lambda *_: stop.set())
                stack.callback(signal.signal, sig, previous)
        metadata = {"driver": str(info.get("driver")), "rate_hz": repr(info.get(F.RATE_HZ.value))}
        writer = RecordingWriter(args.out, args.id, reason="record", metadata=metadata, kinds=kinds)
        started = time.monotonic()
        deadline = started + args.seconds if args.seconds > 0 else None
        seqs = _SeqCounter()
        try:
            while not stop.is_set():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                try:
                    kind, payload = inbox.get(timeout=0.1)
                except queue.Empty:
                    continue
                _write(writer, kind, payload, seqs)
        finally:
            g.close()  # no more samples
            while True:
                try:
                    kind, payload = inbox.get_nowait()
                except queue.Empty:
                    break
                _write(writer, kind, payload, seqs)
            writer.close()
    elapsed = time.monotonic() - started
    counts = writer.counts
    states = counts.get("state", 0)
    rate = states / elapsed if elapsed > 0 else 0.0
    details = (
        f"{states} states ({rate:.0f}/s, {seqs.gaps} ticks missed), {counts.get('event', 0)} "
        f"events, {counts.get('stats', 0)} stats in {elapsed:.1f} s"
    )
    out.ok(
        result_line("record", "written", f"{args.out}: {details}"),
        out=str(args.out),
        counts=counts,
        seconds=elapsed,
        missed_ticks=seqs.gaps,
    )
    return 0


class _SeqCounter:
    def __init__(self) -> None:
        self.last: int | None = None
        self.gaps = 0

    def see(self, seq: Any) -> None:
        if isinstance(seq, int):
            if self.last is not None and seq > self.last + 1:
                self.gaps += seq - self.last - 1
            self.last = seq


def _write(writer, kind: str, payload: bytes, seqs: _SeqCounter) -> None:
    try:
        message = protocol.decode(payload)
    except RequestRejected:
        return
    if kind == "state":
        seqs.see(message.get(F.SEQ.value))
    writer.write(kind, message)


def dump(args: argparse.Namespace, out: Output) -> int:
    """Query ``seagrip/<id>/recorder`` and save the recording."""
    if args.last is not None and not args.last > 0:
        raise ConfigError("--last", f"{args.last:g} must be > 0")
    with gripper(args, telemetry=False) as g:
        check_id(args, g)
        message = g.recorder(args.last, timeout=max(args.timeout, 10.0))
    Path(args.out).write_bytes(message["data"])
    details = (
        f"{args.out}: {message.get('states')} states (seq {message.get('first_seq')}.."
        f"{message.get('last_seq')}), {message.get('events')} events, "
        f"{message.get('seconds', 0.0):.1f} s"
    )
    fields = {k: v for k, v in message.items() if k not in ("data", F.V.value, F.OK.value)}
    out.ok(result_line("dump", "written", details), out=str(args.out), **fields)
    return 0


def main(argv: list[str]) -> int:
    return run_main(_parser(), argv, _record_or_dump)


def _record_or_dump(args: argparse.Namespace, out: Output) -> int:
    return record(args, out) if args.command == "record" else dump(args, out)


__all__ = ["main", "open_session"]
