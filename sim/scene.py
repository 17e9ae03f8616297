"""The MuJoCo model of the SEA gripper and its scene, built from the parameter set.

Per SEA: a motor joint (servo output shaft, with the rotor inertia as armature) driven by a
position actuator of finite stiffness, damping and torque saturation; the torsion spring and the
tendon are one tension-only fixed tendon of length ``R_pulley*theta_motor - R_joint*q`` whose
stiffness ``K_spring / R_pulley**2`` acts only when that length is positive (the cable pulls, it
never pushes). The pulley is massless, so its angle follows from the tendon length (see
:mod:`seagrip.drivers.sim`). Each finger joint has an extension spring, viscous friction and
mechanical limits. The distal tendon passes through the proximal axis, so its length does not
depend on the proximal angle (decoupled routing).

The ``underactuated`` variant is the paper's physical baseline: one tendon per finger over both
joint pulleys (``R_pulley*theta_motor - R_p*q_p - R_d*q_d``), the distal/proximal torque ratio set
by the joint pulley radii; the distal SEAs are present but connected to nothing.

The fingers move in the horizontal x-y plane on a frictionless table, so gravity plays no part
in the plane and is left out; the object slides on x, y and turns about z only.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class SceneSpec:
    """One scene: an optional object on the centre line, the fingertip friction, the variant."""

    obj: ObjectSpec | None = PAPER_OBJECTS["big_cylinder"]
    location: float = 0.12  # [m] object centre from the palm face, on the centre line
    friction: float = 1.2  # fingertip friction coefficient (paper: 1.2 rubber, 0.4 vinyl)
    variant: Variant = "sea"
    ua_ratio: float | None = None  # distal/proximal torque ratio of the underactuated variant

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


def open_pose_motor(params: GripperParams, scene: SceneSpec) -> np.ndarray:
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
    g, servo, sea = params.geometry, params.servo, params.sea
    root = ET.Element("mujoco", model="seagrip")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=f"{MAX_TIMESTEP}",
        gravity="0 0 0",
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
    ET.SubElement(default, "geom", solref="0.004 1", solimp="0.95 0.99 0.001", condim="3")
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
    ET.SubElement(
        world, "geom", name="table", type="plane", size="0.3 0.3 0.01", pos="0 0.1 -0.012",
        material="table", contype="0", conaffinity="0",
    )  # fmt: skip
    palm_half_x = g.base_offset_x + g.link_width
    ET.SubElement(
        world, "geom", name="palm", type="box", size=f"{palm_half_x} 0.015 {g.link_height / 2}",
        pos=f"0 {g.base_y - 0.015 - 0.012} 0", material="finger",
    )  # fmt: skip

    r_prox, r_dist = joint_pulley_radii(params, scene)
    radii = (r_prox, r_dist)
    for finger in (0, 1):
        _add_finger(world, params, scene, finger)
    for i, name in enumerate(JOINT_NAMES):
        _add_motor(world, params, name, index=i)
    _add_object(world, scene)

    tendons = ET.SubElement(root, "tendon")
    stiffness = sea.spring_stiffness / sea.pulley_radius**2  # [N/m]
    for finger in (0, 1):
        p_name, d_name = JOINT_NAMES[2 * finger], JOINT_NAMES[2 * finger + 1]
        routes = (
            [(p_name, [(p_name, radii[0]), (d_name, radii[1])])]
            if scene.variant == "underactuated"
            else [(p_name, [(p_name, radii[0])]), (d_name, [(d_name, radii[1])])]
        )
        for sea_name, joints in routes:
            tendon = ET.SubElement(
                tendons, "fixed", name=f"tendon_{sea_name}", stiffness=f"{stiffness:.6g}",
                springlength="-100 0",
            )  # fmt: skip
            ET.SubElement(tendon, "joint", joint=f"motor_{sea_name}", coef=f"{sea.pulley_radius}")
            for joint, radius in joints:
                ET.SubElement(tendon, "joint", joint=joint, coef=f"{-radius}")

    actuators = ET.SubElement(root, "actuator")
    for name in JOINT_NAMES:
        ET.SubElement(
            actuators, "position", name=f"servo_{name}", joint=f"motor_{name}",
            kp=f"{servo.kp}", kv=f"{servo.kv}", ctrlrange=f"{servo.min_angle} {servo.max_angle}",
            forcerange=f"{-servo.stall_torque} {servo.stall_torque}",
        )  # fmt: skip
    return ET.tostring(root, encoding="unicode")


def build_model(params: GripperParams = DEFAULT_PARAMS, scene: SceneSpec | None = None):
    """Compiled ``mujoco.MjModel`` of the gripper and scene."""
    return mujoco.MjModel.from_xml_string(build_xml(params, scene))


def _add_finger(world: ET.Element, params: GripperParams, scene: SceneSpec, finger: int) -> None:
    g = params.geometry
    side = finger_sign(finger)
    axis = f"0 0 {side:g}"  # positive angle = flexion toward the centre line, for both fingers
    pad = {"priority": "1", "friction": f"{scene.friction} 0.005 0.0001", "material": "pad"}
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


def _add_object(world: ET.Element, scene: SceneSpec) -> None:
    obj = scene.obj
    if obj is None:
        return
    body = ET.SubElement(
        world, "body", name=OBJECT_BODY, pos=f"0 {scene.location} 0",
        euler=f"0 0 {obj.yaw}",
    )  # fmt: skip
    for name, kind, axis in (("object_x", "slide", "1 0 0"), ("object_y", "slide", "0 1 0"),
                             ("object_yaw", "hinge", "0 0 1")):  # fmt: skip
        ET.SubElement(body, "joint", name=name, type=kind, axis=axis, damping="0.002")
    common = {"name": "object_geom", "mass": f"{obj.mass}", "material": "object"}
    h = obj.height / 2
    if obj.shape == "cylinder":
        ET.SubElement(body, "geom", type="cylinder", size=f"{obj.diameter / 2} {h}", **common)
    elif obj.shape == "box":
        ET.SubElement(
            body, "geom", type="box", size=f"{obj.size_x / 2} {obj.size_y / 2} {h}", **common
        )
    else:
        ET.SubElement(body, "geom", type="mesh", mesh="prism", **common)
