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
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

from .base import Proprioception, ReadFailure, Reading
from .errors import ConfigError, DriverError, DriverTimeout, RequestRejected, SeagripError
from .hand_state import aperture, fingertips, grip_force, holding_torques, preshape_angles
from .params import DEFAULT_PARAMS, GripperParams
from .safety import SafetyConfig, SafetyLimits
from .sea import SeaModel, open_pose_motor
from .sea_modes import SeaModes
from .sensing import ProprioceptionFilter, four_angles
from .sequencer import GraspConfig, GraspSequencer
from .underactuated import UnderactuatedGraspSequencer
from .vocabulary import (
    HOLD_PHASES,
    JOINT_NAMES,
    ClearFaultRequest,
    Code,
    Controller,
    EventKind,
    GraspRequest,
    MoveRequest,
    Outcome,
    Phase,
    ReleaseRequest,
    Request,
    ResetRequest,
    SeaMode,
    SeaRequest,
    StopRequest,
    TransitionRequest,
)

GRASPED_PHASES = (Phase.HOLD, Phase.TRANSITION)
"""Phases in which a grasp holds an object (``state.grasped``)."""
POSE_TOLERANCE = 0.01  # [rad] a joint this close to the open controller's pose ...
POSE_STILL = 0.05  # [rad/s] ... and this slow is there; one still off ...
POSE_SETTLE_S = 1.0  # [s] ... this long after its command arrived is stalled


class SupervisorEvent(NamedTuple):
    """Something that happened at tick ``seq`` (time ``t`` [s]); ``request``: the id of the
    request it belongs to, if any."""

    t: float
    seq: int
    kind: str
    request: int | None
    details: Mapping[str, Any]


class GripperState(NamedTuple):
    """The state snapshot of one tick (vectors ``[p1, d1, p2, d2]``, SI units)."""

    seq: int  # tick counter
    t: float  # [s] time of the tick
    phase: str
    controller: str
    sea_modes: list[str]  # what drives each actuator
    q: list[float]  # [rad] joint angles
    qd: list[float]  # [rad/s] joint velocities
    tau: list[float]  # [N*m] joint torques
    motor: list[float]  # [rad] measured motor angles
    pulley: list[float]  # [rad] measured pulley angles
    cmd: list[float]  # [rad] the motor command of this tick
    limited: list[bool]  # a safety limit changed this actuator's command
    lease: float | None  # [s] left of the streamed setpoints' lease
    request: int | None  # the grasp in progress
    fault: dict[str, str] | None  # {"code", "message"} while in fault
    grasped: bool  # a grasp holds an object (phase hold or transition)


def gripper_fields(
    params: GripperParams, q: Sequence[float], tau: Sequence[float]
) -> dict[str, Any]:
    """The gripper-level fields that follow from a state's joint angles ``q`` [rad] and torques
    ``tau`` [N*m]:
    ``aperture`` [m] between the fingertip pads, ``fingertips`` [[x, y], [x, y]] [m] in the palm
    frame, ``grip_force`` [N] (see :func:`~seagrip.controllers.hand_state.grip_force`).
    Computed where they are published, not in the tick."""
    tips = fingertips(params, q)
    return {
        "aperture": aperture(params, tips),
        "fingertips": [list(tips[0]), list(tips[1])],
        "grip_force": grip_force(params, q, tau, tips),
    }


class TickOutput(NamedTuple):
    """What :meth:`Supervisor.step` returns: the motor command [rad] to write, the state and
    the events of the tick."""

    command: np.ndarray
    state: GripperState
    events: tuple[SupervisorEvent, ...]


class Reply(NamedTuple):
    """The answer to a request: ``ok`` with ``fields``, or refused with ``code`` and ``message``.
    The events an accepted request emits come out with the next tick's."""

    ok: bool
    fields: Mapping[str, Any]
    code: str | None = None
    message: str | None = None


