"""The MuJoCo sim driver behind the driver interface."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from seagrip.clients.errors import ConfigError, SeagripError
from seagrip.drivers import (
    DeviceNotConnected,
    DriverConfigError,
    DriverError,
    Reading,
    make_driver,
)
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.objects import PAPER_OBJECTS, ObjectSpec
from seagrip.drivers.mujoco.scene import SceneSpec, build_model


def test_registry_builds_sim_and_rejects_unknown_names():
    assert isinstance(make_driver("sim"), SimDriver)
    with pytest.raises(DriverConfigError, match="driver: unknown driver 'nope'.*sim"):
        make_driver("nope")


def test_error_tree_has_one_root():
    assert issubclass(DriverError, SeagripError)
    assert issubclass(DriverConfigError, ConfigError)
    assert issubclass(DeviceNotConnected, ConnectionError)


def test_read_before_open_raises_not_connected():
    with pytest.raises(DeviceNotConnected):
        SimDriver().read()


def test_read_exposes_only_sensor_data_quantised_like_the_hardware():
    with SimDriver(SceneSpec(obj=PAPER_OBJECTS["big_box"], location=0.10)) as drv:
        for _ in range(200):
            drv.write(np.array(drv.open_pose_motor()) + 0.4)  # close onto the box: contacts exist
        assert drv.evaluator.contacts(), "the scene must be in contact for this test"
        reading = drv.read()
    assert isinstance(reading, Reading)
    assert set(reading._fields) == {"t", "motor", "pulley", "status"}
    assert set(reading.status._fields) == {"ok", "faults", "stale"}
    for values, counts in ((reading.motor, 4096), (reading.pulley, 16384)):
        assert type(values) is tuple and len(values) == 4
        assert all(type(v) is float for v in values)  # the tick's one representation
        ticks = np.array(values) / (2 * math.pi / counts)
        np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)


def test_noise_is_seeded():
    def sample(seed):
        with SimDriver(noise=True, seed=seed) as drv:
            return np.concatenate([drv.read().motor for _ in range(20)])

    np.testing.assert_array_equal(sample(3), sample(3))
    assert not np.array_equal(sample(3), sample(4))


def test_write_rejects_bad_commands_and_changes_nothing():
    with SimDriver() as drv:
        before = drv.mj_data.ctrl.copy()
        for bad in ([0.0, 0.0, 0.0], [math.nan, 0, 0, 0], [0, 0, 0, 99.0]):
            with pytest.raises(DriverError):
                drv.write(bad)
        np.testing.assert_array_equal(drv.mj_data.ctrl, before)
        assert drv.evaluator.time == 0.0


@pytest.mark.parametrize("period", [0.001, 0.002, 0.0033, 0.01])
def test_write_advances_exactly_one_control_period(period):
    with SimDriver(control_period=period) as drv:
        assert drv.physics_timestep <= 0.002
        drv.write(drv.open_pose_motor())
        drv.write(drv.open_pose_motor())
        assert drv.read().t == pytest.approx(2 * period)


def test_bad_config_names_the_field():
    with pytest.raises(DriverConfigError, match="control_period"):
        SimDriver(control_period=0.2)
    with pytest.raises(ConfigError, match="location"):
        SceneSpec(location=2.0)
    with pytest.raises(ConfigError, match=r"objects\[hex\]\.sides"):
        ObjectSpec("hex", "prism", diameter=0.05, sides=2)


@pytest.mark.parametrize(
    "obj",
    [*PAPER_OBJECTS.values(), ObjectSpec("hex", "prism", diameter=0.05, sides=6)],
    ids=lambda o: o.name,
)
def test_every_object_builds(obj):
    model = build_model(scene=SceneSpec(obj=obj))
    assert model.body("object").id > 0


def test_underactuated_variant_couples_both_joints_to_one_tendon():
    scene = SceneSpec(variant="underactuated", ua_ratio=0.4, obj=None)
    model = build_model(scene=scene)
    assert model.ntendon == 2
    with SimDriver(scene) as drv:
        open_motor = drv.open_pose_motor()
        for _ in range(400):
            drv.write(open_motor + np.array([1.2, 0.0, 0.0, 0.0]))  # finger 1 only
        q = drv.evaluator.joint_angles()
        force = drv.evaluator.tendon_forces()
    assert force[0] > 0 and force[1] == 0.0  # the distal SEA drives nothing
    assert q[1] > 0.1, "the distal joint flexes through the shared tendon"


def test_snapshot_command_writes_a_png(tmp_path):
    out = tmp_path / "scene.png"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}  # it picks its own backend
    subprocess.run(
        [sys.executable, "-m", "seagrip.clients.cli", "sim", "snapshot", "--out", str(out),
         "--width", "320", "--height", "240", "--settle", "0.2"],
        check=True, capture_output=True, timeout=120, env=env,
    )  # fmt: skip
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 1000


def test_the_sim_section_takes_a_custom_shape_and_names_bad_fields():
    from seagrip.drivers.errors import DriverConfigError
    from seagrip.drivers.registry import make_driver

    hexagon = {"name": "hexagon", "shape": "prism", "sides": 6, "diameter": 0.05}
    driver = make_driver("sim", {"object": hexagon, "location": 0.11})
    assert driver.scene.obj.shape == "prism" and driver.scene.obj.sides == 6
    assert driver.scene.location == 0.11
    with pytest.raises(DriverConfigError) as err:
        make_driver("sim", {"object": {**hexagon, "sides": 2}})
    assert err.value.field == "object.sides"


@pytest.mark.parametrize(
    ("options", "field"),
    [({"seed": "x"}, "sim.seed"), ({"noise": "yes"}, "sim.noise"),
     ({"control_period": "fast"}, "sim.control_period"), ({"location": True}, "sim.location")],
)  # fmt: skip
def test_driver_options_of_the_wrong_type_name_the_field(options, field):
    from seagrip.drivers.errors import DriverConfigError
    from seagrip.drivers.registry import make_driver

    with pytest.raises(DriverConfigError) as err:
        make_driver("sim", options)
    assert err.value.field in (field, field.split(".", 1)[1])


@pytest.mark.parametrize("scenario", ["paper-fingertip", "paper-envelop", "dev-fingertip"])
def test_a_scene_from_the_model_cache_is_the_scene_compiled_from_its_mjcf(scenario):
    """Every array of the cached-and-patched model equals the one compiled from the scene's own
    MJCF (to rounding), for scenes of the bench: drawn nuisances, both variants."""
    import mujoco

    from seagrip.controllers.params import DEFAULT_PARAMS
    from seagrip.drivers.mujoco.model_cache import scene_model
    from seagrip.sim.scenario import resolve_scenario

    specs = resolve_scenario(scenario).trials(replicates=1)
    for spec in specs[:: max(1, len(specs) // 12)]:
        ua = spec.controller.kind == "ua"
        scene = SceneSpec(
            obj=spec.obj, location=spec.location, friction=spec.friction,
            variant="underactuated" if ua else "sea",
            ua_ratio=spec.controller.ratio if ua else None,
        )  # fmt: skip
        if spec.nuisance is not None:
            scene = spec.nuisance.scene(scene)
        cached, compiled = scene_model(DEFAULT_PARAMS, scene), build_model(DEFAULT_PARAMS, scene)
        for name in dir(compiled):
            want = getattr(compiled, name)
            if name.startswith("_") or not isinstance(want, np.ndarray):
                continue
            got = getattr(cached, name)
            if want.dtype.kind == "f":
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15, err_msg=name)
            else:
                np.testing.assert_array_equal(got, want, err_msg=name)
        assert isinstance(cached, mujoco.MjModel) and cached is not compiled
