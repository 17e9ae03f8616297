"""The Python client of seagripd.

    from seagrip.clients import Gripper

    with Gripper("gripper", connect="tcp/127.0.0.1:7447") as g:
        handle = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0)
        print(handle.wait(timeout=10.0))        # "holding", "failed", "timeout" or "aborted"
        g.transition(ratio=0.5)
        g.release()

Imports only zenoh and msgpack (through :mod:`seagrip.clients.protocol`). Every command returns the
daemon's reply map; an ``ok: false`` reply raises :class:`RequestRejected` with its code, and no
reply in time raises :class:`RequestTimeout`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from seagrip.controllers.vocabulary import GraspRequest, TransitionRequest

from . import protocol
from .errors import ConfigError, NotConnected, RequestRejected, RequestTimeout, SeagripError
from .protocol import Code, EventKind, F, Key, Verb
from .transport import zenoh_config

StateCallback = Callable[[dict[str, Any]], None]


def client_config(
    connect: str | Sequence[str] = protocol.DEFAULT_ENDPOINT,
    *,
    config_file: str | None = None,
    user: str | None = None,
    password: str | None = None,
    shared_memory: bool = False,
) -> zenoh.Config:
    """zenoh client config: explicit endpoints, no multicast scouting, optional credentials
    (:func:`seagrip.clients.transport.zenoh_config` in client mode)."""
    return zenoh_config(
        mode="client",
        connect=connect,
        config_file=config_file,
        shared_memory=shared_memory,
        user=user,
        password=password,
    )


class GraspHandle:
    """A grasp (or a transition of it) in progress: its request id and, once it arrives, the
    ``grasp_done`` event that decides it.

    ``skip``: how many ``grasp_done`` events of this request to pass over (a transition waits for
    the one after the grasp's own).
    """

    def __init__(self, request: int, reply: dict[str, Any], skip: int = 0):
        self.request = request
        self.reply = reply
        self._skip = skip
        self._done = threading.Event()
        self.event: dict[str, Any] | None = None
        self.events: list[dict[str, Any]] = []  # every event of this request seen by the handle
        self._listeners: list[Callable[[dict[str, Any]], None]] = []
        self._events_lock = threading.Lock()

    def listen(self, callback: Callable[[dict[str, Any]], None]) -> None:
        """Call ``callback(event)`` for each event of this request (past ones first)."""
        with self._events_lock:
            past = list(self.events)
            self._listeners.append(callback)
        for event in past:
            callback(event)

    def _on_event(self, event: dict[str, Any]) -> None:
        with self._events_lock:
            self.events.append(event)
            listeners = list(self._listeners)
        for callback in listeners:
            callback(event)
        if event.get(F.KIND) == EventKind.GRASP_DONE and not self._done.is_set():
            if self._skip > 0:
                self._skip -= 1
                return
            self.event = event
            self._done.set()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    @property
    def outcome(self) -> str | None:
        return None if self.event is None else self.event.get(F.OUTCOME)

    @property
    def reason(self) -> str | None:
        return None if self.event is None else self.event.get(F.REASON)

    def wait(self, timeout: float | None = None) -> str:
        """Block until the outcome (``holding``, ``failed``, ``timeout``, ``aborted``) arrives.

        Raises :class:`RequestTimeout` if it has not arrived within ``timeout`` [s].
        """
        if not self._done.wait(timeout):
            raise RequestTimeout(f"request {self.request}: no outcome within {timeout} s")
        return self.outcome  # type: ignore[return-value]


class Gripper:
    """A connection to one seagripd (keys ``seagrip/<id>/...``). Use as a context manager."""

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
        self._config = config or client_config(
            connect, config_file=config_file, user=user, password=password
        )
        self._session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self._state: dict[str, Any] | None = None
        self._state_cond = threading.Condition(self._lock)
        self._callbacks: list[StateCallback] = []
        self._handles: dict[int, list[GraspHandle]] = {}
        self._request_events: dict[int, list[dict[str, Any]]] = {}  # per request id, bounded
        self.events: deque[dict[str, Any]] = deque(maxlen=1024)  # recent events

    # --- lifecycle ----------------------------------------------------------------------------
    def open(self) -> Gripper:
        if self._session is not None:
            return self
        try:
            self._session = zenoh.open(self._config)
        except zenoh.ZError as exc:
            raise NotConnected(f"cannot open a zenoh session: {exc}") from None
        s = self._session
        self._sub_state = s.declare_subscriber(protocol.key(self.id, Key.STATE), self._on_state)
        self._sub_event = s.declare_subscriber(protocol.key(self.id, Key.EVENT), self._on_event)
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
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise NotConnected("the Gripper is not open (use it as a context manager)")
        return self._session

    # --- subscriptions ------------------------------------------------------------------------
    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            state = protocol.decode(sample.payload.to_bytes())
        except RequestRejected:
            return
        with self._state_cond:
            self._state = state
            self._state_cond.notify_all()
            callbacks = list(self._callbacks)
        for callback in callbacks:
            callback(state)

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = protocol.decode(sample.payload.to_bytes())
        except RequestRejected:
            return
        self.events.append(event)
        request = event.get(F.REQUEST)
        with self._lock:
            handles = list(self._handles.get(request, ())) if request is not None else []
            if request is not None:
                self._request_events.setdefault(request, []).append(event)
                while len(self._request_events) > 64:
                    self._request_events.pop(next(iter(self._request_events)))
        for handle in handles:
            handle._on_event(event)

    def state(self, timeout: float | None = None) -> dict[str, Any]:
        """The latest state map (waits up to ``timeout`` [s] for the first one)."""
        timeout = self.timeout if timeout is None else timeout
        with self._state_cond:
            if self._state is None and not self._state_cond.wait_for(
                lambda: self._state is not None, timeout
            ):
                raise RequestTimeout(f"no state from seagrip/{self.id} within {timeout} s")
            return self._state  # type: ignore[return-value]

    def wait_state(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float | None = None
    ) -> dict[str, Any]:
        """Block until a state satisfies ``predicate``; returns that state."""
        timeout = self.timeout if timeout is None else timeout
        with self._state_cond:
            ok = self._state_cond.wait_for(
                lambda: self._state is not None and predicate(self._state), timeout
            )
            if not ok:
                raise RequestTimeout(f"state condition not met within {timeout} s")
            return self._state  # type: ignore[return-value]

    def subscribe(self, callback: StateCallback) -> Callable[[], None]:
        """Call ``callback(state)`` for every state; returns a function that unsubscribes.

        Callbacks run on a zenoh thread, once per control tick: keep them short.
        """
        with self._lock:
            self._callbacks.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._callbacks:
                    self._callbacks.remove(callback)

        return unsubscribe

    # --- queries ------------------------------------------------------------------------------
    def _query(self, key: str, payload: bytes | None, timeout: float | None) -> dict[str, Any]:
        timeout = self.timeout if timeout is None else timeout
        replies = self.session.get(key, payload=payload, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                return protocol.decode(reply.ok.payload.to_bytes())
            raise RequestRejected(Code.TRANSPORT, reply.err.payload.to_string())
        raise RequestTimeout(f"no reply from {key} within {timeout} s")

    def request(
        self, verb: str, fields: dict[str, Any] | None = None, timeout: float | None = None
    ) -> dict[str, Any]:
        """Send ``verb`` with ``fields``; return the ok reply or raise :class:`RequestRejected`."""
        reply = self._query(protocol.cmd_key(self.id, verb), protocol.encode(fields or {}), timeout)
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
    def grasp(
        self,
        type: str = "fingertip",  # noqa: A002 - wire field name
        controller: str = "mimo",
        ratio: float = 0.5,
        torque: float | None = None,
        distal_angle: float = 0.0,
        timeout: float | None = None,
    ) -> GraspHandle:
        """Start a grasp; ``torque`` [N*m] or None, ``distal_angle`` [rad]. Returns a handle.

        The request is checked here first, by the validators the daemon uses, so a bad field
        raises :class:`RequestRejected` without a round trip."""
        request = GraspRequest(type, controller, ratio, torque, distal_angle)
        reply = self.request(Verb.GRASP, request.to_fields(), timeout)
        return self._handle(reply, skip=0)

    def _handle(self, reply: dict[str, Any], skip: int) -> GraspHandle:
        request = reply[F.REQUEST]
        handle = GraspHandle(request, reply, skip)
        with self._lock:
            self._handles.setdefault(request, []).append(handle)
            early = list(self._request_events.get(request, ()))
        for event in early:  # events published before the reply reached us
            handle._on_event(event)
        return handle

    def _outcomes_seen(self, request: int | None) -> int:
        with self._lock:
            return sum(
                1
                for e in self._request_events.get(request, ())
                if e.get(F.KIND) == EventKind.GRASP_DONE
            )

    def transition(self, ratio: float = 0.5, timeout: float | None = None) -> GraspHandle:
        """Fingertip -> enveloping grasp with distal/proximal torque ratio ``ratio``.

        Returns a handle whose ``wait()`` gives the transition's outcome (``holding`` once the
        enveloping grasp settles).
        """
        state = self._state or {}
        before = self._outcomes_seen(state.get(F.REQUEST))
        request = TransitionRequest(ratio)
        reply = self.request(Verb.TRANSITION, request.to_fields(), timeout)
        if reply.get(F.REQUEST) != state.get(F.REQUEST):
            before = self._outcomes_seen(reply.get(F.REQUEST))
        return self._handle(reply, skip=before)

    def release(self, timeout: float | None = None) -> dict[str, Any]:
        return self.request(Verb.RELEASE, {}, timeout)

    def stop(self, timeout: float | None = None) -> dict[str, Any]:
        """E-stop: every motor holds its measured angle from the next tick."""
        return self.request(Verb.STOP, {}, timeout)

    def clear_fault(self, timeout: float | None = None) -> dict[str, Any]:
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
        fields: dict[str, Any] = {F.SETPOINTS.value: list(setpoints)}
        if modes is not None:
            fields[F.MODES.value] = list(modes)
        if lease is not None:
            fields[F.LEASE.value] = lease
        return self.request(Verb.SEA, fields, timeout)

    def wait_phase(self, phase: str, timeout: float | None = None) -> dict[str, Any]:
        return self.wait_state(lambda s: s.get(F.PHASE) == phase, timeout)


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