class DriverPort(Protocol):
    """What the shells need of a driver (:class:`seagrip.drivers.base.Driver` is one)."""

    def read(self) -> Reading: ...

    def read_floats(self) -> Reading: ...

    def write(self, motor_cmd: np.ndarray) -> None: ...

    def write_floats(self, motor_cmd: list[float]) -> None: ...

    def clear_faults(self) -> None: ...

    def held_command(self) -> np.ndarray | None: ...

    def reset_scene(self, request: ResetRequest, *, keep_hand: bool) -> None: ...


class Supervisor:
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
        motor_min: np.ndarray | None = None,
        motor_max: np.ndarray | None = None,
        period: float = 0.002,
        safety: SafetyConfig | None = None,
        grasp: GraspConfig | None = None,
        open_pose: np.ndarray | None = None,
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
            np.full(4, servo.min_angle) if motor_min is None else motor_min,
            np.full(4, servo.max_angle) if motor_max is None else motor_max,
            max_motor_speed=self.safety_config.max_motor_speed,
            torque_limit_fraction=self.safety_config.torque_limit_fraction,
            joint_margin=self.safety_config.joint_margin,
        )
        if open_pose is None:
            open_pose = open_pose_motor(params, self.grasp_config.open_slack)
        self.open_pose = np.clip(
            np.asarray(open_pose, dtype=float), self.limits.motor_min, self.limits.motor_max
        )
        self.seq = 0
        self.phase: Phase = Phase.IDLE
        self.controller: Controller | str = Controller.OPEN  # str: a plugin controller
        self.sequencer: GraspSequencer | None = None
        self.grasp_request: int | None = None
        self.fault: dict[str, str] | None = None
        self.lease_until: float | None = None
        # self.sense as new lists every tick (motor, pulley, q, qd, tau): the tick's arithmetic
        # reads them, then the snapshot hands them out
        self._sensed: tuple[list[float], ...] = ()
        self._last_cmd: np.ndarray | None = None  # [rad] the command last sent ...
        self._last_cmd_l: list[float] = []  # ... and as a list (see last_cmd)
        self._previous_cmd: np.ndarray | None = None
        self.hold_cmd: np.ndarray | None = None
        self._limited: Sequence[bool] = (False,) * 4
        self.bad_readings = 0  # in a row
        self.bad_reading_ticks = 0  # since start: ticks that ran on the last good reading
        self.reading_ok = False
        self.next_request_id = 1
        self._events: list[SupervisorEvent] = []
        self._limit_reasons: tuple[str, ...] = ()
        self._outcomes_sent = 0
        # the open controller's pose: the open pose, or a move's pre-shape
        self._pose_target = self.open_pose.tolist()  # [rad] motor commands
        self._pose_q: list[float] = list(params.joint_lower)  # [rad] the joints it should give
        self._pose_rates = [self.safety_config.open_speed] * 4  # [rad/s] per motor
        self._pose_request: int | None = None  # the request that asked for it
        self._pose_settling = -1.0  # [s] since the commands arrived (-1: not yet)
        self._open_reached = False
        self._grasped = False
        self._release_requested = False

    @property
    def started(self) -> bool:
        return bool(self._sensed)

    @property
    def last_cmd(self) -> np.ndarray | None:
        """The motor command [rad] last sent (``None`` before :meth:`start`)."""
        return self._last_cmd

    @last_cmd.setter
    def last_cmd(self, value: np.ndarray | None) -> None:
        self._last_cmd = value
        self._last_cmd_l = [] if value is None else value.tolist()

    @property
    def sense(self) -> Proprioception | None:
        """What the last healthy reading measured (``None`` before :meth:`start`). Built when
        asked for: the tick itself computes on :attr:`ProprioceptionFilter.lists`."""
        return self.filter.proprioception() if self._sensed else None

    @property
    def limited(self) -> np.ndarray:
        """bool [4]: a safety limit changed this actuator's command on the last tick."""
        return np.array(self._limited)

    # --- lifecycle ----------------------------------------------------------------------------
    def start(
        self,
        reading: Reading,
        now: float,
        details: Mapping[str, Any] | None = None,
        held: np.ndarray | None = None,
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

    def _start_from(self, reading: Reading, when: str, held: np.ndarray | None = None) -> None:
        """Sense a healthy ``reading`` and take ``held`` (or its motor angles) as the last
        command."""
        if not self._healthy_sample(reading):
            why = ", ".join(reading.status.faults) or "non-finite or stale values"
            raise DriverError(f"no healthy reading from the driver {when} ({why})")
        start = reading.motor
        if held is not None:
            held = np.asarray(held, dtype=float)
            if held.shape == _FOUR and np.isfinite(held).all():
                start = held
        self.last_cmd = np.clip(start, self.limits.motor_min, self.limits.motor_max)

    def holds_object(self) -> bool:
        """The sensed joint torques say the fingers hold something: a tendon pulls more than
        ``safety.adopt_torque`` above what its extension spring needs at that angle."""
        sense = self.sense
        if sense is None:
            return False
        needed = holding_torques(self.params, sense.q.tolist())
        limit = self.safety_config.adopt_torque
        return any(t - n > limit for t, n in zip(sense.tau.tolist(), needed, strict=True))

    def _enter_start_state(self, now: float, request: int | None, adopt: bool) -> None:
        """After a start or a device recovery: ``adopt`` what the servos hold, or open."""
        if adopt:
            self.hold_cmd = self.last_cmd.copy()
            self.controller = Controller.ADOPTED
            self.lease_until = None
            self._set_phase(Phase.HOLD, now, request)
            return
        self._enter_open(self.sense, request=request)
        self._set_phase(Phase.IDLE, now, request)

    def resume(
        self, reading: Reading, now: float, request: Request, held: np.ndarray | None = None
    ) -> Reply:
        """``clear_fault`` after the driver reset its devices (reopened a bus, rebooted a servo):
        start again from ``reading`` and ``held`` (see :meth:`start`): adopt a held object or
        open. Refused with ``fault_persists`` while the reading is bad."""
        if self.phase not in HOLD_PHASES:
            return Reply(
                False, {}, Code.WRONG_PHASE, f"clear_fault: nothing to clear in phase {self.phase}"
            )
        self.filter.reset()  # a gap in the sensing: no velocity across it
        try:
            self._start_from(reading, "after clearing the fault", held)
        except DriverError as exc:
            return Reply(False, {}, Code.FAULT_PERSISTS, f"clear_fault: {exc}")
        rid = self._new_request(request.verb, now, {})
        cleared, self.fault = self.fault, None
        adopted = self.holds_object()
        self._emit(now, EventKind.FAULT_CLEARED, rid, {"cleared": cleared, "adopted": adopted})
        self._enter_start_state(now, rid, adopted)
        return Reply(True, {"applied_seq": self.seq + 1, "phase": self.phase.value, "request": rid})

    # --- the tick -----------------------------------------------------------------------------
    def step(self, reading: Reading | ReadFailure, now: float) -> TickOutput:
        """One tick: sense ``reading`` (or a failed read), run phases, leases and the active
        controller, apply the safety limits; return the command, the state and the events.

        The vectors are four scalars each, so the tick's arithmetic runs on lists of floats
        (numpy's per-call overhead would dominate); arrays are made only for the outputs."""
        if not self._sensed or self._last_cmd is None:
            raise SeagripError("Supervisor.step before start()")
        self.seq += 1
        if not self._healthy_sample(reading):
            self._bad_reading(reading, now)
            # no new sample: the last one again, as new lists
            self._sensed = tuple(x.tolist() for x in self.sense[1:])
        if self.lease_until is not None and now >= self.lease_until:
            self.lease_until = None
            self._emit(now, EventKind.LEASE_EXPIRED, None, {"controller": str(self.controller)})
            self._enter_open(self.sense)
        last = self._last_cmd_l
        slew = True
        if self.phase in HOLD_PHASES:
            wanted, slew = self.hold_cmd.tolist(), False
        elif not self.reading_ok:
            wanted = last  # a bad reading: hold until it recovers or faults
        else:
            try:
                wanted = self._controller_step(now)
            except Exception as exc:  # noqa: BLE001 - any controller failure: hold, fault
                self._raise_fault(now, "controller_error", f"{type(exc).__name__}: {exc}")
                wanted, slew = self.hold_cmd.tolist(), False
        motor, pulley, q, qd, tau = self._sensed
        cmd, self._limited, reasons = self.limits.limit_floats(
            wanted, q, motor, pulley, last, self.period, slew
        )
        if (
            reasons
            and reasons != self._limit_reasons
            and any(not r.startswith("slew") for r in reasons)
        ):
            self._emit(now, EventKind.LIMIT, self.grasp_request, {"limits": list(reasons)})
        self._limit_reasons = reasons
        command = np.array(cmd)
        self._previous_cmd = self._last_cmd
        self._last_cmd, self._last_cmd_l = command, cmd
        state = self._state(now, motor, pulley, q, qd, tau)
        return _new_tuple(TickOutput, (command, state, self.drain_events() if self._events else ()))

    def command_failed(self, message: str, now: float) -> TickOutput:
        """The driver could not write this tick's command: fault, and keep the previous command
        as the last one sent. Returns the tick's state and events again, updated."""
        self.last_cmd = self._previous_cmd
        self._raise_fault(now, "driver_error", message)
        return TickOutput(self.last_cmd, self.snapshot(now), self.drain_events())

    def _healthy_sample(self, reading: Reading | ReadFailure) -> bool:
        """A reading that is not flagged and all finite updates the sensing: True."""
        if isinstance(reading, ReadFailure) or not reading.status.ok:
            return False
        motor, pulley = reading.motor, reading.pulley
        if type(motor) is tuple and type(pulley) is tuple and len(motor) == len(pulley) == 4:
            m, p = list(motor), list(pulley)  # a driver's tuples of floats (the sim's read_floats)
        elif (  # the drivers' float arrays of shape (4,): no conversion needed
            type(motor) is np.ndarray
            and type(pulley) is np.ndarray
            and motor.dtype is _FLOAT
            and pulley.dtype is _FLOAT
            and motor.shape == _FOUR
            and pulley.shape == _FOUR
        ):
            m, p = motor.tolist(), pulley.tolist()
        else:
            motor, m = four_angles(motor, "motor")
            pulley, p = four_angles(pulley, "pulley")
        if not (all(map(math.isfinite, m)) and all(map(math.isfinite, p))):
            return False
        self.reading_ok = True
        self.bad_readings = 0
        self._sensed = self.filter.update_lists(reading.t, motor, pulley, m, p)
        return True

    def _bad_reading(self, reading: Reading | ReadFailure, now: float) -> None:
        """A failed read faults at once, unless it is transient (a timeout after the bus
        driver's retries). A reading the driver flags (stale, missing, device error bits), a
        non-finite one or a transient failure is a *bad reading*: the command is held, and
        ``stale_ticks`` of them in a row fault."""
        if isinstance(reading, ReadFailure):
            if not reading.transient:
                self.reading_ok = False
                self._raise_fault(now, "driver_error", reading.message)
                return
            why = reading.message
        else:
            stale = [n for n, s in zip(JOINT_NAMES, reading.status.stale, strict=True) if s]
            why = ", ".join(reading.status.faults) or (
                f"stale: {','.join(stale)}" if stale else "non-finite reading"
            )
        self.reading_ok = False
        self.bad_readings += 1
        self.bad_reading_ticks += 1
        if self.bad_readings >= self.safety_config.stale_ticks:
            self._raise_fault(
                now, "stale_reading", f"{self.bad_readings} bad readings in a row ({why})"
            )

    def _controller_step(self, now: float) -> list[float]:
        """The active controller's motor commands [rad] (a list)."""
        if self.sequencer is not None:
            # the sequencer computes on the lists; it asks for the Proprioception (arrays) only
            # when a controller starts
            cmd = self.sequencer.step_floats(self._sensed, self.period, self.filter.proprioception)
            self._after_sequencer_step(now)
            return cmd
        if self.controller is _OPEN:
            self._ramp_open(now)
        elif self.controller is _ADOPTED:
            return self.hold_cmd.tolist()
        motor, pulley, _, _, tau = self._sensed
        return self.modes.step_floats(motor, pulley, tau, self.period)

    def _ramp_open(self, now: float) -> None:
        """Move the motor setpoints toward the pose at its rates; once they are there, watch
        the joints arrive: ``pose_reached``, or ``stalled`` when something stops them."""
        if self._open_reached:
            return
        current = self.modes.setpoints.tolist()
        pose = self._pose_target
        if current != pose:
            dt = self.period
            target = [
                c + min(max(o - c, -r * dt), r * dt)
                for c, o, r in zip(current, pose, self._pose_rates, strict=True)
            ]
            self.modes.set_all([SeaMode.MOTOR_POSITION] * 4, target)
            return
        self._pose_settling = 0.0 if self._pose_settling < 0 else self._pose_settling + self.period
        q, qd = self._sensed[2], self._sensed[3]
        off = [
            n
            for n, qi, want in zip(JOINT_NAMES, q, self._pose_q, strict=True)
            if abs(qi - want) > POSE_TOLERANCE
        ]
        if not off and max(map(abs, qd)) < POSE_STILL:
            self._open_reached = True
            ap = aperture(self.params, fingertips(self.params, q))
            self._emit(now, EventKind.POSE_REACHED, self._pose_request, {"aperture": ap})
        elif self._pose_settling >= POSE_SETTLE_S:
            self._open_reached = True
            self._emit(now, EventKind.STALLED, self._pose_request, {"joints": off})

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
        self.modes.reset(sense, self.last_cmd)
        self._switch_modes(sense, [SeaMode.MOTOR_POSITION] * 4, force=True)
        if pose is None:
            pose = (
                self.open_pose.tolist(),
                list(self.params.joint_lower),
                [self.safety_config.open_speed] * 4,
            )
        self._pose_target, self._pose_q, self._pose_rates = pose
        self._pose_request = request
        self._pose_settling = -1.0
        self._open_reached = False
        self._grasped = False
        self._release_requested = False
        self.controller = Controller.OPEN
        self.lease_until = None

    def _hold_value(self, sense: Proprioception, i: int, mode: SeaMode) -> float:
        """What actuator ``i`` measures now in ``mode``'s setpoint units."""
        if mode is SeaMode.MOTOR_POSITION:
            return float(self.last_cmd[i])
        if mode is SeaMode.PULLEY_POSITION:
            return float(sense.pulley[i])
        return float(sense.tau[i])

    def _switch_modes(self, sense: Proprioception, modes: list[SeaMode], force: bool = False):
        """Change SEA modes bumplessly, each holding what it measures, before new setpoints.

        SeaModes re-bases a changed mode's integrator on its next step so that the first command
        equals the last one sent; a zero-length step here does that re-basing while the setpoint
        still equals the measured value, so the setpoints set afterwards act in full (a motor
        position setpoint is reached exactly, not offset by the re-basing).
        """
        changed = force
        for i, mode in enumerate(modes):
            if force or mode is not self.modes.modes[i]:
                self.modes.set(i, mode, self._hold_value(sense, i, mode))
                changed = True
        if changed:
            self.modes.step(sense, 0.0)

    def _set_phase(self, phase: Phase, now: float, request: int | None = None) -> None:
        if phase != self.phase:
            previous, self.phase = self.phase, phase
            self._emit(
                now,
                EventKind.PHASE,
                request if request is not None else self.grasp_request,
                {"phase": phase.value, "previous": previous.value},
            )

    def _enter_hold(self, phase: Phase, now: float, request: int | None) -> None:
        sense = self.sense
        measured = sense.motor if sense is not None else self.last_cmd
        self.hold_cmd = np.clip(measured, self.limits.motor_min, self.limits.motor_max)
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
        self.controller = Controller.HOLD
        self.lease_until = None
        self._set_phase(phase, now, request)

    def _raise_fault(self, now: float, code: str, message: str) -> None:
        if self.phase is Phase.FAULT:
            return
        self.fault = {"code": code, "message": message}
        self._emit(now, EventKind.FAULT, None, dict(self.fault))
        self._enter_hold(Phase.FAULT, now, None)

    # --- requests -----------------------------------------------------------------------------
    def apply(self, request: Request, now: float) -> Reply:
        """Apply one validated request at the tick boundary.

        The reply's fields carry ``applied_seq`` (the first tick whose command reflects the
        request: the next one), ``phase`` and what the verb adds (``request``: the id that the
        events of this request carry)."""
        if self.sense is None:
            return Reply(False, {}, Code.WRONG_PHASE, f"{request.verb}: not started")
        handler = self._handlers().get(type(request))
        try:
            if handler is None:
                raise RequestRejected(Code.UNKNOWN_VERB, f"verb: {request.verb!r}")
            fields = handler(request, now)
        except RequestRejected as exc:
            return Reply(False, {}, exc.code, exc.message)
        return Reply(True, {"applied_seq": self.seq + 1, "phase": self.phase.value, **fields})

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

    def _apply_reset(self, request: ResetRequest, now: float) -> dict[str, Any]:
        raise RequestRejected(Code.UNSUPPORTED, "reset: the driver has no scene to set up")

    def _new_request(self, verb: str, now: float, details: Mapping[str, Any]) -> int:
        rid = self.next_request_id
        self.next_request_id += 1
        self._emit(now, EventKind.REQUEST, rid, {"verb": str(verb), **details})
        return rid

    def _apply_stop(self, request: StopRequest, now: float) -> dict[str, Any]:
        rid = self._new_request(request.verb, now, {})
        if self.phase is not Phase.FAULT:
            self._emit(now, EventKind.ESTOP, rid, {})
            self._enter_hold(Phase.STOPPED, now, rid)
        return {"request": rid}

    def _apply_clear_fault(self, request: ClearFaultRequest, now: float) -> dict[str, Any]:
        if self.phase not in HOLD_PHASES:
            raise RequestRejected(
                Code.WRONG_PHASE, f"clear_fault: nothing to clear in phase {self.phase}"
            )
        if not self.reading_ok:
            raise RequestRejected(
                Code.FAULT_PERSISTS, "clear_fault: the driver still reports bad readings"
            )
        rid = self._new_request(request.verb, now, {})
        cleared = self.fault
        self.fault = None
        self._enter_open(self.sense)
        self._set_phase(Phase.IDLE, now, rid)
        self._emit(now, EventKind.FAULT_CLEARED, rid, {"cleared": cleared})
        return {"request": rid}

    def _require_not_held(self, verb: str) -> None:
        if self.phase is Phase.FAULT:
            raise RequestRejected(Code.FAULT, f"{verb}: in fault ({self.fault}); clear_fault first")
        if self.phase is Phase.STOPPED:
            raise RequestRejected(Code.WRONG_PHASE, f"{verb}: e-stopped; clear_fault first")

    def _apply_grasp(self, request: GraspRequest, now: float) -> dict[str, Any]:
        self._require_not_held(request.verb)
        adopted = self.controller is _ADOPTED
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
        sequencer.reset(self.sense, self.last_cmd)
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
        if self.sequencer is not None:
            self.sequencer.request_release()
            self._release_requested = True
            self._set_phase(self.sequencer.phase, now)  # the reply says release, as it is
            return {"request": self.grasp_request}
        at_open = self._pose_target == self.open_pose.tolist()
        if self.controller is Controller.OPEN and at_open:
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
        motor = np.clip(motor, self.limits.motor_min, self.limits.motor_max).tolist()
        now_ap = aperture(self.params, fingertips(self.params, self._sensed[2]))
        duration = max(abs(now_ap - reached) / request.speed, self.period)  # [s]
        top = self.safety_config.max_motor_speed
        rates = [
            min(max(abs(m - c) / duration, 1e-6), top)
            for m, c in zip(motor, self.modes.setpoints.tolist(), strict=True)
        ]
        rid = self._new_request(request.verb, now, request.to_fields())
        self._enter_open(self.sense, request=rid, pose=(motor, q, rates))
        return {"request": rid, "aperture": reached}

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
        return Reply(True, {"applied_seq": self.seq + 1, "phase": self.phase.value, "request": rid})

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
            self.modes.reset(sense, self.last_cmd)
        modes = [m or current for m, current in zip(request.modes, self.modes.modes, strict=True)]
        self._switch_modes(sense, modes, force=not streaming)
        self.controller = Controller.SEA
        for i, (mode, sp) in enumerate(zip(request.modes, request.setpoints, strict=True)):
            if mode is not None and sp is not None:
                self.modes.set(i, mode, sp)
        self.lease_until = now + lease
        return {"lease": lease, "sea_modes": [m.value for m in self.modes.modes]}

    # --- outputs ------------------------------------------------------------------------------
    def _emit(self, now: float, kind: str, request: int | None, details: dict[str, Any]) -> None:
        self._events.append(SupervisorEvent(now, self.seq, str(kind), request, details))

    def sea_modes(self) -> list[str]:
        """What drives each actuator: a SEA mode, or the hand-level controller's name."""
        if self.sequencer is not None:
            return list(self.sequencer.sea_modes)
        if self.controller is _HOLD or self.controller is _ADOPTED:
            return [_MOTOR_POSITION] * 4
        return list(self.modes.mode_values)

    def snapshot(self, now: float) -> GripperState:
        """The state now (new lists: the caller may keep or change them)."""
        s = self.sense
        vectors = s.motor.tolist(), s.pulley.tolist(), s.q.tolist(), s.qd.tolist(), s.tau.tolist()
        return self._state(now, *vectors)

    def _state(
        self,
        now: float,
        motor: list[float],
        pulley: list[float],
        q: list[float],
        qd: list[float],
        tau: list[float],
    ) -> GripperState:
        """The state with these sensed vectors (lists the state may own)."""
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
                q,
                qd,
                tau,
                motor,
                pulley,
                list(self._last_cmd_l),
                list(self._limited),
                lease,
                self.grasp_request,
                None if self.fault is None else dict(self.fault),
                phase in GRASPED_PHASES,
            ),
        )


