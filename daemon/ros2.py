"""ROS 2 on the daemon's own zenoh session (``seagripd --ros2``): ``<ns>/joint_states``
(``sensor_msgs/msg/JointState``) and the action ``<ns>/gripper_cmd``
(``control_msgs/action/GripperCommand``) in rmw_zenoh's layout (:mod:`.rmw_zenoh`), so a ROS 2
system on ``rmw_zenoh_cpp`` sees the gripper with no bridge process.

The loop hands this module the state and events it has already built (:meth:`Ros2Node.offer`:
an attribute store, a queue put when something happened); one thread (``seagripd-ros2``) does
everything else: CDR encoding, publishing, the action's goals. Goals become typed requests queued
like wire requests (:meth:`ZenohService.submit`), so the supervisor sees the same requests it sees
from any client.

GripperCommand mapping (``docs/ros2.md``):

* ``position`` [m] is the **fingertip gap**: the distance across the palm between the two
  fingertips (planar forward kinematics of the measured joint angles; negative once the tips
  have crossed). The open pose of the default hand is about 0.27 m.
* a goal with ``command.position >= ros2.open_position`` (0.2 m) opens the hand (``release``);
  a smaller one grasps (``grasp``, fingertip, MIMO) with ``torque = command.max_effort`` [N*m]
  clamped to the grasp torque range (0, 1] N*m; ``max_effort <= 0`` uses the configured default.
* feedback and result: ``position`` (gap), ``effort`` (mean proximal joint torque [N*m]),
  ``stalled`` (the grasp holds: the fingers squeeze the object and do not move),
  ``reached_goal`` (``|gap - goal| <= ros2.goal_tolerance``).
* a grasp that holds SUCCEEDS; one that fails, times out or is aborted (a fault, an e-stop, a
  newer goal) is ABORTED. A release SUCCEEDS once the hand is back in the open pose.
* cancel releases the hand; the goal ends CANCELED when it is open.
* a goal the supervisor refuses (e.g. a grasp while one is held) is rejected.
* bad input is refused like on the wire, with a rate-limited log line each (the daemon's
  refusal log): a request over ``MAX_REQUEST_BYTES`` (not copied, not decoded), more than
  :data:`MAX_QUEUED` requests waiting, a payload that is not the service's CDR (an unknown
  encapsulation, a short or long body), and a goal whose ``position`` or ``max_effort`` is not
  finite, or whose ``position`` lies outside :data:`POSITION` or is subnormal (a body whose byte
  order differs from its header's). A refused ``send_goal`` is answered ``accepted = false``, a
  refused ``get_result`` with status UNKNOWN, a refused ``cancel_goal`` with
  ``ERROR_REJECTED``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import threading
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from seagrip.clients.protocol import MAX_REQUEST_BYTES, Code, EventKind, F
from seagrip.controllers.errors import RequestRejected
from seagrip.controllers.outputs import GripperState
from seagrip.controllers.params import GripperParams
from seagrip.controllers.touch_geometry import finger_segments
from seagrip.controllers.vocabulary import (
    JOINT_NAMES,
    Controller,
    GraspRequest,
    Outcome,
    Phase,
    ReleaseRequest,
)

from . import journal, rmw_zenoh, ros2_types
from .ecosystem_config import Ros2Config
from .ros2_input import decode, goal_position, grasp_torque, payload
from .service import ZenohService

log = logging.getLogger("seagripd.ros2")

ACTION = "gripper_cmd"
SEND_GOAL = ros2_types.GRIPPER_COMMAND + "_SendGoal"
GET_RESULT = ros2_types.GRIPPER_COMMAND + "_GetResult"
FEEDBACK = ros2_types.GRIPPER_COMMAND + "_FeedbackMessage"

# action_msgs/msg/GoalStatus
STATUS_UNKNOWN, STATUS_ACCEPTED, STATUS_EXECUTING, STATUS_CANCELING = 0, 1, 2, 3
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6
TERMINAL = (STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED)
# action_msgs/srv/CancelGoal return codes
CANCEL_NONE, CANCEL_REJECTED, CANCEL_UNKNOWN_GOAL, CANCEL_TERMINATED = 0, 1, 2, 3
OPEN_TOLERANCE = 0.05  # [rad] motors within this of the open pose: open
KEEP_TERMINAL = 16  # finished goals kept for get_result and the status array
MAX_QUEUED = 64  # service requests waiting for the ros2 thread; beyond: refused at once
ERROR_LOG_PERIOD_S = 10.0  # [s] at most one traceback of the ros2 thread per period


def fingertip_gap(params: GripperParams, q: Sequence[float]) -> float:
    """The gap across the palm between the two fingertips [m] (negative once they cross)."""
    f1, f2 = finger_segments(params, np.asarray(q, dtype=float))
    return float(f2[1][1][0] - f1[1][1][0])


def hand_is_open(state: GripperState, open_pose: Sequence[float]) -> bool:
    """Idle in the open pose: the open controller's command has arrived there and the motors
    follow it within :data:`OPEN_TOLERANCE`."""
    return (
        state.phase == Phase.IDLE
        and state.controller == Controller.OPEN
        and all(abs(c - o) < 1e-6 for c, o in zip(state.cmd, open_pose, strict=False))
        and all(abs(c - m) < OPEN_TOLERANCE for c, m in zip(state.cmd, state.motor, strict=False))
    )


def measure(
    params: GripperParams, state: GripperState, goal_position: float, tolerance: float
) -> tuple[float, float, bool, bool]:
    """A goal's feedback and result: gap [m], effort [N*m], stalled, reached_goal."""
    gap = fingertip_gap(params, state.q)
    effort = 0.5 * (state.tau[0] + state.tau[2])
    return gap, float(effort), state.phase == Phase.HOLD, abs(gap - goal_position) <= tolerance


