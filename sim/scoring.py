"""Scoring of one simulated grasp from ground truth (``SimDriver.evaluator``), as in the paper.

Ground truth is used here only, after the controller has done its work; nothing flows back into
the controller. Definitions (paper section VI-A-2 and VI-B):

* **kind** of the final state, one of :data:`KINDS`, judged after the squeeze and the hold (and,
  in a transition trial, after the transition):

  * ``enveloping``: the object is at rest, touches both fingers, and a proximal link or the palm
    carries it (the grasp is, or reconfigured into, an enveloping one);
  * ``joint_limit``: the object is at rest between both fingers, no proximal link or the palm
    carries it, and some joint *bore on a mechanical limit during the squeeze*
    (:class:`LimitWatch`): the joint torque ratio was no longer the commanded one;
  * ``fingertip``: the object is at rest between both fingers, on the distal links only, and no
    joint bore on a limit;
  * ``caged``: the object is not held at rest between both fingers but is trapped in the closed
    hand, between the palm and the fingertips, with the fingertips closer to each other than the
    object is wide, so it cannot leave (:func:`caged`);
  * ``failed``: anything else (dropped, squeezed out, still moving, or let go: a sequencer
    that gave up opened the hand, and the trial is judged after that).

* **held**: the kind is not ``failed`` (the object is in the hand at the end, caged included).
* **success** depends on the experiment:

  * ``fingertip``: the paper's "the gripper settles down in equilibrium with the object in hand
    after squeezing": kinds ``fingertip``, ``enveloping`` and ``joint_limit``. A caged object is
    *not* a success: it is in the hand, but no grasp holds it in equilibrium (on the paper's
    frictionless table nothing presses it against the links, any push moves it), and none of
    the paper's three kinds of success describes it. It is reported as its own kind, so the
    lenient reading (success + caged = held) can be read off every summary.
  * ``envelop`` and ``transition``: only ``enveloping`` (the paper's goal of both experiments is
    an enveloping grasp); ``held`` is reported apart.

* **bore on a limit**: a joint sits within ``limit_margin`` of a mechanical limit while the limit
  carries more torque than the joint's own extension spring presses into it, by at least
  ``min_limit_torque``, for at least ``min_limit_time``. At the open (lower) stop the spring's
  preload always rests on the stop; the excess over it is the object pushing the link into the
  stop harder than the tendon pulls it away, so the loaded 0-deg distal stop counts and the
  unloaded one does not. At the flexed (upper) stop the spring pulls away, so any sustained load
  counts. The time filter drops the one-tick spikes of an impact.
* **pose change** [deg]: Euclidean distance in the 4-D joint space between the true joint angles
  at the initial touch and at the end.
* **torque magnitude** [N*m]: norm of the four measured joint torques at touch and at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES

KINDS: tuple[str, ...] = ("fingertip", "enveloping", "joint_limit", "caged", "failed")
HELD_KINDS: tuple[str, ...] = ("fingertip", "enveloping", "joint_limit", "caged")
EXPERIMENTS: tuple[str, ...] = ("fingertip", "envelop", "transition")
SUCCESS_KINDS: dict[str, tuple[str, ...]] = {
    "fingertip": ("fingertip", "enveloping", "joint_limit"),
    "envelop": ("enveloping",),
    "transition": ("enveloping",),
}


@dataclass(frozen=True)
class ScoringConfig:
    """Thresholds of the ground-truth judgement."""

    max_object_speed: float = 0.01  # [m/s] held object has stopped
    max_object_yaw_rate: float = 0.2  # [rad/s]
    min_contact_force: float = 0.05  # [N] a contact that carries load
    limit_margin: float = math.radians(2.0)  # [rad] joint this close to a limit is at it
    min_limit_torque: float = 0.01  # [N*m] stop load beyond the extension spring's preload
    min_limit_time: float = 0.02  # [s] how long a stop must carry it to count


@dataclass(frozen=True)
class Score:
    success: bool  # by the experiment's rule (module docstring)
    held: bool  # the object is in the hand at the end (caged included)
    kind: str  # one of KINDS
    pose_change_deg: float | None  # None without a touch
    reason: str  # why it failed, or the kind


def success_of(experiment: str, kind: str) -> bool:
    """Whether a final state of ``kind`` is a success of ``experiment`` (module docstring)."""
    if experiment not in SUCCESS_KINDS:
        raise ConfigError("experiment", f"{experiment!r}; choose one of {', '.join(EXPERIMENTS)}")
    if kind not in KINDS:
        raise ConfigError("kind", f"{kind!r}; choose one of {', '.join(KINDS)}")
    return kind in SUCCESS_KINDS[experiment]


# --- mechanical limits --------------------------------------------------------------------------


def joint_limit_torques(evaluator) -> np.ndarray:
    """[N*m] torque each finger joint's limit exerts now, ``[p1, d1, p2, d2]``: positive from the
    open (lower) stop, toward flexion; negative from the flexed (upper) stop; 0 off the limits.

    Uses ``evaluator.joint_limit_torques()`` when the evaluator has it, else reads the MuJoCo
    limit constraints of the evaluator's model and data (:class:`LimitTorques`).
    """
    return np.asarray(_limit_reader(evaluator)(), dtype=float)


def _limit_reader(evaluator):
    method = getattr(evaluator, "joint_limit_torques", None)
    if method is not None:
        return method
    return LimitTorques(evaluator._m, evaluator._d)  # noqa: SLF001 (until the evaluator has it)


class LimitTorques:
    """Reads the finger joints' limit torques [N*m] ``[p1, d1, p2, d2]`` (signs as
    :func:`joint_limit_torques`) from the active joint-limit constraints of the last step
    (``efc_type == mjCNSTR_LIMIT_JOINT``; ``efc_force >= 0``, a limit only pushes)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self._data = data
        ids = [model.joint(name).id for name in JOINT_NAMES]
        self._slot = {joint: i for i, joint in enumerate(ids)}  # joint id -> index in the four
        self._qpos = [int(model.jnt_qposadr[j]) for j in ids]
        self._middle = [float(model.jnt_range[j].mean()) for j in ids]  # [rad]

    def __call__(self) -> list[float]:
        """The four limit torques [N*m] (plain floats: this runs every tick)."""
        d = self._data
        out = [0.0, 0.0, 0.0, 0.0]
        nefc = d.nefc
        if nefc == 0:
            return out
        types = d.efc_type[:nefc].tolist()
        if _LIMIT_JOINT not in types:
            return out
        ids, forces, qpos = d.efc_id[:nefc].tolist(), d.efc_force[:nefc].tolist(), d.qpos
        for row, kind in enumerate(types):
            if kind != _LIMIT_JOINT:
                continue
            i = self._slot.get(ids[row])
            if i is not None:
                lower = qpos[self._qpos[i]] < self._middle[i]
                out[i] += forces[row] if lower else -forces[row]
        return out


