"""The Python client of seagripd.

    from seagrip.clients import Gripper

    with Gripper("gripper", connect="tcp/127.0.0.1:7447") as g:
        g.on_event(lambda e: print(e.kind, e.details))
        g.move(aperture=0.08).wait(timeout=5.0)        # pre-shape: 80 mm between the pads
        handle = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0)
        print(handle.wait(timeout=10.0))              # "holding", "failed", "timeout", "aborted"
        print(g.state().grip_force, g.state().grasped)
        g.transition(ratio=0.5).wait(timeout=10.0)
        g.release().wait(timeout=10.0)                # returns once the hand is open

Imports only zenoh, msgpack and the domain's stdlib vocabulary. Requests are checked here by the
vocabulary's typed requests (the daemon's own validators); an ``ok: false`` reply raises
:class:`RequestRejected` with its code; no reply in time raises :class:`RequestTimeout`; no daemon
(or no gripper of that id) raises :class:`NotConnected`, naming the endpoint and the ids found.

The client watches the daemon's liveliness token (``seagrip/<id>/alive``). Every :class:`State`
knows when it arrived (``received_at``, ``age_s``); :meth:`Gripper.state` raises
:class:`NotConnected` once the token has gone (the daemon stopped, or the network to it is down
for longer than the zenoh lease), and ``state(max_age=...)`` refuses a state older than that.
Waiting handles end with :class:`NotConnected` when the token goes. Messages say what happened:
a query that ended at once without a reply, one that timed out, one that zenoh refused.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from seagrip.controllers.vocabulary import (
    SPEED,
    GraspRequest,
    MoveRequest,
    Phase,
    ResetRequest,
    SeaRequest,
    TransitionRequest,
)

from . import protocol
from .errors import ConfigError, NotConnected, RequestRejected, RequestTimeout, SeagripError
from .protocol import Code, EventKind, F, Key, Verb
from .transport import reachability, zenoh_config

__all__ = [
    "Event",
    "GraspHandle",
    "Gripper",
    "RequestHandle",
    "State",
    "client_config",
    "find_grippers",
    "wait_for_daemon",
]


def client_config(
    connect: str | Sequence[str] = protocol.DEFAULT_ENDPOINT,
    *,
    config_file: str | None = None,
    user: str | None = None,
    password: str | None = None,
    shared_memory: bool = False,
    open_timeout: float | None = None,
) -> zenoh.Config:
    """zenoh client config: explicit endpoints, no multicast scouting, optional credentials,
    opening gives up after ``open_timeout`` [s] (:func:`seagrip.clients.transport.zenoh_config`
    in client mode)."""
    return zenoh_config(
        mode="client",
        connect=connect,
        config_file=config_file,
        shared_memory=shared_memory,
        user=user,
        password=password,
        open_timeout=open_timeout,
    )


# --- typed wire maps ----------------------------------------------------------------------------
class _WireMap(Mapping[str, Any]):
    """Read access by wire key (``state["q"]``) on top of the typed attributes: ``raw`` is the
    map as it came off the wire (``v`` included)."""

    raw: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self.raw[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.raw)

    def __len__(self) -> int:
        return len(self.raw)

    def to_dict(self) -> dict[str, Any]:
        """The wire map without ``v`` (what ``--json`` prints)."""
        return {k: v for k, v in self.raw.items() if k != F.V}


def _vector(value: Any) -> tuple[float, ...]:
    return tuple(value) if isinstance(value, list | tuple) else ()


@dataclass(frozen=True, eq=False)
class State(_WireMap):
    """One state sample of ``seagrip/<id>/state`` (one control tick).

    Vectors are ``[p1, d1, p2, d2]``. seq: tick counter; t [s]: daemon monotonic time of the
    tick; phase, controller: see :class:`~seagrip.controllers.vocabulary.Phase` and
    ``Controller``; sea_modes: what drives each actuator; q [rad]: joint angles; qd [rad/s]:
    joint velocities; tau [N*m]: joint torques; motor, pulley [rad]: measured motor and pulley
    angles; cmd [rad]: motor commands of the tick; limited: a safety limit changed that command;
    lease [s]: time left on streamed SEA setpoints (None: none); request: the grasp in progress;
    fault: ``{"code", "message"}`` in fault.

    Gripper level (None from a daemon that does not send them): aperture [m]: distance between
    the fingertip pads; fingertips [m]: ``((x, y), (x, y))`` of fingers 1 and 2 in the palm frame;
    grip_force [N]: estimate of the squeeze force; grasped: the supervisor holds an object.

    received_at [s]: ``time.monotonic()`` of this process when the sample arrived; ``age_s``
    [s]: how old it is now (``t`` is the daemon's clock, which another host does not share).
    """

    seq: int
    t: float
    phase: str
    controller: str
    sea_modes: tuple[str, ...]
    q: tuple[float, ...]
    qd: tuple[float, ...]
    tau: tuple[float, ...]
    motor: tuple[float, ...]
    pulley: tuple[float, ...]
    cmd: tuple[float, ...]
    limited: tuple[bool, ...]
    lease: float | None
    request: int | None
    fault: dict[str, Any] | None
    aperture: float | None = None
    fingertips: tuple[tuple[float, float], ...] | None = None
    grip_force: float | None = None
    grasped: bool | None = None
    received_at: float = 0.0
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def age_s(self) -> float:
        """[s] how long ago this state arrived here (``time.monotonic() - received_at``)."""
        return time.monotonic() - self.received_at

    @classmethod
    def from_wire(cls, message: Mapping[str, Any], received_at: float | None = None) -> State:
        """The typed state of a decoded wire map (missing fields: None or empty).

        received_at [s]: this process's ``time.monotonic()`` when it arrived (default: now)."""
        m = dict(message)
        tips = m.get(F.FINGERTIPS)
        return cls(
            seq=m.get(F.SEQ, -1),
            t=m.get(F.T, 0.0),
            phase=m.get(F.PHASE, ""),
            controller=m.get(F.CONTROLLER, ""),
            sea_modes=tuple(m.get(F.SEA_MODES) or ()),
            q=_vector(m.get(F.Q)),
            qd=_vector(m.get(F.QD)),
            tau=_vector(m.get(F.TAU)),
            motor=_vector(m.get(F.MOTOR)),
            pulley=_vector(m.get(F.PULLEY)),
            cmd=_vector(m.get(F.CMD)),
            limited=tuple(bool(x) for x in m.get(F.LIMITED) or ()),
            lease=m.get(F.LEASE),
            request=m.get(F.REQUEST),
            fault=m.get(F.FAULT),
            aperture=m.get(F.APERTURE),
            fingertips=None if tips is None else tuple(tuple(p) for p in tips),
            grip_force=m.get(F.GRIP_FORCE),
            grasped=m.get(F.GRASPED),
            received_at=time.monotonic() if received_at is None else received_at,
            raw=m,
        )


@dataclass(frozen=True, eq=False)
class Event(_WireMap):
    """One event of ``seagrip/<id>/event``.

    kind: an :class:`~seagrip.controllers.vocabulary.EventKind` value (``phase``, ``touch``,
    ``grasp_done``, ``object_lost``, ``stalled``, ``pose_reached``, ``reset``, ``fault``, ...);
    t [s]: daemon monotonic time of the tick it happened in; seq: that tick; request: the id of
    the request it belongs to (None: none); details: the kind's fields (e.g. ``outcome`` and
    ``reason`` of ``grasp_done``, ``aperture`` [m] of ``pose_reached``, ``joints`` of
    ``stalled``), also readable as ``event["outcome"]``.
    """

    kind: str
    t: float
    seq: int
    request: int | None
    details: dict[str, Any]
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def from_wire(cls, message: Mapping[str, Any]) -> Event:
        m = dict(message)
        own = (F.V, F.KIND, F.T, F.SEQ, F.REQUEST)
        return cls(
            kind=m.get(F.KIND, ""),
            t=m.get(F.T, 0.0),
            seq=m.get(F.SEQ, -1),
            request=m.get(F.REQUEST),
            details={k: v for k, v in m.items() if k not in own},
            raw=m,
        )


MAX_HANDLES = 64  # requests whose events the client keeps collecting
ZENOH_TIMEOUT = "Timeout"  # the payload of the error reply zenoh gives a query that timed out
StateCallback = Callable[[State], None]
EventCallback = Callable[[Event], None]
StatsCallback = Callable[[dict[str, Any]], None]


# --- requests in progress -----------------------------------------------------------------------
class RequestHandle:
    """An accepted request whose effect arrives later as an event: ``wait()`` blocks until it.

    request: the id the events carry (None: the reply named none); reply: the daemon's reply
    map; events: every event of this request seen so far; event: the one that finished it.
    Finished by an event of kind ``done_kind``; a phase change to ``stopped`` or ``fault`` (or,
    for a pose, to a grasp) before that ends the wait with :class:`RequestRejected`.
    """

    done_kind: str = ""
    verb: str = ""

    def __init__(self, request: int | None, reply: dict[str, Any], *, finished: bool = False):
        self.request = request
        self.reply = reply
        self.applied_seq: int = reply.get(F.APPLIED_SEQ, -1)
        self.event: Event | None = None
        self.events: list[Event] = []
        self.error: SeagripError | None = None
        self._done = threading.Event()
        if finished:
            self._done.set()
        self._listeners: list[EventCallback] = []
        self._feed_lock = threading.RLock()

    # --- delivery (zenoh thread) ---------------------------------------------------------------
    def _after(self, event: Event) -> bool:
        """Whether ``event`` came after the request was applied (events a request emits when
        it is applied carry the tick before ``applied_seq``)."""
        return event.seq >= self.applied_seq - 1

    def _mine(self, event: Event) -> bool:
        if self.request is not None:
            return event.request == self.request
        return self._after(event)

    def _interrupts(self, event: Event) -> RequestRejected | None:
        if event.kind == EventKind.PHASE and self._after(event):
            phase = event.get(F.PHASE)
            if phase == Phase.FAULT:
                return RequestRejected(Code.FAULT, f"{self._what}: interrupted by a fault")
            if phase == Phase.STOPPED:
                return RequestRejected(Code.WRONG_PHASE, f"{self._what}: interrupted by an e-stop")
        return None

    def _finishes(self, event: Event) -> bool:
        return event.kind == self.done_kind

    def _feed(self, event: Event) -> None:
        with self._feed_lock:
            if not self._done.is_set():
                error = self._interrupts(event)
                if error is not None:
                    self.error = error
                    self._done.set()
            if not self._mine(event):
                return
            self.events.append(event)  # also after it is done (e.g. the phase that follows)
            for callback in list(self._listeners):
                callback(event)
            if not self._done.is_set() and self._finishes(event):
                self.event = event
                self._done.set()

    # --- user side -----------------------------------------------------------------------------
    @property
    def _what(self) -> str:
        return f"{self.verb} (request {self.request})"

    def listen(self, callback: EventCallback) -> None:
        """Call ``callback(event)`` for each event of this request (past ones first)."""
        with self._feed_lock:
            for event in list(self.events):
                callback(event)
            self._listeners.append(callback)

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def _fail(self, error: SeagripError) -> None:
        """End the wait with ``error`` (the daemon went away) unless it is done already."""
        with self._feed_lock:
            if not self._done.is_set():
                self.error = error
                self._done.set()

    def _wait(self, timeout: float | None) -> Event | None:
        if not self._done.wait(timeout):
            raise RequestTimeout(f"{self._what}: no {self.done_kind} event within {timeout} s")
        if self.error is not None:
            raise self.error
        return self.event

    def wait(self, timeout: float | None = None) -> Event | None:
        """Block until the request's effect is done (at most ``timeout`` [s]); returns the event
        that says so (None when nothing had to happen). Raises :class:`RequestTimeout`,
        :class:`RequestRejected` if a fault or an e-stop interrupted it, or
        :class:`NotConnected` if the daemon's liveliness token went away first."""
        return self._wait(timeout)


class PoseHandle(RequestHandle):
    """A ``release`` or ``move``: done at the ``pose_reached`` event (the open controller reached
    its pose), or at ``stalled`` (something stopped the fingers short of it: :attr:`stalled`).
    ``already_open``: a release that had nothing to do (``wait()`` returns None at once).
    ``aperture`` [m]: the target a move actually uses (after clamping)."""

    done_kind = EventKind.POSE_REACHED

    def __init__(self, verb: str, reply: dict[str, Any]):
        self.verb = verb
        self.already_open = bool(reply.get(F.ALREADY_OPEN))
        self.aperture: float | None = reply.get(F.APERTURE)
        super().__init__(reply.get(F.REQUEST), reply, finished=self.already_open)

    def _finishes(self, event: Event) -> bool:
        return event.kind in (EventKind.POSE_REACHED, EventKind.STALLED)

    @property
    def stalled(self) -> bool:
        """The fingers stopped short of the pose (an object in the way): ``wait()`` returned the
        ``stalled`` event, whose ``joints`` name them."""
        return self.event is not None and self.event.kind == EventKind.STALLED

    def _interrupts(self, event: Event) -> RequestRejected | None:
        error = super()._interrupts(event)
        if error is None and event.kind == EventKind.PHASE and self._after(event):
            phase = event.get(F.PHASE)
            if phase not in (Phase.IDLE, Phase.RELEASE):
                error = RequestRejected(
                    Code.WRONG_PHASE, f"{self._what}: interrupted, phase is now {phase}"
                )
        return error


class ResetHandle(RequestHandle):
    """A ``reset`` of the simulated scene: done at the ``reset`` event."""

    done_kind = EventKind.RESET
    verb = Verb.RESET

    def __init__(self, reply: dict[str, Any]):
        super().__init__(reply.get(F.REQUEST), reply)


class GraspHandle(RequestHandle):
    """A grasp (or a transition of it) in progress: done at its ``grasp_done`` event.

    ``skip``: how many ``grasp_done`` events of this request to pass over (a transition waits for
    the one after the grasp's own). ``wait()`` returns the outcome string.
    """

    done_kind = EventKind.GRASP_DONE

    def __init__(self, request: int, reply: dict[str, Any], skip: int = 0, verb: str = "grasp"):
        super().__init__(request, reply)
        self.verb = verb
        self._skip = skip

    def _interrupts(self, event: Event) -> RequestRejected | None:
        return None  # a grasp ends with its own grasp_done (aborted by an e-stop)

    def _finishes(self, event: Event) -> bool:
        if event.kind != EventKind.GRASP_DONE:
            return False
        if self._skip > 0:
            self._skip -= 1
            return False
        return True

    @property
    def outcome(self) -> str | None:
        return None if self.event is None else self.event.get(F.OUTCOME)

    @property
    def reason(self) -> str | None:
        return None if self.event is None else self.event.get(F.REASON)

    def wait(self, timeout: float | None = None) -> str:  # type: ignore[override]
        """Block until the outcome (``holding``, ``failed``, ``timeout``, ``aborted``) arrives.

        Raises :class:`RequestTimeout` if it has not arrived within ``timeout`` [s], and
        :class:`NotConnected` if the daemon's liveliness token went away first.
        """
        if not self._done.wait(timeout):
            raise RequestTimeout(f"{self._what}: no outcome within {timeout} s")
        if self.event is None and self.error is not None:
            raise self.error
        return self.outcome  # type: ignore[return-value]


# --- the client ---------------------------------------------------------------------------------
def find_grippers(session: zenoh.Session, timeout: float = 1.0) -> list[str]:
    """Ids of the grippers whose liveliness token ``seagrip/<id>/alive`` the session sees."""
    ids = set()
    for reply in session.liveliness().get(f"seagrip/*/{Key.ALIVE}", timeout=timeout):
        if reply.ok is not None:
            parts = str(reply.ok.key_expr).split("/")
            if len(parts) == 3:
                ids.add(parts[1])
    return sorted(ids)


def _describe(endpoints: Sequence[str]) -> str:
    return ", ".join(endpoints) if endpoints else "the endpoints of the zenoh config"


class Gripper:
    """A connection to one seagripd (keys ``seagrip/<id>/...``). Use as a context manager.

    id: the gripper id; connect: endpoint(s) of the daemon (or of a zenoh router); timeout [s]:
    default reply timeout; config: a ready zenoh config (replaces connect and the credentials);
    user, password, config_file: zenoh authentication and a JSON5 client config (TLS, ...).
    Nothing is sent before :meth:`open`; every call on an unopened Gripper raises
    :class:`NotConnected` at once.

    The daemon's liveliness token is watched from :meth:`open` on (:attr:`daemon_present`):
    once it goes, :meth:`state` and :meth:`wait_state` raise :class:`NotConnected` (until a
    daemon publishes again) and every waiting handle ends with it. zenoh drops the token when
    the daemon stops, and when the link to it has been silent for the lease (3 s, see
    :mod:`seagrip.clients.transport`); the session reconnects by itself.
    """

    def __init__(
        self,
        id: str = protocol.DEFAULT_ID,  # noqa: A002 - the gripper id is called id on the wire
        connect: str | Sequence[str] = protocol.DEFAULT_ENDPOINT,
        *,
        timeout: float = 2.0,
        config: zenoh.Config | None = None,
        user: str | None = None,
        password: str | None = None,
        config_file: str | None = None,
    ):
        if not protocol.valid_id(id):
            raise ConfigError("id", f"invalid gripper id {id!r} (letters, digits, - and _)")
        self.id = id
        self.timeout = timeout
        self.endpoints: list[str] = []  # for messages; unknown with a ready config
        if config is None:
            self.endpoints = [connect] if isinstance(connect, str) else list(connect)
        self._config = config or client_config(
            connect, config_file=config_file, user=user, password=password, open_timeout=timeout
        )
        self._credentials = user is not None or password is not None
        self._session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self._state: State | None = None
        self._stats: dict[str, Any] | None = None
        self._state_cond = threading.Condition(self._lock)
        self._state_callbacks: list[StateCallback] = []
        self._event_callbacks: list[EventCallback] = []
        self._stats_callbacks: list[StatsCallback] = []
        self._handles: list[RequestHandle] = []
        self._request_events: dict[int, list[Event]] = {}  # per request id, bounded
        self.events: deque[Event] = deque(maxlen=1024)  # recent events
        self._present: bool | None = None  # the daemon's liveliness token (None: not seen)
        self._gone_at = -math.inf  # [s] monotonic: states received before this are void

    # --- lifecycle ----------------------------------------------------------------------------
    def open(self) -> Gripper:
        """Open the zenoh session and subscribe; :class:`NotConnected` names the endpoint when
        nothing listens there."""
        if self._session is not None:
            return self
        try:
            self._session = zenoh.open(self._config)
        except zenoh.ZError:
            refused = " (or it refused these credentials)" if self._credentials else ""
            found = reachability(self.endpoints)
            if "accepts TCP" in found:  # something listens, its zenoh did not answer in time
                raise NotConnected(
                    f"no zenoh session within {self.timeout:g} s: {found}, but nothing answered "
                    f"there{refused} (a frozen or overloaded seagripd, or not zenoh)"
                ) from None
            raise NotConnected(
                f"nothing answers at {_describe(self.endpoints)}{refused}: start seagripd "
                "there, or connect to the endpoint it listens on"
            ) from None
        s = self._session
        self._subs = [
            s.declare_subscriber(protocol.key(self.id, Key.STATE), self._on_state),
            s.declare_subscriber(protocol.key(self.id, Key.EVENT), self._on_event),
            s.declare_subscriber(protocol.key(self.id, Key.STATS), self._on_stats),
            s.liveliness().declare_subscriber(
                protocol.key(self.id, Key.ALIVE), self._on_alive, history=True
            ),
        ]
        return self

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> Gripper:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._session is not None

    @property
    def daemon_present(self) -> bool | None:
        """Whether the daemon's liveliness token is there: True, False once it went away (the
        daemon stopped or the link to it is down), None before this session saw it at all."""
        return self._present

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise NotConnected(
                f"Gripper {self.id!r} is not open: use `with Gripper(...) as g:` or call open()"
            )
        return self._session

    # --- subscriptions ------------------------------------------------------------------------
    def _on_state(self, sample: zenoh.Sample) -> None:
        received_at = time.monotonic()
        try:
            state = State.from_wire(protocol.decode(sample.payload.to_bytes()), received_at)
        except RequestRejected:
            return
        with self._state_cond:
            self._state = state
            self._state_cond.notify_all()
            callbacks = list(self._state_callbacks)
        for callback in callbacks:
            callback(state)

    def _on_stats(self, sample: zenoh.Sample) -> None:
        try:
            stats = protocol.decode(sample.payload.to_bytes())
        except RequestRejected:
            return
        with self._lock:
            self._stats = stats
            callbacks = list(self._stats_callbacks)
        for callback in callbacks:
            callback(stats)

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = Event.from_wire(protocol.decode(sample.payload.to_bytes()))
        except RequestRejected:
            return
        with self._lock:
            self.events.append(event)
            if event.request is not None:
                self._request_events.setdefault(event.request, []).append(event)
                while len(self._request_events) > 64:
                    self._request_events.pop(next(iter(self._request_events)))
            if len(self._handles) > MAX_HANDLES:  # finished ones still collect their events
                self._handles = [h for h in self._handles if not h.done][-MAX_HANDLES:]
            handles = list(self._handles)
            callbacks = list(self._event_callbacks)
        for callback in callbacks:  # before the handles: a wait() returns after the callbacks
            callback(event)
        for handle in handles:
            handle._feed(event)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if str(sample.key_expr) != protocol.key(self.id, Key.ALIVE):
            return
        present = sample.kind == zenoh.SampleKind.PUT
        with self._state_cond:
            self._present = present
            if not present:
                self._gone_at = time.monotonic()
            self._state_cond.notify_all()
            handles = [] if present else list(self._handles)
        if handles:
            error = NotConnected(self._gone_message("while the request was in progress"))
            for handle in handles:
                handle._fail(error)

    def _gone_message(self, what: str) -> str:
        return (
            f"seagrip/{self.id}: the daemon's liveliness token went away {what} (seagripd "
            "stopped, or the network to it has been down for longer than the zenoh lease)"
        )

    def _usable(self) -> State | None:
        """The newest state if it came after the token last went away (call with the lock)."""
        state = self._state
        return state if state is not None and state.received_at > self._gone_at else None

    def _gone(self) -> bool:
        """No usable state and the token is gone (call with the lock)."""
        return self._present is False and self._usable() is None

    def state(self, timeout: float | None = None, max_age: float | None = None) -> State:
        """The latest state; waits up to ``timeout`` [s] for the first one, or, with
        ``max_age`` [s], for one that arrived at most that long ago.

        Raises :class:`NotConnected` once the daemon's liveliness token has gone (no state
        since), and :class:`RequestTimeout` when no state (young enough) came in time; the
        message says how old the newest one is."""
        self.session  # noqa: B018 - NotConnected at once when not open
        timeout = self.timeout if timeout is None else timeout

        def ready() -> bool:
            state = self._usable()
            fresh = state is not None and (max_age is None or state.age_s <= max_age)
            return fresh or self._gone()

        with self._state_cond:
            self._state_cond.wait_for(ready, timeout)
            state, newest, gone = self._usable(), self._state, self._gone()
        if gone:
            ago = f"{time.monotonic() - self._gone_at:.2f} s ago"
            old = "" if newest is None else f"; the newest state is {newest.age_s:.2f} s old"
            raise NotConnected(self._gone_message(ago) + old)
        if state is None:
            raise self._silence(f"no state from seagrip/{self.id} within {timeout:g} s")
        if max_age is not None and state.age_s > max_age:
            raise self._silence(
                f"the newest state from seagrip/{self.id} is {state.age_s:.2f} s old, more than "
                f"max_age {max_age:g} s, and none came within {timeout:g} s"
            )
        return state

    def stats(self, timeout: float | None = None) -> dict[str, Any]:
        """The latest loop statistics map (published every ``loop.stats_period_s``, 1 s)."""
        self.session  # noqa: B018
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while self._stats is None and time.monotonic() < deadline:
            time.sleep(0.02)
        if self._stats is None:
            raise self._silence(f"no stats from seagrip/{self.id} within {timeout} s")
        return self._stats

    def wait_state(self, predicate: Callable[[State], bool], timeout: float | None = None) -> State:
        """Block until a state satisfies ``predicate``; returns that state. Raises
        :class:`RequestTimeout`, or :class:`NotConnected` once the daemon's token goes."""
        self.session  # noqa: B018
        timeout = self.timeout if timeout is None else timeout

        def ready() -> bool:
            state = self._usable()
            return (state is not None and predicate(state)) or self._gone()

        with self._state_cond:
            self._state_cond.wait_for(ready, timeout)
            state, gone = self._usable(), self._gone()
        if gone:
            raise NotConnected(self._gone_message("while waiting for a state condition"))
        if state is None:
            raise self._silence(f"no state from seagrip/{self.id} within {timeout:g} s")
        if not predicate(state):
            raise RequestTimeout(
                f"state condition not met within {timeout:g} s (phase {state.phase!r}, "
                f"newest state {state.age_s:.2f} s old)"
            )
        return state

    def wait_phase(self, phase: str, timeout: float | None = None) -> State:
        return self.wait_state(lambda s: s.phase == phase, timeout)

    def _subscribe(self, callbacks: list, callback: Callable) -> Callable[[], None]:
        with self._lock:
            callbacks.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in callbacks:
                    callbacks.remove(callback)

        return unsubscribe

    def on_state(self, callback: StateCallback) -> Callable[[], None]:
        """Call ``callback(state)`` for every :class:`State`; returns a function that
        unsubscribes. Callbacks run on a zenoh thread, once per control tick: keep them short."""
        return self._subscribe(self._state_callbacks, callback)

    subscribe = on_state

    def on_event(self, callback: EventCallback) -> Callable[[], None]:
        """Call ``callback(event)`` for every :class:`Event`; returns a function that
        unsubscribes. Callbacks run on a zenoh thread."""
        return self._subscribe(self._event_callbacks, callback)

    def on_stats(self, callback: StatsCallback) -> Callable[[], None]:
        """Call ``callback(stats)`` for every loop statistics map; returns the unsubscriber."""
        return self._subscribe(self._stats_callbacks, callback)

    # --- queries ------------------------------------------------------------------------------
    def grippers(self, timeout: float = 1.0) -> list[str]:
        """Ids of the grippers seen through liveliness (``seagrip/*/alive``)."""
        return find_grippers(self.session, timeout)

    def _silence(self, message: str, at_once: bool = False) -> SeagripError:
        """The error for "nothing came": :class:`NotConnected` (with the ids that are there) when
        this gripper's liveliness token is absent, else :class:`RequestTimeout`.

        at_once: the query ended without a reply before its timeout."""
        denied = (
            " although its liveliness token is there: access control may deny this user that key"
            if at_once
            else ""
        )
        if self._present:  # the token is there: no need to ask the network again
            return RequestTimeout(message + denied)
        if self._present is False:
            ago = f"{time.monotonic() - self._gone_at:.2f} s ago"
            return NotConnected(f"{message}: {self._gone_message(ago)}")
        try:
            ids = self.grippers(timeout=min(self.timeout, 1.0))
        except zenoh.ZError:
            ids = []
        if self.id in ids:
            return RequestTimeout(message + denied)
        where = _describe(self.endpoints)
        if ids:
            return NotConnected(
                f"no gripper {self.id!r} at {where}; grippers there: {', '.join(ids)}"
            )
        found = reachability(self.endpoints)
        if "accepts TCP" in found:
            return NotConnected(f"{message}: {found}, but no seagripd answers there")
        return NotConnected(
            f"no seagripd answers at {where}: start seagripd, or connect to its endpoint"
        )

    def _query(self, key: str, payload: bytes | None, timeout: float | None) -> dict[str, Any]:
        """The decoded first reply to ``get(key, payload)``. Errors say which of three things
        happened: no reply within ``timeout`` (zenoh ends the query with its timeout error), a
        query that ended at once without any reply (nothing answers that key: no daemon, or
        access control denies it), or an error reply from zenoh (``transport``)."""
        timeout = self.timeout if timeout is None else timeout
        start = time.monotonic()
        try:
            for reply in self.session.get(key, payload=payload, timeout=timeout):
                if reply.ok is not None:  # the first reply (only the daemon may answer)
                    return protocol.decode(reply.ok.payload.to_bytes())
                text = reply.err.payload.to_bytes().decode("utf-8", "replace")  # any bytes
                if text == ZENOH_TIMEOUT or time.monotonic() - start >= timeout:
                    raise self._silence(f"no reply from {key} within {timeout:g} s")
                raise RequestRejected(
                    Code.TRANSPORT, f"{key}: zenoh answered an error: {text[:200]}"
                )
        except zenoh.ZError as exc:
            raise NotConnected(f"{key}: the query failed: {exc}") from None
        took = time.monotonic() - start
        if took >= timeout:
            raise self._silence(f"no reply from {key} within {timeout:g} s")
        raise self._silence(
            f"no reply from {key}: the query ended after {took * 1e3:.0f} ms without one",
            at_once=True,
        )

    def request(
        self, verb: str, fields: dict[str, Any] | None = None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Send ``verb`` with ``fields``; return the ok reply or raise :class:`RequestRejected`.
        The request carries ``expires`` (now plus the timeout): a daemon that could only apply
        it after this client stopped waiting refuses it (``expired``) instead."""
        timeout = self.timeout if timeout is None else timeout
        fields = {**(fields or {}), F.EXPIRES.value: protocol.expires_after(timeout)}
        reply = self._query(protocol.cmd_key(self.id, verb), protocol.encode(fields), timeout)
        if not reply.get(F.OK):
            error = reply.get(F.ERROR) or {}
            raise RequestRejected(
                error.get(F.CODE, Code.MALFORMED), error.get(F.MESSAGE, "reply without an error")
            )
        return reply

    def request_raw(
        self, verb: str, payload: bytes | None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Send raw bytes to ``cmd/<verb>`` and return the decoded reply map, ok or not."""
        return self._query(protocol.cmd_key(self.id, verb), payload, timeout)

    def info(self, timeout: float | None = None) -> dict[str, Any]:
        """Version, driver, rate, joint names, limits, gains, calibration summary."""
        return self._query(protocol.key(self.id, Key.INFO), None, timeout)

    def alive(self, timeout: float = 1.0) -> bool:
        """Whether the daemon's liveliness token is present."""
        replies = self.session.liveliness().get(protocol.key(self.id, Key.ALIVE), timeout=timeout)
        return any(reply.ok is not None for reply in replies)

    # --- commands -----------------------------------------------------------------------------
    def _track(self, handle: RequestHandle) -> RequestHandle:
        """Register ``handle`` and feed it the events that came before the reply did."""
        with self._lock:
            if handle.done and handle.request is None:
                return handle
            if handle.request is not None:  # its own events, and later phase changes
                early = list(self._request_events.get(handle.request, ()))
                seen = {id(e) for e in early}
                early += [
                    e
                    for e in self.events
                    if e.kind == EventKind.PHASE and handle._after(e) and id(e) not in seen
                ]
                early.sort(key=lambda e: e.seq)
            else:
                early = [e for e in self.events if handle._after(e)]
            self._handles.append(handle)
            handle._feed_lock.acquire()  # live events wait until the early ones are in
        try:
            for event in early:
                handle._feed(event)
        finally:
            handle._feed_lock.release()
        return handle

    def grasp(
        self,
        type: str = "fingertip",  # noqa: A002 - wire field name
        controller: str = "mimo",
        ratio: float = 0.5,
        torque: float | None = None,
        distal_angle: float = 0.0,
        timeout: float | None = None,
    ) -> GraspHandle:
        """Start a grasp; ``ratio`` distal/proximal torque [-], ``torque`` [N*m] or None (the
        configured one), ``distal_angle`` at touch [rad]. Returns a :class:`GraspHandle`.

        The request is checked here first, by the validators the daemon uses, so a bad field
        raises :class:`RequestRejected` without a round trip."""
        request = GraspRequest(type, controller, ratio, torque, distal_angle)
        reply = self.request(Verb.GRASP, request.to_fields(), timeout)
        return self._track(GraspHandle(reply[F.REQUEST], reply))  # type: ignore[return-value]

    def _outcomes_seen(self, request: int | None) -> int:
        with self._lock:
            return sum(
                1
                for e in self._request_events.get(request, ())  # type: ignore[arg-type]
                if e.kind == EventKind.GRASP_DONE
            )

    def transition(self, ratio: float = 0.5, timeout: float | None = None) -> GraspHandle:
        """Fingertip -> enveloping grasp with distal/proximal torque ratio ``ratio`` [-].

        Returns a handle whose ``wait()`` gives the transition's outcome (``holding`` once the
        enveloping grasp settles).
        """
        request = TransitionRequest(ratio)
        state = self._state
        current = None if state is None else state.request
        before = self._outcomes_seen(current)
        reply = self.request(Verb.TRANSITION, request.to_fields(), timeout)
        if reply.get(F.REQUEST) != current:
            before = self._outcomes_seen(reply.get(F.REQUEST))
        handle = GraspHandle(reply[F.REQUEST], reply, skip=before, verb="transition")
        return self._track(handle)  # type: ignore[return-value]

    def release(self, timeout: float | None = None) -> PoseHandle:
        """Open the hand (an unfinished grasp ends ``aborted``). ``release().wait()`` returns
        once the hand is open (the ``pose_reached`` event); in idle with nothing to release it
        changes nothing and ``wait()`` returns at once."""
        reply = self.request(Verb.RELEASE, {}, timeout)
        return self._track(PoseHandle(Verb.RELEASE, reply))  # type: ignore[return-value]

    def move(
        self, aperture: float, speed: float = SPEED.default, timeout: float | None = None
    ) -> PoseHandle:
        """Pre-shape the open hand (in idle): ``aperture`` [m] between the fingertip pads, reached
        at ``speed`` [m/s]. ``handle.aperture`` is the target used (clamped to what the fingers
        reach); ``wait()`` returns the ``pose_reached`` event."""
        request = MoveRequest(aperture, speed)
        reply = self.request(Verb.MOVE, request.to_fields(), timeout)
        return self._track(PoseHandle(Verb.MOVE, reply))  # type: ignore[return-value]

    def reset(
        self,
        object: str | Mapping[str, Any] | None = None,  # noqa: A002 - wire field name
        location: float | None = None,
        friction: float | None = None,
        timeout: float | None = None,
    ) -> ResetHandle:
        """Set the simulated scene up again (sim driver only, in idle; else ``unsupported`` or
        ``wrong_phase``). object: a paper object's name, ``"none"``, or a table of
        ``vocabulary.OBJECT_FIELDS`` (name, shape, diameter [m], size_x [m], size_y [m], sides,
        mass [kg], yaw_deg [deg]); location [m] from the palm; friction [-]. None keeps the
        current value. ``wait()`` returns the ``reset`` event."""
        request = ResetRequest(object, location, friction)
        fields = {k: v for k, v in request.to_fields().items() if v is not None}
        reply = self.request(Verb.RESET, fields, timeout)
        return self._track(ResetHandle(reply))  # type: ignore[return-value]

    def stop(self, timeout: float | None = None) -> dict[str, Any]:
        """E-stop: every motor holds its measured angle from the next tick."""
        return self.request(Verb.STOP, {}, timeout)

    def clear_fault(self, timeout: float | None = None) -> dict[str, Any]:
        """Leave ``stopped`` or ``fault`` for ``idle`` (the hand then moves to its open pose)."""
        return self.request(Verb.CLEAR_FAULT, {}, timeout)

    def set_sea(
        self,
        modes: Sequence[str | None] | None = None,
        setpoints: Sequence[float | None] = (None, None, None, None),
        lease: float | None = None,
        timeout: float | None = None,
    ) -> dict[str, Any]:
        """Per-actuator SEA modes and setpoints (motor rad | pulley rad | joint torque N*m).

        The setpoints expire after ``lease`` [s] (daemon default if None) unless renewed:
        stream them to keep control.
        """
        request = SeaRequest(
            None if modes is None else tuple(modes), tuple(setpoints), lease
        )  # checked here, with the daemon's validators
        fields: dict[str, Any] = {F.SETPOINTS.value: list(request.setpoints or ())}
        if modes is not None:
            fields[F.MODES.value] = list(request.to_fields()[F.MODES])
        if lease is not None:
            fields[F.LEASE.value] = request.lease
        return self.request(Verb.SEA, fields, timeout)


def wait_for_daemon(gripper: Gripper, timeout: float = 30.0) -> dict[str, Any]:
    """Poll ``info`` until the daemon answers (it may still be starting); returns the info."""
    deadline = time.monotonic() + timeout
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            return gripper.info(timeout=1.0)
        except SeagripError as exc:
            last = exc
            time.sleep(0.1)
    raise RequestTimeout(f"seagrip/{gripper.id} did not answer within {timeout} s ({last})")
