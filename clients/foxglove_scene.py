"""The 3D scene of ``seagrip foxglove``: the hand drawn from the measured joint angles, and in
the simulation the object where the simulator has it (ground truth, not what the gripper senses).

Frame ``palm`` (the daemon's palm frame: x across the palm, y out of it, the proximal joint axes
at ``y = base_y``, z up out of the finger plane), metres. The hand comes from the daemon's
``info["geometry"]`` (link lengths, widths, joint positions) and each state's ``q``, by the same
planar forward kinematics as the daemon's ``fingertips``: links, joints, fingertip pads. The
object comes from the sim driver's ``seagrip/<id>/scene`` (its MuJoCo XML and joint positions),
read here with the standard library only.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

FRAME = "palm"
HAND_ID = "hand"
OBJECT_ID = "object"
_LINK = (0.30, 0.36, 0.42, 1.0)  # RGBA
_JOINT = (0.75, 0.75, 0.78, 1.0)
_PAD = (0.10, 0.10, 0.10, 1.0)
_TIP = (0.15, 0.55, 0.95, 1.0)  # the fingertip point the state's ``fingertips`` names
_PALM = (0.22, 0.25, 0.30, 1.0)
_OBJECT = (0.95, 0.55, 0.10, 0.55)  # translucent: the measured hand stays visible through it
_GEOMETRY_KEYS = ("base_offset_x", "base_y", "proximal_length", "distal_length", "link_width")


@dataclass(frozen=True)
class HandGeometry:
    """The link geometry of both fingers [m] (``info["geometry"]`` of the daemon)."""

    base_offset_x: float
    base_y: float
    proximal_length: float
    distal_length: float
    link_width: float
    link_height: float = 0.02

    @classmethod
    def from_info(cls, info: Mapping[str, Any]) -> HandGeometry | None:
        """From the daemon's info (None when it names no geometry: an older daemon)."""
        g = info.get("geometry")
        if not isinstance(g, Mapping) or not all(
            isinstance(g.get(k), int | float) for k in _GEOMETRY_KEYS
        ):
            return None
        height = g.get("link_height", 0.02)
        return cls(*(float(g[k]) for k in _GEOMETRY_KEYS), link_height=float(height))


@dataclass(frozen=True)
class SceneObject:
    """The simulated object: ``shape`` (cylinder, box, prism), its centre (x, y) [m] and yaw
    [rad] in the palm frame, ``size`` (cylinder: radius, half height; box: half sizes x, y, z)
    and, for a prism, its outline ``polygon`` [(x, y)] in its own frame and half height."""

    name: str
    shape: str
    x: float
    y: float
    yaw: float
    size: tuple[float, ...]
    polygon: tuple[tuple[float, float], ...] = ()


def _floats(text: str | None, n: int | None = None) -> list[float]:
    values = [float(v) for v in (text or "").split()]
    if n is not None and len(values) < n:
        values += [0.0] * (n - len(values))
    return values


_QPOS_WIDTH = {"free": 7, "ball": 4, "slide": 1, "hinge": 1}


def object_from_scene(scene: Mapping[str, Any]) -> SceneObject | None:
    """The object of a ``seagrip/<id>/scene`` reply (``mjcf``, ``qpos``), or None without one.

    The joints' positions come in document order of the XML (MuJoCo's qpos order); the object
    body's slide joints along x and y and its hinge about z move it from its body position."""
    try:
        root = ET.fromstring(scene["mjcf"])
        qpos = list(scene["qpos"])
    except (KeyError, TypeError, ET.ParseError):
        return None
    address, joints = 0, {}
    for joint in root.iter("joint"):
        if joint.get("name"):
            joints[joint.get("name")] = address
        address += _QPOS_WIDTH.get(joint.get("type", "hinge"), 1)
    body = next((b for b in root.iter("body") if b.get("name") == OBJECT_ID), None)
    if body is None:
        return None
    geom = next((g for g in body.iter("geom")), None)
    if geom is None:
        return None
    bx, by, _ = _floats(body.get("pos"), 3)
    yaw = _floats(body.get("euler"), 3)[2]
    dx = dy = 0.0
    for joint in body.findall("joint"):
        value = qpos[joints[joint.get("name")]] if joint.get("name") in joints else 0.0
        axis = _floats(joint.get("axis"), 3)
        if joint.get("type") == "slide":
            dx, dy = dx + axis[0] * value, dy + axis[1] * value
        elif joint.get("type", "hinge") == "hinge" and abs(axis[2]) > 0.5:
            yaw += axis[2] * value
    kind = geom.get("type", "sphere")
    name = geom.get("name", OBJECT_ID)
    if kind == "mesh":
        mesh = next((m for m in root.iter("mesh") if m.get("name") == geom.get("mesh")), None)
        vertices = _floats(None if mesh is None else mesh.get("vertex"))
        points = list(zip(vertices[0::3], vertices[1::3], vertices[2::3], strict=False))
        if not points:
            return None
        half = max(p[2] for p in points)
        outline = tuple(dict.fromkeys((round(x, 6), round(y, 6)) for x, y, _ in points))
        return SceneObject(name, "prism", bx + dx, by + dy, yaw, (half,), outline)
    shape = {"cylinder": "cylinder", "box": "box"}.get(kind)
    if shape is None:
        return None
    return SceneObject(name, shape, bx + dx, by + dy, yaw, tuple(_floats(geom.get("size"))))


