"""The grasp sequencer's empty-hand verdict: the same test for every sequencer.

The hand is called empty only when the fingers have closed onto each other and the region the
palm and the links enclose has no room for the smallest object the gripper is specified for
(``GripperParams.smallest_object``; :func:`~.touch_geometry.could_hold`), in every pose the
measurements allow (:meth:`EmptyHandVerdict._joint_poses`: one pose for the fully actuated
hand; the underactuated one overrides it). Tips that meet in front of room for an object make
the approach probe (the sequencer's ``_probe``) instead of giving up.
"""

from __future__ import annotations

from .base import Proprioception
from .touch_geometry import could_hold, fingers_closed
from .vocabulary import GraspType, Phase


class EmptyHandVerdict:
    """The verdict's part of :class:`~.sequencer.GraspSequencer` (a mixin on its state)."""

    def _empty_hand(self, sense: Proprioception) -> bool:
        """Nothing can be in the hand: the fingers have closed onto each other and the region
        they enclose with the palm has no room for the smallest specified object
        (:meth:`_could_hold`). Judged every 10th tick, on proprioception only.

        Not judged once an enveloping grasp wraps its distal joints (there the fingertips may
        meet around the object), nor during a transition."""
        if self._tick % 10 or self.config.finger_gap_min == 0:
            return False
        enveloping = self.request.type is GraspType.ENVELOP
        if enveloping and (self._wrapping or self.phase is not Phase.APPROACH):
            return False
        if self._stage == "transition" and not self._regrasping:
            return False
        return not self._could_hold(sense, self.params.smallest_object)

    def _joint_poses(self, sense: Proprioception) -> list[list[float]]:
        """The joint angles [rad] the hand may be at, given what it measures: the pulley
        readings less the tendons' stretch under the measured torques (one pose)."""
        q, tau, k = sense.q, sense.tau, self._stretch
        # plain floats: the kinematics' scalar math is cheaper on them than on numpy scalars
        return [[q[0] - k[0] * tau[0], q[1] - k[1] * tau[1], q[2] - k[2] * tau[2],
                 q[3] - k[3] * tau[3]]]  # fmt: skip

    def _could_hold(self, sense: Proprioception, width: float) -> bool:
        """Whether an object ``width`` [m] wide could be in the hand in some pose that the
        measurements allow (:meth:`_joint_poses`; :func:`~.touch_geometry.could_hold`)."""
        gap = self.config.finger_gap_min
        return any(could_hold(self.params, q, width, gap) for q in self._joint_poses(sense))

    def _tips_meet(self, sense: Proprioception) -> bool:
        """The fingers touch each other in every pose the measurements allow."""
        gap = self.config.finger_gap_min
        return all(fingers_closed(self.params, q, gap) for q in self._joint_poses(sense))
