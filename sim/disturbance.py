"""The disturbance stage: how much external load a held grasp takes, direction by direction.

After the hold, with the controller still running, the held object is pushed by a slowly ramped
external load through its centre (MuJoCo's ``xfrc_applied`` on the object body, world frame).
Each direction is a rerun from the same held state: the trial's state at the end of its hold
(the MuJoCo data, the driver's sensing and actuation state and the supervisor's) is saved once
and restored for every direction, so the trial itself is not run again. Directions
(:data:`DIRECTIONS`):

* ``pullout``: a force along the fingers, away from the palm (+y);
* ``lateral+`` / ``lateral-``: a force across the fingers, toward finger 2 (+x) and finger 1;
* ``torque+`` / ``torque-``: a torque about the grasp plane's normal (+z and -z).

Per direction the ramp runs until the object is lost or the load reaches its limit, and two
loads are recorded: where the object has *moved* ``moved_mm`` from its held place (``moved_deg``
of yaw for a torque), and where it is *lost*: it touches no finger for ``contact_gap_s``, the
hand leaves ``hold``, or it has moved ``lost_mm`` (``lost_deg``). A threshold not reached by the
limit is recorded at the limit (a lower bound). A trial's figures (:data:`METRICS`) take the
weaker of the two ways where a direction has two.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.shell import run_for
from seagrip.controllers.vocabulary import Phase
from seagrip.drivers.mujoco.scene import OBJECT_BODY

from .scoring import ScoringConfig, finger_contacts

METRICS: tuple[str, ...] = (
    "pullout_loss_N",
    "lateral_5mm_N",
    "lateral_loss_N",
    "torque_5deg_Nm",
    "torque_loss_Nm",
)
"""A trial's disturbance figures (``trials.csv`` columns, ``summary.json`` keys)."""

DIRECTIONS: dict[str, tuple[int, float]] = {
    "pullout": (1, 1.0),  # (index in xfrc_applied's [fx, fy, fz, tx, ty, tz], sign)
    "lateral+": (0, 1.0),
    "lateral-": (0, -1.0),
    "torque+": (5, 1.0),
    "torque-": (5, -1.0),
}


@dataclass(frozen=True)
class DisturbanceConfig:
    """The ``[disturbance]`` table: ramps, limits and thresholds (SI units unless named)."""

    force_rate: float = 1.0  # [N/s] ramp of the pull-out and lateral forces
    torque_rate: float = 0.05  # [N*m/s] ramp of the torque about the grasp plane's normal
    max_force: float = 20.0  # [N] a force ramp stops here (a lower bound is recorded)
    max_torque: float = 0.4  # [N*m] a torque ramp stops here
    moved_mm: float = 5.0  # [mm] the object has moved: its centre this far from where it was held
    moved_deg: float = 5.0  # [deg] ... or turned this far under a torque
    lost_mm: float = 80.0  # [mm] the object is lost: this far from where it was held ...
    lost_deg: float = 90.0  # [deg] ... turned this far ...
    contact_gap_s: float = 0.04  # [s] ... or touching no finger for this long

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"disturbance.{f.name}", f"must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"disturbance.{f.name}", f"must be > 0, got {value}")
        if self.moved_mm >= self.lost_mm:
            raise ConfigError("disturbance.moved_mm", "must be below disturbance.lost_mm")
        if self.moved_deg >= self.lost_deg:
            raise ConfigError("disturbance.moved_deg", "must be below disturbance.lost_deg")

    @classmethod
    def from_mapping(cls, section: Any) -> DisturbanceConfig:
        """From a scenario's ``[disturbance]`` table; unknown keys are named."""
        if not isinstance(section, dict):
            raise ConfigError("disturbance", "must be a table")
        known = {f.name for f in fields(cls)}
        for key in section:
            if key not in known:
                raise ConfigError(f"disturbance.{key}", f"unknown key; valid: {sorted(known)}")
        return cls(**section)


@dataclass(frozen=True)
class Push:
    """One direction's outcome: the loads [N or N*m] at which the object moved and was lost
    (``None``: not within the limit, then recorded at the limit by :func:`disturb`)."""

    moved: float | None
    lost: float | None


@dataclass
class Held:
    """A trial at the end of its hold: its sim driver and supervisor, the time ``now`` [s] of
    its last tick, and the scoring thresholds (the contact force that counts)."""

    driver: Any
    supervisor: Any
    now: float
    scoring: ScoringConfig


