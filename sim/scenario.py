"""Scenario files (TOML, DESIGN section 6) and the paper's built-in sweeps.

::

    experiment = "fingertip"            # fingertip | envelop | transition
    controllers = ["mimo", "ftr-0.4", "ua-0.4"]
    seed = 0                            # optional: base of the per-trial seeds

    [[objects]]                         # a paper object by name ...
    name = "big_cylinder"
    [[objects]]                         # ... or any cylinder, box or regular prism
    name = "hexagon"
    shape = "prism"                     # cylinder | box (size_x, size_y) | prism (sides)
    sides = 6
    diameter = 0.05                     # m
    mass = 0.1                          # kg (optional)
    yaw_deg = 0.0                       # optional

    [sweep]
    locations = [0.10, 0.12, 0.14]      # m from the palm, on the centre line
    distal_angles_deg = [0, 30, 60]     # initial touch poses (ignored for ua-* controllers)
    friction = [1.2, 0.4]
    replicates = 1                      # optional: trials per condition, each its own draw

    [nuisance]                          # optional: over the paper bench's defaults, e.g.
    placement_lateral_mm = 5.0          # (sim/nuisance.py documents every key)
    latency_ticks = 0

    [grasp]                             # optional GraspConfig overrides (SI), e.g.
    squeeze_torque = 0.5

Controller labels: ``mimo``; ``ftr-R`` fixed torque ratio R; ``ua-R`` the physically
underactuated variant with pulley ratio R; ``mimo-then-R`` (transition experiments) a MIMO
fingertip grasp, then joint torque control with ratio R; or the name of an installed plugin
controller (``seagrip.controllers.registry``; fingertip and envelop experiments), configured by
its ``[grasp.<name>]`` table. Every problem is reported as one
:class:`ConfigError` naming the field, before any trial runs.

Every scenario runs on the randomised bench by default: each trial draws the nuisances of the
paper's hand-placed bench (:class:`~seagrip.sim.nuisance.NuisanceConfig`'s defaults, with the
file's ``[nuisance]`` keys over them); ``Scenario.trials(ideal=True)`` turns them all off.

Seeds. Each replicate of a condition (object, location, friction) has its own nuisance seed,
:func:`~seagrip.sim.nuisance.condition_seed` of the base seed, the condition's indices and the
replicate; it does not depend on the controller or the touch pose, so every controller and every
touch pose of a condition and replicate meets the same bench (common random numbers: paired
comparisons compare the controllers, not their luck). The sensor noise has a seed per trial,
``base * 1000003 + index``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.plugin_squeeze import check_plugin_tables
from seagrip.controllers.registry import ControllerError, default_registry
from seagrip.controllers.sequencer import GraspConfig
from seagrip.controllers.vocabulary import plugin_name_problem
from seagrip.drivers.mujoco.objects import ObjectSpec, parse_object
from seagrip.drivers.toml_files import read_toml

from .disturbance import DisturbanceConfig
from .nuisance import Nuisance, NuisanceConfig, condition_seed
from .trial import ControllerLabel, TrialSpec

EXPERIMENTS: tuple[str, ...] = ("fingertip", "envelop", "transition")
TOP_KEYS = {
    "experiment", "controllers", "objects", "sweep", "grasp", "seed", "name", "nuisance",
    "disturbance",
}  # fmt: skip
SWEEP_KEYS = {"locations", "distal_angles_deg", "friction", "replicates"}
MAX_REPLICATES = 1000
LOCATION_RANGE = (0.03, 0.2)  # [m] object centres the scene accepts
FRICTION_RANGE = (0.05, 3.0)  # pad friction coefficients the scene accepts


@dataclass(frozen=True)
class Scenario:
    """A validated sweep."""

    name: str
    experiment: str
    controllers: tuple[ControllerLabel, ...]
    objects: tuple[ObjectSpec, ...]
    locations: tuple[float, ...]  # [m]
    distal_angles: tuple[float, ...]  # [rad]
    friction: tuple[float, ...]
    seed: int = 0
    grasp: GraspConfig = field(default_factory=GraspConfig)
    replicates: int = 1
    nuisance: NuisanceConfig = field(default_factory=NuisanceConfig)
    disturbance: DisturbanceConfig | None = None  # the [disturbance] table: the stage runs

    @property
    def labels(self) -> list[str]:
        return [c.label for c in self.controllers]

    def trials(
        self, seed: int | None = None, replicates: int | None = None, ideal: bool = False
    ) -> list[TrialSpec]:
        """Every trial of the sweep, replicate by replicate; the underactuated variant skips the
        touch-angle dimension.

        ``seed``: the base seed (default the scenario's); ``replicates``: trials per condition
        (default the scenario's); ``ideal``: no nuisances at all (the perfect bench). The seeds
        are in the module docstring.
        """
        base = self.seed if seed is None else seed
        if isinstance(base, bool) or not isinstance(base, int) or base < 0:
            raise ConfigError("seed", f"must be a non-negative integer, got {base!r}")
        count = self.replicates if replicates is None else replicates
        _check_replicates("replicates", count)
        config = None if ideal else self.nuisance
        draws: dict[tuple[int, int, int, int], Nuisance] = {}
        out: list[TrialSpec] = []
        for rep in range(count):
            for ctrl in self.controllers:
                angles: tuple[float | None, ...] = (
                    self.distal_angles if ctrl.uses_touch_angle else (None,)
                )
                for i, obj in enumerate(self.objects):
                    for j, loc in enumerate(self.locations):
                        for angle in angles:
                            for k, mu in enumerate(self.friction):
                                index = len(out)
                                drawn = None
                                if config is not None:  # one draw per condition and replicate
                                    cell = (i, j, k, rep)
                                    if cell not in draws:
                                        draws[cell] = config.draw(condition_seed(base, *cell))
                                    drawn = draws[cell]
                                out.append(
                                    TrialSpec(
                                        index=index,
                                        experiment=self.experiment,
                                        controller=ctrl,
                                        obj=obj,
                                        location=loc,
                                        distal_angle=angle,
                                        friction=mu,
                                        seed=base * 1_000_003 + index,
                                        replicate=rep,
                                        nuisance=drawn,
                                    )
                                )
        return out

    def nuisance_description(self, ideal: bool = False) -> dict[str, float | int] | str:
        """What the trials are drawn from, for ``summary.json``: the ``[nuisance]`` sizes by key,
        or ``"ideal"``."""
        return "ideal" if ideal else self.nuisance.as_dict()


def _check_replicates(where: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_REPLICATES:
        raise ConfigError(where, f"must be an integer in [1, {MAX_REPLICATES}], got {value!r}")
    return value


def parse_controller(label: Any, where: str, experiment: str) -> ControllerLabel:
    """``mimo`` | ``mimo-paper`` | ``ftr-R`` | ``ua-R`` | ``mimo-then-R``."""
    if not isinstance(label, str):
        raise ConfigError(where, f"must be a string, got {label!r}")
    if label in ("mimo", "mimo-paper"):
        if experiment == "transition":
            raise ConfigError(where, "a transition experiment needs 'mimo-then-R'")
        return ControllerLabel(label, label)
    for prefix, kind, low, high in (
        ("mimo-then-", "transition", 0.05, 3.0),
        ("ftr-", "ftr", 0.05, 3.0),
        ("ua-", "ua", 0.05, 2.0),
    ):
        if label.startswith(prefix):
            text = label[len(prefix) :]
            try:
                ratio = float(text)
            except ValueError:
                raise ConfigError(where, f"ratio {text!r} in {label!r} is not a number") from None
            if not (math.isfinite(ratio) and low <= ratio <= high):
                raise ConfigError(where, f"ratio {ratio} in {label!r} outside [{low}, {high}]")
            if (kind == "transition") != (experiment == "transition"):
                raise ConfigError(
                    where, f"{label!r} does not fit experiment {experiment!r}"
                    " (mimo-then-R is for transition experiments only)",
                )  # fmt: skip
            if kind == "ua" and experiment != "fingertip":
                raise ConfigError(where, "ua-R controllers run fingertip experiments only")
            return ControllerLabel(label, kind, ratio)
    if plugin_name_problem(label) is None and default_registry().is_plugin(label):
        if experiment == "transition":
            raise ConfigError(where, f"{label!r}: a transition experiment needs 'mimo-then-R'")
        try:
            default_registry().load(label)  # imported now: a broken plugin fails here
        except ControllerError as exc:
            raise ConfigError(where, str(exc)) from None
        return ControllerLabel(label, "plugin")
    plugins = ", ".join(n for n in default_registry().names() if default_registry().is_plugin(n))
    raise ConfigError(
        where, f"unknown controller {label!r}; valid: mimo, mimo-paper, ftr-R, ua-R, mimo-then-R, "
        f"or an installed plugin controller ({plugins or 'none installed'})",
    )  # fmt: skip


def _number_list(data: dict, key: str, where: str, low: float, high: float) -> tuple[float, ...]:
    if key not in data:
        raise ConfigError(where, "missing")
    values = data[key]
    if not isinstance(values, list) or not values:
        raise ConfigError(where, f"must be a non-empty list of numbers, got {values!r}")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(f"{where}[{i}]", f"must be a number, got {v!r}")
        if not low <= v <= high:
            raise ConfigError(f"{where}[{i}]", f"must be within [{low}, {high}], got {v}")
        out.append(float(v))
    return tuple(out)


def _parse_object(data: Any, i: int) -> ObjectSpec:
    return parse_object(data, f"objects[{i}]")


def _parse_controllers(labels: Any, experiment: str) -> tuple[ControllerLabel, ...]:
    """``controllers``: a non-empty list of distinct labels."""
    if not isinstance(labels, list) or not labels:
        raise ConfigError("controllers", "must be a non-empty list of controller labels")
    controllers = tuple(
        parse_controller(label, f"controllers[{i}]", experiment) for i, label in enumerate(labels)
    )
    seen: set[str] = set()
    for i, c in enumerate(controllers):
        if c.label in seen:
            raise ConfigError(f"controllers[{i}]", f"{c.label!r} listed twice")
        seen.add(c.label)
    return controllers


def _parse_objects(objects_data: Any) -> tuple[ObjectSpec, ...]:
    """``[[objects]]``: a non-empty array of tables with distinct names."""
    if not isinstance(objects_data, list) or not objects_data:
        raise ConfigError("objects", "must be a non-empty array of tables ([[objects]])")
    objects = tuple(_parse_object(o, i) for i, o in enumerate(objects_data))
    names = [o.name for o in objects]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise ConfigError(f"objects[{i}].name", f"{n!r} used twice")
    return objects


def _check_nuisance_fits(
    nuisance: NuisanceConfig, locations: tuple[float, ...], friction: tuple[float, ...]
) -> None:
    """The placement depth [mm] and friction spread keep every swept value in its range."""
    depth = nuisance.placement_depth_mm / 1000  # [m]
    for i, loc in enumerate(locations):
        if not (LOCATION_RANGE[0] <= loc - depth and loc + depth <= LOCATION_RANGE[1]):
            raise ConfigError(
                "nuisance.placement_depth_mm", f"moves sweep.locations[{i}] = {loc} m outside "
                f"[{LOCATION_RANGE[0]}, {LOCATION_RANGE[1]}] m",
            )  # fmt: skip
    spread = nuisance.friction_spread
    for i, mu in enumerate(friction):
        if not (FRICTION_RANGE[0] <= mu * (1 - spread) and mu * (1 + spread) <= FRICTION_RANGE[1]):
            raise ConfigError(
                "nuisance.friction_spread", f"moves sweep.friction[{i}] = {mu} outside "
                f"[{FRICTION_RANGE[0]}, {FRICTION_RANGE[1]}]",
            )  # fmt: skip


def parse_scenario(data: dict[str, Any], name: str = "scenario") -> Scenario:
    """Validate a decoded TOML document."""
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(key, f"unknown key; valid: {sorted(TOP_KEYS)}")
    experiment = data.get("experiment")
    if experiment not in EXPERIMENTS:
        raise ConfigError("experiment", f"{experiment!r} is not one of {list(EXPERIMENTS)}")
    controllers = _parse_controllers(data.get("controllers"), experiment)
    objects = _parse_objects(data.get("objects"))
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise ConfigError("sweep", "missing table [sweep]")
    for key in sweep:
        if key not in SWEEP_KEYS:
            raise ConfigError(f"sweep.{key}", f"unknown key; valid: {sorted(SWEEP_KEYS)}")
    locations = _number_list(sweep, "locations", "sweep.locations", *LOCATION_RANGE)
    friction = _number_list(sweep, "friction", "sweep.friction", *FRICTION_RANGE)
    if "distal_angles_deg" in sweep:
        angles_deg = _number_list(sweep, "distal_angles_deg", "sweep.distal_angles_deg", 0, 90)
    else:
        angles_deg = (0.0,)
    replicates = _check_replicates("sweep.replicates", sweep.get("replicates", 1))
    nuisance = NuisanceConfig.from_mapping(data.get("nuisance", {}))
    _check_nuisance_fits(nuisance, locations, friction)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("seed", f"must be a non-negative integer, got {seed!r}")
    grasp_data = data.get("grasp", {})
    if not isinstance(grasp_data, dict):
        raise ConfigError("grasp", "must be a table")
    grasp = GraspConfig.from_mapping(grasp_data)
    plugins = [c.label for c in controllers if c.kind == "plugin"]
    # each plugin built once from its [grasp.<name>] table: a table it refuses fails here
    check_plugin_tables(DEFAULT_PARAMS, grasp.plugins, plugins)
    scenario_name = data.get("name", name)
    if not isinstance(scenario_name, str):
        raise ConfigError("name", "must be a string")
    return Scenario(
        name=scenario_name,
        experiment=experiment,
        controllers=controllers,
        objects=objects,
        locations=locations,
        distal_angles=tuple(math.radians(a) for a in angles_deg),
        friction=friction,
        seed=seed,
        grasp=grasp,
        replicates=replicates,
        nuisance=nuisance,
        disturbance=(
            DisturbanceConfig.from_mapping(data["disturbance"]) if "disturbance" in data else None
        ),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    path = Path(path)
    return parse_scenario(read_toml(path, "scenario"), name=path.stem)


SCENARIO_DIR = Path(__file__).parent / "scenarios"
BUILTINS: tuple[str, ...] = (
    "paper-fingertip",  # the test set: the paper's sweeps
    "paper-envelop",
    "paper-transition",
    "dev-fingertip",  # the development set: tuning happens here
    "dev-envelop",
    "dev-transition",
)


def resolve_scenario(name_or_path: str) -> Scenario:
    """A built-in name (``paper-fingertip``, ...) or a scenario file path."""
    if name_or_path in BUILTINS:
        return load_scenario(SCENARIO_DIR / f"{name_or_path}.toml")
    path = Path(name_or_path)
    if not path.exists():
        raise ConfigError(
            "scenario", f"{name_or_path!r} is neither a built-in ({', '.join(BUILTINS)}) nor a file"
        )
    return load_scenario(path)
