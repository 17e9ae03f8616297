"""The daemon's log, one line per thing an operator looks for in the journal: every request
accepted or refused, every grasp outcome, fault, recovery, lost object, stall and lease expiry,
and the shutdown. Lines go to the ``seagripd`` logger (stderr, so journald under systemd)."""

from __future__ import annotations

import logging
from collections.abc import Iterable

from seagrip.controllers.supervisor import SupervisorEvent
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


def refused(verb: str, code: str | None, message: str | None) -> None:
    """A request the supervisor refused."""
    log.info("refused %s: %s: %s", verb, code, message)


def stopping(phase: str, why: str) -> None:
    log.info("stopping%s in phase %s", f" on {why}" if why else "", phase)
