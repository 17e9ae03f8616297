"""The typed messages of the client: :class:`State` (one control tick of
``seagrip/<id>/state``) and :class:`Event` (one of ``seagrip/<id>/event``), read by attribute in
SI units or, as the wire map they came as, by wire key (``state["q"]``)."""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from .protocol import F

__all__ = ["Event", "State"]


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
