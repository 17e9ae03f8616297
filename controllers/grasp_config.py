"""The grasp sequencer's configuration (:class:`GraspConfig`: thresholds, timeouts and gains, SI
units) and the check of a grasp request against the gripper."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from .errors import ConfigError, RequestRejected
from .mimo import MimoGains
from .params import GripperParams
from .registry import default_registry
from .sea_modes import SeaGains
from .vocabulary import RATIO, Code, GraspRequest


def _number(field_name: str, value: Any, low: float, high: float, *, low_open: bool = False):
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(field_name, f"must be a finite number, got {value!r}")
    if value < low or value > high or (low_open and value == low):
        lo = "(" if low_open else "["
        raise ConfigError(field_name, f"must be in {lo}{low}, {high}], got {value}")


@dataclass(frozen=True)
class GraspConfig:
    """Thresholds, timeouts and gains of the sequencer (SI units)."""

    approach_torque: float = 0.15  # [N*m] proximal joint torque while closing
    envelop_distal_torque: float = 0.25  # [N*m] distal torque wrapping an enveloping grasp ...
    envelop_proximal_torque: float = 0.3  # [N*m] ... while the proximal joints hold the object
    envelop_backoff: float = 0.08  # [rad] distal back-off when the fingertips meet, not the object
    probe_distal_torque: float = 0.03  # [N*m] distal torque while the tips meet in front of
    # room for an object: the distal joints yield and the proximal ones close on (module doc)
    approach_timeout: float = 3.0  # [s]
    min_approach_time: float = 0.1  # [s] no touch is taken before this
    distal_tolerance: float = 0.06  # [rad] distal joint near its touch angle
    touch_band: float = 0.004  # [rad] proximal angles stay within this ...
    touch_dwell: float = 0.06  # [s] ... for this long: the fingers have stopped
    touch_torque_fraction: float = 0.8  # ... while pulling at least this x approach_torque
    squeeze_torque: float = 0.5  # [N*m] default proximal squeeze torque (torque ratio)
    transition_torque: float = 0.3  # [N*m] proximal torque of the grasp a transition ends in
    transition_pull_ratio: float = 1.0  # distal/proximal ratio pulling the object in first ...
    transition_pull_torque: float = 0.3  # [N*m] ... under this proximal torque ...
    transition_pull_time: float = 1.5  # [s] ... until the fingers stop, at most this long
    mimo_reference_torque: float | None = None  # [N*m] default tau_des; None = max joint torque
    tendon_compliance: float | None = None  # [m/N] tendon stretch per newton between SEA and
    # joint: angles read through the pulleys are corrected by it (MIMO, the empty-hand test);
    # None: the bench's calibrated value where the runner knows one, else 0
    torque_ramp_time: float = 0.3  # [s] torque ratio setpoint ramp
    mimo: MimoGains = field(default_factory=MimoGains)
    settle_torque_band: float = 0.02  # [N*m] torques stay within this ...
    settle_angle_band: float = 0.006  # [rad] ... and angles within this ...
    settle_dwell: float = 0.12  # [s] ... for this long: settled
    hold_torque_gain: float = 1.0  # [motor rad per N*m*s] MIMO's hold: integral gain on the
    # squeeze's torque error (MimoController.hold); 0: eq. 2 regulating the touch pose on
    # (the paper's MIMO, whose squeeze decays as its angle integral winds it out)
    grip_lost_fraction: float = 0.5  # a hold whose grip force falls below this share of its
    # value when the hold began announces grip_lost
    squeeze_timeout: float = 3.0  # [s]
    transition_timeout: float = 3.0  # [s] of each transition stage
    transition_regrasps: int = 2  # re-grasps after a pull-in that stops on the open stops
    # (controllers/transition.py); 0: none
    release_timeout: float = 2.0  # [s]
    release_dwell: float = 0.1  # [s] time at the open command before idle
    limit_margin: float = 0.03  # [rad] a joint this close to a mechanical limit is at it
    finger_gap_min: float = 0.002  # [m] link surfaces closer: nothing between them (0: off)
    open_slack: float = 0.005  # [rad] motor below the taut point in the open pose
    sea: SeaGains = field(default_factory=SeaGains)
    plugins: dict[str, dict[str, Any]] = field(default_factory=dict)  # [grasp.<name>] tables
    # of plugin controllers (controllers.registry), by name

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("mimo", "sea", "plugins") or value is None:
                continue
            _number(f.name, value, 0.0, 100.0, low_open=f.name not in _MAY_BE_ZERO)
        if self.tendon_compliance is not None:
            _number("tendon_compliance", self.tendon_compliance, 0.0, 1e-3)
        _number("transition_pull_ratio", self.transition_pull_ratio, 0.0, RATIO.high, low_open=True)

    @classmethod
    def from_mapping(cls, section: dict[str, Any]) -> GraspConfig:
        """From a config section; ``mimo`` is a sub-section (see :meth:`MimoGains.from_mapping`)."""
        known = {f.name for f in fields(cls)} - {"sea", "plugins"}
        section, plugins = default_registry().split_tables(section, known)
        kwargs: dict[str, Any] = {"plugins": plugins} if plugins else {}
        for key, value in section.items():
            if key not in known:
                raise ConfigError(f"grasp.{key}", f"unknown key; valid: {sorted(known)}")
            if key == "mimo":
                if not isinstance(value, dict):
                    raise ConfigError("grasp.mimo", "must be a table")
                kwargs["mimo"] = MimoGains.from_mapping(value, base=cls().mimo)
            else:
                kwargs[key] = value
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            if exc.field.startswith(("grasp.", "mimo.")):
                raise
            raise exc.renamed(f"grasp.{exc.field}") from None


_MAY_BE_ZERO = (
    "open_slack", "finger_gap_min", "tendon_compliance", "hold_torque_gain", "transition_regrasps",
)  # fmt: skip


def check_request(params: GripperParams, req: GraspRequest, config: GraspConfig) -> None:
    """Raises :class:`RequestRejected` for a grasp the gripper cannot make: a distal touch
    angle outside the distal range, a torque above the joints' maximum."""
    p = params
    if not p.distal.lower <= req.distal_angle <= p.distal.upper - config.limit_margin:
        raise RequestRejected(
            Code.OUT_OF_RANGE,
            f"distal_angle: {req.distal_angle:.3f} rad outside the distal range "
            f"[{p.distal.lower:.3f}, {p.distal.upper - config.limit_margin:.3f}]",
            "distal_angle",
        )
    top = min(p.max_joint_torque)
    if req.torque is not None and req.torque > top:
        raise RequestRejected(
            Code.OUT_OF_RANGE,
            f"torque: {req.torque:g} N*m exceeds the joint maximum {top:.3f}",
            "torque",
        )