_LIMIT_JOINT = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)


class LimitWatch:
    """Whether any finger joint bore on a mechanical limit during the squeeze.

    Call :meth:`observe` every control tick from the touch to the end of the trial; then read
    :attr:`bore` (and :attr:`joints`, the names of the joints that did). The rule is in the
    module docstring.
    """

    def __init__(self, params: GripperParams, config: ScoringConfig | None = None):
        cfg = config or ScoringConfig()
        self._margin = cfg.limit_margin
        self._min_torque = cfg.min_limit_torque
        self._min_time = cfg.min_limit_time
        joints = [params.joint(i) for i in range(len(JOINT_NAMES))]
        self._lower = [j.lower for j in joints]  # [rad]
        self._upper = [j.upper for j in joints]
        # [N*m] what the extension spring alone presses into each stop
        self._preload_lower = [
            max(0.0, j.extension_stiffness * (j.lower - j.extension_rest)) for j in joints
        ]
        self._preload_upper = [
            max(0.0, j.extension_stiffness * (j.extension_rest - j.upper)) for j in joints
        ]
        self._since: list[float | None] = [None] * len(JOINT_NAMES)
        self._bore = [False] * len(JOINT_NAMES)
        self.peak_excess = [0.0] * len(JOINT_NAMES)  # [N*m] largest stop load over the preload
        self._read = None

    def observe(self, evaluator) -> None:
        """Take one tick of ground truth: joint angles, limit torques and the time."""
        if self._read is None:
            self._read = _limit_reader(evaluator)
        t = evaluator.time
        q = evaluator.joint_angles().tolist()
        tau = self._read()
        for i in range(4):  # plain floats: this runs every tick
            if q[i] <= self._lower[i] + self._margin:
                excess = tau[i] - self._preload_lower[i]
            elif q[i] >= self._upper[i] - self._margin:
                excess = -tau[i] - self._preload_upper[i]
            else:
                self._since[i] = None
                continue
            if excess > self.peak_excess[i]:
                self.peak_excess[i] = excess
            if excess < self._min_torque:
                self._since[i] = None
            elif self._since[i] is None:
                self._since[i] = t
            elif t - self._since[i] >= self._min_time:
                self._bore[i] = True

    @property
    def bore(self) -> bool:
        """True when some joint bore on a limit for at least ``min_limit_time``."""
        return any(self._bore)

    @property
    def joints(self) -> tuple[str, ...]:
        """The names of the joints that bore on a limit."""
        return tuple(name for name, b in zip(JOINT_NAMES, self._bore, strict=True) if b)


