"""The randomised bench: the config, the draws, and each nuisance felt by the real MuJoCo model
or by the sim driver's sensing and actuation, at the boundary where it acts."""

from __future__ import annotations

import math
import pickle
from dataclasses import asdict, replace

import numpy as np
import pytest

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.drivers.errors import DriverConfigError
from seagrip.drivers.mujoco.driver import Imperfections, SimDriver
from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
from seagrip.drivers.mujoco.scene import SceneSpec, build_xml
from seagrip.sim.experiment import CSV_FIELDS, ControllerLabel, TrialSpec, run_trial
from seagrip.sim.nuisance import COLUMNS, LIMITS, NuisanceConfig, condition_seed

IDEAL = NuisanceConfig.ideal()
MOTOR_COUNT = 2 * math.pi / DEFAULT_PARAMS.servo.counts_per_rev  # [rad]
PULLEY_COUNT = 2 * math.pi / DEFAULT_PARAMS.sea.encoder_counts_per_rev  # [rad]


def only(**sizes) -> NuisanceConfig:
    """The perfect bench with just these nuisances on."""
    return replace(IDEAL, **sizes)


def driver_for(config: NuisanceConfig, scene: SceneSpec | None = None, seed: int = 11):
    """A sim driver on ``scene`` with one draw of ``config`` in its physics and its I/O."""
    drawn = config.draw(seed)
    return SimDriver(drawn.scene(scene or SceneSpec()), imperfections=drawn.imperfections())


def hold(driver: SimDriver, command: np.ndarray, ticks: int) -> None:
    for _ in range(ticks):
        driver.write(command)


# --- the config and its draws ----------------------------------------------------------------


def test_ideal_is_every_nuisance_off_and_the_default_is_the_paper_bench():
    assert IDEAL.is_ideal and not NuisanceConfig().is_ideal
    assert all(v == 0 for v in IDEAL.as_dict().values())
    assert all(v > 0 for v in NuisanceConfig().as_dict().values())
    assert set(LIMITS) == set(NuisanceConfig().as_dict())


def test_the_same_seed_gives_the_same_draws_and_another_seed_others():
    config = NuisanceConfig()
    assert config.draw(5) == config.draw(5)
    assert config.draw(5) != config.draw(6)
    drawn = config.draw(5)
    assert pickle.loads(pickle.dumps(drawn)) == drawn  # travels to worker processes
    assert abs(drawn.lateral) <= 0.003 and abs(drawn.depth) <= 0.003
    assert abs(drawn.yaw) <= math.radians(5)
    assert all(0.9 <= s <= 1.1 for s in drawn.friction_scale)
    assert all(0.95 <= s <= 1.05 for s in drawn.stiffness_scale)
    assert all(abs(z) <= 4 * MOTOR_COUNT for z in drawn.motor_zero)
    assert all(abs(z) <= 4 * PULLEY_COUNT for z in drawn.pulley_zero)
    assert drawn.friction_scale[0] != drawn.friction_scale[1]  # the fingers differ


def test_turning_one_nuisance_off_leaves_the_others_draws():
    full = NuisanceConfig().draw(9)
    fewer = replace(NuisanceConfig(), placement_lateral_mm=0.0, friction_spread=0.0).draw(9)
    assert fewer.lateral == 0.0 and fewer.friction_scale == (1.0, 1.0)
    assert (fewer.depth, fewer.yaw, fewer.stiffness_scale, fewer.motor_zero) == (
        full.depth, full.yaw, full.stiffness_scale, full.motor_zero,
    )  # fmt: skip


def test_from_mapping_merges_over_the_defaults():
    config = NuisanceConfig.from_mapping({"yaw_deg": 10, "latency_ticks": 2})
    assert config.yaw_deg == 10.0 and config.latency_ticks == 2
    assert config.placement_depth_mm == NuisanceConfig().placement_depth_mm
    assert NuisanceConfig.from_mapping({}) == NuisanceConfig()


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ({"placement": 3.0}, "nuisance.placement"),
        ({"yaw_deg": "5"}, "nuisance.yaw_deg"),
        ({"yaw_deg": math.nan}, "nuisance.yaw_deg"),
        ({"yaw_deg": 90.0}, "nuisance.yaw_deg"),
        ({"friction_spread": -0.1}, "nuisance.friction_spread"),
        ({"mass_spread": True}, "nuisance.mass_spread"),
        ({"latency_ticks": 1.0}, "nuisance.latency_ticks"),
        ({"latency_ticks": -1}, "nuisance.latency_ticks"),
        ({"cable_stretch": 1.0}, "nuisance.cable_stretch"),
        ({"pad_compliance": 0.002}, "nuisance.pad_compliance"),
        ({"zero_offset_counts": 1e6}, "nuisance.zero_offset_counts"),
    ],
)
def test_bad_keys_and_values_name_the_field(table, field):
    with pytest.raises(ConfigError) as info:
        NuisanceConfig.from_mapping(table)
    assert info.value.field == field


