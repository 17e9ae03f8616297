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
DISTAL = (False, True, False, True)  # [p1, d1, p2, d2]


class PdSqueeze(HandController):
    """The controller; ``settings`` as in :data:`DEFAULTS` (checked by :func:`make_controller`).

    Four values per vector: plain Python floats, as seagrip's tick itself computes (numpy's
    per-call overhead would cost more than the arithmetic)."""

    def __init__(self, params: GripperParams, settings: Mapping[str, float]):
        self.settings = dict(settings)
        model = SeaModel(params)
        # [N*m/rad] joint torque per rad of spring deflection, per joint
        self._k = [float(k) for k in model.torque_per_deflection]
        self._tau_max = [float(t) for t in params.max_joint_torque]  # [N*m]
        self._q_touch = [0.0] * 4  # [rad]
        self._tau_start = [0.0] * 4  # [N*m]
        self._integral = [0.0] * 4  # [rad] of motor command
        self._elapsed = 0.0  # [s] since the touch

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        self._q_touch = [float(q) for q in sense.q]
        self._tau_start = [max(float(t), 0.0) for t in sense.tau]
        self._elapsed = 0.0
        # bumpless: the first command is the one last sent
        self._integral = [
            float(motor_cmd[i]) - (float(sense.pulley[i]) + self._tau_start[i] / self._k[i])
            for i in range(4)
        ]

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        s = self.settings
        self._elapsed += dt
        ramp = min(self._elapsed / s["ramp_time"], 1.0)
        torque, ki = s["torque"], s["ki"]
        command = []
        for i in range(4):
            law = torque  # proximal
            if DISTAL[i]:  # the ratio, and the PD pull back to the touch angle
                law = s["ratio"] * torque + s["stiffness"] * (self._q_touch[i] - sense.q[i])
                law -= s["damping"] * sense.qd[i]
            start = self._tau_start[i]
            target = min(max(start + ramp * (law - start), 0.0), self._tau_max[i])  # tendons pull
            k = self._k[i]
            self._integral[i] += ki * (target - sense.tau[i]) / k * dt
            command.append(sense.pulley[i] + target / k + self._integral[i])
        return command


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
