"""The randomised bench: the nuisances of the paper's hand-placed test bench, drawn per trial.

The paper's trials were run by hand: an object set down near a mark on a table, a gripper
whose springs, encoders, servos and tendons are real parts with tolerances. A simulation of a
perfect bench makes every cell of a sweep one deterministic trial, with the two fingers mirror
images of each other. :class:`NuisanceConfig` (a scenario's ``[nuisance]`` table) gives the size
of each imperfection; :meth:`NuisanceConfig.draw` draws one trial's values (:class:`Nuisance`)
from that trial's own seed, and the values act as physics in the MuJoCo scene
(:class:`~seagrip.drivers.mujoco.scene.SceneSpec`) or in the sim driver's sensing and
actuation path (:class:`~seagrip.drivers.mujoco.driver.Imperfections`). The controllers are
told nothing: they keep the nominal :class:`~seagrip.controllers.params.GripperParams`.

Every key (units in the name or below; 0 turns it off):

==================== ============= ===================================================== =========
key                  unit          what is drawn per trial                               default
==================== ============= ===================================================== =========
placement_lateral_mm mm            object centre off the centre line, U(-a, a)           3
placement_depth_mm   mm            object centre off its location along the fingers      3
yaw_deg              deg           yaw of a non-round object (box, prism), U(-a, a)      5
friction_spread      fraction      each finger's pad friction x (1 + U(-a, a))           0.1
table_friction       coefficient   object-table Coulomb friction (fixed)                 0.1
mass_spread          fraction      object mass x (1 + U(-a, a))                          0.2
stiffness_error      fraction      each SEA spring's true rate x (1 + U(-a, a))          0.05
zero_offset_counts   counts        each encoder's zero error, U(-a, a) of its own counts 4
deadband_deg         deg           servo deadband (fixed)                                0.2
backlash_deg         deg           servo gear play (fixed)                               0.3
cable_stretch        m/N           tendon stretch per newton of tension (fixed)          5e-6
latency_ticks        ticks         commands reach the servos this many ticks late        1
pad_compliance       s             pad contact time constant (MuJoCo solref; fixed)      0.008
==================== ============= ===================================================== =========

The physical reason of each is in :class:`NuisanceConfig`. The drawn values do not depend on
which keys are on: the generator always draws the same numbers in the same order and scales
them, so turning one nuisance off leaves the draws of the others as they were.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES
from seagrip.drivers.mujoco.driver import Imperfections
from seagrip.drivers.mujoco.scene import RIGID_TIMECONST, SceneSpec


@dataclass(frozen=True)
class NuisanceConfig:
    """The sizes of the bench's nuisances (a scenario's ``[nuisance]`` table); the defaults model
    the paper's hand-placed bench, :meth:`ideal` is a perfect one."""

    placement_lateral_mm: float = 3.0
    """[mm] half-range of the object's offset across the centre line: the objects were set down
    by hand on a marked line; a few mm is what a careful hand achieves."""
    placement_depth_mm: float = 3.0
    """[mm] half-range of the offset along the fingers, from the swept location (same reason)."""
    yaw_deg: float = 5.0
    """[deg] half-range of the yaw of a box or prism set down by hand (cylinders: no effect)."""
    friction_spread: float = 0.1
    """Relative half-range of each finger's pad friction, drawn per finger: rubber and vinyl
    pads are cut and glued by hand, and their friction changes with dust, wear and the grasp
    force; one coefficient for both pads makes the two fingers mirror images."""
    table_friction: float = 0.1
    """Coulomb coefficient between object and table (the paper: "negligible"; a smooth table
    under a printed or plastic object is still about 0.1). The object rests on the table under
    gravity, so the friction scales with its weight."""
    mass_spread: float = 0.2
    """Relative half-range of the object's mass: the paper does not give its objects' masses,
    the simulation's are estimates."""
    stiffness_error: float = 0.05
    """Relative half-range of each SEA spring's true rate against the nominal one the
    controller uses: torsion springs are sold with a rate tolerance of 5-10 %."""
    zero_offset_counts: float = 4.0
    """[counts] half-range of each encoder's residual zero error after calibration, in its own
    counts (servo 4096/rev: 0.35 deg, pulley 16384/rev: 0.09 deg): the zeros are found from the
    tendon going taut at the open stop, which compliance and slack blur by a few counts."""
    deadband_deg: float = 0.2
    """[deg] servo deadband: a goal within this of the one it follows does not move it (the
    servo's position deadband and its motor driver's dead zone)."""
    backlash_deg: float = 0.3
    """[deg] play of the servo's gear train: on a reversal the output shaft stays until the
    set-point has taken the play up (small hobby and robot servos: 0.2-0.5 deg)."""
    cable_stretch: float = 5e-6
    """[m/N] stretch of the tendon between SEA pulley and joint per newton of tension (a
    pre-stretched Spectra line of about 1 mm over about 0.1 m, EA of order 20 kN): the pulley
    encoder sees the spring only, so the joint angle inferred from it is off by the stretch
    (about 0.6 mm, 4.5 deg of joint, at the full 125 N)."""
    latency_ticks: int = 1
    """[ticks] a command reaches the servo this many control ticks late (the bus transfer and
    the servo's own update cycle take about one 2-4 ms tick)."""
    pad_compliance: float = 0.008
    """[s] time constant of the pad contacts (MuJoCo solref) in place of the rigid 4 ms of every
    other contact: soft rubber and vinyl pads give under the grasp force (0: rigid pads)."""

    @classmethod
    def ideal(cls) -> NuisanceConfig:
        """A perfect bench: every nuisance off."""
        return cls(**{f.name: (0 if f.name == "latency_ticks" else 0.0) for f in fields(cls)})

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], base: NuisanceConfig | None = None):
        """``base`` (default: the paper's bench) with the keys of ``table`` (a scenario file's
        ``[nuisance]``) over it; errors name ``nuisance.<key>``."""
        if not isinstance(table, Mapping):
            raise ConfigError("nuisance", "must be a table")
        valid = {f.name for f in fields(cls)}
        changes: dict[str, Any] = {}
        for key, value in table.items():
            where = f"nuisance.{key}"
            if key not in valid:
                raise ConfigError(where, f"unknown key; valid: {sorted(valid)}")
            low, high = LIMITS[key]
            if key == "latency_ticks":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ConfigError(where, f"must be an integer, got {value!r}")
            elif (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise ConfigError(where, f"must be a number, got {value!r}")
            if not low <= value <= high:
                raise ConfigError(where, f"must be within [{low:g}, {high:g}], got {value!r}")
            if key == "pad_compliance" and 0 < value < RIGID_TIMECONST:
                raise ConfigError(
                    where, f"must be 0 (rigid pads) or at least {RIGID_TIMECONST} s, got {value!r}"
                )
            changes[key] = int(value) if key == "latency_ticks" else float(value)
        return replace(base or cls(), **changes)

    def as_dict(self) -> dict[str, float | int]:
        """The sizes by key, as in a scenario file."""
        return asdict(self)

    @property
    def is_ideal(self) -> bool:
        return self == NuisanceConfig.ideal()

    def draw(self, seed: int, params: GripperParams = DEFAULT_PARAMS) -> Nuisance:
        """One trial's nuisances from its own generator seeded by ``seed`` (same seed, same
        draws). ``params``: the gripper (its encoders' counts per revolution)."""
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError("seed", f"must be a non-negative integer, got {seed!r}")
        u = np.random.default_rng(seed).uniform(-1.0, 1.0, DRAWS).tolist()
        motor_count = 2 * math.pi / params.servo.counts_per_rev  # [rad]
        pulley_count = 2 * math.pi / params.sea.encoder_counts_per_rev  # [rad]
        z = self.zero_offset_counts
        return Nuisance(
            seed=seed,
            lateral=u[0] * self.placement_lateral_mm / 1000,
            depth=u[1] * self.placement_depth_mm / 1000,
            yaw=math.radians(u[2] * self.yaw_deg),
            friction_scale=(1 + u[3] * self.friction_spread, 1 + u[4] * self.friction_spread),
            mass_scale=1 + u[5] * self.mass_spread,
            stiffness_scale=_four(1 + self.stiffness_error * v for v in u[6:10]),
            motor_zero=_four(v * z * motor_count for v in u[10:14]),
            pulley_zero=_four(v * z * pulley_count for v in u[14:18]),
            table_friction=self.table_friction,
            deadband=math.radians(self.deadband_deg),
            backlash=math.radians(self.backlash_deg),
            cable_stretch=self.cable_stretch,
            latency_ticks=self.latency_ticks,
            pad_timeconst=self.pad_compliance,
        )


DRAWS = 18  # uniform numbers per trial: placement 3, pad friction 2, mass 1, springs 4, zeros 8

LIMITS: dict[str, tuple[float, float]] = {
    "placement_lateral_mm": (0.0, 20.0),
    "placement_depth_mm": (0.0, 20.0),
    "yaw_deg": (0.0, 45.0),
    "friction_spread": (0.0, 0.5),
    "table_friction": (0.0, 1.0),
    "mass_spread": (0.0, 0.5),
    "stiffness_error": (0.0, 0.3),
    "zero_offset_counts": (0.0, 200.0),
    "deadband_deg": (0.0, 5.0),
    "backlash_deg": (0.0, 5.0),
    "cable_stretch": (0.0, 1e-4),
    "latency_ticks": (0, 5),
    "pad_compliance": (0.0, 0.05),
}
"""The accepted range of each key (a scenario file outside it is rejected)."""


def _four(values) -> tuple[float, float, float, float]:
    return tuple(values)  # type: ignore[return-value]  # (four by construction)


@dataclass(frozen=True)
class Nuisance:
    """The nuisances of one trial, as drawn (SI units)."""

    seed: int
    lateral: float  # [m] object offset across the centre line (x)
    depth: float  # [m] object offset along the fingers (y), from the swept location
    yaw: float  # [rad] added to a non-round object's yaw
    friction_scale: tuple[float, float]  # pad friction of finger 1, 2 / nominal
    mass_scale: float  # object mass / nominal
    stiffness_scale: tuple[float, float, float, float]  # true spring rate / nominal, per SEA
    motor_zero: tuple[float, float, float, float]  # [rad] servo sensor zero error, per SEA
    pulley_zero: tuple[float, float, float, float]  # [rad] pulley encoder zero error, per SEA
    table_friction: float  # object-table Coulomb coefficient
    deadband: float  # [rad] servo deadband
    backlash: float  # [rad] servo gear play
    cable_stretch: float  # [m/N] tendon compliance
    latency_ticks: int  # command delay [ticks]
    pad_timeconst: float  # [s] pad contact time constant (0: rigid)

    def scene(self, scene: SceneSpec) -> SceneSpec:
        """``scene`` (the nominal one of the trial) with this draw's physics in it."""
        obj = scene.obj
        if obj is not None:
            yaw = obj.yaw + (self.yaw if obj.shape != "cylinder" else 0.0)
            obj = replace(obj, mass=obj.mass * self.mass_scale, yaw=yaw)
        return replace(
            scene,
            obj=obj,
            location=scene.location + self.depth,
            lateral_offset=self.lateral,
            friction_scale=self.friction_scale,
            table_friction=self.table_friction,
            spring_scale=self.stiffness_scale,
            cable_compliance=self.cable_stretch,
            pad_timeconst=self.pad_timeconst,
        )

    def imperfections(self):
        """The sensing and actuation part, for :class:`~seagrip.drivers.mujoco.driver.SimDriver`."""
        return Imperfections(
            motor_zero=self.motor_zero,
            pulley_zero=self.pulley_zero,
            deadband=self.deadband,
            backlash=self.backlash,
            latency_ticks=self.latency_ticks,
        )

    def columns(self, obj_shape: str | None = None, params: GripperParams = DEFAULT_PARAMS):
        """The ``nz_*`` columns of ``trials.csv`` (units in the names; ``_rel``: relative to
        nominal; zero offsets in the encoders' counts). ``obj_shape``: a cylinder's yaw column is
        0 (its yaw changes nothing)."""
        motor_count = 2 * math.pi / params.servo.counts_per_rev
        pulley_count = 2 * math.pi / params.sea.encoder_counts_per_rev
        yaw = 0.0 if obj_shape == "cylinder" else self.yaw
        out: dict[str, float | int] = {
            "nz_seed": self.seed,
            "nz_lateral_mm": round(self.lateral * 1000, 4),
            "nz_depth_mm": round(self.depth * 1000, 4),
            "nz_yaw_deg": round(math.degrees(yaw), 4),
            "nz_friction_f1_rel": round(self.friction_scale[0] - 1, 5),
            "nz_friction_f2_rel": round(self.friction_scale[1] - 1, 5),
            "nz_mass_rel": round(self.mass_scale - 1, 5),
        }
        for name, k in zip(JOINT_NAMES, self.stiffness_scale, strict=True):
            out[f"nz_stiffness_{name}_rel"] = round(k - 1, 5)
        for name, z in zip(JOINT_NAMES, self.motor_zero, strict=True):
            out[f"nz_motor_zero_{name}_counts"] = round(z / motor_count, 3)
        for name, z in zip(JOINT_NAMES, self.pulley_zero, strict=True):
            out[f"nz_pulley_zero_{name}_counts"] = round(z / pulley_count, 3)
        out.update(
            nz_table_friction=self.table_friction,
            nz_deadband_deg=round(math.degrees(self.deadband), 6),
            nz_backlash_deg=round(math.degrees(self.backlash), 6),
            nz_cable_stretch_m_per_n=self.cable_stretch,
            nz_latency_ticks=self.latency_ticks,
            nz_pad_timeconst_s=self.pad_timeconst,
        )
        return out


COLUMNS: tuple[str, ...] = tuple(
    Nuisance(0, 0, 0, 0, (1, 1), 1, (1, 1, 1, 1), (0,) * 4, (0,) * 4, 0, 0, 0, 0, 0, 0).columns()
)  # type: ignore[arg-type]
"""The ``nz_*`` column names, in order."""


def condition_seed(
    base: int, object_index: int, location_index: int, friction_index: int, replicate: int
) -> int:
    """The nuisance seed of one condition of a sweep: every controller, and every touch pose, at
    the same object, location, friction and replicate draws the same nuisances (common random
    numbers, so paired comparisons compare controllers on the same bench)."""
    entropy = [base, object_index, location_index, friction_index, replicate]
    return int(np.random.SeedSequence(entropy).generate_state(1, np.uint32)[0])
