"""The MuJoCo model of the SEA gripper and its scene, built from the parameter set.

Per SEA: a motor joint (servo output shaft, with the rotor inertia as armature) driven by a
position actuator of finite stiffness, damping and torque saturation; the torsion spring and the
tendon are one tension-only fixed tendon of length ``R_pulley*theta_motor - R_joint*q`` whose
stiffness ``K_spring / R_pulley**2`` acts only when that length is positive (the cable pulls, it
never pushes). The pulley is massless, so its angle follows from the tendon length (see
:mod:`seagrip.drivers.mujoco.driver`). Each finger joint has an extension spring, viscous
friction and mechanical limits. The distal tendon passes through the proximal axis, so its
length does not depend on the proximal angle (decoupled routing).

The ``underactuated`` variant is the paper's physical baseline: one tendon per finger over both
joint pulleys (``R_pulley*theta_motor - R_p*q_p - R_d*q_d``), the distal/proximal torque ratio set
by the joint pulley radii; the distal SEAs are present but connected to nothing.

The fingers move in the horizontal x-y plane, so gravity plays no part in the plane. On the
ideal bench the table is frictionless and gravity is left out: the object slides on x, y and
turns about z only. With ``table_friction`` the object also slides on z and rests under gravity on
the table plane, which alone of the fingers and the palm it collides with: the table's friction
(elliptic cone, several contact points under the object's base) resists its sliding and turning,
proportionally to its weight.

The bench's imperfections that are physics (:mod:`seagrip.sim.nuisance` draws them) are fields
of :class:`SceneSpec`: the object's placement offset, its yaw and mass (in ``obj``), each finger's
pad friction, the table friction, each SEA spring's true stiffness, the tendon's stretch and the
pads' contact softness. Their defaults are the ideal bench, whose model is the same as without
them.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES

from .objects import PAPER_OBJECTS, ObjectSpec

Variant = Literal["sea", "underactuated"]
MAX_TIMESTEP = 0.002  # [s] longest physics step (contact solref is twice this)
OBJECT_BODY = "object"
RIGID_TIMECONST = 0.004  # [s] contact time constant of every geom (MuJoCo solref)
GRAVITY = 9.81  # [m/s^2] (only with table friction: the object's weight loads the table)
TABLE_GROUP = 2  # contype/conaffinity bit of the table: it collides with the object alone


@dataclass(frozen=True)
class SceneSpec:
    """One scene: an optional object near the centre line, the pads, the variant, and the
    physical imperfections of the bench (all off by default).

    ``lateral_offset`` [m]: the object's centre off the centre line (x); ``friction_scale``:
    each finger's pad friction as a multiple of ``friction``; ``table_friction``: Coulomb
    coefficient between object and table (0: frictionless, no gravity); ``spring_scale``: each
    SEA spring's true stiffness as a multiple of the nominal one (``[p1, d1, p2, d2]``; the
    controller keeps believing the nominal one); ``cable_compliance`` [m/N]: stretch of the
    tendon between SEA pulley and joint per newton of tension; ``pad_timeconst`` [s]: time
    constant of the pad contacts (MuJoCo solref; 0: the rigid 4 ms of every other contact).
    """

    obj: ObjectSpec | None = PAPER_OBJECTS["big_cylinder"]
    location: float = 0.12  # [m] object centre from the palm face, on the centre line
    friction: float = 1.2  # fingertip friction coefficient (paper: 1.2 rubber, 0.4 vinyl)
    variant: Variant = "sea"
    ua_ratio: float | None = None  # distal/proximal torque ratio of the underactuated variant
    lateral_offset: float = 0.0  # [m]
    friction_scale: tuple[float, float] = (1.0, 1.0)
    table_friction: float = 0.0
    spring_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    cable_compliance: float = 0.0  # [m/N]
    pad_timeconst: float = 0.0  # [s]

    def __post_init__(self) -> None:
        if not (isinstance(self.location, int | float) and 0.03 <= self.location <= 0.2):
            raise ConfigError("location", f"must be within [0.03, 0.2] m, got {self.location!r}")
        if not (isinstance(self.friction, int | float) and 0.05 <= self.friction <= 3.0):
            raise ConfigError("friction", f"must be within [0.05, 3.0], got {self.friction!r}")
        if self.variant not in ("sea", "underactuated"):
            raise ConfigError("variant", f"{self.variant!r} is not 'sea' or 'underactuated'")
        if self.variant == "underactuated" and not (
            isinstance(self.ua_ratio, int | float) and 0.05 <= self.ua_ratio <= 2.0
        ):
            raise ConfigError("ua_ratio", f"must be within [0.05, 2.0], got {self.ua_ratio!r}")
        _check_number("lateral_offset", self.lateral_offset, -0.05, 0.05, "m")
        _check_vector("friction_scale", self.friction_scale, 2, 0.05, 3.0)
        for i, scale in enumerate(self.friction_scale):
            if not 0.05 <= self.friction * scale <= 3.0:
                raise ConfigError(
                    f"friction_scale[{i}]",
                    f"gives a pad friction of {self.friction * scale:.3g}, outside [0.05, 3.0]",
                )
        _check_number("table_friction", self.table_friction, 0.0, 2.0)
        _check_vector("spring_scale", self.spring_scale, 4, 0.5, 2.0)
        _check_number("cable_compliance", self.cable_compliance, 0.0, 1e-3, "m/N")
        _check_number("pad_timeconst", self.pad_timeconst, 0.0, 0.1, "s")
        if 0.0 < self.pad_timeconst < RIGID_TIMECONST:
            raise ConfigError(
                "pad_timeconst",
                f"must be 0 (rigid) or at least {RIGID_TIMECONST} s, got {self.pad_timeconst}",
            )


def _check_number(name: str, value: object, low: float, high: float, unit: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(name, f"must be a finite number, got {value!r}")
    if not low <= value <= high:
        raise ConfigError(name, f"must be within [{low:g}, {high:g}]{' ' + unit if unit else ''},"
                          f" got {value!r}")  # fmt: skip


def _check_vector(name: str, values: object, n: int, low: float, high: float) -> None:
    if not isinstance(values, tuple) or len(values) != n:
        raise ConfigError(name, f"must be a tuple of {n} numbers, got {values!r}")
    for i, v in enumerate(values):
        _check_number(f"{name}[{i}]", v, low, high)


def spring_stiffness(params: GripperParams, scene: SceneSpec, index: int) -> float:
    """[N/m] true linear stiffness of SEA ``index``'s torsion spring seen along its tendon
    (``K_spring * spring_scale / R_pulley**2``)."""
    sea = params.sea
    return sea.spring_stiffness * scene.spring_scale[index] / sea.pulley_radius**2


def spring_share(params: GripperParams, scene: SceneSpec, index: int) -> float:
    """The part of SEA ``index``'s tendon stretch taken by its spring, the rest by the cable:
    ``1 / (1 + k_spring * cable_compliance)`` (1 without cable stretch)."""
    return 1.0 / (1.0 + spring_stiffness(params, scene, index) * scene.cable_compliance)


def finger_sign(finger: int) -> float:
    """-1 for finger 1 (at x < 0), +1 for finger 2."""
    return -1.0 if finger == 0 else 1.0


def joint_pulley_radii(params: GripperParams, scene: SceneSpec) -> tuple[float, float]:
    """[m] (proximal, distal) joint pulley radii of this scene's variant."""
    r_p = params.proximal.pulley_radius
    if scene.variant == "underactuated":
        return r_p, r_p * float(scene.ua_ratio)  # type: ignore[arg-type]
    return r_p, params.distal.pulley_radius


