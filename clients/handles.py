"""Requests in progress: a handle per accepted request follows its events, and its ``wait()``
returns the request's :class:`Result` (one type for every handle): ``holding`` or not for a
grasp or transition, ``reached`` or ``stalled`` (the joints named) for a move or release,
``done`` for a reset. An e-stop or a fault that interrupts a request ends its wait with
:class:`RequestRejected`, the daemon's liveliness token going away with :class:`NotConnected`."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .errors import RequestRejected, RequestTimeout, SeagripError
from .messages import Event
from .protocol import Code, EventKind, F, Outcome, Phase, Verb

__all__ = [
    "ALREADY_OPEN",
    "DONE",
    "REACHED",
    "GraspHandle",
    "PoseHandle",
    "RequestHandle",
    "ResetHandle",
    "Result",
]

EventCallback = Callable[[Event], None]


REACHED = "reached"  # a move or release got to its pose
ALREADY_OPEN = "already_open"  # a release in idle: nothing to do
DONE = "done"  # a reset set the scene up


@dataclass(frozen=True, eq=False)
class Result:
    """What a request came to: every handle's ``wait()`` returns one.

    verb: ``grasp``, ``transition``, ``move``, ``release`` or ``reset``; request: its id (a
    transition carries its grasp's); outcome: ``holding``, ``failed``, ``timeout`` or ``aborted``
    for a grasp or transition, ``reached``, ``stalled`` or ``already_open`` for a move or
    release, ``done`` for a reset; ok: it did what was asked; code: None when ok, else
    ``not_holding`` or ``stalled`` (the code the CLI prints); reason: why a grasp did not hold;
    joints: the joints a ``stalled`` pose left short of it; aperture [m]: the aperture the pose
    reached (None: not known); event: the event that finished the request (None: nothing had to
    happen).

    It prints as its outcome and compares equal to it: ``handle.wait() == "holding"``.
    """

    verb: str
    request: int | None
    outcome: str
    ok: bool
    code: str | None = None
    reason: str | None = None
    joints: tuple[str, ...] = ()
    aperture: float | None = None
    event: Event | None = None

    def __str__(self) -> str:
        return self.outcome

    def __eq__(self, other: object) -> bool:
        if isinstance(other, str):
            return self.outcome == other
        if isinstance(other, Result):
            return (self.verb, self.request, self.outcome) == (
                other.verb,
                other.request,
                other.outcome,
            )
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.outcome)

    @property
    def message(self) -> str:
        """One line for people: the outcome and what explains it (mm, the joints named)."""
        what = self.outcome
        if self.reason:
            what += f" ({self.reason})"
        if self.joints:
            what += f": {', '.join(self.joints)} short of the pose"
        if self.aperture is not None:
            what += f", aperture {self.aperture * 1e3:.1f} mm"
        return what

    def to_dict(self) -> dict[str, Any]:
        """The JSON fields of the result (SI units)."""
        out: dict[str, Any] = {"request": self.request, "outcome": self.outcome}
        if self.reason is not None:
            out["reason"] = self.reason
        if self.joints:
            out["joints"] = list(self.joints)
        if self.aperture is not None:
            out["aperture"] = self.aperture
        out["event"] = None if self.event is None else self.event.to_dict()
        return out


StatsCallback = Callable[[dict[str, Any]], None]
# blocks until a state of at least that tick has arrived, or for at most that many seconds
StateSync = Callable[[int, float], None]
STATE_SYNC_S = 0.5  # [s] longest wait() waits for the state of its finishing event's tick


class RequestHandle:
    """An accepted request whose effect arrives later as an event: ``wait()`` blocks until it
    and returns its :class:`Result`.

    request: the id the events carry (None: the reply named none); reply: the daemon's reply
    map; events: every event of this request seen so far; event: the one that finished it.
    Finished by an event of a kind in ``done_kinds``; a phase change to ``stopped`` or ``fault``
    (or, for a pose, to a grasp) before that ends the wait with :class:`RequestRejected`.
    """

    done_kinds: tuple[str, ...] = ()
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
        self._state_sync: StateSync | None = None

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
        return event.kind in self.done_kinds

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

    def sync_states(self, state_sync: StateSync) -> None:
        """Have :meth:`wait` return only once the client holds a state at least as new as the
        finishing event (events and states travel on separate keys: an event can arrive
        before the state of its own tick)."""
        self._state_sync = state_sync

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

    def _result(self) -> Result:
        """The result once done (the finishing event is there)."""
        return Result(self.verb, self.request, DONE, True, event=self.event)

    @property
    def result(self) -> Result | None:
        """The :class:`Result` once the request is done (None before, or when it was
        interrupted)."""
        if not self._done.is_set() or (self.error is not None and self.event is None):
            return None
        return self._result()

    @property
    def outcome(self) -> str | None:
        """The result's outcome (None while in progress)."""
        result = self.result
        return None if result is None else result.outcome

    def wait(self, timeout: float | None = None) -> Result:
        """Block until the request is done (at most ``timeout`` [s]); returns its
        :class:`Result` (``ok`` False for a grasp that does not hold or a pose that stalled);
        by then the client's :meth:`~Gripper.state` is at least as new as the finishing event.
        Raises :class:`RequestTimeout`, :class:`RequestRejected` if a fault or an e-stop
        interrupted it, or :class:`NotConnected` if the daemon's liveliness token went away
        first."""
        if not self._done.wait(timeout):
            waited = "" if timeout is None else f" within {timeout:g} s"
            raise RequestTimeout(f"{self._what}: not done{waited}")
        result = self.result
        if result is None:
            raise self.error  # type: ignore[misc]
        if self.event is not None and self._state_sync is not None:
            self._state_sync(self.event.seq, STATE_SYNC_S)
        return result


class PoseHandle(RequestHandle):
    """A ``release`` or ``move``: done at the ``pose_reached`` event (the open controller reached
    its pose: outcome ``reached``), or at ``stalled`` (something stopped the fingers short of
    it: outcome ``stalled``, ``ok`` False, the joints named). ``already_open``: a release that
    had nothing to do (``wait()`` returns at once, outcome ``already_open``). ``aperture``
    [m]: the target a move actually uses (after clamping)."""

    done_kinds = (EventKind.POSE_REACHED, EventKind.STALLED)

    def __init__(self, verb: str, reply: dict[str, Any]):
        self.verb = str(verb)
        self.already_open = bool(reply.get(F.ALREADY_OPEN))
        self.aperture: float | None = reply.get(F.APERTURE)
        super().__init__(reply.get(F.REQUEST), reply, finished=self.already_open)

    @property
    def stalled(self) -> bool:
        """The fingers stopped short of the pose (an object in the way)."""
        return self.event is not None and self.event.kind == EventKind.STALLED

    def _result(self) -> Result:
        if self.already_open:
            return Result(self.verb, self.request, ALREADY_OPEN, True)
        event = self.event
        assert event is not None
        if event.kind == EventKind.STALLED:
            joints = tuple(str(j) for j in event.get(F.JOINTS) or ())
            return Result(
                self.verb, self.request, Code.STALLED.value, False, Code.STALLED.value,
                joints=joints, event=event,
            )  # fmt: skip
        return Result(
            self.verb, self.request, REACHED, True, aperture=event.get(F.APERTURE), event=event
        )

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
    """A ``reset`` of the simulated scene: done at the ``reset`` event (outcome ``done``)."""

    done_kinds = (EventKind.RESET,)
    verb = Verb.RESET.value

    def __init__(self, reply: dict[str, Any]):
        super().__init__(reply.get(F.REQUEST), reply)


class GraspHandle(RequestHandle):
    """A grasp (or a transition of it) in progress: done at its ``grasp_done`` event, whose
    ``outcome`` (``holding``, ``failed``, ``timeout``, ``aborted``) is the result's.

    ``skip``: how many ``grasp_done`` events of this request to pass over (a transition waits for
    the one after the grasp's own).
    """

    done_kinds = (EventKind.GRASP_DONE,)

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
    def reason(self) -> str | None:
        return None if self.event is None else self.event.get(F.REASON)

    def _result(self) -> Result:
        event = self.event
        assert event is not None
        outcome = str(event.get(F.OUTCOME))
        holding = outcome == Outcome.HOLDING
        return Result(
            self.verb, self.request, outcome, holding,
            None if holding else Code.NOT_HOLDING.value, reason=self.reason, event=event,
        )  # fmt: skip
