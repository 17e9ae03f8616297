"""The zenoh side of seagripd, kept off the control path.

* Queries arrive on zenoh's own threads. They are decoded and validated there; a bad request is
  answered at once and never reaches the loop. A valid one is queued as :class:`PendingRequest`.
* The loop drains the queue at a tick boundary, applies each request, and hands the reply back.
* Two threads send what the loop produces, so msgpack encoding and zenoh I/O never run inside a
  tick: the publisher thread sends telemetry (state, events, stats), the reply thread sends
  replies, so a reply never waits behind telemetry.
* Nothing the loop hands over ever blocks it, and no peer can stall the others: the outboxes are
  bounded (a full telemetry outbox drops its oldest entry; the newest state replaces the unsent
  one), and every put and reply uses congestion control *drop*: zenoh queues per peer, so a
  peer that does not read loses its own samples once its queue is full and nobody waits for it.
* State and stats have a zenoh priority of their own (:data:`TELEMETRY`, below the queries'
  default; events are above both), so the publisher thread never puts into a peer's queue that
  carries that peer's query traffic: zenoh's messages that may not be dropped wait for room in
  a full queue up to 5 s, holding it, and a drop put into the same queue waits behind them
  (measured with state at the default priority: a slow client's replies filling its link
  stopped the state of every client for 5.0 s).
* The end of a reply (zenoh's final message of a query) cannot be dropped: it waits for room in
  its peer's full queue on the reply thread, which serves every client in turn. The daemon's
  session lets it wait :data:`CLOSE_UNREAD_MS` (zenoh's default, 5 s, stalled every other
  client's replies that long for each reply to a client that stopped reading), then zenoh
  closes that peer's link; it reconnects by itself once it reads again. A queue is full only
  after the kernel's send buffer to that peer filled: a peer that has not read for seconds.
* A request payload over :data:`MAX_REQUEST_BYTES` is refused (``too_large``) on the zenoh
  thread before it is copied or decoded; decoding runs with msgpack's size limits.
* zenoh's receive runtime gets :data:`~seagrip.clients.transport.RECEIVE_WORKERS` threads, so
  that links to peers that became unreachable together, which block a thread each while they
  close, do not hold up the commands of the others.
"""

from __future__ import annotations

import json
import logging
import queue
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from seagrip.clients import protocol
from seagrip.clients.protocol import MAX_REQUEST_BYTES, Code, Key
from seagrip.clients.transport import LINK_SETTINGS, first_line, use_receive_workers, zenoh_config
from seagrip.controllers.errors import ConfigError, RequestRejected, SeagripError
from seagrip.controllers.vocabulary import Request, Verb

from . import journal
from .config import ZenohConfig

log = logging.getLogger("seagripd.service")

_PUB_TIME = struct.Struct("<d")
SCENE = "scene"  # seagrip/<id>/scene: the simulated scene, for pictures
SCENE_WAIT_S = 2.0  # [s] a scene query waits this long for the loop
MAX_PENDING = 64  # queued requests beyond this are refused with `busy`
MAX_TELEMETRY = 256  # events and stats waiting for the publisher thread; beyond: oldest dropped
MAX_REPLIES = 4 * MAX_PENDING  # replies waiting for the reply thread; beyond: oldest dropped
DROP = zenoh.CongestionControl.DROP
TELEMETRY = zenoh.Priority.DATA_LOW  # state and stats; below queries' default (DATA)
# a non-droppable message (the end of a reply) that finds a peer's queue full waits this long,
# holding the sending thread, then zenoh closes that peer's link (zenoh's default: 5 s)
CLOSE_UNREAD_MS = 20  # [ms]
DAEMON_LINK_SETTINGS = (
    *LINK_SETTINGS,
    (
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        json.dumps(CLOSE_UNREAD_MS * 1000),  # [us]
    ),
)
"""The daemon's :data:`~seagrip.clients.transport.LINK_SETTINGS`, and a peer whose link stays
full is closed after :data:`CLOSE_UNREAD_MS`."""
__all__ = [
    "MAX_PENDING",
    "MAX_REQUEST_BYTES",
    "EndpointBusy",
    "PendingRequest",
    "ZenohService",
    "session_config",
]