def _quat_z(angle: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(angle / 2), "w": math.cos(angle / 2)}


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.0, pitch: float = 0.0):
    """A foxglove Pose: position, rotation by ``yaw`` about z then ``pitch`` about x."""
    from foxglove.messages import Pose, Quaternion, Vector3

    qz = _quat_z(yaw)
    if pitch:
        cx, sx = math.cos(pitch / 2), math.sin(pitch / 2)
        # q = qz * qx
        qz = {
            "x": qz["w"] * sx,
            "y": qz["z"] * sx,
            "z": qz["z"] * cx,
            "w": qz["w"] * cx,
        }
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(**qz))


def _color(rgba: Sequence[float]):
    from foxglove.messages import Color

    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _entity(entity_id: str, timestamp: Any, metadata: Mapping[str, str], **primitives: Any):
    """A SceneEntity of ``primitives`` in the palm frame (locked to it), with ``metadata``."""
    from foxglove.messages import KeyValuePair, SceneEntity

    return SceneEntity(
        timestamp=timestamp,
        frame_id=FRAME,
        id=entity_id,
        frame_locked=True,
        metadata=[KeyValuePair(key=key, value=value) for key, value in metadata.items()],
        **primitives,
    )


def finger_links(
    geometry: HandGeometry, q: Sequence[float]
) -> list[tuple[tuple[float, float], tuple[float, float], tuple[float, float]]]:
    """Per finger: (proximal joint, distal joint, fingertip pad) positions [m] in the palm frame,
    from ``q`` [rad] (the daemon's forward kinematics: the pad at ``distal_length - link_width /
    2`` from the distal joint)."""
    g = geometry
    out = []
    for finger, side in ((0, -1.0), (1, 1.0)):
        qp, qs = q[2 * finger], q[2 * finger] + q[2 * finger + 1]
        base = (side * g.base_offset_x, g.base_y)
        knee = (
            base[0] - side * g.proximal_length * math.sin(qp),
            base[1] + g.proximal_length * math.cos(qp),
        )
        reach = g.distal_length - g.link_width / 2
        tip = (knee[0] - side * reach * math.sin(qs), knee[1] + reach * math.cos(qs))
        out.append((base, knee, tip))
    return out


def hand_entity(geometry: HandGeometry, q: Sequence[float], timestamp: Any, label: str = ""):
    """The ``hand`` SceneEntity: palm, links, joints and fingertip pads from ``q`` [rad]."""
    from foxglove.messages import (
        CubePrimitive,
        CylinderPrimitive,
        SpherePrimitive,
        TextPrimitive,
        Vector3,
    )

    g = geometry
    w, h = g.link_width, g.link_height
    palm_width = 2 * (g.base_offset_x + w)
    cubes = [
        CubePrimitive(
            pose=_pose(0.0, g.base_y - w, 0.0),
            size=Vector3(x=palm_width, y=w, z=h),
            color=_color(_PALM),
        )
    ]
    cylinders, spheres = [], []
    for finger, (base, knee, tip) in enumerate(finger_links(g, q)):
        side = -1.0 if finger == 0 else 1.0
        qp, qs = q[2 * finger], q[2 * finger] + q[2 * finger + 1]
        for (x0, y0), angle, length in ((base, qp, g.proximal_length), (knee, qs, g.distal_length)):
            yaw = side * angle  # finger 1 flexes toward +x, finger 2 toward -x
            cx = x0 - side * (length / 2) * math.sin(angle)
            cy = y0 + (length / 2) * math.cos(angle)
            cubes.append(
                CubePrimitive(
                    pose=_pose(cx, cy, yaw),
                    size=Vector3(x=w * 0.8, y=length, z=h),
                    color=_color(_LINK),
                )
            )
        for x, y in (base, knee):
            cylinders.append(
                CylinderPrimitive(
                    pose=_pose(x, y),
                    size=Vector3(x=w, y=w, z=h * 1.1),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=_color(_JOINT),
                )  # fmt: skip
            )
        cylinders.append(
            CylinderPrimitive(
                pose=_pose(tip[0], tip[1]), size=Vector3(x=w, y=w, z=h), bottom_scale=1.0,
                top_scale=1.0, color=_color(_PAD),
            )
        )  # fmt: skip
        spheres.append(
            SpherePrimitive(
                pose=_pose(tip[0], tip[1], 0.0, z=h / 2 + 0.003),
                size=Vector3(x=0.006, y=0.006, z=0.006),
                color=_color(_TIP),
            )
        )
    texts = []
    if label:
        texts.append(
            TextPrimitive(
                pose=_pose(0.0, g.base_y - 2.5 * w, 0.0), billboard=True, font_size=14.0,
                scale_invariant=True, color=_color((1, 1, 1, 1)), text=label,
            )
        )  # fmt: skip
    return _entity(
        HAND_ID,
        timestamp,
        {"source": "measured joint angles"},
        cubes=cubes,
        cylinders=cylinders,
        spheres=spheres,
        texts=texts,
    )