def ros_uuid(types: Any, uid: bytes):
    """``unique_identifier_msgs/msg/UUID`` of 16 bytes."""
    return types["unique_identifier_msgs/msg/UUID"](uuid=np.frombuffer(uid, dtype=np.uint8).copy())


def cancel_candidates(goals: Any, uid: bytes, stamp: Any) -> tuple[bool, list[Goal]]:
    """CancelGoal's policy: the zero id cancels everything; else the goal with ``uid`` and
    those accepted at or before ``stamp`` (a nonzero time). (everything?, the goals)."""
    everything = uid == bytes(16)
    return everything, [g for g in goals if everything or g.uid == uid or _before(g.stamp, stamp)]


def ros_time(types: Any, t: float):
    """``builtin_interfaces/msg/Time`` of ``t`` [s since the UNIX epoch]."""
    sec = math.floor(t)
    return types["builtin_interfaces/msg/Time"](
        sec=int(sec), nanosec=min(int((t - sec) * 1e9), 999_999_999)
    )


class ErrorLog:
    """The ros2 thread's unexpected errors: each counted, a traceback at most every
    :data:`ERROR_LOG_PERIOD_S`."""

    def __init__(self) -> None:
        self.count = 0
        self._last = -math.inf

    def log(self, exc: Exception) -> None:
        self.count += 1
        now = time.monotonic()
        if now - self._last >= ERROR_LOG_PERIOD_S:
            self._last = now
            log.error("ROS 2 node (%d errors since start)", self.count, exc_info=exc)


@dataclass
class Goal:
    uid: bytes  # 16 bytes
    stamp: tuple[int, int]  # (sec, nanosec) of acceptance
    position: float  # [m] the goal's gap
    release: bool  # opens the hand (else grasps)
    status: int = STATUS_ACCEPTED
    request: int | None = None  # the supervisor's request id of a grasp
    result: tuple[float, float, bool, bool] | None = None
    result_queries: list[Any] = field(default_factory=list)
    canceling: bool = False
    applied_seq: int = 0  # the loop applied the goal's request at this tick