OPEN_POSE_SLACK = 0.005  # [rad] motor angle below the taut point in the open pose


def scene_open_pose(params: GripperParams, scene: SceneSpec) -> np.ndarray:
    """[rad] motor commands of the open pose: every joint at its open limit, each tendon just
    slack (the underactuated variant: one tendon per finger over both joints, distal SEAs idle)."""
    r_sea = params.sea.pulley_radius
    r_prox, r_dist = joint_pulley_radii(params, scene)
    q_open = np.array(params.joint_lower)
    r_joint = np.array([r_prox, r_dist, r_prox, r_dist])
    motor = r_joint * q_open / r_sea - OPEN_POSE_SLACK
    if scene.variant == "underactuated":
        motor[[0, 2]] = (r_prox * q_open[0] + r_dist * q_open[1]) / r_sea - OPEN_POSE_SLACK
        motor[[1, 3]] = 0.0
    return motor


def scene_from_options(
    obj: str | None = None, location: float | None = None, friction: float | None = None
) -> SceneSpec:
    """A scene from config or command-line options: an object name (``"none"`` or ``""``: an
    empty table), its location [m] and the pad friction; ``None`` keeps the default."""
    kwargs: dict = {}
    if obj is not None:
        if obj in ("none", ""):
            kwargs["obj"] = None
        elif obj in PAPER_OBJECTS:
            kwargs["obj"] = PAPER_OBJECTS[obj]
        else:
            raise ConfigError(
                "object", f"{obj!r}; choose 'none' or one of {', '.join(sorted(PAPER_OBJECTS))}"
            )
    if location is not None:
        kwargs["location"] = location
    if friction is not None:
        kwargs["friction"] = friction
    return SceneSpec(**kwargs)


