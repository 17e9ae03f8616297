"""``seagrip foxglove``: a live view of a gripper in Foxglove.

    seagrip foxglove [--host 127.0.0.1] [--port 8765] [--state-rate HZ] [--allow-commands]

Serves the gripper on a Foxglove WebSocket server (the Foxglove SDK's, subprotocol
``foxglove.sdk.v1``). Channels, for gripper id ``<id>``:

* ``/seagrip/<id>/state``, ``/event``, ``/stats``: the wire maps as JSON with JSON schemas that
  name every field (the same topics, schemas and messages as a recording, so one layout serves
  both); the state at most ``--state-rate`` times a second (50 Hz by default);
* ``/seagrip/<id>/scene``: ``foxglove.SceneUpdate`` of the hand drawn from the measured joint
  angles (palm, links, joints, fingertip pads; frame ``palm``), with each forwarded state, and in
  the simulation the object where the simulator has it, marked as ground truth;
* ``/seagrip/<id>/log``: ``foxglove.Log``, one line per event (deg, mm, N*m), for the Log panel.

With ``--allow-commands`` Foxglove's service calls ``/seagrip/<id>/grasp``, ``release``, ``stop``
and ``clear_fault`` (JSON requests) go to the daemon through this bridge's zenoh session: give the
bridge an operator's credentials (``--user``, ``--password-file``) when the daemon has access
control. Anyone who reaches the WebSocket may then command the gripper: keep ``--host`` on
loopback or behind SSH forwarding. ``docs/foxglove-layout.json`` opens a ready view.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from seagrip.controllers.vocabulary import DISTAL_ANGLE, RATIO, TORQUE

from .cli_format import format_event
from .cli_run import (
    Failure,
    Output,
    Parser,
    check_id,
    common_options,
    gripper,
    result_line,
    run_main,
)
from .client import Gripper
from .errors import SeagripError
from .foxglove_scene import (
    HandGeometry,
    SceneObject,
    hand_entity,
    object_entity,
    object_from_scene,
    scene_update,
)
from .messages import Event, State
from .protocol import Code, EventKind
from .recording import SCHEMAS, topic

DEFAULT_PORT = 8765
DEFAULT_STATE_RATE_HZ = 50.0  # what a plot or a 3D view needs; the daemon publishes 500 Hz
SCENE_POLL_S = 0.2  # [s] how often the simulator's object pose is asked for
COMMANDS = ("grasp", "release", "stop", "clear_fault")
_WARNING_KINDS = {
    EventKind.STALLED,
    EventKind.OBJECT_LOST,
    EventKind.LEASE_EXPIRED,
    EventKind.LIMIT,
    EventKind.ESTOP,
    "slow_loop",
}
_GRASP_REQUEST = {
    "title": "seagrip grasp request",
    "type": "object",
    "properties": {
        "type": {"type": "string", "enum": ["fingertip", "envelop"]},
        "controller": {"type": "string", "enum": ["mimo", "torque_ratio"]},
        "ratio": {"type": "number", "description": f"distal/proximal torque, {RATIO.interval}"},
        "torque": {"type": "number", "description": f"grasp torque, {TORQUE.interval}"},
        "distal_angle": {"type": "number", "description": f"at touch, {DISTAL_ANGLE.interval}"},
    },
    "additionalProperties": False,
}
_EMPTY_REQUEST = {"title": "no fields", "type": "object", "additionalProperties": False}
_REPLY = {"title": "seagrip reply", "type": "object", "additionalProperties": True}


def _parser() -> Parser:
    parser = Parser(
        prog="seagrip foxglove",
        parents=[common_options()],
        description="Serve the live gripper to Foxglove over WebSocket: the state, events and "
        "loop stats as JSON, a 3D scene of the hand from the measured joint angles (and the "
        "simulated object, as ground truth), the events as log lines, and with "
        "--allow-commands the services grasp, release, stop and clear_fault. Open Foxglove, "
        "Open connection, ws://HOST:PORT; docs/foxglove-layout.json is a ready layout.",
    )
    parser.add_argument("command", choices=["foxglove"], help=argparse.SUPPRESS)
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (0.0.0.0: every interface)"
    )
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="WebSocket port")
    parser.add_argument(
        "--state-rate", type=float, default=DEFAULT_STATE_RATE_HZ, metavar="HZ",
        help="forward states (and redraw the hand) at most this often; 0: every state",
    )  # fmt: skip
    parser.add_argument(
        "--allow-commands",
        action="store_true",
        help="offer the services grasp, release, stop, clear_fault (with this bridge's zenoh "
        "credentials: give it an operator's)",
    )
    parser.add_argument(
        "--seconds", type=float, default=0.0, metavar="S", help="stop after S s (0: at Ctrl-C)"
    )
    return parser


class FoxgloveBridge:
    """Gripper -> Foxglove: the JSON channels, the scene and the log, messages as they come."""

    def __init__(
        self, gripper_id: str, state_rate_hz: float = DEFAULT_STATE_RATE_HZ, info: Any = None
    ):
        import foxglove
        from foxglove.channels import LogChannel, SceneUpdateChannel

        self.gripper_id = gripper_id
        self._foxglove = foxglove
        self._min_period = 1.0 / state_rate_hz if state_rate_hz > 0 else 0.0
        self._next_state = 0.0
        self._offset: float | None = None  # [s] daemon t -> UNIX time, from the first message
        self.geometry = HandGeometry.from_info(info or {})
        self.object: SceneObject | None = None
        self.channels = {
            kind: foxglove.Channel(topic(gripper_id, kind), schema=SCHEMAS[kind])
            for kind in ("state", "event", "stats")
        }
        self.scene = SceneUpdateChannel(topic(gripper_id, "scene"))
        self.log = LogChannel(topic(gripper_id, "log"))
        self.forwarded = dict.fromkeys((*self.channels, "scene", "log"), 0)
        self.server = None
        self._lock = threading.Lock()

    # --- time ----------------------------------------------------------------------------------
    def _log_ns(self, t: Any) -> int:
        """[ns] UNIX time of daemon time ``t`` [s] (its monotonic clock, which another host
        does not share): mapped by the offset seen at the first message."""
        now = time.time()
        if not isinstance(t, int | float):
            return int(now * 1e9)
        if self._offset is None:
            self._offset = now - t
        return int((t + self._offset) * 1e9)

    # --- forwarding (zenoh threads) -----------------------------------------------------------
    def on_state(self, state: State) -> None:
        if self._min_period:
            now = time.monotonic()
            if now < self._next_state:
                return
            self._next_state = now + self._min_period
        log_ns = self._log_ns(state.t)
        with self._lock:
            self.channels["state"].log(state.raw, log_time=log_ns)
            self.forwarded["state"] += 1
            self._draw(state, log_ns)

    def _draw(self, state: State, log_ns: int) -> None:
        if self.geometry is None or len(state.q) != 4:
            return
        from foxglove.messages import Timestamp

        stamp = Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000)
        label = f"{state.phase}"
        if state.aperture is not None:
            label += f"  aperture {state.aperture * 1e3:.1f} mm"
        if state.grip_force is not None and state.grasped:
            label += f"  grip {state.grip_force:.2f} N"
        entities = [hand_entity(self.geometry, state.q, stamp, label)]
        obj = self.object
        if obj is not None:
            entities.append(object_entity(obj, stamp))
        self.scene.log(scene_update(entities), log_time=log_ns)
        self.forwarded["scene"] += 1

    def on_event(self, event: Event) -> None:
        from foxglove.messages import Log, LogLevel, Timestamp

        log_ns = self._log_ns(event.t)
        if event.kind == EventKind.FAULT:
            level = LogLevel.Error
        elif event.kind in _WARNING_KINDS or event.get("outcome") not in (None, "holding"):
            level = LogLevel.Warning
        else:
            level = LogLevel.Info
        line = Log(
            timestamp=Timestamp(log_ns // 1_000_000_000, log_ns % 1_000_000_000),
            level=level,
            message=format_event(event).removeprefix("event ").strip(),
            name=f"seagrip/{self.gripper_id}",
        )
        with self._lock:
            self.channels["event"].log(event.raw, log_time=log_ns)
            self.log.log(line, log_time=log_ns)
            self.forwarded["event"] += 1
            self.forwarded["log"] += 1

    def on_stats(self, stats: dict[str, Any]) -> None:
        with self._lock:
            self.channels["stats"].log(stats, log_time=self._log_ns(stats.get("t")))
            self.forwarded["stats"] += 1

    # --- serving -------------------------------------------------------------------------------
    def serve(self, host: str, port: int, services: list | None = None) -> int:
        """Start the WebSocket server (with ``services``, if any); the port it listens on."""
        capabilities = [self._foxglove.Capability.Services] if services else None
        self.server = self._foxglove.start_server(
            name=f"seagrip {self.gripper_id}", host=host, port=port,
            capabilities=capabilities, services=services or None,
        )  # fmt: skip
        return self.server.port

    def attach(self, g: Gripper) -> None:
        """Forward everything ``g`` receives."""
        g.on_state(self.on_state)
        g.on_event(self.on_event)
        g.on_stats(self.on_stats)

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None
        for channel in (*self.channels.values(), self.scene, self.log):
            channel.close()


def services(g: Gripper, gripper_id: str) -> list:
    """The Foxglove services ``/seagrip/<id>/<verb>`` of :data:`COMMANDS`: a JSON request in,
    the daemon's reply as JSON out; a refusal is the service call's error (its message)."""
    import foxglove

    calls: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
        "grasp": lambda fields: g.grasp(**fields).reply,
        "release": lambda fields: g.release().reply,
        "stop": lambda fields: g.stop(),
        "clear_fault": lambda fields: g.clear_fault(),
    }

    def schema(name: str, body: dict[str, Any]) -> Any:
        data = json.dumps(body).encode()
        return foxglove.MessageSchema(
            encoding="json", schema=foxglove.Schema(name=name, encoding="jsonschema", data=data)
        )

    out = []
    for verb in COMMANDS:
        request = _GRASP_REQUEST if verb == "grasp" else _EMPTY_REQUEST

        def handler(call: Any, verb: str = verb) -> bytes:
            fields = json.loads(bytes(call.payload) or b"{}")
            if not isinstance(fields, dict):
                raise ValueError(f"{verb}: the request must be a JSON object")
            try:
                reply = calls[verb](fields)
            except TypeError as exc:  # an unknown field
                raise ValueError(f"{verb}: {exc}") from None
            except SeagripError as exc:
                raise ValueError(f"{verb}: {exc}") from None
            return json.dumps({k: v for k, v in reply.items() if k != "v"}).encode()

        out.append(
            foxglove.Service(
                f"/seagrip/{gripper_id}/{verb}",
                schema=foxglove.ServiceSchema(
                    name=f"seagrip.{verb}",
                    request=schema(f"seagrip.{verb}.Request", request),
                    response=schema("seagrip.Reply", _REPLY),
                ),
                handler=handler,
            )
        )
    return out


def _poll_scene(g: Gripper, bridge: FoxgloveBridge, stop: threading.Event) -> None:
    """Keep ``bridge.object`` where the simulator has the object (until ``stop``; at once when
    the driver has no scene)."""
    while not stop.is_set():
        try:
            scene = g.scene(timeout=2.0)
        except SeagripError:
            scene = {}  # busy or slow: try again
        if scene is None:
            return  # not the sim driver: there is no ground truth to show
        if scene:
            bridge.object = object_from_scene(scene)
        stop.wait(SCENE_POLL_S)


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
    bridge = None
    try:
        with gripper(args) as g:
            check_id(args, g)
            bridge = FoxgloveBridge(args.id, args.state_rate, g.info(timeout=args.timeout))
            offered = services(g, args.id) if args.allow_commands else None
            try:
                port = bridge.serve(args.host, args.port, offered)
            except RuntimeError as exc:  # the SDK could not bind the port
                raise Failure(
                    Code.ERROR, f"cannot serve on {args.host}:{args.port}: {exc}"
                ) from None
            bridge.attach(g)
            threading.Thread(target=_poll_scene, args=(g, bridge, stop), daemon=True).start()
            url = f"ws://{args.host}:{port}"
            if not out.json:
                commands = ", commands allowed" if args.allow_commands else ""
                print(f"foxglove: serving {url} (gripper {args.id}{commands}); Ctrl-C ends",
                      flush=True)  # fmt: skip
            deadline = time.monotonic() + args.seconds if args.seconds > 0 else None
            while not stop.wait(0.2):
                if deadline is not None and time.monotonic() >= deadline:
                    break
            stop.set()
    finally:
        stop.set()
        if bridge is not None:
            bridge.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    counts = ", ".join(f"{n} {kind}" for kind, n in bridge.forwarded.items())
    out.ok(result_line("foxglove", "stopped", f"{url}: forwarded {counts}"), url=url,
           forwarded=bridge.forwarded)  # fmt: skip
    return 0


def main(argv: list[str]) -> int:
    return run_main(_parser(), argv, serve)


__all__ = ["COMMANDS", "DEFAULT_STATE_RATE_HZ", "FoxgloveBridge", "main", "services"]