def test_condition_seeds_differ_per_condition_and_replicate():
    seeds = {
        condition_seed(0, o, loc, f, r)
        for o in range(4) for loc in range(3) for f in range(2) for r in range(5)
    }  # fmt: skip
    assert len(seeds) == 4 * 3 * 2 * 5
    assert condition_seed(0, 1, 2, 1, 3) == condition_seed(0, 1, 2, 1, 3)
    assert condition_seed(0, 1, 2, 1, 3) != condition_seed(1, 1, 2, 1, 3)


# --- the ideal bench is today's model, bit for bit -----------------------------------------------


def test_a_zero_draw_builds_the_very_same_model_as_no_draw():
    for obj in (PAPER_OBJECTS["big_box"], PAPER_OBJECTS["small_cylinder"]):
        scene = SceneSpec(obj=obj, location=0.1, friction=0.4)
        assert build_xml(scene=IDEAL.draw(3).scene(scene)) == build_xml(scene=scene)
    assert IDEAL.draw(3).imperfections().ideal


def test_a_trial_with_a_zero_draw_is_the_trial_without_nuisances():
    spec = TrialSpec(
        0, "fingertip", ControllerLabel("ftr-0.4", "ftr", 0.4), PAPER_OBJECTS["big_box"], 0.12,
        math.radians(30), 0.4, 7,
    )  # fmt: skip
    plain = asdict(run_trial(spec))
    zero = asdict(run_trial(replace(spec, nuisance=IDEAL.draw(1))))
    for row in (plain, zero):
        row.pop("wall_s")
    assert zero.pop("nuisance")["nz_seed"] == 1 and plain.pop("nuisance") is None
    assert zero == plain


def test_a_randomised_trial_is_reproducible_and_shows_its_draws():
    spec = TrialSpec(
        0, "fingertip", ControllerLabel("mimo", "mimo"), PAPER_OBJECTS["small_box"], 0.12,
        math.radians(0), 1.2, 7, replicate=2, nuisance=NuisanceConfig().draw(4),
    )  # fmt: skip
    a, b = run_trial(spec), run_trial(spec)
    a.wall_s = b.wall_s = 0.0
    assert a == b
    row = a.row()
    assert list(row) == CSV_FIELDS and row["replicate"] == 2
    assert set(COLUMNS) <= set(row) and row["nz_seed"] == 4
    assert row["nz_lateral_mm"] == pytest.approx(spec.nuisance.lateral * 1000, abs=1e-3)
    assert row["nz_latency_ticks"] == 1 and row["nz_table_friction"] == 0.1


# --- each nuisance, felt by the physics --------------------------------------------------------


def test_placement_offsets_and_yaw_move_the_objects_initial_pose():
    box = SceneSpec(obj=PAPER_OBJECTS["big_box"], location=0.11)
    config = only(placement_lateral_mm=4.0, placement_depth_mm=4.0, yaw_deg=10.0)
    drawn = config.draw(21)
    assert min(abs(drawn.lateral), abs(drawn.depth), abs(drawn.yaw)) > 0
    with driver_for(config, box, seed=21) as drv:
        x, y, yaw = drv.evaluator.object_pose()
    palm_face_y = DEFAULT_PARAMS.geometry.palm_face_y  # locations are from the palm's face
    assert (x, y) == pytest.approx((drawn.lateral, palm_face_y + 0.11 + drawn.depth), abs=1e-12)
    model_yaw = drv.scene.obj.yaw
    assert model_yaw == pytest.approx(drawn.yaw) and yaw == 0.0  # the body turned, at rest
    cylinder = SceneSpec(obj=PAPER_OBJECTS["big_cylinder"])
    assert drawn.scene(cylinder).obj.yaw == 0.0  # a round object's yaw changes nothing


