"""``seagrip foxglove``: a live view of a gripper in Foxglove.

    seagrip foxglove [--host 127.0.0.1] [--port 8765] [--state-rate HZ] [--seconds S]

Subscribes to ``seagrip/<id>/state``, ``event`` and ``stats`` and serves them on a Foxglove
WebSocket server (the Foxglove SDK's, subprotocol ``foxglove.sdk.v1``) as the JSON channels
``/seagrip/<id>/state``, ``/event`` and ``/stats``: the same topics, schemas and messages as a
recording (:mod:`seagrip.clients.recording`), so one Foxglove layout serves both. Open Foxglove,
"Open connection", ``ws://<host>:<port>``. Takes the client options of every command
(``--connect EP --id ID`` ...). Imports zenoh, msgpack and the Foxglove SDK only
(``pip install 'seagrip[foxglove]'``).
"""

from __future__ import annotations

import argparse
import signal
import threading
import time

import zenoh

from . import protocol
from .cli_run import (
    Failure,
    Output,
    Parser,
    check_id,
    common_options,
    gripper,
    parse,
    result_line,
    run,
)
from .errors import RequestRejected
from .protocol import Code, F
from .recording import SCHEMAS, epoch_offset, topic

DEFAULT_PORT = 8765


def _parser() -> Parser:
    parser = Parser(
        prog="seagrip foxglove", parents=[common_options()], description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("command", choices=["foxglove"], help=argparse.SUPPRESS)
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (loopback)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="WebSocket port (8765)")
    parser.add_argument(
        "--state-rate", type=float, default=0.0, metavar="HZ",
        help="forward states at most this often (0: every state)",
    )  # fmt: skip
    parser.add_argument("--seconds", type=float, default=0.0, help="stop after S s (0: Ctrl-C)")
    return parser


class FoxgloveBridge:
    """zenoh -> Foxglove: one channel per kind, messages logged as they arrive."""

    def __init__(self, gripper_id: str, state_rate_hz: float = 0.0):
        import foxglove

        self.gripper_id = gripper_id
        self._foxglove = foxglove
        self._offset = epoch_offset()
        self._min_period = 1.0 / state_rate_hz if state_rate_hz > 0 else 0.0
        self._next_state = 0.0
        self.channels = {
            kind: foxglove.Channel(topic(gripper_id, kind), schema=SCHEMAS[kind])
            for kind in ("state", "event", "stats")
        }
        self.forwarded = dict.fromkeys(self.channels, 0)
        self.server = None

    def serve(self, host: str, port: int) -> int:
        """Start the WebSocket server; the port it listens on."""
        self.server = self._foxglove.start_server(
            name=f"seagrip {self.gripper_id}", host=host, port=port
        )
        return self.server.port

    def subscribe(self, session: zenoh.Session) -> None:
        for kind in self.channels:
            session.declare_subscriber(
                protocol.key(self.gripper_id, kind),
                lambda sample, kind=kind: self.forward(kind, sample.payload.to_bytes()),
            )

    def forward(self, kind: str, payload: bytes) -> None:
        if kind == "state" and self._min_period:
            now = time.monotonic()
            if now < self._next_state:
                return
            self._next_state = now + self._min_period
        try:
            message = protocol.decode(payload)
        except RequestRejected:
            return
        t = message.get(F.T.value)
        log_ns = int(((t if isinstance(t, int | float) else time.monotonic()) + self._offset) * 1e9)
        self.channels[kind].log(message, log_time=log_ns)
        self.forwarded[kind] += 1

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None
        for channel in self.channels.values():
            channel.close()


def main(argv: list[str]) -> int:
    parser = _parser()
    args = parse(parser, argv)
    if isinstance(args, int):
        return args
    return run("foxglove", args, lambda out: serve(args, out), parser)


def serve(args: argparse.Namespace, out: Output) -> int:
    """Serve until ``--seconds`` pass or SIGINT/SIGTERM; the result line at the end."""
    try:
        import foxglove  # noqa: F401
    except ImportError:
        raise Failure(
            Code.ERROR, "needs the Foxglove SDK: pip install 'seagrip[foxglove]'"
        ) from None
    stop = threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    bridge = FoxgloveBridge(args.id, args.state_rate)
    try:
        with gripper(args) as g:
            check_id(args, g)
            g.info(timeout=args.timeout)
            try:
                port = bridge.serve(args.host, args.port)
            except RuntimeError as exc:  # the SDK could not bind the port
                raise Failure(
                    Code.ERROR, f"cannot serve on {args.host}:{args.port}: {exc}"
                ) from None
            bridge.subscribe(g.session)
            url = f"ws://{args.host}:{port}"
            if not out.json:
                print(f"foxglove: serving {url} (gripper {args.id}); Ctrl-C ends", flush=True)
            deadline = time.monotonic() + args.seconds if args.seconds > 0 else None
            while not stop.wait(0.2):
                if deadline is not None and time.monotonic() >= deadline:
                    break
    finally:
        bridge.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    counts = ", ".join(f"{n} {kind}" for kind, n in bridge.forwarded.items())
    out.ok(result_line("foxglove", "stopped", f"{url}: forwarded {counts}"), url=url,
           forwarded=bridge.forwarded)  # fmt: skip
    return 0


__all__ = ["FoxgloveBridge", "main"]