def object_entity(obj: SceneObject, timestamp: Any):
    """The ``object`` SceneEntity, marked as the simulator's ground truth."""
    from foxglove.messages import (
        CubePrimitive,
        CylinderPrimitive,
        Point3,
        TextPrimitive,
        TriangleListPrimitive,
        Vector3,
    )

    cubes, cylinders, triangles = [], [], []
    if obj.shape == "cylinder":
        radius, half = (obj.size + (0.0, 0.0))[:2]
        cylinders.append(
            CylinderPrimitive(
                pose=_pose(obj.x, obj.y, obj.yaw),
                size=Vector3(x=2 * radius, y=2 * radius, z=2 * half),
                bottom_scale=1.0, top_scale=1.0, color=_color(_OBJECT),
            )
        )  # fmt: skip
        top = half
    elif obj.shape == "box":
        hx, hy, hz = (obj.size + (0.0, 0.0, 0.0))[:3]
        cubes.append(
            CubePrimitive(
                pose=_pose(obj.x, obj.y, obj.yaw),
                size=Vector3(x=2 * hx, y=2 * hy, z=2 * hz),
                color=_color(_OBJECT),
            )
        )
        top = hz
    else:
        top = obj.size[0]
        ring = list(obj.polygon)
        points = []
        for i in range(len(ring)):  # caps as fans, sides as two triangles each
            (x0, y0), (x1, y1) = ring[i], ring[(i + 1) % len(ring)]
            points += [(0, 0, top), (x0, y0, top), (x1, y1, top)]
            points += [(0, 0, -top), (x1, y1, -top), (x0, y0, -top)]
            points += [(x0, y0, -top), (x1, y1, -top), (x1, y1, top)]
            points += [(x0, y0, -top), (x1, y1, top), (x0, y0, top)]
        triangles.append(
            TriangleListPrimitive(
                pose=_pose(obj.x, obj.y, obj.yaw),
                points=[Point3(x=x, y=y, z=z) for x, y, z in points],
                color=_color(_OBJECT),
            )
        )
    label = TextPrimitive(
        pose=_pose(obj.x, obj.y, 0.0, z=top + 0.01), billboard=True, font_size=12.0,
        scale_invariant=True, color=_color((1.0, 0.8, 0.5, 1.0)),
        text=f"{obj.name} (sim ground truth)",
    )  # fmt: skip
    metadata = {
        "ground_truth": "true",
        "source": "simulator (the gripper does not sense it)",
        "name": obj.name,
    }
    return _entity(
        OBJECT_ID,
        timestamp,
        metadata,
        cubes=cubes,
        cylinders=cylinders,
        triangles=triangles,
        texts=[label],
    )


def scene_update(entities: list[Any], deleted: Sequence[str] = (), timestamp: Any = None):
    """A SceneUpdate with ``entities``, deleting the ids in ``deleted``."""
    from foxglove.messages import SceneEntityDeletion, SceneEntityDeletionType, SceneUpdate

    deletions = [
        SceneEntityDeletion(timestamp=timestamp, type=SceneEntityDeletionType.MatchingId, id=i)
        for i in deleted
    ]
    return SceneUpdate(deletions=deletions, entities=entities)


__all__ = [
    "FRAME",
    "HandGeometry",
    "SceneObject",
    "finger_links",
    "hand_entity",
    "object_entity",
    "object_from_scene",
    "scene_update",
]
