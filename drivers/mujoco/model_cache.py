"""Compiled models of scenes, compiled once per structure in each process.

Building the MJCF and compiling it costs more than a short trial's set-up should. Scenes that
differ only in numbers the compiler copies into the model (the object's place, yaw and mass,
the pads' and the table's friction, the pads' contact softness, the springs' stiffness) share
one compiled template: :func:`scene_model` copies it and writes this scene's numbers into the
copy, then recomputes the model's derived constants (``mj_setConst``). Anything else (the
object's shape and size, the variant, whether the table carries the object) is compiled anew,
once. The copy equals a model compiled from the scene's own MJCF to within rounding
(``tests/test_sim_driver.py`` checks every array of the model).
"""

from __future__ import annotations

import copy
import math
import threading
from dataclasses import replace

import mujoco

from seagrip.controllers.params import GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES

from .scene import (
    OBJECT_BODY,
    RIGID_TIMECONST,
    SceneSpec,
    build_model,
    spring_share,
    spring_stiffness,
)

MAX_TEMPLATES = 64  # structures kept per process (a sweep has a handful)

_templates: dict[tuple, mujoco.MjModel] = {}
_lock = threading.Lock()  # the daemon's loop and the emulators' plant may both build scenes


def scene_model(params: GripperParams, scene: SceneSpec) -> mujoco.MjModel:
    """A new compiled model of ``scene`` (the caller owns it). The same scene gives the same
    model whatever was built before it (the template is compiled from a canonical scene)."""
    return scene_model_and_data(params, scene)[0]


def scene_model_and_data(
    params: GripperParams, scene: SceneSpec
) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """:func:`scene_model` and a new ``MjData`` of it, reset (the one its constants were
    computed with: one allocation fewer per scene)."""
    canonical = _canonical(scene)
    key = (params, canonical)
    with _lock:
        template = _templates.get(key)
        if template is None:
            if len(_templates) >= MAX_TEMPLATES:
                _templates.clear()
            template = _templates[key] = build_model(params, canonical)
        model = copy.copy(template)
    _write_numbers(model, params, scene)
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)
    mujoco.mj_resetData(model, data)
    return model, data


def _canonical(scene: SceneSpec) -> SceneSpec:
    """``scene`` with every number :func:`_write_numbers` writes at a fixed value: what must be
    compiled (the object's shape and size, the variant, the table carrying the object)."""
    obj = scene.obj
    return SceneSpec(
        obj=None if obj is None else replace(obj, name="template", mass=1.0, yaw=0.0),
        variant=scene.variant,
        ua_ratio=scene.ua_ratio,
        table_friction=1.0 if obj is not None and scene.table_friction > 0 else 0.0,
    )


def _write_numbers(model: mujoco.MjModel, params: GripperParams, scene: SceneSpec) -> None:
    """Write the numbers of ``scene`` into ``model`` as the MJCF of :func:`build_xml` states
    them (the same rounding where it rounds)."""
    for finger in (0, 1):
        mu = scene.friction * scene.friction_scale[finger]
        p_name, d_name = JOINT_NAMES[2 * finger], JOINT_NAMES[2 * finger + 1]
        timeconst = scene.pad_timeconst if scene.pad_timeconst > 0 else RIGID_TIMECONST
        for geom in (f"{p_name}_link", f"{d_name}_link", f"{d_name}_tip"):
            g = model.geom(geom)
            g.friction[0] = mu
            g.solref[0] = timeconst
    for i, name in enumerate(JOINT_NAMES):
        tendon = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, f"tendon_{name}")
        if tendon >= 0:
            k = spring_stiffness(params, scene, i) * spring_share(params, scene, i)
            model.tendon_stiffness[tendon] = float(f"{k:.6g}")  # as the MJCF writes it
    obj = scene.obj
    if obj is None:
        return
    if scene.table_friction > 0:
        model.geom("table").friction[0] = scene.table_friction
    body = model.body(OBJECT_BODY)
    # the location is measured from the palm's inner face, as build_xml places it
    body.pos[:] = (scene.lateral_offset, params.geometry.palm_face_y + scene.location, 0.0)
    body.quat[:] = (math.cos(obj.yaw / 2), 0.0, 0.0, math.sin(obj.yaw / 2))
    body.inertia[:] = body.inertia * (obj.mass / body.mass[0])
    body.mass[0] = obj.mass
