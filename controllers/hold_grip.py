"""The grasp sequencer's hold: the squeeze stays where the grasp put it, and a grip that falls
anyway is announced (``grip_lost``)."""

from __future__ import annotations

from .base import Proprioception, SequencerEvent
from .hand_state import fingertips, grip_force
from .mimo import MimoController
from .vocabulary import EventKind, Phase


class HoldGrip:
    """The hold's part of :class:`~.sequencer.GraspSequencer` (a mixin on its state)."""

    def _begin_hold(self, sense: Proprioception) -> None:
        """Hold the squeeze where the grasp put it, and remember its grip force."""
        if isinstance(self._controller, MimoController) and self.config.hold_torque_gain > 0:
            self._controller.hold(self._sense, self.config.hold_torque_gain)
        self._hold_grip = self._grip_force(sense)
        self._grip_lost = False
        self._set_phase(Phase.HOLD)

    def _grip_force(self, sense: Proprioception) -> float:
        """[N] the squeeze between the pads, estimated from the measured joint torques (on the
        underactuated hand from the proximal torques, the distal ones being ratio x those)."""
        q, tau = self._joint_poses(sense)[0], list(sense.tau)
        return grip_force(self.params, q, tau, fingertips(self.params, q))

    def _watch_grip(self, sense: Proprioception) -> None:
        if self._grip_lost or self._hold_grip <= 0 or self._tick % 25:
            return
        now = self._grip_force(sense)
        if now < self.config.grip_lost_fraction * self._hold_grip:
            self._grip_lost = True
            details = {"t": self._t, "grip_force": now, "hold_grip_force": self._hold_grip}
            self._events.append(SequencerEvent(EventKind.GRIP_LOST, details))