_FLOAT = np.dtype(float)
_FOUR = (4,)
_new_tuple = tuple.__new__
# what the tick compares with, as module constants (an Enum member's lookup on its class costs
# several times the comparison)
_OPEN, _HOLD, _IDLE = Controller.OPEN, Controller.HOLD, Phase.IDLE
_ADOPTED = Controller.ADOPTED
_MOTOR_POSITION = SeaMode.MOTOR_POSITION.value


# --- the shells' shared half-tick ---------------------------------------------------------------
def run_tick(supervisor: Supervisor, driver: DriverPort, now: float) -> TickOutput:
    """``driver.read_floats()`` -> :meth:`Supervisor.step` -> ``driver.write_floats()`` (the
    float forms of ``read`` and ``write``, see :class:`~seagrip.drivers.base.Driver`), with
    driver errors handed to the supervisor as faults (the daemon loop and the experiment runner
    both tick through this). A timeout (the bus's retries spent within the tick) is a bad
    reading: the tick runs on the last good one. Nothing a driver raises leaves the tick: an
    error outside the driver error tree is a driver fault too, named by its type."""
    try:
        reading: Reading | ReadFailure = driver.read_floats()
    except DriverTimeout as exc:
        reading = ReadFailure(f"read timed out: {exc}", transient=True)
    except DriverError as exc:
        reading = ReadFailure(f"read: {exc}", transient=False)
    except Exception as exc:  # noqa: BLE001 - a driver bug must not stop the loop either
        reading = ReadFailure(f"read: {type(exc).__name__}: {exc}", transient=False)
    out = supervisor.step(reading, now)
    try:
        driver.write_floats(supervisor._last_cmd_l)  # out.command as the list it was made from
    except Exception as exc:  # noqa: BLE001 - DriverError, or a driver bug: a fault either way
        what = str(exc) if isinstance(exc, DriverError) else f"{type(exc).__name__}: {exc}"
        failed = supervisor.command_failed(f"write: {what}", now)
        return TickOutput(failed.command, failed.state, out.events + failed.events)
    return out


