"""What each request does to the supervisor: the handlers of :meth:`Supervisor.apply`, one per
request type, each returning the reply's fields or raising :class:`RequestRejected`.

A part of :class:`~seagrip.controllers.supervisor.Supervisor` (its base class), kept apart
because it is one concern: the rules of every verb (the phases it is allowed in, what it
changes). The tick, the phases and the faults are the supervisor's.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .base import Reading
from .errors import DriverError, RequestRejected
from .hand_state import aperture, fingertips, holding_torques, preshape_angles
from .outputs import Reply
from .sequencer import GraspSequencer
from .underactuated import UnderactuatedGraspSequencer
from .vocabulary import (
    HALTED_PHASES,
    ClearFaultRequest,
    Code,
    Controller,
    EventKind,
    GraspRequest,
    MoveRequest,
    Phase,
    ReleaseRequest,
    Request,
    ResetRequest,
    SeaRequest,
    StopRequest,
    TransitionRequest,
)


class RequestHandlers:
    """The request handlers of the supervisor (which provides every attribute they use)."""

    def resume(
        self, reading: Reading, now: float, request: Request, held: Sequence[float] | None = None
    ) -> Reply:
        """``clear_fault`` after the driver reset its devices (reopened a bus, rebooted a servo):
        start again from ``reading`` and ``held`` (see :meth:`start`), then clear as
        :meth:`apply` does. Refused with ``fault_persists`` while the reading is bad."""
        if self.phase not in HALTED_PHASES:
            return Reply(
                False, {}, Code.WRONG_PHASE, f"clear_fault: nothing to clear in phase {self.phase}"
            )
        self.filter.reset()  # a gap in the sensing: no velocity across it
        try:
            self._start_from(reading, "after clearing the fault", held)
        except DriverError as exc:
            return Reply(False, {}, Code.FAULT_PERSISTS, f"clear_fault: {exc}")
        return self._accepted(self._clear_fault(request, now))

    def _clear_fault(self, request: Request, now: float) -> dict[str, Any]:
        """The one way out of ``stopped`` and ``fault``, as at start-up from the last command:
        ``fault_cleared``, then adopt what the servos hold (phase ``hold``) or open (``idle``)."""
        rid = self._new_request(request.verb, now, {})
        cleared, self.fault = self.fault, None
        adopted = self.holds_object()
        self._emit(now, EventKind.FAULT_CLEARED, rid, {"cleared": cleared, "adopted": adopted})
        self._enter_start_state(now, rid, adopted)
        return {"request": rid}

    def restart(self, reading: Reading, now: float, request: ResetRequest) -> Reply:
        """The driver set its scene up again (``reset``): start over from ``reading``, with a
        ``reset`` event. Or, when the hand was kept (an object taken out of a grasp), only the
        event."""
        if self.sequencer is None:
            self.filter.reset()
            self._start_from(reading, "after the reset")
        rid = self._new_request(request.verb, now, request.to_fields())
        if self.sequencer is None:
            self._enter_open(self.sense, request=rid)
        self._emit(now, EventKind.RESET, rid, {"hand": "kept" if self.sequencer else "open"})
        return self._accepted({"request": rid})

    def _new_request(self, verb: str, now: float, details: Mapping[str, Any]) -> int:
        rid = self.next_request_id
        self.next_request_id += 1
        self._emit(now, EventKind.REQUEST, rid, {"verb": str(verb), **details})
        return rid

    def _accepted(self, fields: Mapping[str, Any]) -> Reply:
        return Reply(True, {"applied_seq": self.seq + 1, "phase": self.phase.value, **fields})

    def _handlers(self) -> dict[type, Callable[[Any, float], dict[str, Any]]]:
        return {
            StopRequest: self._apply_stop,
            ClearFaultRequest: self._apply_clear_fault,
            GraspRequest: self._apply_grasp,
            TransitionRequest: self._apply_transition,
            ReleaseRequest: self._apply_release,
            SeaRequest: self._apply_sea,
            MoveRequest: self._apply_move,
            ResetRequest: self._apply_reset,
        }

    def _apply_stop(self, request: StopRequest, now: float) -> dict[str, Any]:
        rid = self._new_request(request.verb, now, {})
        if self.phase is not Phase.FAULT:
            self._emit(now, EventKind.ESTOP, rid, {})
            self._halt(Phase.STOPPED, now, rid)
        return {"request": rid}

    def _apply_clear_fault(self, request: ClearFaultRequest, now: float) -> dict[str, Any]:
        if self.phase not in HALTED_PHASES:
            raise RequestRejected(
                Code.WRONG_PHASE, f"clear_fault: nothing to clear in phase {self.phase}"
            )
        if not self.readings.ok:
            raise RequestRejected(
                Code.FAULT_PERSISTS, "clear_fault: the driver still reports bad readings"
            )
        return self._clear_fault(request, now)

    def _require_not_held(self, verb: str) -> None:
        if self.phase is Phase.FAULT:
            raise RequestRejected(Code.FAULT, f"{verb}: in fault ({self.fault}); clear_fault first")
        if self.phase is Phase.STOPPED:
            raise RequestRejected(Code.WRONG_PHASE, f"{verb}: e-stopped; clear_fault first")

    def _apply_grasp(self, request: GraspRequest, now: float) -> dict[str, Any]:
        self._require_not_held(request.verb)
        adopted = self.controller is Controller.ADOPTED
        if (self.phase is not Phase.IDLE and not adopted) or self.sequencer is not None:
            raise RequestRejected(Code.WRONG_PHASE, f"grasp: not idle (phase {self.phase})")
        # a bad reading within its grace (stale_ticks) is no reason to refuse: the grasp starts
        # from the last good one, and its controller runs once readings are good again
        if self.underactuated_ratio is None:
            sequencer = GraspSequencer(self.params, request, self.grasp_config)
        else:
            sequencer = UnderactuatedGraspSequencer(
                self.params, request, self.underactuated_ratio, self.grasp_config
            )
        sequencer.reset(self.sense, self._last_cmd)
        rid = self._new_request(request.verb, now, request.to_fields())
        self.sequencer = sequencer
        self.grasp_request = rid
        self._outcomes_sent = 0
        self._grasped = self._release_requested = False
        self.lease_until = None
        self.controller = request.controller  # a Controller, or a plugin controller's name
        self._set_phase(sequencer.phase, now, rid)
        return {"request": rid}

    def _apply_transition(self, request: TransitionRequest, now: float) -> dict[str, Any]:
        self._require_not_held(request.verb)
        if self.sequencer is None:
            raise RequestRejected(Code.WRONG_PHASE, "transition: no grasp in progress")
        self.sequencer.request_transition(request.ratio)
        self.controller = Controller.TORQUE_RATIO  # the transition runs joint torque control
        return {"request": self.grasp_request}

    def _apply_release(self, request: ReleaseRequest, now: float) -> dict[str, Any]:
        """Open the hand; in ``idle`` at the open pose already, a success that changes nothing."""
        self._require_not_held(request.verb)
        if self.sequencer is not None and self.sequencer.phase is Phase.RELEASE:
            return {"request": self.grasp_request}  # opening already: release is idempotent
        if self.sequencer is not None:
            self.sequencer.request_release()
            self._release_requested = True
            self._set_phase(self.sequencer.phase, now)  # the reply says release, as it is
            return {"request": self.grasp_request}
        if self.controller is Controller.OPEN and self.pose.at_open:
            return {"request": None, "already_open": True}
        rid = self._new_request(request.verb, now, {})
        self._enter_open(self.sense, request=rid)
        self._set_phase(Phase.IDLE, now, rid)  # from an adopted hold; idle stays idle
        return {"request": rid}

    def _apply_move(self, request: MoveRequest, now: float) -> dict[str, Any]:
        """Pre-shape the open hand: symmetric, distal joints straight, pads ``aperture`` apart."""
        self._require_not_held(request.verb)
        if self.sequencer is not None or self.phase is not Phase.IDLE:
            raise RequestRejected(Code.WRONG_PHASE, f"move: a grasp is in progress ({self.phase})")
        if self.underactuated_ratio is not None:
            raise RequestRejected(Code.UNSUPPORTED, "move: not on the underactuated variant")
        q, reached = preshape_angles(self.params, request.aperture)
        hold = holding_torques(self.params, q)
        motor = self.model.motor_for_joint(np.array(q), np.array(hold))
        # a joint at its open limit keeps the open pose's slack tendon
        motor = np.where(np.array(q) <= np.array(self.params.joint_lower), self.open_pose, motor)
        motor = self.limits.clip(motor.tolist())
        now_ap = aperture(self.params, fingertips(self.params, self.sense.q))
        duration = max(abs(now_ap - reached) / request.speed, self.period)  # [s]
        top = self.safety_config.max_motor_speed
        rates = [
            min(max(abs(m - c) / duration, 1e-6), top)
            for m, c in zip(motor, self.modes.setpoints, strict=True)
        ]
        rid = self._new_request(request.verb, now, request.to_fields())
        self._enter_open(self.sense, request=rid, pose=(motor, q, rates))
        return {"request": rid, "aperture": reached}

    def _apply_sea(self, request: SeaRequest, now: float) -> dict[str, Any]:
        self._require_not_held(request.verb)
        if self.sequencer is not None or self.phase is not Phase.IDLE:
            raise RequestRejected(Code.WRONG_PHASE, f"sea: a grasp is in progress ({self.phase})")
        cfg = self.safety_config
        lease = request.lease if request.lease is not None else cfg.lease_s
        if lease > cfg.max_lease_s:
            raise RequestRejected(
                Code.OUT_OF_RANGE,
                f"lease: {lease:g} s above the maximum {cfg.max_lease_s:g} s",
                "lease",
            )
        sense = self.sense
        streaming = self.controller is Controller.SEA
        if not streaming:
            self.modes.reset(self._last_cmd)
        modes = [m or current for m, current in zip(request.modes, self.modes.modes, strict=True)]
        self.modes.switch(sense, self._last_cmd, modes, force=not streaming)
        self.controller = Controller.SEA
        for i, (mode, sp) in enumerate(zip(request.modes, request.setpoints, strict=True)):
            if mode is not None and sp is not None:
                self.modes.set(i, mode, sp)
        self.lease_until = now + lease
        return {"lease": lease, "sea_modes": [m.value for m in self.modes.modes]}

    def _apply_reset(self, request: ResetRequest, now: float) -> dict[str, Any]:
        raise RequestRejected(Code.UNSUPPORTED, "reset: the driver has no scene to set up")
