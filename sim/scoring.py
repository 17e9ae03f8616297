"""Scoring of one simulated grasp from ground truth (``SimDriver.evaluator``), as in the paper.

Ground truth is used here only, after the controller has done its work; nothing flows back into
the controller. Definitions (paper section VI-A-2):

* **success**: the object is held in equilibrium after squeezing and a short hold: it touches
  both fingers and it has stopped moving.
* **kind** of a success: ``enveloping`` when a proximal link or the palm touches the object (the
  grasp reconfigured into an enveloping one), else ``joint_limit`` when a joint sits at a
  mechanical limit (the torque ratio is no longer the commanded one), else ``fingertip``.
* **caged** objects count as ``enveloping`` successes too, with the reason ``caged``: the object
  is inside the closed hand, between the palm and the fingertips, and the fingertips are closer
  to each other than the object is wide, so it cannot leave (it may still drift inside). In the
  plane, on a frictionless table, nothing presses such an object against the links; on the
  paper's bench, where "object in hand, in equilibrium" was judged by eye, it counts. Summaries
  report the caged fraction separately.
* **pose change** [deg]: Euclidean distance in the 4-D joint space between the true joint angles
  at the initial touch and at the end.
* **torque magnitude** [N*m]: norm of the four measured joint torques at touch and at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from seagrip.controllers.params import GripperParams

KINDS: tuple[str, ...] = ("fingertip", "enveloping", "joint_limit", "failed")


@dataclass(frozen=True)
class ScoringConfig:
    """Thresholds of the ground-truth judgement."""

    max_object_speed: float = 0.01  # [m/s] held object has stopped
    max_object_yaw_rate: float = 0.2  # [rad/s]
    min_contact_force: float = 0.05  # [N] a contact that carries load
    limit_margin: float = math.radians(2.0)  # [rad] joint this close to a limit is at it


@dataclass(frozen=True)
class Score:
    success: bool
    kind: str  # one of KINDS
    pose_change_deg: float | None  # None without a touch
    reason: str  # why it failed, or the kind


def finger_contacts(evaluator, min_force: float) -> dict[str, bool]:
    """Which link groups touch the object: keys ``finger1``, ``finger2``, ``proximal``."""
    touched = {"finger1": False, "finger2": False, "proximal": False, "palm": False}
    for c in evaluator.contacts():
        names = {c.geom1, c.geom2}
        if "object_geom" not in names or c.normal_force < min_force:
            continue
        other = (names - {"object_geom"}).pop() if len(names) > 1 else ""
        if other.startswith(("p1_", "d1_")):
            touched["finger1"] = True
        if other.startswith(("p2_", "d2_")):
            touched["finger2"] = True
        if other.startswith(("p1_", "p2_")):
            touched["proximal"] = True
        if other == "palm":
            touched["palm"] = True
    return touched


def caged(evaluator, params: GripperParams, q: np.ndarray, object_width: float) -> bool:
    """The object is trapped in the closed hand (see the module docstring)."""
    from seagrip.controllers.touch_geometry import finger_segments

    pose = evaluator.object_pose()
    if pose is None or object_width <= 0:
        return False
    (_, (k1, t1)), (_, (k2, t2)) = finger_segments(params, q)
    gap = math.dist(t1, t2) - params.geometry.link_width  # between the fingertip surfaces
    if gap >= object_width:
        return False
    x, y = pose[0], pose[1]
    return params.geometry.base_y < y < min(t1[1], t2[1]) and t1[0] < x < t2[0]


def smallest_width(obj) -> float:
    """[m] the narrowest extent of an object (inscribed diameter, shorter box side)."""
    if obj.shape == "cylinder":
        return float(obj.diameter)
    if obj.shape == "box":
        return float(min(obj.size_x, obj.size_y))
    return float(obj.diameter * math.cos(math.pi / obj.sides))


def score_grasp(
    evaluator,
    params: GripperParams,
    touch_q: np.ndarray | None,
    controller_holding: bool,
    config: ScoringConfig | None = None,
    object_width: float = 0.0,
) -> Score:
    """Judge the grasp now. ``touch_q``: true joint angles [rad] at the touch (None: no touch);
    ``controller_holding``: the sequencer reported ``holding``; ``object_width`` [m]: the
    object's smallest width (for the cage test)."""
    cfg = config or ScoringConfig()
    q = evaluator.joint_angles()
    change = None
    if touch_q is not None:
        change = float(np.degrees(np.linalg.norm(q - np.asarray(touch_q))))
    if not controller_holding:
        return Score(False, "failed", change, "the sequencer gave the grasp up")
    vel = evaluator.object_velocity()
    if vel is None:
        return Score(False, "failed", change, "no object in the scene")
    touched = finger_contacts(evaluator, cfg.min_contact_force)
    if not (touched["finger1"] and touched["finger2"]):
        if caged(evaluator, params, q, object_width):  # trapped, even if it still drifts
            return Score(True, "enveloping", change, "caged")
        return Score(False, "failed", change, "object not between both fingers")
    speed = math.hypot(vel[0], vel[1])
    if speed > cfg.max_object_speed or abs(vel[2]) > cfg.max_object_yaw_rate:
        return Score(False, "failed", change, f"object still moving ({speed * 1000:.1f} mm/s)")
    if touched["proximal"] or touched["palm"]:
        return Score(True, "enveloping", change, "enveloping")
    lower, upper = np.array(params.joint_lower), np.array(params.joint_upper)
    at_limit = (q <= lower + cfg.limit_margin) | (q >= upper - cfg.limit_margin)
    # a distal joint straight at touch (0 deg touch pose) starts at its limit: only count limits
    # reached during the squeeze
    if touch_q is not None:
        touch = np.asarray(touch_q)
        started = (touch <= lower + cfg.limit_margin) | (touch >= upper - cfg.limit_margin)
        at_limit &= ~started
    if np.any(at_limit):
        return Score(True, "joint_limit", change, "joint_limit")
    return Score(True, "fingertip", change, "fingertip")


def torque_magnitude(tau: np.ndarray) -> float:
    """Norm [N*m] of the four joint torques."""
    return float(np.linalg.norm(tau))