def test_friction_spread_gives_each_finger_its_own_pads_and_mass_spread_the_object():
    config = only(friction_spread=0.2, mass_spread=0.3)
    drawn = config.draw(2)
    with driver_for(config, SceneSpec(friction=0.4), seed=2) as drv:
        m = drv.mj_model
        for finger, geoms in ((0, ("p1_link", "d1_link", "d1_tip")), (1, ("p2_link", "d2_tip"))):
            for geom in geoms:
                assert m.geom(geom).friction[0] == pytest.approx(0.4 * drawn.friction_scale[finger])
        mass = m.body("object").mass[0]
    assert mass == pytest.approx(PAPER_OBJECTS["big_cylinder"].mass * drawn.mass_scale)
    assert drawn.friction_scale[0] != pytest.approx(drawn.friction_scale[1])


def _slide_under(push: float, table_friction: float) -> float:
    """[m] how far a horizontal push [N] moves the object on the table in 0.2 s."""
    config = only(table_friction=table_friction)
    with driver_for(config) as drv:
        m, d = drv.mj_model, drv.mj_data
        start = drv.evaluator.object_pose()[0]
        d.xfrc_applied[m.body("object").id, 0] = push
        hold(drv, drv.open_pose_motor(), 50)
        return drv.evaluator.object_pose()[0] - start


def test_table_friction_holds_the_object_against_a_push_below_its_limit_only():
    weight = PAPER_OBJECTS["big_cylinder"].mass * 9.81  # [N]
    limit = 0.2 * weight
    assert _slide_under(0.7 * limit, 0.2) < 1e-4
    assert _slide_under(1.5 * limit, 0.2) > 2e-3
    assert _slide_under(0.7 * limit, 0.0) > 2e-3  # the ideal table: frictionless


def _squeezing_the_box(config: NuisanceConfig, seed: int = 3):
    """Squeeze the big box, to rest, with about 100 N on the proximal tendons: (reading, true
    joint angles, true tendon forces)."""
    box = SceneSpec(obj=PAPER_OBJECTS["big_box"], location=0.10)
    with driver_for(config, box, seed=seed) as drv:
        hold(drv, drv.open_pose_motor() + np.array([0.9, 0.3, 0.9, 0.3]), 500)
        assert np.max(np.abs(drv.evaluator.joint_velocities())) < 0.01  # [rad/s] at rest
        return drv.read(), drv.evaluator.joint_angles(), drv.evaluator.tendon_forces()


def test_stiffness_error_makes_the_true_spring_torque_differ_from_the_believed_one():
    config = only(stiffness_error=0.2)
    drawn = config.draw(7)
    reading, _, force = _squeezing_the_box(config, seed=7)
    deflection = reading.motor[0] - reading.pulley[0]  # [rad] as the sensors see it
    believed = DEFAULT_PARAMS.sea.spring_stiffness * deflection  # [N*m] at the SEA
    true = force[0] * DEFAULT_PARAMS.sea.pulley_radius
    assert deflection > 0.2
    assert true / believed == pytest.approx(drawn.stiffness_scale[0], rel=0.01)
    assert abs(drawn.stiffness_scale[0] - 1) > 0.02


def test_cable_stretch_puts_the_inferred_joint_angle_off_by_the_stretch():
    r_joint, r_pulley = DEFAULT_PARAMS.proximal.pulley_radius, DEFAULT_PARAMS.sea.pulley_radius
    for stretch in (0.0, 2e-5):
        reading, q, force = _squeezing_the_box(only(cable_stretch=stretch))
        inferred = reading.pulley[0] * r_pulley / r_joint  # [rad] the controllers' joint angle
        assert force[0] > 50.0
        expected = force[0] * stretch / r_joint  # [rad] the cable's stretch at the joint
        assert inferred - q[0] == pytest.approx(expected, abs=2 * PULLEY_COUNT)
    assert expected > 0.1


def test_zero_offsets_shift_the_readings_and_the_commands():
    config = only(zero_offset_counts=20.0)
    drawn = config.draw(8)
    with (
        driver_for(config, SceneSpec(obj=None), seed=8) as drv,
        SimDriver(SceneSpec(obj=None)) as ideal,
    ):
        slack = np.array(drv.open_pose_motor()) - 0.05  # [rad] further open: every tendon slack
        hold(drv, slack, 150)
        hold(ideal, slack, 150)
        seen, true_motor = drv.read(), drv.mj_data.qpos[drv._motor_qpos]
        # the servo goes where the command puts it through its wrong zero; its reading agrees
        np.testing.assert_allclose(true_motor, slack - drawn.motor_zero, atol=1e-4)
        np.testing.assert_allclose(seen.motor, ideal.read().motor, atol=MOTOR_COUNT)
        # slack tendons: pulley and motor truly equal, read apart by the two zero errors
        deflection = np.subtract(seen.motor, seen.pulley)
        expected = np.array(drawn.motor_zero) - np.array(drawn.pulley_zero)
        np.testing.assert_allclose(deflection, expected, atol=MOTOR_COUNT)
    assert np.max(np.abs(expected)) > 5 * PULLEY_COUNT


