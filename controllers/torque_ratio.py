"""Joint torque control: the fixed torque ratio baseline and enveloping grasps.

* :class:`JointTorqueController` puts chosen joints in SEA torque mode and ramps their setpoints
  to target joint torques [N*m]; the other actuators hold their last motor command.
* :class:`TorqueRatioController` is the paper's Fixed Torque Ratio Controller: every distal joint
  gets ``ratio`` times the proximal torque, whatever the configuration, which is what a
  tendon-pulley underactuated finger does. With a ratio of 0.5-1.0 it is also the enveloping
  grasp and the fingertip-to-enveloping transition.
* :class:`ProximalTorqueController` is the controller of the physically underactuated variant:
  torque control on the proximal SEAs only (one tendon per finger over both joint pulleys), no
  joint angle used.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .base import HandController, Proprioception
from .checks import finite
from .errors import ConfigError
from .sea import SeaModel
from .sea_modes import SeaGains, SeaMode, SeaModes
from .vocabulary import PROXIMAL


class JointTorqueController(HandController):
    """Joint torque control on the joints whose target is not ``None``.

    targets: joint torques [N*m] ordered ``[p1, d1, p2, d2]``; ``None`` holds that actuator's
    motor command. ramp_time: [s] the setpoints move linearly from the torques measured at
    :meth:`reset` (or from the previous setpoints after :meth:`set_targets`) to the targets.
    """

    def __init__(
        self,
        model: SeaModel,
        targets: Sequence[float | None],
        ramp_time: float = 0.3,
        sea_gains: SeaGains | None = None,
    ):
        if isinstance(targets, str | bytes) or len(targets) != 4:
            raise ConfigError("targets", f"expected 4 entries [N*m] or None, got {targets!r}")
        self.model = model
        self.ramp_time = finite("ramp_time", ramp_time)
        self.modes = SeaModes(model, sea_gains)
        self._active = [t is not None for t in targets]
        self._target = [  # [N*m]
            0.0 if t is None else finite(f"targets[{i}]", t) for i, t in enumerate(targets)
        ]
        self._start = list(self._target)  # [N*m]
        self._elapsed = 0.0
        self._started = False

    @property
    def targets(self) -> list[float]:
        """Target joint torques [N*m] (NaN where the actuator only holds its command)."""
        pairs = zip(self._target, self._active, strict=True)
        return [target if active else math.nan for target, active in pairs]

    @property
    def setpoints(self) -> list[float]:
        """Current (ramped) torque setpoints [N*m]."""
        return self._setpoints()

    def _setpoints(self) -> list[float]:
        ramp = self.ramp_time
        s = 1.0 if ramp <= 0 else min(self._elapsed / ramp, 1.0)
        return [a + s * (b - a) for a, b in zip(self._start, self._target, strict=True)]

    def set_targets(self, targets: Sequence[float | None]) -> None:
        """New targets, ramped from the current setpoints (bumpless)."""
        if isinstance(targets, str | bytes) or len(targets) != 4:
            raise ConfigError("targets", f"expected 4 entries [N*m] or None, got {targets!r}")
        now = self._setpoints()
        values = [None if t is None else finite(f"targets[{i}]", t) for i, t in enumerate(targets)]
        for i, t in enumerate(values):
            if t is not None:
                self._active[i] = True
                self._target[i] = t
        self._start = now
        self._elapsed = 0.0

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        self.modes.reset(motor_cmd)
        tau = sense.tau
        self._start = [
            tau[i] if active else target
            for i, (active, target) in enumerate(zip(self._active, self._target, strict=True))
        ]
        self._elapsed = 0.0
        for i in range(4):
            if self._active[i]:
                self.modes.set(i, SeaMode.TORQUE, self._start[i])
            else:
                self.modes.set(i, SeaMode.MOTOR_POSITION, float(motor_cmd[i]))
        self._started = True

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        if not self._started:
            raise ConfigError("sense", f"{type(self).__name__}.step before reset()")
        self._ramp(dt)
        return self.modes.step(sense, dt)

    def _ramp(self, dt: float) -> None:
        ramping = self._elapsed < self.ramp_time
        self._elapsed += dt
        if ramping:  # after the ramp the setpoints stay put
            for i, sp in enumerate(self._setpoints()):
                if self._active[i]:
                    self.modes.set(i, SeaMode.TORQUE, sp)


class TorqueRatioController(JointTorqueController):
    """Fixed torque ratio: ``tau_distal = ratio * tau_proximal`` on both fingers.

    proximal_torque: [N*m] target of both proximal joints; ratio: distal / proximal [-].
    start_at_ratio: the ramp starts from the measured torques with the larger of each finger's
    two lowered to the ratio (taking over from another controller, the ratio holds from the
    first tick); otherwise from the measured torques as they are.
    """

    def __init__(
        self,
        model: SeaModel,
        proximal_torque: float,
        ratio: float,
        ramp_time: float = 0.3,
        sea_gains: SeaGains | None = None,
        start_at_ratio: bool = False,
    ):
        self.proximal_torque = finite("proximal_torque", proximal_torque)
        self.ratio = finite("ratio", ratio)
        self.start_at_ratio = bool(start_at_ratio)
        super().__init__(model, ratio_targets(proximal_torque, ratio), ramp_time, sea_gains)

    def reset(self, sense: Proprioception, motor_cmd: Sequence[float]) -> None:
        super().reset(sense, motor_cmd)
        if not self.start_at_ratio:
            return
        for p, d in ((0, 1), (2, 3)):
            tau_p, tau_d = max(self._start[p], 0.0), max(self._start[d], 0.0)
            if tau_d < self.ratio * tau_p:
                tau_p = tau_d / self.ratio
            else:
                tau_d = self.ratio * tau_p
            self._start[p], self._start[d] = tau_p, tau_d
            self.modes.set(p, SeaMode.TORQUE, tau_p)
            self.modes.set(d, SeaMode.TORQUE, tau_d)

    def set_ratio(self, ratio: float, proximal_torque: float | None = None) -> None:
        """Change the ratio (and optionally the proximal torque) online, ramped."""
        if proximal_torque is not None:
            self.proximal_torque = finite("proximal_torque", proximal_torque)
        self.ratio = finite("ratio", ratio)
        self.set_targets(ratio_targets(self.proximal_torque, self.ratio))


class ProximalTorqueController(JointTorqueController):
    """Underactuated variant: torque control on p1 and p2 only; d1, d2 hold their commands.

    The distal torque is ``ratio * proximal`` by the pulley radii of the single tendon, not by
    control; no joint angle is used (in this gripper the pulley no longer measures one joint).
    """

    def __init__(
        self,
        model: SeaModel,
        proximal_torque: float,
        ramp_time: float = 0.3,
        sea_gains: SeaGains | None = None,
    ):
        targets: list[float | None] = [None] * 4
        for i in PROXIMAL:
            targets[i] = finite("proximal_torque", proximal_torque)
        super().__init__(model, targets, ramp_time, sea_gains)


def ratio_targets(proximal_torque: float, ratio: float) -> list[float]:
    """``[T, ratio*T, T, ratio*T]`` [N*m]."""
    t = finite("proximal_torque", proximal_torque)
    ratio = finite("ratio", ratio)
    return [t, ratio * t, t, ratio * t]
