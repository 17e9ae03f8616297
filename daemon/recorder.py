"""The flight recorder of seagripd: every tick's state and every event of the last
``recorder.seconds`` in memory, served as MCAP on ``seagrip/<id>/recorder`` and written to
``recorder.dir`` by itself on every fault.

The loop only appends (:meth:`FlightRecorder.append`: one ``deque.append`` of objects it has
already built). The recorder thread drains that inbox every few tens of milliseconds into a
bounded ring of compact msgpack records (no Python containers kept alive per tick, so the
garbage collector has nothing more to scan), answers dump queries and writes fault recordings:
all encoding (msgpack, JSON, MCAP, zstd) happens there, never in the loop.

The directory is checked when the recorder starts (its state is in ``info`` and ``stats``:
:attr:`FlightRecorder.dir_state`), temporary files that a killed daemon or a full disk left
behind are removed then and after every failed write, and a fault recording that cannot be
written is an event clients see (``recorder_failed``, with the directory and why), besides the
log line.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import msgpack
import zenoh

from seagrip.clients import protocol
from seagrip.clients.protocol import Code, EventKind, F
from seagrip.clients.recording import RecordingWriter, epoch_offset
from seagrip.controllers.errors import RequestRejected
from seagrip.controllers.outputs import GripperState
from seagrip.controllers.vocabulary import shown

from .ecosystem_config import RecorderConfig

log = logging.getLogger("seagripd.recorder")

RECORDER_KEY = "recorder"  # seagrip/<id>/recorder
DRAIN_PERIOD = 0.05  # [s] recorder thread wake-up
MAX_EVENTS = 100_000  # events kept (also bounded by time)
_FIELDS = GripperState._fields


class FlightRecorder:
    """The ring of the last ``cfg.seconds`` of states and events, and its thread.

    gripper_id: the ``<id>``; rate_hz: the control rate (sizes the ring); metadata: strings
    stored in every recording's ``seagrip`` metadata (driver, version, ...).
    """

    def __init__(
        self,
        gripper_id: str,
        cfg: RecorderConfig,
        rate_hz: float,
        metadata: dict[str, str] | None = None,
        complete_state: Callable[[dict[str, Any]], None] | None = None,
    ):
        """complete_state: adds the derived fields (aperture, grip force, ...) to each state map
        when a recording is written."""
        self._complete_state = complete_state
        self.gripper_id = gripper_id
        self.cfg = cfg
        self.capacity = math.ceil(cfg.seconds * rate_hz) + 1
        self.metadata = dict(metadata or {})
        self._inbox: deque[tuple[GripperState, Sequence[dict[str, Any]]]] = deque()
        self._states: deque[tuple[float, bytes]] = deque(maxlen=self.capacity)
        self._events: deque[tuple[float, dict[str, Any]]] = deque(maxlen=MAX_EVENTS)
        self._lock = threading.Lock()  # the rings: recorder thread vs. in-process dump()
        self._queries: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._wake = threading.Event()
        self._stop = False
        self._thread: threading.Thread | None = None
        self._queryable: Any = None
        self._fault_due: list[tuple[float, dict[str, Any]]] = []  # (monotonic deadline, event)
        self.offset = epoch_offset()
        self.written: list[Path] = []  # fault recordings written
        self.failed = 0  # fault recordings that could not be written
        self.dir_state = "unchecked"  # "ok" or "unusable: why" (see check_directory)
        self.on_failure: Callable[[dict[str, Any]], None] | None = None  # gets the event map
        self._last_seq = 0

    # --- from the loop ------------------------------------------------------------------------
    def append(self, state: GripperState, events: Sequence[dict[str, Any]] = ()) -> None:
        """Record one tick (cheap: one append; the recorder thread does the rest)."""
        self._inbox.append((state, events))

    # --- lifecycle ----------------------------------------------------------------------------
    def check_directory(self) -> str:
        """Create the directory if needed, remove the temporary files a failed write left, and
        say whether fault recordings can be written there (:attr:`dir_state`)."""
        from .preflight import recorder_directory_state

        directory = self.cfg.directory()
        self.dir_state = recorder_directory_state(directory)
        if self.dir_state == "ok":
            self._remove_temporaries(directory)
        else:
            log.warning("flight recorder: %s: fault recordings cannot be written", self.dir_state)
        return self.dir_state

    def _remove_temporaries(self, directory: Path) -> None:
        for tmp in directory.glob(f"{self.gripper_id}-*-fault.mcap.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()

    def describe(self) -> dict[str, Any]:
        """What ``info`` and ``stats`` say of the recorder."""
        return {
            "dir": str(self.cfg.directory()),
            "dir_state": self.dir_state,
            "written": len(self.written),
            "failed": self.failed,
        }

    def start(self, session: zenoh.Session | None = None) -> None:
        """Check the directory, start the recorder thread; with a session, declare
        ``seagrip/<id>/recorder``."""
        self.check_directory()
        if session is not None:
            self._queryable = session.declare_queryable(
                protocol.key(self.gripper_id, RECORDER_KEY), self._queries.put
            )
        self._thread = threading.Thread(target=self._run, name="seagripd-recorder", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Write a pending fault recording, stop the thread, undeclare the queryable."""
        self._stop = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        if self._queryable is not None:
            with contextlib.suppress(zenoh.ZError):
                self._queryable.undeclare()
            self._queryable = None

    # --- the recorder thread --------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            self._wake.wait(DRAIN_PERIOD)
            self._wake.clear()
            try:
                self.drain()
                while True:
                    try:
                        query = self._queries.get_nowait()
                    except queue.Empty:
                        break
                    self._answer(query)
                now = time.monotonic()
                due = [f for f in self._fault_due if f[0] <= now or self._stop]
                for item in due:
                    self._fault_due.remove(item)
                    self.write_fault_recording(item[1])
            except Exception:  # the recorder must never take the daemon down
                log.exception("flight recorder")
            if self._stop:
                return

    def drain(self) -> int:
        """Move what the loop appended into the rings; the number of ticks moved."""
        moved = 0
        inbox = self._inbox
        pack = msgpack.packb
        while inbox:
            state, events = inbox.popleft()
            self._last_seq = state.seq
            record = (state.t, pack(state))
            with self._lock:
                self._states.append(record)
                for event in events:
                    self._events.append((event.get(F.T.value, state.t), event))
                oldest = self._states[0][0]
                while self._events and self._events[0][0] < oldest:  # older than any state
                    self._events.popleft()
            for event in events:
                if event.get(F.KIND.value) == EventKind.FAULT and self.cfg.on_fault:
                    self._fault_due.append((time.monotonic() + self.cfg.fault_post_s, event))
            moved += 1
        return moved

    # --- dumps --------------------------------------------------------------------------------
    def dump(self, last_s: float | None = None, *, reason: str = "dump") -> tuple[bytes, dict]:
        """The last ``last_s`` [s] (default: everything held) as an MCAP recording, and a
        summary ``{states, events, first_seq, last_seq, seconds}``."""
        with self._lock:
            states = list(self._states)
            events = list(self._events)
        if last_s is not None and states:
            t0 = states[-1][0] - last_s
            states = [s for s in states if s[0] >= t0]
            events = [e for e in events if e[0] >= t0]
        elif states:
            events = [e for e in events if e[0] >= states[0][0]]
        buf = io.BytesIO()
        writer = RecordingWriter(
            buf, self.gripper_id, reason=reason, offset=self.offset, metadata=self.metadata
        )
        unpack = msgpack.unpackb
        first = last = None
        i = 0
        for t, packed in states:
            while i < len(events) and events[i][0] <= t:
                writer.write("event", events[i][1])
                i += 1
            message = dict(zip(_FIELDS, unpack(packed), strict=False))
            if self._complete_state is not None:
                self._complete_state(message)
            writer.write("state", message, t)
            seq = message.get("seq")
            first = seq if first is None else first
            last = seq
        for _, event in events[i:]:
            writer.write("event", event)
        writer.close()
        summary = {
            "states": len(states),
            "events": len(events),
            "first_seq": first,
            "last_seq": last,
            "seconds": (states[-1][0] - states[0][0]) if len(states) > 1 else 0.0,
        }
        return buf.getvalue(), summary

    def _answer(self, query: zenoh.Query) -> None:
        key = protocol.key(self.gripper_id, RECORDER_KEY)
        try:
            last_s = _parse_dump_request(query)
            data, summary = self.dump(last_s)
            reply = protocol.ok_reply(format="mcap", data=data, **summary)
        except RequestRejected as exc:
            reply = protocol.error_reply(exc.code, exc.message)
        try:
            query.reply(
                key, protocol.encode(reply), congestion_control=zenoh.CongestionControl.DROP
            )
        finally:
            query.drop()

    def write_fault_recording(self, event: dict[str, Any]) -> Path | None:
        """Write the ring to ``<dir>/<id>-<UTC time>-fault.mcap`` (atomically: a temporary file
        renamed); the path, or None when the directory cannot be written (logged)."""
        directory = self.cfg.directory()
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        path = directory / f"{self.gripper_id}-{stamp}-fault.mcap"
        tmp = path.with_suffix(".mcap.tmp")
        try:
            directory.mkdir(parents=True, exist_ok=True)
            data, summary = self.dump(reason="fault")
            tmp.write_bytes(data)
            os.replace(tmp, path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                tmp.unlink()  # a full disk must not stay full of halves
            self._failed(directory, exc)
            return None
        self.dir_state = "ok"
        self.written.append(path)
        log.warning(
            "fault %s: flight recording %s (%d states, %.1f s)",
            event.get("code"), path, summary["states"], summary["seconds"],
        )  # fmt: skip
        self._prune(directory)
        return path

    def _failed(self, directory: Path, exc: OSError) -> None:
        self.failed += 1
        why = exc.strerror or str(exc)
        self.dir_state = f"unusable: {directory}: {why}"
        log.warning("fault recording not written to %s: %s", directory, exc)
        if self.on_failure is not None:
            self.on_failure(
                {
                    F.T.value: time.monotonic(),
                    F.SEQ.value: self._last_seq,
                    F.KIND.value: EventKind.RECORDER_FAILED.value,
                    F.REQUEST.value: None,
                    "dir": str(directory),
                    F.MESSAGE.value: f"fault recording not written: {why}",
                }
            )

    def _prune(self, directory: Path) -> None:
        if self.cfg.max_files <= 0:
            return
        files = sorted(directory.glob(f"{self.gripper_id}-*-fault.mcap"))
        for old in files[: max(0, len(files) - self.cfg.max_files)]:
            with contextlib.suppress(OSError):
                old.unlink()


def _parse_dump_request(query: zenoh.Query) -> float | None:
    """``last_s`` from the query's payload (a msgpack map ``{v: 1, last_s: S}``; empty = all)."""
    payload = query.payload
    if payload is not None and len(payload) > protocol.MAX_REQUEST_BYTES:
        raise RequestRejected(Code.TOO_LARGE, f"payload: over {protocol.MAX_REQUEST_BYTES} bytes")
    raw = None if payload is None else payload.to_bytes()
    if not raw:
        return None
    request = protocol.decode(raw, limits=protocol.REQUEST_LIMITS)
    unknown = set(request) - {"v", "last_s"}
    if unknown:
        raise RequestRejected(
            Code.UNKNOWN_FIELD, f"{shown(sorted(unknown)[0])}: the recorder takes last_s"
        )
    last_s = request.get("last_s")
    if last_s is None:
        return None
    if isinstance(last_s, bool) or not isinstance(last_s, int | float) or not math.isfinite(last_s):
        raise RequestRejected(Code.BAD_TYPE, f"last_s: expected a number, got {shown(last_s)}")
    if last_s <= 0:
        raise RequestRejected(Code.OUT_OF_RANGE, f"last_s: {last_s} must be > 0")
    return float(last_s)


__all__ = ["FlightRecorder", "RECORDER_KEY"]
