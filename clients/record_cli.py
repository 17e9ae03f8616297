"""``seagrip record`` and ``seagrip dump``: MCAP recordings of a gripper.

    seagrip record --out F.mcap [--seconds S] [--no-stats]   # live: state, events, stats
    seagrip dump --last S --out F.mcap                       # the daemon's flight recorder

Both take the client options of every command (``--connect EP``, ``--id ID``, ``--user``,
``--password``, ``--zenoh-config``, ``--timeout``). The recording format is
:mod:`seagrip.clients.recording`'s. Imports zenoh, msgpack and mcap only.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from . import protocol
from .client import client_config
from .client_cli import USER_ENV, common_options, password
from .errors import ConfigError, RequestRejected
from .protocol import F, Key

RECORDER = "recorder"  # seagrip/<id>/recorder


def open_session(args: argparse.Namespace) -> zenoh.Session:
    """A zenoh client session from the client options (:func:`client_cli.common_options`:
    the password comes from ``$SEAGRIP_PASSWORD`` or ``--password-file``, never the command
    line)."""
    return zenoh.open(
        client_config(
            args.connect or [protocol.DEFAULT_ENDPOINT],
            config_file=args.zenoh_config,
            user=args.user or os.environ.get(USER_ENV),
            password=password(args),
        )
    )


def query_info(session: zenoh.Session, gripper_id: str, timeout: float) -> dict[str, Any] | None:
    """The daemon's info map, or None when no daemon answers within ``timeout`` [s]."""
    for reply in session.get(protocol.key(gripper_id, Key.INFO), timeout=timeout):
        if reply.ok is not None:
            return protocol.decode(reply.ok.payload.to_bytes())
    return None


def _parser() -> argparse.ArgumentParser:
    common = common_options()
    parser = argparse.ArgumentParser(prog="seagrip", description="MCAP recordings of a gripper")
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
        "--seconds", type=float, default=0.0, help="stop after this long [s] (0: at Ctrl-C)"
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


def record(args: argparse.Namespace) -> int:
    """Subscribe and write until ``--seconds`` pass (or SIGINT/SIGTERM); print a summary."""
    from .recording import RecordingWriter

    if args.seconds < 0:
        raise ConfigError("seconds", f"{args.seconds} must be >= 0")
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    stop = threading.Event()
    with contextlib.ExitStack() as stack:
        session = stack.enter_context(open_session(args))
        info = query_info(session, args.id, args.timeout)
        if info is None:
            print(f"seagrip record: no reply from seagripd {args.id!r} (is it running?)",
                  file=sys.stderr)  # fmt: skip
            return 2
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
        writer = RecordingWriter(args.out, args.id, reason="record", metadata=metadata)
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
            session.close()  # no more samples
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
    print(
        f"{args.out}: {states} states ({states / elapsed if elapsed > 0 else 0:.0f}/s, "
        f"{seqs.gaps} ticks missed), {counts.get('event', 0)} events, "
        f"{counts.get('stats', 0)} stats in {elapsed:.1f} s"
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


def dump(args: argparse.Namespace) -> int:
    """Query ``seagrip/<id>/recorder`` and save the recording."""
    request: dict[str, Any] = {}
    if args.last is not None:
        if args.last <= 0:
            raise ConfigError("last", f"{args.last} must be > 0")
        request["last_s"] = args.last
    with open_session(args) as session:
        replies = session.get(
            protocol.key(args.id, RECORDER),
            payload=protocol.encode(request),
            timeout=max(args.timeout, 10.0),
        )
        reply = next((r for r in replies if r.ok is not None), None)
    if reply is None:
        print(f"seagrip dump: no reply from seagripd {args.id!r} (is it running, with its "
              "flight recorder on?)", file=sys.stderr)  # fmt: skip
        return 2
    message = protocol.decode(reply.ok.payload.to_bytes())
    if not message.get(F.OK.value):
        error = message.get(F.ERROR.value) or {}
        print(f"seagrip dump: rejected: {error.get(F.MESSAGE.value)}", file=sys.stderr)
        return 1
    Path(args.out).write_bytes(message["data"])
    print(
        f"{args.out}: {message.get('states')} states (seq {message.get('first_seq')}.."
        f"{message.get('last_seq')}), {message.get('events')} events, "
        f"{message.get('seconds', 0.0):.1f} s"
    )
    return 0


_FLAGS = {"seconds": "--seconds", "last": "--last", "connect": "--connect"}


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    try:
        return record(args) if args.command == "record" else dump(args)
    except ConfigError as exc:
        flag = _FLAGS.get(exc.field, f"--{exc.field.replace('_', '-')}")
        print(f"seagrip {args.command}: error: argument {flag}: {exc.reason}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"seagrip {args.command}: {exc}", file=sys.stderr)
        return 1
    except zenoh.ZError as exc:
        print(f"seagrip {args.command}: zenoh: {exc}", file=sys.stderr)
        return 2


__all__ = ["common_options", "main", "open_session", "query_info"]
