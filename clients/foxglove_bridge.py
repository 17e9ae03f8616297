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
import sys
import threading
import time

import zenoh

from . import protocol
from .errors import RequestRejected
from .protocol import F
from .record_cli import common_options, open_session, query_info
from .recording import SCHEMAS, epoch_offset, topic

DEFAULT_PORT = 8765


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    args = _parser().parse_args(argv)
    try:
        import foxglove  # noqa: F401
    except ImportError:
        print("seagrip foxglove: needs the Foxglove SDK: pip install 'seagrip[foxglove]'",
              file=sys.stderr)  # fmt: skip
        return 2
    stop = threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    bridge = FoxgloveBridge(args.id, args.state_rate)
    try:
        with open_session(args) as session:
            if query_info(session, args.id, args.timeout) is None:
                print(f"seagrip foxglove: no reply from seagripd {args.id!r} (is it running?)",
                      file=sys.stderr)  # fmt: skip
                return 2
            port = bridge.serve(args.host, args.port)
            bridge.subscribe(session)
            print(f"seagrip foxglove: ws://{args.host}:{port} (gripper {args.id})", flush=True)
            deadline = time.monotonic() + args.seconds if args.seconds > 0 else None
            while not stop.wait(0.2):
                if deadline is not None and time.monotonic() >= deadline:
                    break
    except zenoh.ZError as exc:
        print(f"seagrip foxglove: zenoh: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # the SDK could not bind the port
        print(f"seagrip foxglove: {exc}", file=sys.stderr)
        return 1
    finally:
        bridge.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


__all__ = ["FoxgloveBridge", "main"]
