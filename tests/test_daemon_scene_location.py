"""Locations are measured from the palm's inner face, in a running sim daemon's scene as in the
docs: a daemon with ``[sim] location = 0.12`` has the object's centre 120 mm from the palm face
(and so does a ``reset`` with ``location = 0.12``)."""

from __future__ import annotations

import msgpack
import mujoco
import pytest
from helpers import deployed_daemon

from seagrip.clients.launch import DaemonProcess
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
from seagrip.drivers.mujoco.scene import SceneSpec


def _scene(daemon: DaemonProcess) -> tuple[mujoco.MjModel, mujoco.MjData]:
    with daemon.session() as session:
        replies = [r for r in session.get(f"seagrip/{daemon.gripper_id}/scene", timeout=5.0)]
    reply = msgpack.unpackb(replies[0].ok.payload.to_bytes())
    assert reply["ok"], reply
    model = mujoco.MjModel.from_xml_string(reply["scene"]["mjcf"])
    data = mujoco.MjData(model)
    data.qpos[:] = reply["scene"]["qpos"]
    mujoco.mj_forward(model, data)
    return model, data


def _centre_from_palm_face(daemon: DaemonProcess) -> float:
    """[m] the object's centre from the palm's inner (+y) face, in the scene the daemon
    publishes."""
    model, data = _scene(daemon)
    palm = model.geom("palm")
    palm_face_y = float(data.geom_xpos[palm.id][1] + palm.size[1])
    return float(data.xpos[model.body("object").id][1]) - palm_face_y


def test_the_object_centre_is_the_configured_distance_from_the_palm_face(tmp_path):
    """One daemon: 100 mm from its config file's ``[sim] location``, then 140 mm from a
    ``reset`` (both set the scene's location)."""
    config = tmp_path / "seagripd.toml"
    config.write_text('[sim]\nobject = "big_cylinder"\nlocation = 0.10\n')
    with deployed_daemon("--config", str(config), gripper_id="palmface") as daemon:
        assert _centre_from_palm_face(daemon) == pytest.approx(0.10, abs=0.001)
        with daemon.gripper(timeout=5.0) as g:
            g.reset(object="big_cylinder", location=0.14).wait(timeout=20.0)
        assert _centre_from_palm_face(daemon) == pytest.approx(0.14, abs=0.001)


@pytest.mark.parametrize("location", [0.10, 0.14])
def test_the_simulated_physics_puts_the_object_there_too(location):
    """The sim driver's own model (the one its physics runs: copied from a compiled template)
    agrees with the scene it publishes: ground truth 12 mm in front of the joint axes' line."""
    scene = SceneSpec(obj=PAPER_OBJECTS["big_cylinder"], location=location)
    with SimDriver(scene) as driver:
        model, data = driver.mj_model, driver.mj_data
        palm = model.geom("palm")
        palm_face_y = float(data.geom_xpos[palm.id][1] + palm.size[1])
        centre_y = float(driver.evaluator.object_pose()[1])
    assert palm_face_y == pytest.approx(DEFAULT_PARAMS.geometry.palm_face_y, abs=1e-9)
    assert centre_y - palm_face_y == pytest.approx(location, abs=0.001)
