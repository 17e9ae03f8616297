"""The fingertip-to-enveloping transition of the grasp sequencer, with its re-grasp ratchet.

From ``hold`` (a fingertip grasp), joint torque control in stages, all in phase ``transition``:

1. **pull-in** at the top of the paper's ratio range (``transition_pull_ratio``, 1.0; never
   below the requested ratio) under a low proximal torque (``transition_pull_torque``): the
   distal joints out-pull the proximal ones, the distal links tilt until the contact normals
   point at the palm, and the object slides in between the opening proximal links; until the
   fingers stop, at most ``transition_pull_time``.
2. **re-grasp** (the ratchet), when the pull-in stopped with both proximal joints on their open
   stops: the fingers cannot draw the object further, and it is short of the proximal links, so
   a grasp at the requested ratio would push it back out. The hand opens, grasps the object
   again where it now is (the approach and touch of a fingertip grasp, then MIMO's squeeze) and
   pulls again, at most ``transition_regrasps`` times. Proprioception only: the stops are read
   from the joint angles.
3. **grasp** at the requested ratio (0.5-1.0 in the paper) and ``transition_torque``: the
   proximal links close onto the object.

Every stage starts from the measured torques with its ratio already holding (bumpless); the hand
settles back to ``hold``.
"""

from __future__ import annotations

import math

from .base import Proprioception
from .errors import InvalidPhase
from .mimo import MimoController
from .torque_ratio import TorqueRatioController
from .vocabulary import RATIO, Phase


class TransitionStages:
    """The transition's part of :class:`~.sequencer.GraspSequencer` (a mixin: it works on the
    sequencer's state, see the module docstring)."""

    def request_transition(self, ratio: float) -> None:
        """From ``hold``: joint torque control ending at distal = ``ratio`` x proximal, after a
        pull-in (and re-grasps) that bring the object onto the proximal links."""
        ratio = RATIO.check(ratio)
        self._require("request_transition", (Phase.HOLD,))
        if not self.uses_joint_angles:
            raise InvalidPhase("request_transition (underactuated gripper)", self.phase, ())
        self._ratio = float(ratio)
        self._regrasps_left = int(self.config.transition_regrasps)
        self._stages_left = self._pull_and_grasp()
        self._start_stage()
        self._stage = "transition"
        self._set_phase(Phase.TRANSITION, ratio=self._ratio)

    def _pull_and_grasp(self) -> list[tuple[float, float, float]]:
        """(ratio, proximal torque [N*m], longest time [s]) of the pull-in and the grasp."""
        cfg = self.config
        return [
            (max(self._ratio, cfg.transition_pull_ratio), cfg.transition_pull_torque,
             cfg.transition_pull_time),
            (self._ratio, cfg.transition_torque, math.inf),
        ]  # fmt: skip

    def _start_stage(self) -> None:
        """The next transition stage: its torque ratio controller, from the present torques."""
        ratio, torque, self._stage_time = self._stages_left.pop(0)
        cfg = self.config
        ctrl = TorqueRatioController(
            self.model, torque, ratio, cfg.torque_ramp_time, cfg.sea, start_at_ratio=True
        )
        self._start_controller(ctrl)
        self._phase_t = 0.0

    def _next_stage(self, sense: Proprioception) -> bool:
        """Transition: the stage that ran settled (or its time is up): start the next one, or
        a re-grasp after a pull-in that stopped on the open stops. False when none is left."""
        if not self._stages_left:
            return False
        pulled = len(self._stages_left) == 1 and not isinstance(self._controller, MimoController)
        if pulled and self._regrasps_left > 0 and self._on_open_stops(sense):
            self._begin_regrasp()
            return True
        self._start_stage()
        return True

    def _on_open_stops(self, sense: Proprioception) -> bool:
        """Both proximal joints at their open (lower) stop."""
        q = self._joint_poses(sense)[0]
        stop = self.params.proximal.lower + self.config.limit_margin
        return q[0] <= stop and q[2] <= stop

    def _begin_regrasp(self) -> None:
        self._regrasps_left -= 1
        self._regrasping = True
        self._controller = None
        self._release_at_open = 0.0
        self._phase_t = 0.0
        self._handler = TransitionStages._regrasp_open

    def _regrasp_open(self, sense: Proprioception, dt: float) -> list[float]:
        """The re-grasp's opening: to the open pose, then the approach again."""
        cmd = self._toward_open(dt)
        if self._release_at_open >= self.config.release_dwell:
            self._last_cmd = cmd
            self._begin_approach(self._sense, regrasp=True)
        return cmd

    def _regrasped(self) -> None:
        """The re-grasp touched the object again: MIMO squeezes, then pull-in and grasp."""
        self._regrasping = False
        self._stages_left = self._pull_and_grasp()
        self._stage_time = math.inf
        self._handler = type(self)._squeeze
        self._phase_t = 0.0
