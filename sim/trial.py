"""The types of one trial: what defines it (:class:`TrialSpec`, its :class:`ControllerLabel`),
how it runs (:class:`RunnerConfig`) and what it gives (:class:`TrialResult`, a row of
``trials.csv`` with the columns :data:`CSV_FIELDS`). The runner is :mod:`seagrip.sim.experiment`;
scenarios, the executors and tuning build and read these."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.sequencer import GraspConfig
from seagrip.drivers.mujoco.objects import ObjectSpec

from .disturbance import METRICS as DISTURBANCE_METRICS
from .disturbance import DisturbanceConfig
from .nuisance import COLUMNS as NUISANCE_COLUMNS
from .nuisance import Nuisance
from .scoring import ScoringConfig


@dataclass(frozen=True)
class ControllerLabel:
    """A controller of the sweep, by its summary label (``mimo``, ``ftr-0.4``, ``ua-0.3``,
    ``mimo-then-0.5``, ``torque-0.8`` for joint torque control with a ratio, or a plugin
    controller's name)."""

    label: str
    kind: str  # "mimo" | "ftr" | "ua" | "transition" | "torque" | "plugin"
    ratio: float | None = None

    @property
    def uses_touch_angle(self) -> bool:
        return self.kind != "ua"


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial: the condition, its replicate, the sensor-noise seed
    and the drawn nuisances (None: the ideal bench)."""

    index: int
    experiment: str  # fingertip | envelop | transition
    controller: ControllerLabel
    obj: ObjectSpec
    location: float  # [m] nominal (the drawn placement offsets are in ``nuisance``)
    distal_angle: float | None  # [rad]; None for the underactuated variant
    friction: float  # nominal pad friction (the drawn spread is in ``nuisance``)
    seed: int  # sensor noise
    replicate: int = 0
    nuisance: Nuisance | None = None


@dataclass(frozen=True)
class RunnerConfig:
    """Timing of a trial (simulated seconds) and the controller configuration."""

    control_period: float = 0.004  # [s] one tick (250 Hz; 2 physics steps per tick): results
    # match 500 Hz (docs/experiments.md) at half the Python work per simulated second
    hold_time: float = 3.0  # [s] hold after the sequencer reports holding, before scoring (and
    # before a transition): long enough to see a grip decay
    max_time: float = 16.0  # [s] hard cap of one trial
    noise: bool = True  # sensor noise on top of quantisation (seeded per trial)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    scoring: ScoringConfig = field(default_factory=ScoringConfig)
    squeeze_torque: float | None = None  # [N*m] override of the request torque
    envelop_mimo_ratio: float = 0.3  # distal/proximal reference torques of enveloping MIMO
    params: GripperParams = DEFAULT_PARAMS  # the gripper (what-if studies change it here)
    disturbance: DisturbanceConfig | None = None  # the disturbance stage after a successful
    # hold (sim/disturbance.py); None: not run


@dataclass
class TrialResult:
    """One row of ``trials.csv`` (:meth:`row`): the condition, the outcome, the score and the
    drawn nuisances (``nuisance``: the ``nz_*`` columns, None on the ideal bench)."""

    index: int
    experiment: str
    controller: str
    object: str
    location_mm: float  # nominal
    distal_angle_deg: float | None
    friction: float  # nominal
    replicate: int
    seed: int
    outcome: str  # sequencer outcome
    reason: str
    gave_up: bool  # the sequencer opened the hand on its own (failed, or timed out)
    gave_up_while_held: bool  # ... while ground truth had the object between the fingers
    held_before_transition: bool | None  # transition trials: held at rest when it began
    success: bool  # as the experiment defines it (scoring)
    held: bool  # the object is in the hand at the end
    kind: str  # fingertip | enveloping | joint_limit | caged | failed
    score_reason: str
    pose_change_deg: float | None
    torque_initial: float | None  # [N*m] at touch
    torque_final: float | None  # [N*m] at the end
    touch_time_s: float | None
    sim_s: float
    wall_s: float
    nuisance: dict[str, float | int] | None = None
    disturbance: dict[str, float] | None = None  # METRICS of the disturbance stage, if it ran
    error: str = ""  # "<fault code>: <message>" when the trial ended in a fault (never a success)

    def row(self) -> dict[str, Any]:
        """The CSV row: every field, the nuisances flattened into their ``nz_*`` columns and
        the disturbance figures into theirs (empty where the stage did not run)."""
        out = asdict(self)
        drawn = out.pop("nuisance") or {}
        out.update({name: drawn.get(name) for name in NUISANCE_COLUMNS})
        pushed = out.pop("disturbance") or {}
        out.update({name: pushed.get(name) for name in DISTURBANCE_METRICS})
        return out


CSV_FIELDS = (
    [f for f in TrialResult.__dataclass_fields__ if f not in ("nuisance", "disturbance")]
    + list(NUISANCE_COLUMNS)
    + list(DISTURBANCE_METRICS)
)
