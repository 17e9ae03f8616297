"""The grasp sequencer: approach and touch, squeeze, hold, transition, release.

A pure state machine over proprioception (joint angles and torques measured through the SEAs): the
daemon runs it tick by tick at its loop rate and the experiment runner runs the very same object
without a clock. It never sees contacts or object poses.

Phases (``Phase`` values, as on the wire)::

    idle --reset--> approach --touch--> squeeze --settled--> hold --request_transition--> transition
                       |                   |                   ^                              |
                       +---failed/timeout--+--> release --> idle          settled / timeout --+
    any active phase --abort--> stopped --request_release--> release --> idle

* **approach**: the distal joints are held at the requested touch angle (joint position control),
  the proximal joints close under a very low joint torque. A touch is detected when the proximal
  joints stop (their angles stay inside ``touch_band`` for ``touch_dwell``). For an enveloping
  grasp the distal joints then close under a low torque too and the touch is taken when all four
  stop. Closing onto a joint limit, or the fingers closing onto each other, means nothing is
  between them: outcome ``failed``.
* **squeeze**: the chosen controller (MIMO or fixed torque ratio) raises the torques until they
  and the joint angles settle (inside ``settle_*_band`` for ``settle_dwell``): outcome ``holding``.
* **hold**: the squeeze controller keeps running, holding the squeeze where the grasp put it
  (MIMO's integral keeps the object's place across the fingers but holds the squeeze on the
  torques the grasp reached, so it cannot wind the squeeze back out:
  :meth:`~.mimo.MimoController.hold`). If the grip force (estimated from the joint
  torques) falls below ``grip_lost_fraction`` of its value at the start of the hold, a
  ``grip_lost`` event says so, once per hold. A lost object (fingers closed with no room
  left between them) fails the grasp. A squeeze that does not settle in time holds on
  (outcome ``timeout``) unless the hand is empty.
* **transition**: joint torque control turns a fingertip grasp into an enveloping one, in two
  stages. The pull-in runs at the top of the paper's ratio range (``transition_pull_ratio``,
  1.0; never below the requested ratio) under a low proximal torque: the distal joints out-pull
  the proximal ones, the distal links tilt until the contact normals point at the palm, and the
  object slides or rolls in between the opening proximal links. When the fingers stop (or after
  ``transition_pull_time``) the grasp stage takes over at the requested ratio (0.5-1.0 in the
  paper) and ``transition_torque``: the proximal links close onto the object. Both stages
  start from the measured torques with the ratio already holding (bumpless), and the hand
  settles back to hold.
* **release**: motor position control back to the open pose, then ``idle``.

Every path ends in an outcome (``holding``, ``failed``, ``timeout`` or ``aborted``, with a reason
for the last three), announced by a ``grasp_done`` event.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .base import HandController, Proprioception, SequencerEvent
from .empty_hand import EmptyHandVerdict
from .errors import InvalidPhase
from .grasp_config import GraspConfig, check_request
from .hold_grip import HoldGrip
from .mimo import MimoController, tendon_stretch
from .params import GripperParams
from .plugin_squeeze import PluginSqueeze, plugin_squeeze
from .sea import SeaModel, nominal_open_pose
from .sea_modes import SeaModes
from .torque_ratio import JointTorqueController, ProximalTorqueController, TorqueRatioController
from .touch_geometry import fingers_closed
from .transition import TransitionStages
from .vocabulary import (
    DISTAL,
    PROXIMAL,
    Controller,
    EventKind,
    GraspRequest,
    GraspType,
    Outcome,
    Phase,
    SeaMode,
)


class _StillWindow:
    """Detects that some values stopped changing: inside ``band`` for ``dwell`` seconds."""

    def __init__(self, dwell: float):
        self.dwell = dwell
        self._ref: list[float] | None = None
        self._elapsed = 0.0

    def restart(self) -> None:
        self._ref = None
        self._elapsed = 0.0

    def update(self, values: list[float], bands: list[float], dt: float) -> bool:
        """``values`` (a list the window may keep) against the reference, each within its
        band; ``dt`` [s] the tick."""
        ref = self._ref
        if ref is None or _moved(values, ref, bands):
            self._ref = values
            self._elapsed = 0.0
            return False
        self._elapsed += dt
        return self._elapsed >= self.dwell


def _moved(values: list[float], ref: list[float], bands: list[float]) -> bool:
    """Some value left its band around the reference (``any(|values - ref| > bands)``)."""
    for i, band in enumerate(bands):  # noqa: SIM110 - any(<generator>) costs more here
        if abs(values[i] - ref[i]) > band:
            return True
    return False


_ACTIVE = (Phase.APPROACH, Phase.SQUEEZE, Phase.HOLD, Phase.TRANSITION, Phase.RELEASE)


class GraspSequencer(EmptyHandVerdict, HoldGrip, TransitionStages, HandController):
    """One grasp, from the open pose back to idle. See the module docstring for the phases.

    params: the gripper's parameter set; request: what to grasp; config: thresholds and gains.
    ``phase``, ``outcome`` (``None`` until decided) and ``reason`` are public attributes;
    :meth:`drain_events` returns what happened since the last call. Requests made between ticks
    take effect from the last sensing and command.
    """

    uses_joint_angles = True  # False on the underactuated variant (no joint angles measured)

    def __init__(
        self,
        params: GripperParams,
        request: GraspRequest,
        config: GraspConfig | None = None,
    ):
        self.params = params
        self.request = request
        self.config = config or GraspConfig()
        self.model = SeaModel(params)
        # [rad per N*m] the stretch of each tendon in its joint's angle reading
        self._stretch = tendon_stretch(self.model, self.config.tendon_compliance or 0.0).tolist()
        check_request(params, request, self.config)
        self.phase: Phase = Phase.IDLE
        self.outcome: str | None = None
        self.reason: str | None = None
        self.touch_q: np.ndarray | None = None  # [rad] joint angles at touch
        self.touch_tau: np.ndarray | None = None  # [N*m] joint torques at touch
        self._events: list[SequencerEvent] = []
        self._modes = SeaModes(self.model, self.config.sea)
        self._controller: JointTorqueController | MimoController | PluginSqueeze | None = None
        # a plugin's squeeze, built with the request (a refusal comes back as the reply)
        self._plugin = plugin_squeeze(params, request, self.config.plugins, self.uses_joint_angles)
        self._open_cmd = nominal_open_pose(params, self.config.open_slack).tolist()  # [rad]
        self._last_cmd: list[float] | None = None  # [rad]
        self._sense: Proprioception | None = None  # the tick's sensing
        self._t = 0.0  # [s] time since reset
        self._phase_t = 0.0  # [s] time in the current phase
        self._stage = "grasp"
        self._wrapping = False  # enveloping approach: distal joints closing too
        self._stages_left: list[tuple[float, float, float]] = []  # transition stages to come
        self._stage_time = math.inf  # [s] longest time of the transition stage running
        self._wrap_capped = False  # ... and stopped short of the other finger
        self._probing = False  # approach: tips met in front of room for an object (_probe)
        self._regrasping = False  # a transition's re-grasp: opening or approaching again
        self._regrasps_left = 0
        self._ratio = 0.5  # the transition's requested distal/proximal ratio
        self._hold_grip = 0.0  # [N] grip force when the hold began
        self._grip_lost = False  # grip_lost announced in this hold
        self._still = _StillWindow(self.config.touch_dwell)
        self._release_at_open = 0.0
        self._tick = 0
        cfg = self.config
        n = 4 if self.uses_joint_angles else len(PROXIMAL)  # values watched for stillness
        self._touch_bands = [cfg.touch_band] * n  # [rad]
        self._settle_bands = [cfg.settle_angle_band] * n + [cfg.settle_torque_band] * n
        self._handler = _HANDLERS[self.phase]  # the phase's tick (see _set_phase)

    @property
    def open_command(self) -> list[float]:
        """Motor commands [rad] of the open pose that release returns to (a new list)."""
        return list(self._open_cmd)

    @property
    def sea_modes(self) -> tuple[str, str, str, str]:
        """What drives each actuator ``[p1, d1, p2, d2]`` right now.

        A SEA mode value (``motor_position``, ``pulley_position``, ``torque``) where the actuator
        is under SEA-level control: the approach, the joint torque controllers (fixed ratio,
        transition, underactuated) and the motor-position moves of release, idle and stop; the
        hand-level controller's name (``mimo``) where it commands the motors directly."""
        ctrl = self._controller
        if self.phase is _APPROACH:
            return self._modes.mode_values  # type: ignore[return-value]
        if isinstance(ctrl, JointTorqueController):  # squeeze, hold, transition
            return ctrl.modes.mode_values  # type: ignore[return-value]
        if isinstance(ctrl, MimoController):
            return _MIMO_MODES
        if isinstance(ctrl, PluginSqueeze):
            return ctrl.sea_modes
        return _MOTOR_MODES  # idle, release, stopped, fault: motor commands held or moving open

    # --- public requests ----------------------------------------------------------------------
    def request_release(self) -> None:
        """Open the hand. An unfinished grasp ends ``aborted``."""
        allowed = (Phase.APPROACH, Phase.SQUEEZE, Phase.HOLD, Phase.TRANSITION, Phase.STOPPED)
        self._require("release", allowed)
        if self.phase in (Phase.APPROACH, Phase.SQUEEZE, Phase.TRANSITION):
            self._finish(Outcome.ABORTED, "released on request")
        self._begin_release()

    def abort(self, reason: str) -> None:
        """Stop where the hand is: hold the last motor commands, phase ``stopped``."""
        self._require("abort", _ACTIVE)
        self._controller = None
        self._finish(Outcome.ABORTED, str(reason))
        self._set_phase(Phase.STOPPED, reason=str(reason))

    @property
    def has_events(self) -> bool:
        """:meth:`drain_events` would return some."""
        return bool(self._events)

    def drain_events(self) -> list[SequencerEvent]:
        events, self._events = self._events, []
        return events

    # --- HandController -----------------------------------------------------------------------
    def reset(self, sense: Proprioception, motor_cmd: np.ndarray) -> None:
        """Start the grasp from ``sense`` and the last command sent (normally the open pose)."""
        if self.phase is not Phase.IDLE:
            raise InvalidPhase("reset", self.phase, (Phase.IDLE,))
        self._last_cmd = [float(c) for c in motor_cmd]
        self._sense = sense
        self._t = 0.0
        self.outcome = None
        self.reason = None
        self.touch_q = None
        self.touch_tau = None
        self._stage = "grasp"
        self._begin_approach(sense)

    def step(self, sense: Proprioception, dt: float) -> list[float]:
        """One tick of ``dt`` [s] on ``sense``; the motor commands [rad] as a new list. The
        first step without a :meth:`reset` starts from the measured motor angles."""
        if self._last_cmd is None:
            self.reset(sense, sense.motor)
        self._sense = sense
        self._t += dt
        self._phase_t += dt
        self._tick += 1
        cmd = self._handler(self, sense, dt)
        self._last_cmd = cmd
        return list(cmd)

    # --- approach and touch -------------------------------------------------------------------
    def _begin_approach(self, sense: Proprioception, regrasp: bool = False) -> None:
        """The approach from the last command; ``regrasp``: a transition's re-grasp, which
        keeps the phase ``transition``."""
        self._modes.reset(self._last_cmd)
        distal_pulley = float(self.model.pulley_angle(np.full(4, self.request.distal_angle))[1])
        for i in DISTAL:
            if self.uses_joint_angles:
                self._modes.set(i, SeaMode.PULLEY_POSITION, distal_pulley)
            else:
                self._modes.set(i, SeaMode.MOTOR_POSITION, float(self._last_cmd[i]))
        for i in PROXIMAL:
            self._modes.set(i, SeaMode.TORQUE, self.config.approach_torque)
        self._wrapping = False
        self._wrap_capped = False
        self._probing = False
        self._still = _StillWindow(self.config.touch_dwell)
        if regrasp:
            self._handler, self._phase_t = type(self)._approach, 0.0
        else:
            self._set_phase(Phase.APPROACH)

    def _position(self, sense: Proprioception) -> list[float]:
        """What shows the fingers moving: joint angles, or (underactuated) proximal pulleys
        [rad], as a new list."""
        if self.uses_joint_angles:
            return list(sense.q)
        pulley = sense.pulley
        return [pulley[i] for i in PROXIMAL]

    def _probe(self) -> None:
        """The tips meet in front of room for an object: the distal joints yield so that the
        proximal ones close on, onto the object or, on an empty hand, until no room is left."""
        for i in DISTAL:
            self._modes.set(i, SeaMode.TORQUE, self.config.probe_distal_torque)
        self._probing = True
        self._still = _StillWindow(self.config.touch_dwell)

    def _approach(self, sense: Proprioception, dt: float) -> list[float]:
        cfg = self.config
        q, tau = sense.q, sense.tau
        cmd = self._modes.step(sense, dt)
        if self._phase_t > cfg.approach_timeout:
            self._fail(Outcome.TIMEOUT, f"no touch within {cfg.approach_timeout:.1f} s")
            return cmd
        if self._empty_hand(sense):
            self._fail(Outcome.FAILED, "nothing held: the fingers closed with no room between them")
            return cmd
        if (
            not self._probing
            and not self._wrapping
            and self.uses_joint_angles
            and self._every(10)
            and self._tips_meet(sense)
        ):
            self._probe()
            return cmd
        if self._wrapping and not self._wrap_capped and self._every(5):
            self._cap_wrap(q)
        still = self._still.update(self._position(sense), self._touch_bands, dt)
        if self._phase_t < cfg.min_approach_time or not still:
            return cmd
        pulling = cfg.touch_torque_fraction * cfg.approach_torque
        if tau[0] < pulling or tau[2] < pulling:
            return cmd  # tendons still slack: the fingers have not started closing
        wrap_pull = cfg.touch_torque_fraction * cfg.envelop_distal_torque
        if self._wrapping and not self._wrap_capped and (tau[1] < wrap_pull or tau[3] < wrap_pull):
            return cmd
        if self.uses_joint_angles:
            if not (self._wrapping or self._probing) and any(
                abs(q[i] - self.request.distal_angle) > cfg.distal_tolerance for i in DISTAL
            ):
                return cmd
            upper = self.params.proximal.upper - cfg.limit_margin
            if q[0] >= upper or q[2] >= upper:
                self._fail(Outcome.FAILED, "a finger closed to its joint limit: nothing to grasp")
                return cmd
            if self.request.type is GraspType.ENVELOP and not (self._wrapping or self._probing):
                for i in DISTAL:
                    self._modes.set(i, SeaMode.TORQUE, cfg.envelop_distal_torque)
                for i in PROXIMAL:
                    self._modes.set(i, SeaMode.TORQUE, cfg.envelop_proximal_torque)
                self._wrapping = True
                self._still = _StillWindow(cfg.touch_dwell)
                return cmd
        self._touch(q, tau)
        self._last_cmd = cmd
        self._start_controller(self._make_squeeze_controller())
        if self._regrasping:
            self._regrasped()
        else:
            self._set_phase(Phase.SQUEEZE, controller=self.request.controller)
        return cmd

    def _cap_wrap(self, q: list[float]) -> None:
        """Wrapping distal links that meet each other (not the object) back off and hold: the
        proximal links carry the grasp and the distal links only close the cage."""
        if not fingers_closed(self.params, q, self.config.finger_gap_min):
            return
        for i in DISTAL:
            target = max(q[i] - self.config.envelop_backoff, self.params.distal.lower)
            pulley = float(self.model.pulley_angle(np.full(4, target))[i])
            self._modes.set(i, SeaMode.PULLEY_POSITION, pulley)
        self._wrap_capped = True
        self._still = _StillWindow(self.config.touch_dwell)

    def _touch(self, q: list[float], tau: list[float]) -> None:
        self.touch_q = np.array(q)
        self.touch_tau = np.array(tau)
        self._events.append(
            SequencerEvent(
                EventKind.TOUCH,
                {"t": self._t, "q": self.touch_q.tolist(), "tau": self.touch_tau.tolist()},
            )
        )

    # --- squeeze, hold, transition ------------------------------------------------------------
    def _squeeze_torque(self) -> float:
        if self.request.torque is not None:
            return float(self.request.torque)
        return self.config.squeeze_torque

    def _make_squeeze_controller(self) -> HandController:
        cfg, req = self.config, self.request
        if self._plugin is not None:
            return self._plugin
        if not self.uses_joint_angles:
            return ProximalTorqueController(
                self.model, self._squeeze_torque(), cfg.torque_ramp_time, cfg.sea
            )
        if req.controller is Controller.MIMO:
            if req.torque is not None:
                tau_des = np.full(4, float(req.torque))
            elif cfg.mimo_reference_torque is not None:
                tau_des = np.full(4, cfg.mimo_reference_torque)
            else:
                tau_des = np.array(self.params.max_joint_torque)
            if req.type is GraspType.ENVELOP:
                # wrapped distal links must not out-push the proximal ones (or each other)
                tau_des[list(DISTAL)] = req.ratio * tau_des[list(PROXIMAL)]
            q_des = self.touch_q - np.array(self._stretch) * self.touch_tau  # the joints' pose
            return MimoController(
                self.model, q_des, tau_des, cfg.mimo, cfg.tendon_compliance or 0.0
            )
        return TorqueRatioController(
            self.model, self._squeeze_torque(), req.ratio, cfg.torque_ramp_time, cfg.sea
        )

    def _start_controller(
        self, ctrl: JointTorqueController | MimoController | PluginSqueeze
    ) -> None:
        ctrl.reset(self._sense, self._last_cmd)
        self._controller = ctrl
        self._still = _StillWindow(self.config.settle_dwell)

    def _squeeze(self, sense: Proprioception, dt: float) -> list[float]:
        cfg = self.config
        cmd = self._controller.step(sense, dt)
        squeezing = self.phase is _SQUEEZE
        if self._empty_hand(sense):
            self._fail(Outcome.FAILED, "object lost: fingers closed with no room between them")
            return cmd
        if self._stages_left and (self._phase_t > self._stage_time):
            self._next_stage(sense)
        elif self._settled(sense, dt) and not self._next_stage(sense):
            self._finish(Outcome.HOLDING, None)
            self._begin_hold(sense)
            return cmd
        timeout = cfg.squeeze_timeout if squeezing else cfg.transition_timeout
        if self._phase_t > timeout:
            what = "squeeze" if squeezing else "transition"
            reason = f"torques did not settle within {timeout:.1f} s of {what}"
            # keep the object: the hand is not empty (the test above) and still holds it
            self._finish(Outcome.TIMEOUT, reason)
            self._begin_hold(sense)
        return cmd

    def _settled(self, sense: Proprioception, dt: float) -> bool:
        values = self._position(sense)
        tau = sense.tau
        if self.uses_joint_angles:
            values += tau
        else:
            values += [tau[i] for i in PROXIMAL]
        still = self._still.update(values, self._settle_bands, dt)
        ramp = self.config.torque_ramp_time
        if isinstance(self._controller, MimoController):
            ramp = self.config.mimo.ramp_time
        return still and self._phase_t >= ramp

    def _hold(self, sense: Proprioception, dt: float) -> list[float]:
        cmd = self._controller.step(sense, dt)
        if self.uses_joint_angles:
            self._watch_grip(sense)
        if self._empty_hand(sense):
            self._stage = "hold"
            self._fail(Outcome.FAILED, "object lost during hold: no room left between the fingers")
        return cmd

    # --- release ------------------------------------------------------------------------------
    def _begin_release(self) -> None:
        self._controller = None
        self._release_at_open = 0.0
        self._set_phase(Phase.RELEASE)

    def _release(self, sense: Proprioception, dt: float) -> list[float]:
        """Motor position control to the open pose at the servo's speed limit."""
        cmd = self._toward_open(dt)
        if self._release_at_open >= self.config.release_dwell:
            self._set_phase(Phase.IDLE)
        elif self._phase_t > self.config.release_timeout:
            self._set_phase(Phase.IDLE, reason="release timed out")
        return cmd

    def _toward_open(self, dt: float) -> list[float]:
        """One step of the motor commands toward the open pose at the servo's speed limit
        (``_release_at_open``: how long they have been there [s])."""
        max_step = self.config.sea.max_command_rate * dt
        low = -max_step
        cmd = []
        at_open = True  # every |cmd - open| < 1e-9 (False for NaN, as np.max's would be)
        for last, target in zip(self._last_cmd, self._open_cmd, strict=True):
            move = target - last  # clipped into [-max_step, max_step] (NaN stays NaN)
            move = low if move < low else (max_step if move > max_step else move)
            c = last + move
            cmd.append(c)
            at_open = at_open and abs(c - target) < 1e-9
        if at_open:
            self._release_at_open += dt
        return cmd

    def _hold_last(self, sense: Proprioception, dt: float) -> list[float]:
        """Idle and stopped: keep the last motor command."""
        return list(self._last_cmd)

    # --- helpers ------------------------------------------------------------------------------
    def _fail(self, outcome: str, reason: str) -> None:
        """End an unfinished grasp with ``outcome`` and open the hand."""
        self._finish(outcome, reason)
        self._begin_release()

    def _finish(self, outcome: str, reason: str | None) -> None:
        self.outcome = outcome
        self.reason = reason
        details = {"t": self._t, "outcome": outcome, "reason": reason, "stage": self._stage}
        self._events.append(SequencerEvent(EventKind.GRASP_DONE, details))

    def _set_phase(self, phase: Phase, **details: Any) -> None:
        previous = self.phase
        self.phase = phase
        self._handler = _HANDLERS[phase]
        self._phase_t = 0.0
        info = {"t": self._t, "phase": phase.value, "previous": previous.value, **details}
        self._events.append(SequencerEvent(EventKind.PHASE, info))

    def _require(self, action: str, allowed: tuple[Phase, ...]) -> None:
        if self.phase not in allowed:
            raise InvalidPhase(action, self.phase, allowed)

    def _every(self, n: int) -> bool:
        return self._tick % n == 0


# what the tick compares with, as module constants (an Enum member's lookup on its class costs
# several times the comparison)
_APPROACH, _SQUEEZE = Phase.APPROACH, Phase.SQUEEZE
_MIMO_MODES = (Controller.MIMO.value,) * 4
_MOTOR_MODES = (SeaMode.MOTOR_POSITION.value,) * 4

_HANDLERS = {
    Phase.IDLE: GraspSequencer._hold_last,
    Phase.APPROACH: GraspSequencer._approach,
    Phase.SQUEEZE: GraspSequencer._squeeze,
    Phase.TRANSITION: GraspSequencer._squeeze,
    Phase.HOLD: GraspSequencer._hold,
    Phase.RELEASE: GraspSequencer._release,
    Phase.STOPPED: GraspSequencer._hold_last,
    Phase.FAULT: GraspSequencer._hold_last,
}
