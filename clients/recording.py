"""MCAP recordings of a gripper: the one writer of the daemon's flight recorder, ``seagrip
record`` and ``seagrip dump``.

A recording holds, per gripper id, the channels ``/seagrip/<id>/state`` and ``/seagrip/<id>/event``
(both always, messages or not) and ``/seagrip/<id>/stats`` when recorded live (``seagrip
record``; the flight recorder keeps no stats): every message is the wire map of
``docs/protocol.md`` as JSON (message encoding ``json``, schema encoding ``jsonschema``), so
Foxglove, the ``mcap`` CLI and any MCAP reader open it without seagrip's code. The log time of a
message is its ``t`` converted to the UNIX epoch [ns]; a ``seagrip`` metadata record names the
gripper, the reason (``fault``, ``dump``, ``record``) and the clock offset used.

Imports the standard library and ``mcap`` (a dependency of seagrip) only.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable, Mapping
from typing import IO, Any

from mcap.writer import CompressionType, Writer

PROFILE = ""  # plain JSON messages: no ROS profile
CHUNK_SIZE = 64 * 1024  # [bytes] of messages per compressed chunk
_VEC4 = {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}
_NULLABLE_NUMBER = {"type": ["number", "null"]}


def _object_schema(
    title: str, description: str, properties: dict[str, Any] | None = None
) -> dict[str, Any]:
    """A JSON schema of an object that may carry more fields than ``properties`` names."""
    schema: dict[str, Any] = {"title": title, "description": description, "type": "object"}
    if properties:
        schema["properties"] = properties
    schema["additionalProperties"] = True
    return schema


_POINT = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
_PERCENTILES = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("p50", "p99", "max")},
    "additionalProperties": True,
}


def _number(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _integer(description: str) -> dict[str, Any]:
    return {"type": "integer", "description": description}


STATE_SCHEMA: dict[str, Any] = {
    "title": "seagrip.State",
    "description": "One control tick of seagripd (docs/protocol.md, State); SI units, vectors "
    "[p1, d1, p2, d2]",
    "type": "object",
    "properties": {
        "v": _integer("protocol version (1)"),
        "seq": _integer("tick counter"),
        "t": _number("monotonic time of the tick [s]"),
        "phase": {
            "type": "string",
            "description": "idle, approach, squeeze, hold, transition, release, stopped, fault",
        },
        "controller": {"type": "string", "description": "who computes the motor commands"},
        "sea_modes": {"type": "array", "items": {"type": "string"}, "description": "per SEA"},
        "q": {**_VEC4, "description": "joint angles [rad]"},
        "qd": {**_VEC4, "description": "joint velocities [rad/s]"},
        "tau": {**_VEC4, "description": "joint torques [N*m]"},
        "motor": {**_VEC4, "description": "motor angles [rad]"},
        "pulley": {**_VEC4, "description": "pulley angles [rad]"},
        "cmd": {**_VEC4, "description": "motor commands [rad]"},
        "limited": {
            "type": "array",
            "items": {"type": "boolean"},
            "description": "a safety limit changed this actuator's command",
        },
        "lease": {**_NULLABLE_NUMBER, "description": "lease left on streamed setpoints [s]"},
        "request": {"type": ["integer", "null"], "description": "the grasp in progress"},
        "fault": {
            "type": ["object", "null"],
            "properties": {"code": {"type": "string"}, "message": {"type": "string"}},
            "description": "{code, message} in fault",
        },
        "grasped": {"type": "boolean", "description": "a grasp holds an object"},
        "aperture": _number("distance between the fingertip pads [m]"),
        "fingertips": {
            "type": "array",
            "items": _POINT,
            "minItems": 2,
            "maxItems": 2,
            "description": "[[x, y], [x, y]] of the pads in the palm frame [m]",
        },
        "grip_force": _number("estimated squeeze force between the pads [N]"),
    },
    "required": ["seq", "t", "phase", "q", "tau"],
    "additionalProperties": True,
}
EVENT_SCHEMA = _object_schema(
    "seagrip.Event",
    "A seagripd event (docs/protocol.md, Events): kind and its details as further fields",
    {
        "v": _integer("protocol version (1)"),
        "t": _number("monotonic time of the tick it happened in [s]"),
        "seq": _integer("that tick"),
        "kind": {
            "type": "string",
            "description": "started, request, phase, touch, grasp_done, estop, fault, "
            "fault_cleared, lease_expired, limit, object_lost, pose_reached, stalled, "
            "slow_loop, reset",
        },
        "request": {"type": ["integer", "null"], "description": "the request it belongs to"},
        "phase": {"type": "string", "description": "phase: the new phase"},
        "previous": {"type": "string", "description": "phase: the one before"},
        "outcome": {"type": "string", "description": "grasp_done: holding, failed, ..."},
        "reason": {"type": ["string", "null"], "description": "grasp_done, object_lost: why"},
        "stage": {"type": "string", "description": "grasp_done: grasp, transition or hold"},
        "q": {**_VEC4, "description": "touch: joint angles [rad]"},
        "tau": {**_VEC4, "description": "touch: joint torques [N*m]"},
        "aperture": _number("pose_reached: the aperture reached [m]"),
        "joints": {
            "type": "array",
            "items": {"type": "string"},
            "description": "stalled: the joints short of the pose",
        },
    },
)
EVENT_SCHEMA["required"] = ["kind", "t", "seq"]
STATS_SCHEMA = _object_schema(
    "seagrip.Stats",
    "seagripd loop statistics over the last window (docs/protocol.md, Stats)",
    {
        "v": _integer("protocol version (1)"),
        "t": _number("monotonic time [s]"),
        "rate_hz": _number("configured control rate [Hz]"),
        "measured_rate_hz": _number("1 / mean tick period over the window [Hz]"),
        "period_us": {**_PERCENTILES, "description": "tick-to-tick period [us]"},
        "exec_us": {**_PERCENTILES, "description": "tick start to driver write [us]"},
        "lateness_us": {**_PERCENTILES, "description": "start after the deadline [us]"},
        "overruns": _integer("ticks started after their deadline (since start)"),
        "missed": _integer("deadlines skipped (since start)"),
        "ticks": _integer("ticks run (since start)"),
        "window_s": _number("window length [s]"),
        "requests": _integer("requests applied (since start)"),
        "rejected": _integer("requests refused before the loop (since start)"),
        "dropped": _integer("telemetry messages dropped (since start)"),
        "stale_ticks": _integer("ticks run on the last good reading (since start)"),
        "bus": {"type": ["object", "null"], "description": "hardware bus counters"},
        "uptime_s": _number("time since the loop started [s]"),
        "phase": {"type": "string"},
    },
)
STATS_SCHEMA["required"] = ["rate_hz", "measured_rate_hz", "ticks"]
SCHEMAS = {"state": STATE_SCHEMA, "event": EVENT_SCHEMA, "stats": STATS_SCHEMA}


def topic(gripper_id: str, kind: str) -> str:
    """The channel of ``kind`` (state, event, stats): ``/seagrip/<id>/<kind>``."""
    return f"/seagrip/{gripper_id}/{kind}"


def epoch_offset() -> float:
    """Seconds to add to ``CLOCK_MONOTONIC`` for the UNIX epoch (now)."""
    return time.time() - time.monotonic()


def _plain(value: Any) -> Any:
    """JSON-safe: non-finite floats become null (JSON has no NaN)."""
    if isinstance(value, float) and (value != value or value in (float("inf"), float("-inf"))):
        return None
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


class RecordingWriter:
    """Writes one MCAP recording (zstd-compressed chunks). Not thread-safe; ``close()`` ends it.

    output: a path or a binary file. gripper_id: the ``<id>`` of the channels. reason: stored in
    the ``seagrip`` metadata. offset: seconds from ``t`` (monotonic) to the epoch. kinds: the
    channels registered at once (a recording has them even when no message came: an event
    channel without events); others are registered at their first message.
    """

    def __init__(
        self,
        output: str | IO[bytes],
        gripper_id: str,
        *,
        reason: str,
        offset: float | None = None,
        metadata: Mapping[str, str] | None = None,
        kinds: Iterable[str] = ("state", "event"),
    ):
        self._own = isinstance(output, str)
        self._file: IO[bytes] = open(output, "wb") if isinstance(output, str) else output  # noqa: SIM115
        self.gripper_id = gripper_id
        self.offset = epoch_offset() if offset is None else offset
        # small chunks: compressing one holds the GIL briefly (the daemon's loop shares it)
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="seagrip")
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        info = {"id": gripper_id, "reason": reason, "epoch_offset_s": repr(self.offset)}
        self._writer.add_metadata("seagrip", {**info, **(metadata or {})})
        self._closed = False
        for kind in kinds:  # every documented channel is there, messages or not
            self._channel(kind)

    def _channel(self, kind: str) -> int:
        channel = self._channels.get(kind)
        if channel is None:
            schema = self._writer.register_schema(
                name=SCHEMAS[kind]["title"],
                encoding="jsonschema",
                data=json.dumps(SCHEMAS[kind]).encode(),
            )
            channel = self._writer.register_channel(
                topic=topic(self.gripper_id, kind), message_encoding="json", schema_id=schema
            )
            self._channels[kind] = channel
            self._seq[kind] = 0
            self.counts[kind] = 0
        return channel

    def write(self, kind: str, message: Mapping[str, Any], t: float | None = None) -> None:
        """Add one wire map of ``kind`` (``state``, ``event``, ``stats``); ``t`` [s monotonic]
        defaults to the message's own ``t``."""
        channel = self._channel(kind)
        stamp = message.get("t") if t is None else t
        log_ns = int(
            ((stamp if isinstance(stamp, int | float) else time.monotonic()) + self.offset) * 1e9
        )
        try:
            data = json.dumps(message, allow_nan=False, separators=(",", ":"))
        except ValueError:
            data = json.dumps(_plain(dict(message)), separators=(",", ":"))
        self._seq[kind] += 1
        self.counts[kind] += 1
        self._writer.add_message(
            channel_id=channel,
            log_time=log_ns,
            publish_time=log_ns,
            data=data.encode(),
            sequence=self._seq[kind] & 0xFFFFFFFF,
        )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        if self._own:
            self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["RecordingWriter", "SCHEMAS", "epoch_offset", "topic"]