def build_xml(params: GripperParams = DEFAULT_PARAMS, scene: SceneSpec | None = None) -> str:
    """MJCF text of the gripper and scene."""
    scene = scene or SceneSpec()
    g, servo = params.geometry, params.servo
    root = ET.Element("mujoco", model="seagrip")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    table = scene.obj is not None and scene.table_friction > 0
    ET.SubElement(
        root,
        "option",
        timestep=f"{MAX_TIMESTEP}",
        gravity=f"0 0 {-GRAVITY}" if table else "0 0 0",
        integrator="implicitfast",
        cone="elliptic",
        impratio="10",
    )
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth="1280", offheight="960")
    ET.SubElement(
        visual, "headlight", ambient="0.45 0.45 0.45", diffuse="0.4 0.4 0.4", specular="0 0 0"
    )
    default = ET.SubElement(root, "default")
    ET.SubElement(
        default, "geom", solref=f"{RIGID_TIMECONST} 1", solimp="0.95 0.99 0.001", condim="3"
    )
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "material", name="finger", rgba="0.25 0.3 0.35 1")
    ET.SubElement(asset, "material", name="pad", rgba="0.1 0.1 0.1 1")
    ET.SubElement(asset, "material", name="object", rgba="0.95 0.55 0.1 1")
    ET.SubElement(asset, "material", name="table", rgba="0.85 0.85 0.8 1")
    if scene.obj is not None and scene.obj.shape == "prism":
        verts = " ".join(f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in scene.obj.prism_vertices())
        ET.SubElement(asset, "mesh", name="prism", vertex=verts)

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(
        world,
        "light",
        pos="0 0.1 0.6",
        dir="0 0 -1",
        diffuse="0.35 0.35 0.35",
        specular="0.1 0.1 0.1",
    )
    ET.SubElement(world, "camera", name="top", pos="0 0.09 0.42", xyaxes="1 0 0 0 1 0", fovy="45")
    if table:  # the object's base rests on it; priority: its friction is the contact's
        ET.SubElement(
            world, "geom", name="table", type="plane", size="0.3 0.3 0.01",
            pos=f"0 0.1 {-scene.obj.height / 2}", material="table", contype=f"{TABLE_GROUP}",
            conaffinity=f"{TABLE_GROUP}", priority="2",
            friction=f"{scene.table_friction} 0.005 0.0001",
        )  # fmt: skip
    else:
        ET.SubElement(
            world, "geom", name="table", type="plane", size="0.3 0.3 0.01", pos="0 0.1 -0.012",
            material="table", contype="0", conaffinity="0",
        )  # fmt: skip
    palm_half_x = g.base_offset_x + g.link_width
    ET.SubElement(
        world, "geom", name="palm", type="box", size=f"{palm_half_x} 0.015 {g.link_height / 2}",
        pos=f"0 {g.palm_face_y - 0.015} 0", material="finger",
    )  # fmt: skip

    for finger in (0, 1):
        _add_finger(world, params, scene, finger)
    for i, name in enumerate(JOINT_NAMES):
        _add_motor(world, params, name, index=i)
    _add_object(world, scene, g.palm_face_y)

    _add_tendons(root, params, scene)

    actuators = ET.SubElement(root, "actuator")
    for name in JOINT_NAMES:
        ET.SubElement(
            actuators, "position", name=f"servo_{name}", joint=f"motor_{name}",
            kp=f"{servo.kp}", kv=f"{servo.kv}", ctrlrange=f"{servo.min_angle} {servo.max_angle}",
            forcerange=f"{-servo.stall_torque} {servo.stall_torque}",
        )  # fmt: skip
    return ET.tostring(root, encoding="unicode")


