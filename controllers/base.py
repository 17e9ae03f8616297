"""What every controller sees and returns: the shared types of one control tick.

A controller is pure and deterministic: it gets a :class:`Proprioception` (what the SEAs measure,
already converted to joint space) and the tick length, and returns four motor position commands.
It never sees contacts, object poses or simulator internals.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np

__all__ = ["DriverStatus", "Event", "HandController", "Proprioception", "ReadFailure", "Reading"]


class DriverStatus(NamedTuple):
    """Health of one reading."""

    ok: bool  # False when any actuator's reading is missing, stale or flagged by the device
    faults: tuple[str, ...] = ()  # human-readable, e.g. "d1: servo overload"
    stale: tuple[bool, bool, bool, bool] = (False, False, False, False)  # per actuator


HEALTHY = DriverStatus(ok=True)


class Reading(NamedTuple):
    """One sample of the four SEAs, ordered ``[p1, d1, p2, d2]``: what a driver measures.

    ``motor`` and ``pulley`` are float arrays of shape (4,) (what ``Driver.read`` returns), or,
    from ``Driver.read_floats``, possibly tuples of four Python floats (the sim driver's form:
    the tick computes on floats)."""

    t: float  # [s] monotonic time the sample was taken
    motor: np.ndarray | tuple[float, float, float, float]  # [rad] servo output shaft angles
    pulley: np.ndarray | tuple[float, float, float, float]  # [rad] pulley angles
    status: DriverStatus


class ReadFailure(NamedTuple):
    """A read that gave no sample.

    transient: a timeout after the bus driver's own retries (a bad reading: the command is held
    and only several in a row fault); otherwise the driver failed and the supervisor faults.
    """

    message: str
    transient: bool


class Proprioception(NamedTuple):
    """One tick of sensing, ordered ``[p1, d1, p2, d2]``."""

    t: float  # [s] monotonic time of the sample
    motor: np.ndarray  # [rad] servo output shaft angles
    pulley: np.ndarray  # [rad] pulley angles
    q: np.ndarray  # [rad] joint angles
    qd: np.ndarray  # [rad/s] joint velocities (filtered finite difference)
    tau: np.ndarray  # [N*m] joint torques measured through the springs


class Event(NamedTuple):
    """Something that happened during a tick (published on ``seagrip/<id>/event``)."""

    kind: str  # "phase", "touch", "grasp_done", ...
    details: dict[str, Any]


class HandController(ABC):
    """A hand-level controller: proprioception in, motor position commands out."""

    @abstractmethod
    def reset(self, sense: Proprioception, motor_cmd: np.ndarray) -> None:
        """Start from the current sensing and last motor command (bumpless start)."""

    @abstractmethod
    def step(self, sense: Proprioception, dt: float) -> np.ndarray:
        """One tick of length ``dt`` [s]; returns motor position commands [rad] ``[4]``."""
