"""The supervisor: one gripper's tick, readings in, commands, state and events out.

The daemon loop and the experiment runner are thin shells around it (:func:`run_tick`)::

    out = run_tick(supervisor, driver, now)     # read -> step -> write
    publish(out.state, out.events)              # daemon: zenoh; runner: scoring
    reply = supervisor.apply(request, now)      # requests apply at tick boundaries

:class:`Supervisor` owns the phases, faults and stale readings, the leases of streamed SEA
setpoints, the safety limits, the grasp sequencer and the SEA modes. It is pure: no I/O, no clock
(time comes in as ``now`` [s]), same inputs, same outputs.

Controllers (``state.controller``):

* ``open``: idle; the SEA modes hold the open pose (motor position mode), reached at
  ``open_speed`` from wherever the fingers were;
* ``sea``: a client's streamed per-actuator modes and setpoints, valid for a lease;
* ``mimo`` / ``torque_ratio``: a grasp sequencer runs the hand-level controller;
* ``hold``: after an e-stop or a fault, every motor is held at its measured angle;
* ``adopted``: phase ``hold`` after a start (or a device recovery) that found the servos
  holding an object: their commands are held as they were, until ``release`` (the hand opens)
  or a new ``grasp`` (from the hand as it is). Found holding nothing, the supervisor starts in
  ``open`` from the servos' commands instead.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from typing import Any

from .base import Proprioception, ReadFailure, Reading
from .errors import DriverError, RequestRejected, SeagripError
from .hand_state import holding_torques
from .open_pose import OpenPose
from .outputs import GripperState, Reply, SupervisorEvent, TickOutput
from .params import DEFAULT_PARAMS, GripperParams
from .reading_watch import ReadingWatch
from .request_handlers import RequestHandlers
from .safety import SafetyConfig, SafetyLimits
from .sea import SeaModel, nominal_open_pose
from .sea_modes import SeaModes
from .sensing import ProprioceptionFilter, four_angles
from .sequencer import GraspConfig, GraspSequencer
from .vocabulary import (
    HALTED_PHASES,
    Code,
    Controller,
    EventKind,
    Outcome,
    Phase,
    Request,
    SeaMode,
)

GRASPED_PHASES = (Phase.HOLD, Phase.TRANSITION)
"""Phases in which a grasp holds an object (``state.grasped``)."""


class Supervisor(RequestHandlers):
    """The control core of one gripper. Not thread-safe: one thread calls it.

    params: the parameter set (calibrated spring rates included); motor_min, motor_max: the
    actuators' accepted command range [rad]; period: the tick [s]; safety: the safety settings;
    grasp: the sequencer's thresholds and gains; open_pose: motor commands of the open pose [rad]
    (``None``: derived from ``params``); underactuated_ratio: the hand is the physically
    underactuated variant with this distal/proximal pulley ratio (``None``: the SEA hand).
    """

    def __init__(
        self,
        params: GripperParams = DEFAULT_PARAMS,
        motor_min: Sequence[float] | None = None,
        motor_max: Sequence[float] | None = None,
        period: float = 0.002,
        safety: SafetyConfig | None = None,
        grasp: GraspConfig | None = None,
        open_pose: Sequence[float] | None = None,
        underactuated_ratio: float | None = None,
    ):
        self.params = params
        self.period = period
        self.safety_config = safety or SafetyConfig()
        self.grasp_config = grasp or GraspConfig()
        self.underactuated_ratio = underactuated_ratio
        self.model = SeaModel(params)
        self.filter = ProprioceptionFilter(self.model)
        self.modes = SeaModes(self.model)
        servo = params.servo
        self.limits = SafetyLimits(
            params,
            self.model,
            [servo.min_angle] * 4 if motor_min is None else motor_min,
            [servo.max_angle] * 4 if motor_max is None else motor_max,
            max_motor_speed=self.safety_config.max_motor_speed,
            torque_limit_fraction=self.safety_config.torque_limit_fraction,
            joint_margin=self.safety_config.joint_margin,
        )
        if open_pose is None:
            open_pose = nominal_open_pose(params, self.grasp_config.open_slack).tolist()
        self.open_pose = self.limits.clip(open_pose)  # [rad]
        self.seq = 0
        self.phase: Phase = Phase.IDLE
        self.controller: Controller | str = Controller.OPEN  # str: a plugin controller
        self.sequencer: GraspSequencer | None = None
        self.grasp_request: int | None = None
        self.fault: dict[str, str] | None = None
        self.lease_until: float | None = None
        self._last_cmd: list[float] | None = None  # [rad] the command last sent
        self._previous_cmd: list[float] | None = None
        self.hold_cmd: list[float] | None = None  # [rad] in stopped, fault and adopted
        self._limited: Sequence[bool] = (False,) * 4
        self.readings = ReadingWatch(self.filter, self.safety_config.stale_ticks)
        self.next_request_id = 1
        self._events: list[SupervisorEvent] = []
        self._limit_reasons: tuple[str, ...] = ()
        self._outcomes_sent = 0
        # the open controller's pose: the open pose, or a move's pre-shape
        # the open controller's pose: the open pose, or a move's pre-shape
        self.pose = OpenPose(params, self.open_pose, self.safety_config.open_speed)
        self._grasped = False
        self._release_requested = False

    @property
    def started(self) -> bool:
        return self._last_cmd is not None

    @property
    def last_cmd(self) -> list[float] | None:
        """The motor command [rad] last sent (``None`` before :meth:`start`), a new list."""
        return None if self._last_cmd is None else list(self._last_cmd)

    @property
    def sense(self) -> Proprioception | None:
        """What the last healthy reading measured (``None`` before :meth:`start`)."""
        return self.filter.last

    @property
    def limited(self) -> list[bool]:
        """Per actuator: a safety limit changed its command on the last tick."""
        return list(self._limited)

    # --- lifecycle ----------------------------------------------------------------------------
    def start(
        self,
        reading: Reading,
        now: float,
        details: Mapping[str, Any] | None = None,
        held: Sequence[float] | None = None,
    ) -> None:
        """Start bumplessly from a healthy reading: the first command equals ``held`` [rad],
        the commands the servos already hold (the driver's :meth:`held_command`), or else the
        reading's motor angles. Servos found holding an object (see :meth:`holds_object`) are
        adopted: phase ``hold``, controller ``adopted``; otherwise the hand goes to its open
        pose at ``open_speed``.

        Raises :class:`DriverError` if the reading is flagged or not finite: the loop never
        starts from a stale or NaN sample. ``details`` go into the ``started`` event, with
        ``adopted`` (bool).
        """
        self._start_from(reading, "at start", held)
        adopted = self.holds_object()
        self._emit(now, EventKind.STARTED, None, {**dict(details or {}), "adopted": adopted})
        self._enter_start_state(now, None, adopted)

    def _start_from(self, reading: Reading, when: str, held: Sequence[float] | None = None) -> None:
        """Sense a healthy ``reading`` and take ``held`` (or its motor angles) as the last
        command."""
        if not self.readings.healthy(reading):
            why = ", ".join(reading.status.faults) or "non-finite or stale values"
            raise DriverError(f"no healthy reading from the driver {when} ({why})")
        start = self.sense.motor
        if held is not None:
            start = four_angles(held) or start  # a held command that is not 4 finite angles
        self._last_cmd = self.limits.clip(start)

    def holds_object(self) -> bool:
        """The sensed joint torques say the fingers hold something: a tendon pulls more than
        ``safety.adopt_torque`` above what its extension spring needs at that angle."""
        sense = self.sense
        if sense is None:
            return False
        needed = holding_torques(self.params, sense.q)
        limit = self.safety_config.adopt_torque
        return any(t - n > limit for t, n in zip(sense.tau, needed, strict=True))

    def _enter_start_state(self, now: float, request: int | None, adopt: bool) -> None:
        """After a start or a device recovery: ``adopt`` what the servos hold, or open."""
        if adopt:
            self.hold_cmd = self.last_cmd
            self.controller = Controller.ADOPTED
            self.lease_until = None
            self._set_phase(Phase.HOLD, now, request)
            return
        self._enter_open(self.sense, request=request)
        self._set_phase(Phase.IDLE, now, request)

    # --- the tick -----------------------------------------------------------------------------
    def step(self, reading: Reading | ReadFailure, now: float) -> TickOutput:
        """One tick: sense ``reading`` (or a failed read), run phases, leases and the active
        controller, apply the safety limits; return the command, the state and the events."""
        last = self._last_cmd
        if last is None:
            raise SeagripError("Supervisor.step before start()")
        self.seq += 1
        fresh = self.readings.healthy(reading)
        if not fresh:
            self._bad_reading(reading, now)
        sense = self.filter.last
        if self.lease_until is not None and now >= self.lease_until:
            self.lease_until = None
            self._emit(now, EventKind.LEASE_EXPIRED, None, {"controller": str(self.controller)})
            self._enter_open(sense)
        slew = True
        if self.phase in HALTED_PHASES:
            wanted, slew = self.hold_cmd, False
        elif not self.readings.ok:
            wanted = last  # a bad reading: hold until it recovers or faults
        else:
            try:
                wanted = self._controller_step(sense, now)
            except Exception as exc:  # noqa: BLE001 - any controller failure: hold, fault
                self._raise_fault(now, "controller_error", f"{type(exc).__name__}: {exc}")
                wanted, slew = self.hold_cmd, False
        cmd, self._limited, reasons = self.limits.limit(wanted, sense, last, self.period, slew)
        if (
            reasons
            and reasons != self._limit_reasons
            and any(not r.startswith("slew") for r in reasons)
        ):
            self._emit(now, EventKind.LIMIT, self.grasp_request, {"limits": list(reasons)})
        self._limit_reasons = reasons
        self._previous_cmd = last
        self._last_cmd = cmd
        state = self._state(now, sense if fresh else _copied(sense))  # the state owns its lists
        events = self.drain_events() if self._events else ()
        return _new_tuple(TickOutput, (list(cmd), state, events))

    def command_failed(self, message: str, now: float) -> TickOutput:
        """The driver could not write this tick's command: fault, and keep the previous command
        as the last one sent. Returns the tick's state and events again, updated."""
        self._last_cmd = self._previous_cmd
        self._raise_fault(now, "driver_error", message)
        return TickOutput(self.last_cmd, self.snapshot(now), self.drain_events())

    def _bad_reading(self, reading: Reading | ReadFailure, now: float) -> None:
        """A reading the watch refused: hold the command; a fault if it makes one."""
        fault = self.readings.bad(reading)
        if fault is not None:
            self._raise_fault(now, *fault)

    def _controller_step(self, sense: Proprioception, now: float) -> list[float]:
        """The active controller's motor commands [rad] (a list)."""
        if self.sequencer is not None:
            cmd = self.sequencer.step(sense, self.period)
            self._after_sequencer_step(now)
            return cmd
        if self.controller is _OPEN:
            event = self.pose.ramp(self.modes, sense, self.period)
            if event is not None:
                self._emit(now, event[0], self.pose.request, event[1])
        elif self.controller is _ADOPTED:
            return self.hold_cmd
        return self.modes.step(sense, self.period)

    def _after_sequencer_step(self, now: float) -> None:
        if self.sequencer.has_events:
            self._pass_sequencer_events(now)
        if self.sequencer.phase is not self.phase:
            self._set_phase(self.sequencer.phase, now)
        grasped = self.phase in GRASPED_PHASES
        if self._grasped and not grasped and not self._release_requested:
            reason = self.sequencer.reason or "the fingers closed: nothing between them"
            self._emit(now, EventKind.OBJECT_LOST, self.grasp_request, {"reason": reason})
        self._grasped = grasped
        if self.phase is _IDLE:
            rid = self.grasp_request
            self.sequencer = None
            self.grasp_request = None
            self._enter_open(self.sense, request=rid)

    def _pass_sequencer_events(self, now: float) -> None:
        """Emit the sequencer's events under the grasp's request id.

        Its ``grasp_done`` events (one per stage: grasp, transition, hold) pass unchanged; its
        ``phase`` events are replaced by the supervisor's own, which also cover stopped and fault.
        """
        for event in self.sequencer.drain_events():
            if event.kind == EventKind.PHASE:
                continue
            details = dict(event.details)
            if "t" in details:  # time since the grasp started; the event has its own t
                details["t_grasp"] = details.pop("t")
            if event.kind == EventKind.GRASP_DONE:
                self._outcomes_sent += 1
            self._emit(now, event.kind, self.grasp_request, details)

    # --- modes and phases ---------------------------------------------------------------------
    def _enter_open(
        self,
        sense: Proprioception,
        request: int | None = None,
        pose: tuple[list[float], list[float], list[float]] | None = None,
    ) -> None:
        """The open controller from the last command: to the open pose, or to ``pose``
        (motor targets [rad], the joint angles they give [rad], motor rates [rad/s]);
        ``request``: the id its ``pose_reached`` or ``stalled`` event carries."""
        self.modes.reset(self._last_cmd)
        self.modes.switch(sense, self._last_cmd, [SeaMode.MOTOR_POSITION] * 4, force=True)
        self.pose.go(request, *(pose or ()))
        self._grasped = False
        self._release_requested = False
        self.controller = Controller.OPEN
        self.lease_until = None

    def _set_phase(self, phase: Phase, now: float, request: int | None = None) -> None:
        if phase != self.phase:
            previous, self.phase = self.phase, phase
            self._emit(
                now,
                EventKind.PHASE,
                request if request is not None else self.grasp_request,
                {"phase": phase.value, "previous": previous.value},
            )

    def _halt(self, phase: Phase, now: float, request: int | None) -> None:
        sense = self.sense
        measured = sense.motor if sense is not None else self._last_cmd
        self.hold_cmd = self.limits.clip(measured)
        if self.sequencer is not None:
            reason = "e-stop" if phase is Phase.STOPPED else "fault"
            with contextlib.suppress(SeagripError):
                self.sequencer.abort(reason)
            self._pass_sequencer_events(now)
            if self._outcomes_sent == 0:  # the sequencer had no grasp_done to give
                self._emit(
                    now,
                    EventKind.GRASP_DONE,
                    self.grasp_request,
                    {"outcome": Outcome.ABORTED.value, "reason": reason},
                )
            self.sequencer = None
            self.grasp_request = None
        self.controller = Controller.HALTED
        self.lease_until = None
        self._set_phase(phase, now, request)

    def _raise_fault(self, now: float, code: str, message: str) -> None:
        if self.phase is Phase.FAULT:
            return
        self.fault = {"code": code, "message": message}
        self._emit(now, EventKind.FAULT, None, dict(self.fault))
        self._halt(Phase.FAULT, now, None)

    # --- requests -----------------------------------------------------------------------------
    def apply(self, request: Request, now: float) -> Reply:
        """Apply one validated request at the tick boundary.

        The reply's fields carry ``applied_seq`` (the first tick whose command reflects the
        request: the next one), ``phase`` and what the verb adds (``request``: the id that the
        events of this request carry). A handler that fails with anything but a refusal is a
        bug: the request is refused and the supervisor faults (``request_error``), and the
        loop goes on."""
        if self.sense is None:
            return Reply(False, {}, Code.WRONG_PHASE, f"{request.verb}: not started")
        handler = self._handlers().get(type(request))
        try:
            if handler is None:
                raise RequestRejected(Code.UNKNOWN_VERB, f"verb: {request.verb!r}")
            fields = handler(request, now)
        except RequestRejected as exc:
            return Reply(False, {}, exc.code, exc.message)
        except Exception as exc:  # noqa: BLE001 - a handler's bug must not end the loop
            message = f"{request.verb}: {type(exc).__name__}: {exc}"
            self._raise_fault(now, "request_error", message)
            return Reply(False, {}, Code.FAULT, message)
        return self._accepted(fields)

    def loop_slow(self, now: float, measured_hz: float, fault: bool) -> None:
        """The loop around the supervisor ran slow (``measured_hz`` [Hz]): a ``slow_loop`` event,
        and with ``fault`` a ``loop_overrun`` fault (the motors are held)."""
        details = {"measured_hz": round(measured_hz, 1), "rate_hz": round(1.0 / self.period, 1)}
        self._emit(now, EventKind.SLOW_LOOP, None, details)
        if fault:
            message = f"the loop ran at {measured_hz:.0f} Hz of {1.0 / self.period:.0f} Hz"
            self._raise_fault(now, "loop_overrun", message)

    def drain_events(self) -> tuple[SupervisorEvent, ...]:
        """The events emitted since the last call (by ticks or requests)."""
        if not self._events:
            return ()
        events, self._events = tuple(self._events), []
        return events

    # --- outputs ------------------------------------------------------------------------------
    def _emit(self, now: float, kind: str, request: int | None, details: dict[str, Any]) -> None:
        self._events.append(SupervisorEvent(now, self.seq, str(kind), request, details))

    def sea_modes(self) -> list[str]:
        """What drives each actuator: a SEA mode, or the hand-level controller's name."""
        if self.sequencer is not None:
            return list(self.sequencer.sea_modes)
        if self.controller is _HALTED or self.controller is _ADOPTED:
            return [_MOTOR_POSITION] * 4
        return list(self.modes.mode_values)

    def snapshot(self, now: float) -> GripperState:
        """The state now (new lists: the caller may keep or change them)."""
        return self._state(now, _copied(self.sense))

    def _state(self, now: float, sense: Proprioception) -> GripperState:
        """The state with the sensed vectors of ``sense`` (lists the state may own: a tick's
        sensing is new lists, which nothing else changes)."""
        lease = self.lease_until
        if lease is not None:
            lease = lease - now if lease > now else 0.0  # [s] left
        phase = self.phase
        # tuple.__new__: the fields as one tuple, in order (what GripperState._make does, without
        # its Python-level call and length check: this runs every tick)
        return _new_tuple(
            GripperState,
            (
                self.seq,
                now,
                str(phase),  # the value: Phase and Controller are StrEnums
                str(self.controller),
                self.sea_modes(),
                sense.q,
                sense.qd,
                sense.tau,
                sense.motor,
                sense.pulley,
                list(self._last_cmd),
                list(self._limited),
                lease,
                self.grasp_request,
                None if self.fault is None else dict(self.fault),
                phase in GRASPED_PHASES,
            ),
        )


_new_tuple = tuple.__new__


def _copied(sense: Proprioception) -> Proprioception:
    """``sense`` with new lists (for a state that must not share them)."""
    return Proprioception(
        sense.t, list(sense.motor), list(sense.pulley), list(sense.q), list(sense.qd),
        list(sense.tau),
    )  # fmt: skip


# what the tick compares with, as module constants (an Enum member's lookup on its class costs
# several times the comparison)
_OPEN, _HALTED, _IDLE = Controller.OPEN, Controller.HALTED, Phase.IDLE
_ADOPTED = Controller.ADOPTED
_MOTOR_POSITION = SeaMode.MOTOR_POSITION.value