def _add_tendons(root: ET.Element, params: GripperParams, scene: SceneSpec) -> None:
    """Each SEA's tendon: a tension-only fixed tendon from the motor over its joint pulleys
    (both of a finger's joints on the underactuated variant), its spring in series with the
    cable."""
    sea = params.sea
    r_prox, r_dist = joint_pulley_radii(params, scene)
    radii = (r_prox, r_dist)
    tendons = ET.SubElement(root, "tendon")
    for finger in (0, 1):
        p_name, d_name = JOINT_NAMES[2 * finger], JOINT_NAMES[2 * finger + 1]
        routes = (
            [(p_name, [(p_name, radii[0]), (d_name, radii[1])])]
            if scene.variant == "underactuated"
            else [(p_name, [(p_name, radii[0])]), (d_name, [(d_name, radii[1])])]
        )
        for sea_name, joints in routes:
            index = JOINT_NAMES.index(sea_name)
            # [N/m] the spring in series with the cable (the cable's compliance adds)
            stiffness = spring_stiffness(params, scene, index) * spring_share(params, scene, index)
            tendon = ET.SubElement(
                tendons, "fixed", name=f"tendon_{sea_name}", stiffness=f"{stiffness:.6g}",
                springlength="-100 0",
            )  # fmt: skip
            ET.SubElement(tendon, "joint", joint=f"motor_{sea_name}", coef=f"{sea.pulley_radius}")
            for joint, radius in joints:
                ET.SubElement(tendon, "joint", joint=joint, coef=f"{-radius}")


def build_model(params: GripperParams = DEFAULT_PARAMS, scene: SceneSpec | None = None):
    """Compiled ``mujoco.MjModel`` of the gripper and scene."""
    return mujoco.MjModel.from_xml_string(build_xml(params, scene))