# --- the final state ----------------------------------------------------------------------------


def finger_contacts(evaluator, min_force: float) -> dict[str, bool]:
    """Which link groups touch the object: ``finger1``, ``finger2``, ``proximal``, ``palm``."""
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
    """The object is trapped in the closed hand: between the palm and the fingertips, with the
    fingertips' surfaces closer to each other than the object's smallest width [m]."""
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


def between_fingers(
    evaluator, params: GripperParams, object_width: float, config: ScoringConfig | None = None
) -> bool:
    """Ground truth: the object is in the hand now, touching both fingers or caged
    (:func:`caged`). What a sequencer that gives up at this moment lets go of."""
    cfg = config or ScoringConfig()
    if evaluator.object_pose() is None:
        return False
    touched = finger_contacts(evaluator, cfg.min_contact_force)
    if touched["finger1"] and touched["finger2"]:
        return True
    return caged(evaluator, params, evaluator.joint_angles(), object_width)


def score_grasp(
    evaluator,
    params: GripperParams,
    touch_q: np.ndarray | None,
    config: ScoringConfig | None = None,
    object_width: float = 0.0,
    *,
    experiment: str = "fingertip",
    bore_on_limit: bool = False,
) -> Score:
    """Judge the grasp now by ground truth alone, whatever the sequencer concluded (the rules
    are in the module docstring).

    ``touch_q``: true joint angles [rad] at the touch (None: no touch); ``object_width`` [m]:
    the object's smallest width (for the cage
    test); ``experiment``: ``fingertip``, ``envelop`` or ``transition``; ``bore_on_limit``:
    :attr:`LimitWatch.bore` of this trial.
    """
    if experiment not in EXPERIMENTS:
        raise ConfigError("experiment", f"{experiment!r}; choose one of {', '.join(EXPERIMENTS)}")
    cfg = config or ScoringConfig()
    q = evaluator.joint_angles()
    change = None
    if touch_q is not None:
        change = float(np.degrees(np.linalg.norm(q - np.asarray(touch_q))))

    def judged(kind: str, reason: str) -> Score:
        return Score(success_of(experiment, kind), kind != "failed", kind, change, reason)

    vel = evaluator.object_velocity()
    if vel is None:
        return judged("failed", "no object in the scene")
    touched = finger_contacts(evaluator, cfg.min_contact_force)
    speed = math.hypot(vel[0], vel[1])
    moving = speed > cfg.max_object_speed or abs(vel[2]) > cfg.max_object_yaw_rate
    if not (touched["finger1"] and touched["finger2"]) or moving:
        if caged(evaluator, params, q, object_width):  # trapped, even if it still drifts
            return judged("caged", "caged")
        if moving:
            return judged("failed", f"object still moving ({speed * 1000:.1f} mm/s)")
        return judged("failed", "object not between both fingers")
    if touched["proximal"] or touched["palm"]:
        return judged("enveloping", "enveloping")
    if bore_on_limit:
        return judged("joint_limit", "joint_limit")
    return judged("fingertip", "fingertip")


def torque_magnitude(tau: np.ndarray) -> float:
    """Norm [N*m] of the four joint torques."""
    return float(np.linalg.norm(tau))
