"""What every controller sees and returns: the shared types of one control tick.

A controller is pure and deterministic: it gets a :class:`Proprioception` (what the SEAs measure,
already converted to joint space) and the tick length, and returns four motor position commands.
It never sees contacts, object poses or simulator internals.

The tick has one numeric representation: every vector is four Python floats ordered
``[p1, d1, p2, d2]`` (a tuple in a :class:`Reading`, lists elsewhere). With four values, plain
floats are several times cheaper than numpy arrays, whose per-call overhead would dominate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, NamedTuple

__all__ = [
    "DriverStatus",
    "HandController",
    "Proprioception",
    "ReadFailure",
    "Reading",
    "SequencerEvent",
]


class DriverStatus(NamedTuple):
    """Health of one reading."""

    ok: bool  # False when any actuator's reading is missing, stale or flagged by the device
    faults: tuple[str, ...] = ()  # human-readable, e.g. "d1: servo overload"
    stale: tuple[bool, bool, bool, bool] = (False, False, False, False)  # per actuator


HEALTHY = DriverStatus(ok=True)


class Reading(NamedTuple):
    """One sample of the four SEAs, ordered ``[p1, d1, p2, d2]``: what a driver measures."""

    t: float  # [s] monotonic time the sample was taken
    motor: tuple[float, float, float, float]  # [rad] servo output shaft angles
    pulley: tuple[float, float, float, float]  # [rad] pulley angles
    status: DriverStatus


class ReadFailure(NamedTuple):
    """A read that gave no sample.

    transient: a timeout after the bus driver's own retries (a bad reading: the command is held
    and only several in a row fault); otherwise the driver failed and the supervisor faults.
    """

    message: str
    transient: bool


class Proprioception(NamedTuple):
    """One tick of sensing, ordered ``[p1, d1, p2, d2]``, each vector a list of four floats
    (new lists every sample: a reader may keep them)."""

    t: float  # [s] monotonic time of the sample
    motor: list[float]  # [rad] servo output shaft angles
    pulley: list[float]  # [rad] pulley angles
    q: list[float]  # [rad] joint angles
    qd: list[float]  # [rad/s] joint velocities (filtered finite difference)
    tau: list[float]  # [N*m] joint torques measured through the springs


class SequencerEvent(NamedTuple):
    """Something the grasp sequencer saw during a tick; the supervisor passes it on as a
    :class:`~seagrip.controllers.outputs.SupervisorEvent` (published on
    ``seagrip/<id>/event``)."""

    kind: str  # "phase", "touch", "grasp_done", ...
    details: dict[str, Any]


class HandController(ABC):
    """A hand-level controller: proprioception in, motor position commands out."""

    @abstractmethod
    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        """Start from the current sensing and last motor command [rad] (bumpless start)."""

    @abstractmethod
    def step(self, sense: Proprioception, dt: float) -> list[float]:
        """One tick of length ``dt`` [s] (after :meth:`reset`); returns the four motor position
        commands [rad] as a new list."""