def _add_finger(world: ET.Element, params: GripperParams, scene: SceneSpec, finger: int) -> None:
    g = params.geometry
    side = finger_sign(finger)
    axis = f"0 0 {side:g}"  # positive angle = flexion toward the centre line, for both fingers
    mu = scene.friction * scene.friction_scale[finger]
    pad = {"priority": "1", "friction": f"{mu} 0.005 0.0001", "material": "pad"}
    if scene.pad_timeconst > 0:  # the pads' priority makes their solref the contact's
        pad["solref"] = f"{scene.pad_timeconst} 1"
    hw, hh = g.link_width / 2, g.link_height / 2
    p_name, d_name = JOINT_NAMES[2 * finger], JOINT_NAMES[2 * finger + 1]
    prox = ET.SubElement(
        world, "body", name=f"proximal_{finger + 1}", pos=f"{side * g.base_offset_x} {g.base_y} 0"
    )
    _add_joint(prox, p_name, params.proximal, axis)
    ET.SubElement(
        prox, "geom", name=f"{p_name}_link", type="box", pos=f"0 {g.proximal_length / 2} 0",
        size=f"{hw} {g.proximal_length / 2} {hh}", mass=f"{g.proximal_mass}", **pad,
    )  # fmt: skip
    dist = ET.SubElement(prox, "body", name=f"distal_{finger + 1}", pos=f"0 {g.proximal_length} 0")
    _add_joint(dist, d_name, params.distal, axis)
    straight = g.distal_length - hw
    ET.SubElement(
        dist, "geom", name=f"{d_name}_link", type="box", pos=f"0 {straight / 2} 0",
        size=f"{hw} {straight / 2} {hh}", mass=f"{g.distal_mass}", **pad,
    )  # fmt: skip
    ET.SubElement(
        dist, "geom", name=f"{d_name}_tip", type="cylinder", pos=f"0 {straight} 0",
        size=f"{hw} {hh}", mass="0.001", **pad,
    )  # fmt: skip
    ET.SubElement(dist, "site", name=f"tip_{finger + 1}", pos=f"0 {g.distal_length} 0")


def _add_joint(body: ET.Element, name: str, joint, axis: str) -> None:
    ET.SubElement(
        body, "joint", name=name, type="hinge", axis=axis, range=f"{joint.lower} {joint.upper}",
        stiffness=f"{joint.extension_stiffness}", springref=f"{joint.extension_rest}",
        damping=f"{joint.damping}", ref="0", limited="true", solreflimit="0.004 1",
    )  # fmt: skip


def _add_motor(world: ET.Element, params: GripperParams, name: str, index: int) -> None:
    """Servo output shaft: a hidden body below the table, one hinge each."""
    body = ET.SubElement(
        world, "body", name=f"motor_{name}", pos=f"{0.03 * index - 0.045} -0.1 -0.1"
    )
    ET.SubElement(
        body, "joint", name=f"motor_{name}", type="hinge", axis="0 0 1",
        armature=f"{params.servo.rotor_inertia}", damping="0.001",
    )  # fmt: skip
    ET.SubElement(
        body, "geom", type="cylinder", size="0.01 0.005", mass="0.005", contype="0",
        conaffinity="0", rgba="0.4 0.4 0.45 1",
    )  # fmt: skip


def _add_object(world: ET.Element, scene: SceneSpec, palm_face_y: float) -> None:
    """The object, its centre ``scene.location`` [m] from the palm's inner face (at y =
    ``palm_face_y`` [m]) on the centre line."""
    obj = scene.obj
    if obj is None:
        return
    x = f"{scene.lateral_offset}" if scene.lateral_offset else "0"
    body = ET.SubElement(
        world, "body", name=OBJECT_BODY, pos=f"{x} {palm_face_y + scene.location} 0",
        euler=f"0 0 {obj.yaw}",
    )  # fmt: skip
    dofs = [("object_x", "slide", "1 0 0"), ("object_y", "slide", "0 1 0"),
            ("object_yaw", "hinge", "0 0 1")]  # fmt: skip
    common = {"name": "object_geom", "mass": f"{obj.mass}", "material": "object"}
    if scene.table_friction > 0:  # it rests on the table under gravity, collides with it too
        dofs.append(("object_z", "slide", "0 0 1"))
        both = f"{1 | TABLE_GROUP}"
        common.update(contype=both, conaffinity=both)
    for name, kind, axis in dofs:
        ET.SubElement(body, "joint", name=name, type=kind, axis=axis, damping="0.002")
    h = obj.height / 2
    if obj.shape == "cylinder":
        ET.SubElement(body, "geom", type="cylinder", size=f"{obj.diameter / 2} {h}", **common)
    elif obj.shape == "box":
        ET.SubElement(
            body, "geom", type="box", size=f"{obj.size_x / 2} {obj.size_y / 2} {h}", **common
        )
    else:
        ET.SubElement(body, "geom", type="mesh", mesh="prism", **common)
