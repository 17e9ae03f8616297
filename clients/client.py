"""The Python client of seagripd.

    from seagrip.clients import Gripper

    with Gripper("gripper", connect="tcp/127.0.0.1:7447") as g:
        g.on_event(lambda e: print(e.kind, e.details))
        g.move(aperture=0.08).wait(timeout=5.0)        # pre-shape: 80 mm between the pads
        handle = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0)
        result = handle.wait(timeout=10.0)            # a Result: "holding", "failed", ...
        print(result, result.ok, g.state().grip_force, g.state().grasped)
        g.transition(ratio=0.5).wait(timeout=10.0)
        g.release().wait(timeout=10.0)                # returns once the hand is open

Every handle's ``wait()`` returns a :class:`~.handles.Result`: its ``outcome`` (``holding``,
``reached``, ``stalled``, ...), ``ok``, and ``code`` when not ok (``not_holding``; ``stalled`` for
a move or release an object stopped short, with the ``joints`` named).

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

import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import zenoh

from seagrip.controllers.vocabulary import (
    SPEED,
    GraspRequest,
    MoveRequest,
    ResetRequest,
    SeaRequest,
    TransitionRequest,
)

from . import protocol
from .errors import NotConnected, RequestRejected, RequestTimeout, SeagripError
from .handles import GraspHandle, PoseHandle, RequestHandle, ResetHandle
from .link import GripperLink, client_config, find_grippers
from .messages import Event, State
from .protocol import EventKind, F, Key, Verb

__all__ = [
    "Gripper",
    "client_config",
    "find_grippers",
    "wait_for_daemon",
]

MAX_HANDLES = 64  # requests whose events the client keeps collecting
StateCallback = Callable[[State], None]
EventCallback = Callable[[Event], None]
StatsCallback = Callable[[dict[str, Any]], None]


class Gripper(GripperLink):
    """A connection to one seagripd (keys ``seagrip/<id>/...``). Use as a context manager.

    id: the gripper id; connect: endpoint(s) of the daemon (or of a zenoh router); timeout [s]:
    default reply timeout; config: a ready zenoh config (replaces connect and the credentials);
    user, password, config_file: zenoh authentication and a JSON5 client config (TLS, ...);
    telemetry: subscribe to the state, events and stats (False: queries and commands only, for
    a tool that subscribes by itself, such as a recorder; then no state and no handle waits).
    Nothing is sent before :meth:`open`; every call on an unopened Gripper raises
    :class:`NotConnected` at once.

    The daemon's liveliness token is watched from :meth:`open` on (:attr:`daemon_present`):
    once it goes, :meth:`state` and :meth:`wait_state` raise :class:`NotConnected` (until a
    daemon publishes again) and every waiting handle ends with it. zenoh drops the token when
    the daemon stops, and when the link to it has been silent for the lease (3 s, see
    :mod:`seagrip.clients.transport`); the session reconnects by itself.
    """

    def __init__(self, *args: Any, telemetry: bool = True, **kwargs: Any):
        super().__init__(*args, **kwargs)  # id, connect, timeout, config, user, password, ...
        self._state: State | None = None
        self._stats: dict[str, Any] | None = None
        self._state_callbacks: list[StateCallback] = []
        self._event_callbacks: list[EventCallback] = []
        self._stats_callbacks: list[StatsCallback] = []
        self._handles: list[RequestHandle] = []
        self._request_events: dict[int, list[Event]] = {}  # per request id, bounded
        self.events: deque[Event] = deque(maxlen=1024)  # recent events
        self._telemetry = telemetry

    def __enter__(self) -> Gripper:
        self.open()
        return self

    def _declare(self, session: zenoh.Session) -> list:
        if not self._telemetry:
            return []
        return [
            session.declare_subscriber(protocol.key(self.id, Key.STATE), self._on_state),
            session.declare_subscriber(protocol.key(self.id, Key.EVENT), self._on_event),
            session.declare_subscriber(protocol.key(self.id, Key.STATS), self._on_stats),
        ]

    def _daemon_gone(self, error: NotConnected) -> None:
        with self._lock:
            handles = list(self._handles)
        for handle in handles:
            handle._fail(error)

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
        self._check_id()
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

    def _state_reaching(self, seq: int, timeout: float) -> None:
        """Block until the newest state is of tick ``seq`` or later, at most ``timeout`` [s]."""
        with self._state_cond:
            self._state_cond.wait_for(
                lambda: self._state is not None and self._state.seq >= seq, timeout
            )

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
        self._check_id()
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
            handle.sync_states(self._state_reaching)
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
        """Leave ``stopped`` or ``fault`` as at start-up: servos that hold an object are adopted
        (phase ``hold``, controller ``adopted``), otherwise the hand opens (phase ``idle``)."""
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
