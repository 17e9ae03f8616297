"""The daemon's log, one line per thing an operator looks for in the journal: every request
accepted or refused, every grasp outcome, fault, recovery, lost object, stall and lease expiry,
and the shutdown. Lines go to the ``seagripd`` logger (stderr, so journald under systemd)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Iterable

from seagrip.controllers.outputs import SupervisorEvent
from seagrip.controllers.vocabulary import EventKind

log = logging.getLogger("seagripd")

_QUIET = ("phase", "touch", "limit", "started", "pose_reached")  # in the event stream only


def events(batch: Iterable[SupervisorEvent]) -> None:
    """Log the events of one tick that belong in the journal."""
    for event in batch:
        if event.kind in _QUIET:
            continue
        details = event.details
        rid = "" if event.request is None else f" #{event.request}"
        if event.kind == EventKind.REQUEST:
            fields = ", ".join(f"{k}={v}" for k, v in details.items() if k != "verb")
            log.info("request%s %s %s", rid, details.get("verb"), fields)
        elif event.kind == EventKind.GRASP_DONE:
            reason = details.get("reason")
            log.info(
                "grasp%s %s: %s%s",
                rid,
                details.get("stage", "grasp"),
                details.get("outcome"),
                f" ({reason})" if reason else "",
            )
        elif event.kind == EventKind.FAULT:
            log.error("fault: %s: %s", details.get("code"), details.get("message"))
        elif event.kind == EventKind.FAULT_CLEARED:
            cleared = details.get("cleared") or {}
            log.warning("recovered%s: cleared %s", rid, cleared.get("code", "e-stop"))
        elif event.kind == EventKind.ESTOP:
            log.warning("e-stop%s: every motor held where it is", rid)
        elif event.kind == EventKind.OBJECT_LOST:
            log.warning("object lost%s: %s", rid, details.get("reason"))
        elif event.kind == EventKind.STALLED:
            log.warning("stalled%s: %s short of the pose", rid, ",".join(details.get("joints", ())))
        elif event.kind == EventKind.LEASE_EXPIRED:
            log.info("lease expired: %s setpoints dropped, back to open", details.get("controller"))
        else:
            log.info("%s%s %s", event.kind, rid, dict(details))


REFUSAL_BURST = 5  # refusals logged one by one in a burst ...
REFUSAL_LINES_PER_S = 0.5  # ... and this many per second after it; the others are counted
REFUSAL_WINDOW_S = 1.0  # [s] the counted ones: one summary line per window at most


class RefusalLog:
    """Refused requests in the log without flooding it: a token bucket lets
    :data:`REFUSAL_BURST` refusals through one line each, then :data:`REFUSAL_LINES_PER_S`; the
    others get one summary line per :data:`REFUSAL_WINDOW_S` window (how many, by verb and
    code). Thread-safe: the zenoh threads, the ROS 2 thread and the loop refuse requests."""

    def __init__(
        self,
        burst: int = REFUSAL_BURST,
        lines_per_s: float = REFUSAL_LINES_PER_S,
        window_s: float = REFUSAL_WINDOW_S,
    ):
        self.burst = burst
        self.lines_per_s = lines_per_s
        self.window_s = window_s
        self._lock = threading.Lock()
        self._start = -math.inf
        self._tokens = float(burst)
        self._filled = time.monotonic()
        self._counted: Counter[tuple[str, str]] = Counter()
        self.summarised = 0  # refusals that got no line of their own, since start

    def refused(self, verb: str, code: str | None, message: str | None) -> None:
        now = time.monotonic()
        with self._lock:
            summary = self._roll(now)
            self._tokens = min(self.burst, self._tokens + (now - self._filled) * self.lines_per_s)
            self._filled = now
            if self._tokens >= 1.0:
                self._tokens -= 1.0
                line = (verb, code, message)
            else:
                self._counted[(str(verb), str(code))] += 1
                self.summarised += 1
                line = None
        if summary:
            log.info("%s", summary)
        if line is not None:
            log.info("refused %s: %s: %s", *line)

    def flush(self) -> None:
        """Log the summary of a window that has ended (the loop calls this once a second)."""
        with self._lock:
            summary = self._roll(time.monotonic())
        if summary:
            log.info("%s", summary)

    def _roll(self, now: float) -> str:
        if now - self._start < self.window_s:
            return ""
        counted, span = self._counted, now - self._start
        self._start, self._counted = now, Counter()
        if not counted:
            return ""
        kinds = ", ".join(f"{verb} {code} x{n}" for (verb, code), n in counted.most_common(8))
        more = "" if len(counted) <= 8 else f", and {len(counted) - 8} more kinds"
        return (
            f"refused {sum(counted.values())} more requests in the last {min(span, 99):.1f} s "
            f"(not logged one by one): {kinds}{more}"
        )


REFUSALS = RefusalLog()
"""The daemon's one refusal log (the zenoh service and the loop)."""


def refused(verb: str, code: str | None, message: str | None) -> None:
    """A request refused (by the zenoh service or the supervisor)."""
    REFUSALS.refused(verb, code, message)


def stopping(phase: str, why: str) -> None:
    log.info("stopping%s in phase %s", f" on {why}" if why else "", phase)