class Ros2Node:
    """The ROS 2 node of one gripper on the daemon's session; a thread and its queues."""

    def __init__(
        self,
        service: ZenohService,
        cfg: Ros2Config,
        gripper_id: str,
        params: GripperParams,
        open_pose: Sequence[float],
    ):
        self.service = service
        self.open_pose = [float(x) for x in open_pose]
        self.cfg = cfg
        self.params = params
        self.namespace = cfg.resolved_namespace(gripper_id)
        self.joint_names = [cfg.joint_prefix + n for n in JOINT_NAMES]
        self._every_state = cfg.rate_hz <= 0
        self._js_period = 0.0 if self._every_state else 1.0 / cfg.rate_hz
        self._fb_period = 1.0 / cfg.feedback_rate_hz
        self._latest: GripperState | None = None
        self._inbox: queue.SimpleQueue[tuple] = queue.SimpleQueue()
        self._goals: OrderedDict[bytes, Goal] = OrderedDict()
        self._active: Goal | None = None
        self._stop = False
        self._thread: threading.Thread | None = None
        self._node: rmw_zenoh.Node | None = None
        self._offset = time.time() - time.monotonic()
        self._types = ros2_types.typestore().types
        self.published = 0
        self._errors = ErrorLog()

    # --- from the loop ------------------------------------------------------------------------
    def offer(self, state: GripperState, events: Sequence[dict[str, Any]] = ()) -> None:
        """The tick's state and events (cheap: a store, and a queue put when needed)."""
        self._latest = state
        if events:
            self._inbox.put(("events", events))
        elif self._every_state:
            self._inbox.put(("state",))

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self) -> None:
        """Declare the node and its entities and start the thread (before the loop runs: the
        type store generates its CDR code here, not while the loop shares the GIL)."""
        store = ros2_types.typestore()
        for name in (
            ros2_types.JOINT_STATE, FEEDBACK, ros2_types.GOAL_STATUS_ARRAY,
            SEND_GOAL + "_Request", SEND_GOAL + "_Response", GET_RESULT + "_Request",
            GET_RESULT + "_Response", ros2_types.CANCEL_GOAL + "_Request",
            ros2_types.CANCEL_GOAL + "_Response",
        ):  # fmt: skip
            store.get_msgdef(name)
        cfg = self.cfg
        node = rmw_zenoh.Node(self.service.session, cfg.domain_id, self.namespace, cfg.node_name)
        self._node = node
        self._js = node.publisher("joint_states", ros2_types.JOINT_STATE)
        base = f"{ACTION}/_action/"
        self._feedback = node.publisher(base + "feedback", FEEDBACK)
        self._status = node.publisher(
            base + "status", ros2_types.GOAL_STATUS_ARRAY, rmw_zenoh.STATUS_QOS
        )
        self._srv_goal = node.service(
            base + "send_goal", SEND_GOAL, lambda q: self._take("send_goal", q)
        )
        self._srv_cancel = node.service(
            base + "cancel_goal", ros2_types.CANCEL_GOAL, lambda q: self._take("cancel", q)
        )
        self._srv_result = node.service(
            base + "get_result", GET_RESULT, lambda q: self._take("get_result", q)
        )
        self._thread = threading.Thread(target=self._run, name="seagripd-ros2", daemon=True)
        self._thread.start()
        log.info(
            "ROS 2 (rmw_zenoh): domain %d, node %s%s, %s/joint_states, action %s/%s",
            cfg.domain_id, self.namespace.rstrip("/") + "/", cfg.node_name,
            self.namespace.rstrip("/"), self.namespace.rstrip("/"), ACTION,
        )  # fmt: skip

    def close(self) -> None:
        """Abort what runs, answer waiting result requests, undeclare the node."""
        self._stop = True
        self._inbox.put(("stop",))
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self._node is not None:
            self._node.close()
            self._node = None

    # --- zenoh threads: the request bound -------------------------------------------------------
    def _take(self, kind: str, query: zenoh.Query) -> None:
        """Queue a service request for the ros2 thread, or refuse it here: too large (before
        it is copied) or too many waiting."""
        payload = query.payload
        if payload is not None and len(payload) > MAX_REQUEST_BYTES:
            self._refuse(
                kind,
                query,
                Code.TOO_LARGE,
                f"payload: {len(payload)} bytes, more than {MAX_REQUEST_BYTES}",
            )
        elif self._inbox.qsize() >= MAX_QUEUED:
            self._refuse(kind, query, Code.BUSY, f"more than {MAX_QUEUED} requests queued")
        else:
            self._inbox.put((kind, query))

    def _refuse(self, kind: str, query: zenoh.Query, code: str, message: str) -> None:
        """Answer a refused service request with its service's "no" and log it (rate-limited
        by the daemon's refusal log)."""
        journal.refused(f"ros2 {kind}", code, message)
        T = self._types
        try:
            if kind == "send_goal":
                stamp = self._time()
                response = T[SEND_GOAL + "_Response"](accepted=False, stamp=stamp)
                rmw_zenoh.reply(query, self._srv_goal.key, response, SEND_GOAL + "_Response")
            elif kind == "get_result":
                self._respond_result(query, None)
                return
            elif kind == "cancel":
                name = ros2_types.CANCEL_GOAL + "_Response"
                response = T[name](return_code=CANCEL_REJECTED, goals_canceling=[])
                rmw_zenoh.reply(query, self._srv_cancel.key, response, name)
        finally:
            query.drop()

    # --- the ros2 thread ----------------------------------------------------------------------
    def _run(self) -> None:
        now = time.monotonic()
        next_js = now
        next_fb = now
        last_seq = -1
        while True:
            timeout = max(0.0, min(next_js, next_fb) - time.monotonic())
            try:
                item = self._inbox.get(timeout=timeout)
            except queue.Empty:
                item = None
            try:
                if item is not None:
                    if item[0] == "stop":
                        self._shutdown()
                        return
                    self._handle(item)
                now = time.monotonic()
                state = self._latest
                if state is not None and state.seq != last_seq:
                    if self._every_state or now >= next_js:
                        self._publish_joint_states(state)
                        last_seq = state.seq
                        next_js = now + self._js_period
                    if self._active is not None:
                        self._progress(state)
                if now >= next_fb:
                    next_fb = now + self._fb_period
                    if self._active is not None and state is not None:
                        self._publish_feedback(self._active, state)
                if now >= next_js and not self._every_state:
                    next_js = now + self._js_period
            except Exception as exc:  # a bug: logged (a traceback at most every 10 s), goes on
                self._errors.log(exc)

    def _handle(self, item: tuple) -> None:
        kind = item[0]
        if kind in ("send_goal", "cancel", "get_result"):
            try:
                self._serve(kind, item[1])
            except RequestRejected as exc:
                self._refuse(kind, item[1], exc.code, exc.message)
        elif kind == "events":
            for event in item[1]:
                self._on_event(event)
        elif kind == "applied":
            self._on_applied(*item[1:])

    def _serve(self, kind: str, query: zenoh.Query) -> None:
        if kind == "send_goal":
            self._on_send_goal(query)
        elif kind == "cancel":
            self._on_cancel(query)
        else:
            self._on_get_result(query)

    # --- messages -----------------------------------------------------------------------------
    def _time(self, t_monotonic: float | None = None):
        t = time.time() if t_monotonic is None else t_monotonic + self._offset
        return ros_time(self._types, t)

    def _uuid(self, uid: bytes):
        return ros_uuid(self._types, uid)

    def _publish_joint_states(self, state: GripperState) -> None:
        T = self._types
        message = T[ros2_types.JOINT_STATE](
            header=T["std_msgs/msg/Header"](stamp=self._time(state.t), frame_id=""),
            name=self.joint_names,
            position=np.asarray(state.q, dtype=np.float64),
            velocity=np.asarray(state.qd, dtype=np.float64),
            effort=np.asarray(state.tau, dtype=np.float64),
        )
        self._js.publish(message)
        self.published += 1

    def _measure(self, goal: Goal, state: GripperState) -> tuple[float, float, bool, bool]:
        return measure(self.params, state, goal.position, self.cfg.goal_tolerance)

    def _feedback_body(self, values: tuple[float, float, bool, bool], kind: str):
        gap, effort, stalled, reached = values
        return self._types[f"{ros2_types.GRIPPER_COMMAND}_{kind}"](
            position=gap, effort=effort, stalled=stalled, reached_goal=reached
        )

    def _publish_feedback(self, goal: Goal, state: GripperState) -> None:
        message = self._types[FEEDBACK](
            goal_id=self._uuid(goal.uid),
            feedback=self._feedback_body(self._measure(goal, state), "Feedback"),
        )
        self._feedback.publish(message)

    def _publish_status(self) -> None:
        T = self._types
        statuses = [
            T["action_msgs/msg/GoalStatus"](
                goal_info=self._goal_info(g),
                status=g.status,
            )
            for g in self._goals.values()
        ]
        self._status.publish(T[ros2_types.GOAL_STATUS_ARRAY](status_list=statuses))

    def _goal_info(self, goal: Goal):
        T = self._types
        return T["action_msgs/msg/GoalInfo"](
            goal_id=self._uuid(goal.uid),
            stamp=T["builtin_interfaces/msg/Time"](sec=goal.stamp[0], nanosec=goal.stamp[1]),
        )

    # --- goals --------------------------------------------------------------------------------
    def _on_send_goal(self, query: zenoh.Query) -> None:
        request = decode(payload(query), SEND_GOAL + "_Request")
        uid = bytes(np.asarray(request.goal_id.uuid, dtype=np.uint8))
        command = request.goal.command
        position = goal_position(command.position)
        max_effort = float(command.max_effort)
        if not math.isfinite(max_effort):
            raise RequestRejected(
                Code.BAD_TYPE, f"command.max_effort: must be finite, got {max_effort}"
            )
        now = self._time()
        goal = Goal(uid, (now.sec, now.nanosec), position, position >= self.cfg.open_position)
        state = self._latest
        if goal.release and state is not None and self._is_open(state):
            self._respond_goal(query, goal, True)  # already open: nothing to do
            self._admit(goal)
            self._finish(goal, STATUS_SUCCEEDED, state)
            return
        typed = ReleaseRequest() if goal.release else GraspRequest(torque=grasp_torque(max_effort))
        self.service.submit(typed, lambda reply: self._inbox.put(("applied", query, goal, reply)))

    def _on_applied(self, query: zenoh.Query, goal: Goal, reply: dict[str, Any]) -> None:
        if not reply.get(F.OK.value):
            error = reply.get(F.ERROR.value) or {}
            log.info("GripperCommand goal rejected: %s", error.get(F.MESSAGE.value))
            self._respond_goal(query, goal, False)
            return
        goal.request = reply.get(F.REQUEST.value)
        goal.applied_seq = int(reply.get("applied_seq") or 0)
        previous = self._active
        self._respond_goal(query, goal, True)
        self._admit(goal)
        if previous is not None and previous.status not in TERMINAL:
            self._finish(previous, STATUS_ABORTED, self._latest)  # preempted by the new goal
        goal.status = STATUS_EXECUTING
        self._active = goal
        self._publish_status()

    def _admit(self, goal: Goal) -> None:
        self._goals[goal.uid] = goal
        while len(self._goals) > KEEP_TERMINAL + 1:
            oldest = next(iter(self._goals.values()))
            if oldest.status not in TERMINAL:
                break
            self._goals.popitem(last=False)

    def _respond_goal(self, query: zenoh.Query, goal: Goal, accepted: bool) -> None:
        T = self._types
        stamp = T["builtin_interfaces/msg/Time"](sec=goal.stamp[0], nanosec=goal.stamp[1])
        response = T[SEND_GOAL + "_Response"](accepted=accepted, stamp=stamp)
        try:
            rmw_zenoh.reply(query, self._srv_goal.key, response, SEND_GOAL + "_Response")
        finally:
            query.drop()

    def _on_event(self, event: dict[str, Any]) -> None:
        goal = self._active
        if goal is None:
            return
        kind = event.get(F.KIND.value)
        state = self._latest
        if kind in (EventKind.FAULT, EventKind.ESTOP):
            self._finish(goal, STATUS_ABORTED, state)
        elif (
            kind == EventKind.GRASP_DONE
            and not (goal.release or goal.canceling)
            and event.get(F.REQUEST.value) == goal.request
        ):
            ok = event.get(F.OUTCOME.value) == Outcome.HOLDING
            self._finish(goal, STATUS_SUCCEEDED if ok else STATUS_ABORTED, state)

    def _is_open(self, state: GripperState) -> bool:
        return hand_is_open(state, self.open_pose)

    def _progress(self, state: GripperState) -> None:
        """A release (or a cancel) ends when the hand is back in the open pose."""
        goal = self._active
        if goal is None or state.seq <= goal.applied_seq:
            return
        if (goal.release or goal.canceling) and self._is_open(state):
            self._finish(goal, STATUS_CANCELED if goal.canceling else STATUS_SUCCEEDED, state)

    def _finish(self, goal: Goal, status: int, state: GripperState | None) -> None:
        if goal.status in TERMINAL:
            return
        goal.status = status
        if state is not None:
            goal.result = self._measure(goal, state)
        else:
            goal.result = (math.nan, math.nan, False, False)
        if self._active is goal:
            self._active = None
        for query in goal.result_queries:
            self._respond_result(query, goal)
        goal.result_queries.clear()
        self._publish_status()

    def _on_get_result(self, query: zenoh.Query) -> None:
        request = decode(payload(query), GET_RESULT + "_Request")
        uid = bytes(np.asarray(request.goal_id.uuid, dtype=np.uint8))
        goal = self._goals.get(uid)
        if goal is None:
            self._respond_result(query, None)
        elif goal.status in TERMINAL:
            self._respond_result(query, goal)
        else:
            goal.result_queries.append(query)  # answered when the goal ends

    def _respond_result(self, query: zenoh.Query, goal: Goal | None) -> None:
        values = (0.0, 0.0, False, False) if goal is None or goal.result is None else goal.result
        response = self._types[GET_RESULT + "_Response"](
            status=STATUS_UNKNOWN if goal is None else goal.status,
            result=self._feedback_body(values, "Result"),
        )
        try:
            rmw_zenoh.reply(query, self._srv_result.key, response, GET_RESULT + "_Response")
        finally:
            query.drop()

    def _on_cancel(self, query: zenoh.Query) -> None:
        name = ros2_types.CANCEL_GOAL
        request = decode(payload(query), name + "_Request")
        info = request.goal_info
        uid = bytes(np.asarray(info.goal_id.uuid, dtype=np.uint8))
        everything, candidates = cancel_candidates(self._goals.values(), uid, info.stamp)
        if not everything and not candidates and uid not in self._goals:
            code, canceling = CANCEL_UNKNOWN_GOAL, []
        else:
            canceling = [g for g in candidates if g.status not in TERMINAL]
            code = CANCEL_NONE if canceling else CANCEL_TERMINATED
        for goal in canceling:
            goal.canceling = True
            goal.status = STATUS_CANCELING
        if canceling:
            state = self._latest
            if state is not None and self._is_open(state):
                for goal in canceling:
                    self._finish(goal, STATUS_CANCELED, state)
            else:
                # the goals end CANCELED once the hand is open (seen in the state), so the
                # release's reply itself is not needed
                self.service.submit(ReleaseRequest(), lambda _reply: None)
            self._publish_status()
        response = self._types[name + "_Response"](
            return_code=code, goals_canceling=[self._goal_info(g) for g in canceling]
        )
        try:
            rmw_zenoh.reply(query, self._srv_cancel.key, response, name + "_Response")
        finally:
            query.drop()

    def _shutdown(self) -> None:
        for goal in list(self._goals.values()):
            if goal.status not in TERMINAL:
                with contextlib.suppress(Exception):
                    self._finish(goal, STATUS_ABORTED, self._latest)


def _before(stamp: tuple[int, int], limit) -> bool:
    """A goal accepted at or before ``limit`` (a nonzero Time) for cancel's time policy."""
    if limit.sec == 0 and limit.nanosec == 0:
        return False
    return (stamp[0], stamp[1]) <= (limit.sec, limit.nanosec)


__all__ = ["ACTION", "Ros2Node", "fingertip_gap", "grasp_torque"]
