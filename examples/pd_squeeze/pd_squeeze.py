"""``pd_squeeze``: a squeeze controller for seagrip, packaged apart and registered as a plugin.

From the touch on, each tick (vectors ordered ``[p1, d1, p2, d2]``, SI units):

* the proximal joints squeeze: their torque target ramps from the torque measured at the touch to
  ``torque`` [N*m] over ``ramp_time`` [s];
* the distal joints get ``ratio`` times the proximal target, plus a PD law that pulls them back
  to the angle they touched at: ``stiffness * (q_touch - q) - damping * qd``. A fingertip that
  starts to roll or slide is pushed back, which keeps the grasp where it was made;
* each joint's torque target becomes a motor command through the spring (paper eq. 1):
  ``motor = pulley + tau / k`` (``k``: joint torque per rad of spring deflection), plus an
  integral of the torque error (gain ``ki`` [1/s]) that absorbs what the model misses.

Config (the ``[grasp.pd_squeeze]`` table of a scenario or of seagripd's config; every key
optional): ``torque`` [N*m], ``ratio`` [-], ``stiffness`` [N*m/rad], ``damping`` [N*m*s/rad],
``ki`` [1/s], ``ramp_time`` [s].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from seagrip.controllers.base import HandController, Proprioception
from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import GripperParams
from seagrip.controllers.sea import SeaModel

# key: (default, low, high) -- the accepted range, low excluded when it is 0 for gains that
# must act
DEFAULTS: dict[str, tuple[float, float, float]] = {
    "torque": (0.5, 0.0, 1.0),  # [N*m] proximal squeeze torque
    "ratio": (0.5, 0.0, 2.0),  # [-] distal / proximal torque
    "stiffness": (0.4, 0.0, 5.0),  # [N*m/rad] distal pull back to the touch angle
    "damping": (0.01, 0.0, 0.5),  # [N*m*s/rad] distal damping
    "ki": (12.0, 0.0, 100.0),  # [1/s] integral gain of the torque loops
    "ramp_time": (0.3, 0.0, 5.0),  # [s] the proximal torque's ramp
}
MUST_BE_POSITIVE = ("torque", "ratio", "ramp_time")
PROXIMAL, DISTAL = [0, 2], [1, 3]


class PdSqueeze(HandController):
    """The controller; ``settings`` as in :data:`DEFAULTS` (checked by :func:`make_controller`)."""

    def __init__(self, params: GripperParams, settings: Mapping[str, float]):
        self.settings = dict(settings)
        model = SeaModel(params)
        self._k = model.torque_per_deflection  # [N*m/rad] joint torque per spring deflection
        self._tau_max = np.array(params.max_joint_torque)  # [N*m]
        self._q_touch = np.zeros(4)  # [rad]
        self._tau_start = np.zeros(4)  # [N*m]
        self._integral = np.zeros(4)  # [rad] of motor command
        self._elapsed = 0.0  # [s] since the touch

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        # the tick's vectors are lists of four floats; this controller computes on arrays
        self._q_touch = np.array(sense.q)
        self._tau_start = np.clip(sense.tau, 0.0, None)
        self._elapsed = 0.0
        # bumpless: the first command is the one last sent
        self._integral = np.array(motor_cmd) - (np.array(sense.pulley) + self._tau_start / self._k)

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        q, qd, tau, pulley = (np.array(v) for v in (sense.q, sense.qd, sense.tau, sense.pulley))
        s = self.settings
        self._elapsed += dt
        ramp = min(self._elapsed / s["ramp_time"], 1.0)
        law = np.empty(4)
        law[PROXIMAL] = s["torque"]
        pd = s["stiffness"] * (self._q_touch[DISTAL] - q[DISTAL])
        pd -= s["damping"] * qd[DISTAL]
        law[DISTAL] = s["ratio"] * s["torque"] + pd
        target = self._tau_start + ramp * (law - self._tau_start)
        target = np.clip(target, 0.0, self._tau_max)  # a tendon only pulls
        self._integral += s["ki"] * (target - tau) / self._k * dt
        return (pulley + target / self._k + self._integral).tolist()


def make_controller(params: GripperParams, config: Mapping[str, Any]) -> PdSqueeze:
    """The factory seagrip calls (the entry point): ``config`` checked key by key."""
    settings = {key: default for key, (default, _, _) in DEFAULTS.items()}
    for key, value in config.items():
        if key not in DEFAULTS:
            raise ConfigError(key, f"unknown key; valid: {', '.join(DEFAULTS)}")
        _, low, high = DEFAULTS[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"must be a number, got {value!r}")
        if not (math.isfinite(value) and low <= value <= high) or (
            key in MUST_BE_POSITIVE and value == 0
        ):
            raise ConfigError(key, f"must be in [{low}, {high}], got {value!r}")
        settings[key] = float(value)
    return PdSqueeze(params, settings)
