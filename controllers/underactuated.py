"""The physically underactuated variant of the gripper: the paper's second baseline."""

from __future__ import annotations

import numpy as np

from .base import Proprioception
from .params import GripperParams
from .sequencer import GraspConfig, GraspSequencer
from .vocabulary import RATIO, GraspRequest


class UnderactuatedGraspSequencer(GraspSequencer):
    """The same sequence on the physically underactuated variant (paper's second baseline).

    One tendon per finger runs over both joint pulleys, so the distal torque is
    ``ua_ratio x proximal`` by construction. Torque control on the proximal SEAs only; no joint
    angle is used (the pulley angle no longer measures one joint): the fingers count as stopped
    when the proximal pulleys stop, and the distal touch angle cannot be chosen.
    """

    uses_joint_angles = False

    def __init__(
        self,
        params: GripperParams,
        request: GraspRequest,
        ua_ratio: float,
        config: GraspConfig | None = None,
    ):
        self.ua_ratio = RATIO.check(ua_ratio, "ua_ratio")
        super().__init__(params, request, config)
        # one tendon over both joint pulleys: it is just slack with both joints open
        r_sea, r_p = params.sea.pulley_radius, params.proximal.pulley_radius
        taut = (r_p * params.proximal.lower + r_p * self.ua_ratio * params.distal.lower) / r_sea
        slack = self.config.open_slack
        self._open_cmd = [taut - slack, 0.0, taut - slack, 0.0]  # [rad]

        # the distal angles each finger's poses are sampled at [rad] (_joint_poses)
        lower, upper = params.distal.lower, params.distal.upper
        self._distal_samples = np.linspace(lower, upper, _POSE_SAMPLES).tolist()

    def _joint_poses(self, sense: Proprioception) -> list[list[float]]:
        """Every pose the hand may be at: a proximal pulley measures one finger's tendon, the
        sum ``q_p + ua_ratio * q_d`` [rad], not its two joints. Each finger's poses are that
        sum's split at :data:`_POSE_SAMPLES` distal angles across the distal range, with the
        proximal angle it leaves inside its own range; the hand's poses are their pairs."""
        p = self.params
        r = p.sea.pulley_radius / p.proximal.pulley_radius
        fingers = []
        for i in (0, 2):
            excursion = sense.pulley[i] * r  # [rad] q_p + ua_ratio * q_d
            poses = [
                (excursion - self.ua_ratio * qd, qd)
                for qd in self._distal_samples
                if p.proximal.lower <= excursion - self.ua_ratio * qd <= p.proximal.upper
            ]
            if not poses:  # outside every pose (noise at a limit): the nearest one
                qp = min(max(excursion, p.proximal.lower), p.proximal.upper)
                poses = [(qp, 0.0)]
            fingers.append(poses)
        return [[a[0], a[1], b[0], b[1]] for a in fingers[0] for b in fingers[1]]


_POSE_SAMPLES = 7
"""Distal angles per finger at which the underactuated hand's possible poses are sampled."""