def test_deadband_ignores_a_goal_change_within_it_only():
    band = math.radians(0.5)
    with driver_for(only(deadband_deg=0.5)) as drv:
        start = np.array(drv.open_pose_motor())
        drv.write(start + 0.9 * band)
        np.testing.assert_array_equal(drv.mj_data.ctrl, start)
        drv.write(start + 1.1 * band)
        np.testing.assert_allclose(drv.mj_data.ctrl, start + 1.1 * band)


def test_backlash_is_a_dead_zone_on_every_reversal():
    play = math.radians(1.0)
    with driver_for(only(backlash_deg=1.0)) as drv:
        start = np.array(drv.open_pose_motor())
        up = start + 0.02
        hold(drv, up, 3)
        np.testing.assert_allclose(drv.mj_data.ctrl, up - play / 2)  # dragged on one flank
        drv.write(up - 0.9 * play)  # back, but less than the play: the shaft stays
        np.testing.assert_allclose(drv.mj_data.ctrl, up - play / 2)
        drv.write(up - 1.1 * play)  # past it: the other flank drags the shaft back
        np.testing.assert_allclose(drv.mj_data.ctrl, up - 1.1 * play + play / 2)


def test_latency_applies_each_command_ticks_late():
    with driver_for(only(latency_ticks=2)) as drv:
        start = np.array(drv.open_pose_motor())
        commands = [start + 0.01 * k for k in range(1, 5)]
        applied = []
        for cmd in commands:
            drv.write(cmd)
            applied.append(drv.mj_data.ctrl.copy())
    np.testing.assert_allclose(applied[0], start)
    np.testing.assert_allclose(applied[1], start)
    np.testing.assert_allclose(applied[2], commands[0])
    np.testing.assert_allclose(applied[3], commands[1])


def _penetration(config: NuisanceConfig) -> float:
    """[m] deepest pad-object penetration after closing the fingers onto the big box."""
    with driver_for(config, SceneSpec(obj=PAPER_OBJECTS["big_box"], location=0.10)) as drv:
        hold(drv, drv.open_pose_motor() + np.array([0.9, 0.3, 0.9, 0.3]), 300)
        m, d = drv.mj_model, drv.mj_data
        obj = m.geom("object_geom").id
        depths = [-d.contact[k].dist for k in range(d.ncon) if obj in d.contact[k].geom]
        solref = m.geom("d1_tip").solref[0]
    assert depths, "the fingers must touch the box"
    return max(depths), solref


def test_pad_compliance_softens_the_pad_contacts():
    rigid, rigid_ref = _penetration(IDEAL)
    soft, soft_ref = _penetration(only(pad_compliance=0.012))
    assert (rigid_ref, soft_ref) == (0.004, 0.012)
    assert soft > 3 * rigid


def test_the_sim_driver_rejects_bad_imperfections_naming_the_field():
    for kwargs, field in (
        ({"deadband": -0.1}, "deadband"),
        ({"backlash": math.inf}, "backlash"),
        ({"latency_ticks": 1.5}, "latency_ticks"),
        ({"motor_zero": (0.0, 0.0, 0.0)}, "motor_zero"),
        ({"pulley_zero": (0.0, 0.0, 0.0, 9.0)}, "pulley_zero[3]"),
    ):
        with pytest.raises(DriverConfigError) as info:
            Imperfections(**kwargs)
        assert info.value.field == field
    with pytest.raises(DriverConfigError) as info:
        SimDriver(imperfections={"deadband": 0.1})
    assert info.value.field == "imperfections"
    with pytest.raises(ConfigError) as info:
        SceneSpec(friction=1.2, friction_scale=(1.0, 3.0))
    assert info.value.field == "friction_scale[1]"
    with pytest.raises(ConfigError) as info:
        SceneSpec(pad_timeconst=0.001)
    assert info.value.field == "pad_timeconst"
