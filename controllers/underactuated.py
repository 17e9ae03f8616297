"""The physically underactuated variant of the gripper: the paper's second baseline."""

from __future__ import annotations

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