def apply_request(
    supervisor: Supervisor, driver: DriverPort, request: Request, now: float
) -> Reply:
    """:meth:`Supervisor.apply`, plus what needs the driver: the device reset a ``clear_fault``
    of a fault needs (reopen a bus that went away, reboot a servo in hardware error; a reset
    that fails refuses the request with what the driver said), after which the supervisor
    starts again from a fresh reading (:meth:`Supervisor.resume`: no command jump, a held
    object stays held); and the scene a sim driver sets up again for
    ``reset``."""
    if isinstance(request, ResetRequest):
        return _reset_scene(supervisor, driver, request, now)
    if isinstance(request, ClearFaultRequest) and supervisor.phase is Phase.FAULT:
        try:
            driver.clear_faults()
            held = driver.held_command()  # what the devices hold, else what was last sent
            held = supervisor.last_cmd if held is None else held
            return supervisor.resume(driver.read(), now, request, held)
        except Exception as exc:  # noqa: BLE001 - DriverError, or a driver bug: refused either way
            what = str(exc) if isinstance(exc, DriverError) else f"{type(exc).__name__}: {exc}"
            return Reply(False, {}, Code.FAULT_PERSISTS, f"clear_fault: {what}")
    return supervisor.apply(request, now)


def _reset_scene(
    supervisor: Supervisor, driver: DriverPort, request: ResetRequest, now: float
) -> Reply:
    """``reset``: in ``idle`` the whole scene (the hand opens); during a grasp only
    ``object = "none"``, which takes the object out of the hand."""
    phase = supervisor.phase
    if phase in HOLD_PHASES:
        return Reply(False, {}, Code.WRONG_PHASE, f"reset: in phase {phase}; clear_fault first")
    keep_hand = supervisor.sequencer is not None
    if keep_hand and (
        request.object != "none" or request.location is not None or request.friction is not None
    ):
        return Reply(
            False,
            {},
            Code.WRONG_PHASE,
            f"reset: a grasp is in progress ({phase}); only object = 'none' (take it away)",
        )
    try:
        driver.reset_scene(request, keep_hand=keep_hand)
        return supervisor.restart(driver.read(), now, request)
    except RequestRejected as exc:
        return Reply(False, {}, exc.code, exc.message)
    except ConfigError as exc:
        return Reply(False, {}, Code.OUT_OF_RANGE, f"reset: {exc}")
    except DriverError as exc:
        return Reply(False, {}, Code.FAULT, f"reset: {exc}")
    except ValueError as exc:  # a scene the simulator cannot build (e.g. a sub-micron object)
        return Reply(False, {}, Code.OUT_OF_RANGE, f"reset: the scene cannot be built: {exc}")