class Outbox:
    """A bounded FIFO between the loop and one sender thread: :meth:`put` never blocks; when
    full it drops the oldest item (returns False). :meth:`get` blocks; ``None`` once closed."""

    def __init__(self, maxlen: int):
        self._items: deque = deque()
        self._maxlen = maxlen
        self._cond = threading.Condition(threading.Lock())
        self._closed = False
        self._signalled = False  # the newest state waits (never dropped, never queued twice)
        self.dropped = 0

    def __len__(self) -> int:
        return len(self._items)

    def put(self, item: Any) -> bool:
        with self._cond:
            kept = len(self._items) < self._maxlen
            if not kept:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._cond.notify()
        return kept

    def signal(self) -> None:
        """Ask for ``("state",)`` from :meth:`get`: once, however often it is signalled."""
        with self._cond:
            self._signalled = True
            self._cond.notify()

    def get(self) -> Any:
        with self._cond:
            while not self._items and not self._signalled and not self._closed:
                self._cond.wait()
            if self._signalled:
                self._signalled = False
                return ("state",)
            return self._items.popleft() if self._items else None

    def close(self) -> None:
        """Wake the sender: it sends what is queued, then gets ``None``."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class EndpointBusy(SeagripError):
    """A listen endpoint of the daemon is in use (another seagripd?)."""


def bind_error(cfg: ZenohConfig, exc: zenoh.ZError) -> SeagripError:
    """What a failed ``zenoh.open`` of the daemon means, in one line without zenoh's source
    paths: a busy endpoint, or the ``zenoh`` setting it could not use."""
    why = first_line(exc)
    endpoints = ", ".join(cfg.listen) or "(the config file's)"
    if "in use" in why.lower():
        cause = "address already in use" if "already in use" in why.lower() else why
        return EndpointBusy(
            f"zenoh endpoint {endpoints} is busy ({cause}): another seagripd listens there? "
            "Nothing was opened; pass --listen with a free endpoint"
        )
    field = "zenoh.config_file" if cfg.config_file and not cfg.listen else "zenoh.listen"
    return ConfigError(field, f"zenoh cannot open a session on {endpoints}: {why}")


def session_config(cfg: ZenohConfig, *, mode: str = "peer") -> zenoh.Config:
    """The daemon's zenoh config (:func:`seagrip.clients.transport.zenoh_config`): the
    ``[zenoh]`` section's endpoints, config file and shared memory flag; errors name the
    ``zenoh.*`` field."""
    try:
        return zenoh_config(
            mode=mode,
            listen=cfg.listen,
            connect=cfg.connect,
            config_file=cfg.config_file or None,
            shared_memory=cfg.shared_memory,
            link_settings=DAEMON_LINK_SETTINGS,
        )
    except ConfigError as exc:
        raise exc.renamed(f"zenoh.{exc.field}") from None


@dataclass
class PendingRequest:
    request: Request
    query: Any  # zenoh.Query, replied to by the publisher thread (None: an internal request)
    reply_key: str
    received: float  # [s] monotonic
    on_reply: Callable[[dict[str, Any]], None] | None = None  # internal: gets the reply map
    expires: float | None = None  # [s] UNIX time: not to be applied after this (+ clock skew)


def expiry_refusal(
    pending: PendingRequest, clock_skew_s: float, wall_now: float, monotonic_now: float
) -> RequestRejected | None:
    """The ``expired`` refusal of a request applied at ``wall_now`` [s, UNIX time], or None if
    it may be applied: it has no ``expires``, it is a ``stop`` (always applied), or
    ``wall_now <= expires + clock_skew_s``. The message says how late it is, and whether it was
    late already when it arrived (the sender's clock is behind this host's by about that much,
    or the network held it up) or became late waiting for the loop (this host stalled)."""
    if pending.expires is None or pending.request.verb is Verb.STOP:
        return None
    late = wall_now - (pending.expires + clock_skew_s)
    if late <= 0.0:
        return None
    waited = monotonic_now - pending.received
    on_arrival = late - waited
    if on_arrival > 0.0:
        why = (
            f"it had expired {on_arrival:.3f} s before seagripd received it: the sender's clock is "
            f"at least {on_arrival + clock_skew_s:.3f} s behind this host's (at most "
            f"{clock_skew_s:g} s allowed), or the network or this host held it up that long"
        )
    else:
        why = f"seagripd was held up {waited:.3f} s before it could apply it"
    return RequestRejected(
        Code.EXPIRED,
        f"expires: {pending.request.verb} not applied, {late:.3f} s past its expires "
        f"(+ {clock_skew_s:g} s clock skew allowed): {why}; nothing changed",
    )


class ZenohService:
    """Declares the v1 keys of one gripper and moves data between zenoh and the loop."""

    def __init__(self, gripper_id: str, cfg: ZenohConfig, clock_skew_s: float = 0.25):
        """clock_skew_s: how far past its ``expires`` a request is still applied [s]."""
        self._complete_state: Callable[[dict[str, Any]], None] | None = None
        self.clock_skew_s = clock_skew_s
        self.gripper_id = gripper_id
        self.cfg = cfg
        self._info_payload = b""
        self.requests: queue.SimpleQueue[PendingRequest] = queue.SimpleQueue()
        self.scene_requests: queue.SimpleQueue[queue.SimpleQueue] = queue.SimpleQueue()
        self._outbox = Outbox(MAX_TELEMETRY)  # telemetry: ("state",) ("event", m) ("stats", m)
        self._replies = Outbox(MAX_REPLIES)  # ("reply", query, key, m) ("callback", fn, m)
        # only the newest state is worth sending: a slow publisher never builds a state backlog
        self._latest_state: dict[str, Any] | None = None
        self._state_lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self._thread: threading.Thread | None = None
        self._reply_thread: threading.Thread | None = None
        self._closing = False
        self.rejected = 0  # requests refused before reaching the loop
        self.received = 0
        self._lock = threading.Lock()

    # --- lifecycle ----------------------------------------------------------------------------
    def bind(self) -> None:
        """Open the zenoh session: its listen endpoints are bound, nothing is declared yet.
        Raises :class:`EndpointBusy` (a listen endpoint is in use) or :class:`ConfigError`
        (``zenoh.*``: an endpoint that cannot be resolved or bound, a file the zenoh config
        names), before any device is opened."""
        # peers that go unreachable together must not stall the others' commands (transport.py)
        use_receive_workers()
        conf = session_config(self.cfg)
        try:
            self._session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise bind_error(self.cfg, exc) from None

    def serve(
        self,
        info: dict[str, Any],
        complete_state: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        """Declare the keys (``info`` is what ``seagrip/<id>/info`` answers) and start the
        sender threads. complete_state: adds derived fields to each state map on the
        publisher thread."""
        gid = self.gripper_id
        self._info_payload = protocol.encode(info)
        self._complete_state = complete_state
        s = self.session
        # every publication uses congestion control drop: a peer whose queue is full loses
        # samples, nobody waits for it (docs/protocol.md, "Delivery")
        self._pub_state = s.declare_publisher(
            protocol.key(gid, Key.STATE),
            congestion_control=DROP,
            priority=TELEMETRY,
            express=True,
        )
        self._pub_event = s.declare_publisher(
            protocol.key(gid, Key.EVENT),
            congestion_control=DROP,
            reliability=zenoh.Reliability.RELIABLE,
            priority=zenoh.Priority.INTERACTIVE_HIGH,  # ahead of state in each peer's queue
        )
        self._pub_stats = s.declare_publisher(
            protocol.key(gid, Key.STATS), congestion_control=DROP, priority=TELEMETRY
        )
        self._cmd_prefix = protocol.key(gid, Key.CMD) + "/"
        self._q_cmd = s.declare_queryable(self._cmd_prefix + "**", self._on_command)
        self._q_info = s.declare_queryable(protocol.key(gid, Key.INFO), self._on_info)
        self._q_scene = s.declare_queryable(protocol.key(gid, SCENE), self._on_scene)
        self._thread = threading.Thread(
            target=self._publisher_loop, name="seagripd-pub", daemon=True
        )
        self._thread.start()
        self._reply_thread = threading.Thread(
            target=self._reply_loop, name="seagripd-reply", daemon=True
        )
        self._reply_thread.start()

    def announce(self) -> None:
        """Declare the liveliness token (once the loop runs)."""
        self._token = self._session.liveliness().declare_token(
            protocol.key(self.gripper_id, Key.ALIVE)
        )

    def close(self) -> None:
        """Refuse what is still queued, stop the publisher thread, close the session."""
        self._closing = True
        while True:
            try:
                pending = self.requests.get_nowait()
            except queue.Empty:
                break
            self.reply(pending, protocol.error_reply(Code.SHUTTING_DOWN, "seagripd is stopping"))
        self._outbox.close()
        self._replies.close()
        for thread in (self._thread, self._reply_thread):
            if thread is not None:
                thread.join(timeout=2.0)
        if self._session is not None:
            self._session.close()
            self._session = None

    # --- from the loop ------------------------------------------------------------------------
    def publish_state(self, snapshot: dict[str, Any]) -> None:
        with self._state_lock:
            self._latest_state = snapshot  # replaces an unsent one
        self._outbox.signal()

    def publish_event(self, event: dict[str, Any]) -> None:
        self._outbox.put(("event", event))

    def publish_stats(self, stats: dict[str, Any]) -> None:
        self._outbox.put(("stats", stats))

    def reply(self, pending: PendingRequest, reply: dict[str, Any]) -> None:
        if pending.on_reply is not None:
            kept = self._replies.put(("callback", pending.on_reply, reply))
        else:
            kept = self._replies.put(("reply", pending.query, pending.reply_key, reply))
        if not kept:  # the reply thread is stuck: the oldest query ends without its reply
            log.warning("reply outbox full: dropped the oldest reply")

    @property
    def dropped(self) -> int:
        """Telemetry entries (events, stats) dropped because the publisher thread fell behind."""
        return self._outbox.dropped

    def _backlog(self) -> str | None:
        """Why a new request is refused with ``busy`` now (None: it is not)."""
        if self.requests.qsize() >= MAX_PENDING:
            return f"more than {MAX_PENDING} requests queued"
        if len(self._replies) >= MAX_PENDING:
            return f"more than {MAX_PENDING} replies waiting to be sent"
        return None

    # --- from inside the daemon (the ROS 2 action server) -------------------------------------
    @property
    def session(self) -> zenoh.Session:
        """The daemon's zenoh session (open)."""
        if self._session is None:
            raise RuntimeError("the zenoh service is not open")
        return self._session

    def submit(self, request: Request, on_reply: Callable[[dict[str, Any]], None]) -> None:
        """Queue a typed request as a wire request is queued; ``on_reply(reply map)`` runs on the
        publisher thread once the loop applied it (or refused it: ``busy``, ``shutting_down``)."""
        if self._closing:
            on_reply(protocol.error_reply(Code.SHUTTING_DOWN, "seagripd is stopping"))
        elif (busy := self._backlog()) is not None:
            on_reply(protocol.error_reply(Code.BUSY, busy))
        else:
            self.requests.put(PendingRequest(request, None, "", time.monotonic(), on_reply))

    # --- zenoh threads ------------------------------------------------------------------------
    def _on_scene(self, query: zenoh.Query) -> None:
        """``seagrip/<id>/scene``: the loop copies the driver's scene at a tick boundary (its
        physics is not to be read from another thread); this thread waits for the copy."""
        wanted: queue.SimpleQueue = queue.SimpleQueue()
        self.scene_requests.put(wanted)
        try:
            scene = wanted.get(timeout=SCENE_WAIT_S)
        except queue.Empty:
            scene = protocol.error_reply(Code.BUSY, "scene: the loop did not answer")
        query.reply(
            protocol.key(self.gripper_id, SCENE), protocol.encode(scene), congestion_control=DROP
        )

    def serve_scene(self, description: dict[str, Any] | None) -> None:
        """From the loop: answer the waiting scene queries with ``description`` (``None``: the
        driver has no scene)."""
        if description is None:
            reply = protocol.error_reply(Code.UNSUPPORTED, "scene: the driver has no scene")
        else:
            reply = protocol.ok_reply(scene=description)
        while not self.scene_requests.empty():
            self.scene_requests.get_nowait().put(reply)

    def _on_info(self, query: zenoh.Query) -> None:
        query.reply(
            protocol.key(self.gripper_id, Key.INFO), self._info_payload, congestion_control=DROP
        )

    def _on_command(self, query: zenoh.Query) -> None:
        with self._lock:
            self.received += 1
        ke = str(query.key_expr)
        verb = ke[len(self._cmd_prefix) :] if ke.startswith(self._cmd_prefix) else ""
        if not verb or any(c in verb for c in "*$/?#"):
            # a glob query gets its answer on a key inside the glob; a concrete one on its own key
            wild = "*" in ke or "$" in ke
            self._refuse(
                query,
                self._cmd_prefix + "invalid" if wild else ke,
                RequestRejected(Code.BAD_KEY, f"key: {ke!r} must name one verb"),
            )
            return
        reply_key = ke
        try:
            if self._closing:
                raise RequestRejected(Code.SHUTTING_DOWN, "seagripd is stopping")
            payload = query.payload
            if payload is not None and len(payload) > MAX_REQUEST_BYTES:  # before copying it
                raise RequestRejected(
                    Code.TOO_LARGE, f"payload: {len(payload)} bytes, more than {MAX_REQUEST_BYTES}"
                )
            request, expires = protocol.parse_command(
                verb, None if payload is None else payload.to_bytes()
            )
            if (busy := self._backlog()) is not None:
                raise RequestRejected(Code.BUSY, busy)
        except RequestRejected as exc:
            self._refuse(query, reply_key, exc)
            return
        pending = PendingRequest(request, query, reply_key, time.monotonic(), expires=expires)
        # not raised: a traceback held in a local would keep the query alive until the cyclic
        # collector runs, and zenoh ends a query (its final reply) only when it is dropped
        late = expiry_refusal(pending, self.clock_skew_s, time.time(), pending.received)
        if late is not None:
            self._refuse(query, reply_key, late)
            return
        self.requests.put(pending)

    def _refuse(self, query: zenoh.Query, reply_key: str, exc: RequestRejected) -> None:
        with self._lock:
            self.rejected += 1
        journal.refused(reply_key.rsplit("/", 1)[-1], exc.code, exc.message)
        query.reply(
            reply_key,
            protocol.encode(protocol.error_reply(exc.code, exc.message)),
            congestion_control=DROP,
        )

    def _publisher_loop(self) -> None:
        """Telemetry: state (the newest only), events, stats."""
        while (item := self._outbox.get()) is not None:
            kind = item[0]
            try:
                if kind == "state":
                    with self._state_lock:
                        snapshot, self._latest_state = self._latest_state, None
                    if snapshot is None:
                        continue
                    if self._complete_state is not None:
                        self._complete_state(snapshot)
                    payload = protocol.encode(snapshot)
                    # attachment: publish time, float64 little-endian monotonic [s]
                    self._pub_state.put(payload, attachment=_PUB_TIME.pack(time.monotonic()))
                elif kind == "event":
                    self._pub_event.put(protocol.encode(item[1]))
                elif kind == "stats":
                    self._pub_stats.put(protocol.encode(item[1]))
            except Exception:  # a failed put must not kill the publisher thread
                log.exception("publishing %s failed", kind)

    def _reply_loop(self) -> None:
        """Replies to the loop's requests (wire queries and internal callbacks)."""
        while (item := self._replies.get()) is not None:
            kind = item[0]
            try:
                if kind == "reply":
                    _, query, reply_key, reply = item
                    query.reply(reply_key, protocol.encode(reply), congestion_control=DROP)
                    query.drop()
                elif kind == "callback":
                    item[1](item[2])
            except Exception:  # a failed reply must not kill the reply thread
                log.exception("sending a %s failed", kind)