def disturb(held: Held, config: DisturbanceConfig) -> dict[str, float]:
    """The disturbance figures (:data:`METRICS`) of a held trial; ``held`` is copied for each
    direction (:func:`held_copy`) and left as it is."""
    pushes: dict[str, Push] = {}
    for name in DIRECTIONS:
        # the second way of a direction need not ramp past the load at which the first was
        # lost: the weaker of the two is already known there
        first = pushes.get({"lateral-": "lateral+", "torque-": "torque+"}.get(name, ""))
        stop = None if first is None else first.lost
        pushes[name] = push(held_copy(held), name, config, stop)

    def at(p: Push, attr: str, limit: float) -> float:
        value = getattr(p, attr)
        return limit if value is None else value

    fmax, tmax = config.max_force, config.max_torque
    lateral = (pushes["lateral+"], pushes["lateral-"])
    torque = (pushes["torque+"], pushes["torque-"])
    return {
        "pullout_loss_N": at(pushes["pullout"], "lost", fmax),
        "lateral_5mm_N": min(at(p, "moved", fmax) for p in lateral),
        "lateral_loss_N": min(at(p, "lost", fmax) for p in lateral),
        "torque_5deg_Nm": min(at(p, "moved", tmax) for p in torque),
        "torque_loss_Nm": min(at(p, "lost", tmax) for p in torque),
    }


def held_copy(held: Held) -> Held:
    """A copy of the held trial to rerun from: its MuJoCo data, its driver and supervisor.

    A deep copy, with one repair: a driver that keeps numpy views into its ``MjData`` (fast
    paths of the tick) would otherwise keep views into a detached copy of the arrays; they are
    bound again to the copied ``MjData``'s own arrays."""
    twin = copy.deepcopy(held)
    data, twin_data = held.driver.mj_data, twin.driver.mj_data
    arrays = {}
    for name in dir(data):
        value = None if name.startswith("_") else getattr(data, name, None)
        if isinstance(value, np.ndarray) and value.size:
            arrays[(value.ctypes.data, value.shape)] = name
    for attr, value in vars(held.driver).items():
        if isinstance(value, np.ndarray) and value.size:
            field_name = arrays.get((value.ctypes.data, value.shape))
            if field_name is not None:
                setattr(twin.driver, attr, getattr(twin_data, field_name))
    return twin


def push(held: Held, direction: str, config: DisturbanceConfig, stop: float | None = None) -> Push:
    """Ramp the load of ``direction`` on the object of ``held`` (a copy of the held trial,
    ticked on through :func:`~seagrip.controllers.shell.run_for`) until it is lost or the load
    reaches its limit (or ``stop``, if lower)."""
    axis, sign = DIRECTIONS[direction]
    is_torque = axis >= 3
    rate = config.torque_rate if is_torque else config.force_rate
    limit = config.max_torque if is_torque else config.max_force
    if stop is not None:
        limit = min(limit, stop)
    body = mujoco.mj_name2id(held.driver.mj_model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    if body < 0:
        raise ConfigError("disturbance", "the scene has no object to push")
    ramp = _Ramp(held, body, axis, sign, rate, limit, config)
    period = held.driver.control_period
    run_for(held.supervisor, held.driver, limit / rate + 2 * period, held.now, until=ramp)
    return Push(ramp.moved, ramp.lost)


class _Ramp:
    """The ``until`` of a push: sets the load for the next tick and watches the object."""

    def __init__(self, held: Held, body: int, axis: int, sign: float, rate: float,
                 limit: float, config: DisturbanceConfig):  # fmt: skip
        self.evaluator, self.scoring, self.config = held.driver.evaluator, held.scoring, config
        self.force = held.driver.mj_data.xfrc_applied[body]
        self.axis, self.sign, self.limit = axis, sign, limit
        self.per_tick = rate * held.driver.control_period  # [N or N*m] the ramp's step
        self.is_torque = axis >= 3
        self.start = self.evaluator.object_pose().tolist()
        self.step = 1
        self.moved: float | None = None
        self.lost: float | None = None
        self.untouched = 0.0  # [s]
        self.period = held.driver.control_period
        self._apply()

    def _load(self) -> float:
        return min(self.limit, self.step * self.per_tick)

    def _apply(self) -> None:
        self.force[:] = 0.0
        self.force[self.axis] = self.sign * self._load()

    def __call__(self, out, now: float) -> bool:
        cfg, load = self.config, self._load()  # the load this tick ran under
        x0, y0, yaw0 = self.start
        x, y, yaw = self.evaluator.object_pose().tolist()
        shift = math.hypot(x - x0, y - y0) * 1000.0  # [mm]
        turn = abs(math.degrees(yaw - yaw0))
        moved = turn >= cfg.moved_deg if self.is_torque else shift >= cfg.moved_mm
        if self.moved is None and moved:
            self.moved = load
        touched = finger_contacts(self.evaluator, self.scoring.min_contact_force)
        touching = touched["finger1"] or touched["finger2"]
        self.untouched = 0.0 if touching else self.untouched + self.period
        if (
            self.untouched >= cfg.contact_gap_s
            or out.state.phase != Phase.HOLD
            or shift >= cfg.lost_mm
            or turn >= cfg.lost_deg
        ):
            self.lost = load
            if self.moved is None:
                self.moved = load  # lost before it had visibly moved: it moved at that load
            return True
        if load >= self.limit:
            return True
        self.step += 1
        self._apply()
        return False


__all__ = [
    "DIRECTIONS", "METRICS", "DisturbanceConfig", "Held", "Push", "disturb", "held_copy", "push",
]  # fmt: skip
