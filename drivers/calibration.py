"""Calibration of the SEAs: zero offsets of motor and pulley, and the spring stiffness.

The calibration lives in its own file (TOML or JSON), separate from the config, because it
belongs to one physical gripper and changes when it is reassembled::

    version = 1
    source = "seagrip calibrate"
    created = "2026-12-13T04:00:00Z"

    [joints.p1]
    motor_zero = 2048.0        # [counts] servo Present Position at motor angle 0
    motor_sign = 1             # +1 if increasing counts wind the tendon
    pulley_zero = 5000.0       # [counts] encoder reading at pulley angle 0
    pulley_sign = 1            # +1 if increasing counts turn the pulley the flexing way
    spring_stiffness = 3.02    # [N*m/rad] identified K_spring (optional)

Zero offsets (:func:`calibrate_zeros`), springs unloaded: with its tendon slack a spring carries
no load, so motor and pulley angles are equal; winding the motor slowly from there, the pulley
follows it until the tendon goes taut with the joint resting on its open stop, where the pulley
angle is known from the geometry (``R_joint * q_lower / R_pulley``). The pulley's plateau fixes
its zero, the slack sample then fixes the motor's, and the following slope gives the encoder's
direction. All four SEAs run at once.

Spring stiffness (:func:`identify_stiffness`): in free space (no object, fingers apart) each
joint is held at a few angles; in static equilibrium the spring torque balances the joint's
extension spring, ``K * delta * R_joint / R_pulley = k_ext * (q - q_rest)``, so a least-squares
fit over the holds gives ``K``. The extension springs' rate is the reference load: a spring of
unknown rate gives a ``K`` wrong by the same factor.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES

from .base import Driver
from .errors import DriverError
from .toml_files import read_toml

FORMAT_VERSION = 1
UNCALIBRATED = "uncalibrated"


class CalibrationError(DriverError):
    """A calibration routine could not finish (the message says which SEA and why)."""


@dataclass(frozen=True)
class JointCalibration:
    motor_zero: float = 0.0  # [counts]
    motor_sign: int = 1
    pulley_zero: float = 0.0  # [counts]
    pulley_sign: int = 1
    spring_stiffness: float | None = None  # [N*m/rad]


@dataclass(frozen=True)
class Calibration:
    joints: Mapping[str, JointCalibration]
    spring_stiffness: Mapping[str, float] | None = None  # unused when per-joint values exist
    source: str = ""
    created: str = ""
    version: int = FORMAT_VERSION

    @classmethod
    def identity(cls, motor_sign: Mapping[str, int] | None = None) -> Calibration:
        """Raw counts as angles: what the routines run on before a calibration exists."""
        signs = dict(motor_sign or {})
        return cls(
            joints={n: JointCalibration(motor_sign=signs.get(n, 1)) for n in JOINT_NAMES},
            source=UNCALIBRATED,
        )

    @property
    def is_identity(self) -> bool:
        """True for :meth:`identity`: raw counts as angles, nothing calibrated."""
        return self.source == UNCALIBRATED

    def joint(self, name: str) -> JointCalibration:
        """The calibration of joint ``name`` (``p1``, ``d1``, ``p2`` or ``d2``)."""
        try:
            return self.joints[name]
        except KeyError:
            raise ConfigError("joint", f"{name!r} is not one of {', '.join(self.joints)}") from None

    def stiffness(self) -> dict[str, float] | None:
        """Identified K_spring per joint [N*m/rad], or None if not identified."""
        values = {n: j.spring_stiffness for n, j in self.joints.items()}
        if all(v is not None for v in values.values()):
            return values  # type: ignore[return-value]
        if self.spring_stiffness is not None:
            return dict(self.spring_stiffness)
        return None

    def summary(self) -> dict[str, Any]:
        """A small JSON-able summary (for the daemon's info and the CLI)."""
        return {
            "source": self.source,
            "created": self.created,
            "joints": {
                n: {
                    "motor_zero": j.motor_zero,
                    "motor_sign": j.motor_sign,
                    "pulley_zero": j.pulley_zero,
                    "pulley_sign": j.pulley_sign,
                    "spring_stiffness": j.spring_stiffness,
                }
                for n, j in self.joints.items()
            },
        }


# --- file I/O -------------------------------------------------------------------------------------
def _number(
    table: Mapping[str, Any], key: str, where: str, *, required: bool = True
) -> float | None:
    if key not in table:
        if required:
            raise ConfigError(f"{where}.{key}", "missing")
        return None
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}.{key}", f"must be a finite number, got {value!r}")
    return float(value)


def _sign(table: Mapping[str, Any], key: str, where: str) -> int:
    value = table.get(key, 1)
    if value not in (1, -1) or isinstance(value, bool):
        raise ConfigError(f"{where}.{key}", f"must be 1 or -1, got {value!r}")
    return int(value)


def parse_calibration(data: Mapping[str, Any], origin: str = "calibration") -> Calibration:
    """Validate a decoded calibration document; errors name the field."""
    if not isinstance(data, Mapping):
        raise ConfigError(origin, "must be a table")
    version = data.get("version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise ConfigError(f"{origin}.version", f"unsupported version {version!r} (expected 1)")
    joints_table = data.get("joints")
    if not isinstance(joints_table, Mapping):
        raise ConfigError(f"{origin}.joints", "missing table [joints.<name>]")
    unknown = sorted(set(joints_table) - set(JOINT_NAMES))
    if unknown:
        raise ConfigError(
            f"{origin}.joints", f"unknown joint(s) {unknown}; expected {list(JOINT_NAMES)}"
        )
    joints = {}
    for name in JOINT_NAMES:
        where = f"{origin}.joints.{name}"
        table = joints_table.get(name)
        if not isinstance(table, Mapping):
            raise ConfigError(where, "missing")
        extra = sorted(
            set(table)
            - {"motor_zero", "motor_sign", "pulley_zero", "pulley_sign", "spring_stiffness"}
        )
        if extra:
            raise ConfigError(f"{where}.{extra[0]}", "unknown key")
        k = _number(table, "spring_stiffness", where, required=False)
        if k is not None and not 0.05 <= k <= 100.0:
            raise ConfigError(
                f"{where}.spring_stiffness", f"{k} N*m/rad is implausible (0.05..100)"
            )
        joints[name] = JointCalibration(
            motor_zero=_number(table, "motor_zero", where),  # type: ignore[arg-type]
            motor_sign=_sign(table, "motor_sign", where),
            pulley_zero=_number(table, "pulley_zero", where),  # type: ignore[arg-type]
            pulley_sign=_sign(table, "pulley_sign", where),
            spring_stiffness=k,
        )
    source = data.get("source", "")
    created = data.get("created", "")
    if not isinstance(source, str) or not isinstance(created, str):
        raise ConfigError(f"{origin}.source", "source and created must be strings")
    return Calibration(joints=joints, source=source, created=created)


def load_calibration(path: str | Path) -> Calibration:
    """Read a ``.toml`` or ``.json`` calibration file."""
    path = Path(path)
    if path.suffix != ".json":
        return parse_calibration(read_toml(path, "calibration"), "calibration")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError("calibration", f"cannot read {path}: {exc.strerror}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError("calibration", f"{path} is not valid JSON: {exc}") from exc
    return parse_calibration(data, "calibration")


def dump_calibration(cal: Calibration, path: str | Path) -> Path:
    """Write ``cal`` as TOML (or JSON if the name ends in ``.json``)."""
    path = Path(path)
    doc: dict[str, Any] = {
        "version": FORMAT_VERSION,
        "source": cal.source,
        "created": cal.created or datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "joints": {},
    }
    for name in JOINT_NAMES:
        j = cal.joints[name]
        entry: dict[str, Any] = {
            "motor_zero": round(j.motor_zero, 3),
            "motor_sign": j.motor_sign,
            "pulley_zero": round(j.pulley_zero, 3),
            "pulley_sign": j.pulley_sign,
        }
        if j.spring_stiffness is not None:
            entry["spring_stiffness"] = round(j.spring_stiffness, 4)
        doc["joints"][name] = entry
    if path.suffix == ".json":
        path.write_text(json.dumps(doc, indent=2) + "\n")
        return path
    lines = [
        f"version = {doc['version']}",
        f"source = {json.dumps(doc['source'])}",
        f"created = {json.dumps(doc['created'])}",
    ]
    for name, entry in doc["joints"].items():
        lines.append("")
        lines.append(f"[joints.{name}]")
        lines += [f"{k} = {v!r}" for k, v in entry.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


# --- routines -------------------------------------------------------------------------------------
class _Pacer:
    """Runs a driver at a fixed period in real time: write, read, wait."""

    def __init__(self, driver: Driver, period: float):
        self.driver = driver
        self.period = period
        self._next = time.perf_counter()

    def tick(self, cmd: np.ndarray):
        self.driver.write(cmd)
        self._next += self.period
        delay = self._next - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        else:
            self._next = time.perf_counter()
        return self.driver.read()

    def hold(self, cmd: np.ndarray, seconds: float):
        samples = []
        for _ in range(max(1, int(round(seconds / self.period)))):
            samples.append(self.tick(cmd))
        return samples

    def ramp(self, start: np.ndarray, target: np.ndarray, speed: float):
        steps = max(1, int(math.ceil(np.max(np.abs(target - start)) / (speed * self.period))))
        reading = None
        for k in range(1, steps + 1):
            reading = self.tick(start + (target - start) * k / steps)
        return reading


def _mean(samples, attr: str) -> np.ndarray:
    return np.mean([getattr(s, attr) for s in samples], axis=0)


@dataclass
class ZeroResult:
    """What :func:`calibrate_zeros` found, in the raw units of the driver it ran on [rad]."""

    motor_zero: np.ndarray  # [rad] raw motor angle at true motor angle 0
    pulley_zero: np.ndarray  # [rad] raw pulley angle at true pulley angle 0
    pulley_sign: np.ndarray  # +1/-1 per SEA
    taut_motor: np.ndarray = field(
        default_factory=lambda: np.zeros(4)
    )  # [rad] raw, at the taut point


def calibrate_zeros(
    driver: Driver,
    params: GripperParams = DEFAULT_PARAMS,
    *,
    period: float = 0.004,
    unwind: float = 0.15,
    speed: float = 0.25,
    threshold: float | None = None,
    max_travel: float = 1.2,
) -> ZeroResult:
    """Find the zero offsets with the springs unloaded (see the module docstring).

    ``driver`` must report raw angles (an uncalibrated HardwareDriver). Moves each motor at
    most ``unwind`` back and ``unwind + max_travel`` forward [rad].
    period: control period [s]; speed: winding speed [rad/s]; threshold: spring deflection that
    marks the taut point [rad] (default per SEA: half the deflection that lifts the joint off its
    preloaded open stop, at least 2.5 motor counts, so the pulley is still on the stop).
    """
    from seagrip.controllers.sea import SeaModel

    model = SeaModel(params)
    if threshold is None:
        joints = [params.joint(i) for i in range(4)]
        preload = np.array([j.extension_stiffness * (j.lower - j.extension_rest) for j in joints])
        quantum = 2 * math.pi / params.servo.counts_per_rev
        thresholds = np.clip(0.5 * preload / model.torque_per_deflection, 2.5 * quantum, 0.01)
    else:
        thresholds = np.full(4, float(threshold))
    pace = _Pacer(driver, period)
    start = driver.read()
    here = np.asarray(start.motor, dtype=float)
    pace.hold(here, 0.1)
    slack = here - unwind
    pace.ramp(here, slack, speed * 2)
    settled = pace.hold(slack, 0.3)
    m0, p0 = _mean(settled[-20:], "motor"), _mean(settled[-20:], "pulley")

    cmd = slack.copy()
    step = speed * period
    taut = np.zeros(4, dtype=bool)
    taut_motor = np.zeros(4)
    taut_pulley = np.zeros(4)
    sign = np.zeros(4)
    travelled = 0.0
    while not taut.all():
        if travelled > unwind + max_travel:
            names = [JOINT_NAMES[i] for i in np.flatnonzero(~taut)]
            raise CalibrationError(
                f"{names}: tendon never went taut over {unwind + max_travel:.2f} rad; "
                "check motor_sign and that the fingers are free"
            )
        cmd = np.where(taut, cmd, cmd + step)
        travelled += step
        r = pace.tick(cmd)
        dm = np.asarray(r.motor) - m0
        dp = np.asarray(r.pulley) - p0
        for i in np.flatnonzero(~taut):
            if sign[i] == 0 and abs(dm[i]) > 0.03:
                if abs(abs(dp[i]) - abs(dm[i])) > 0.5 * abs(dm[i]):
                    raise CalibrationError(
                        f"{JOINT_NAMES[i]}: pulley did not follow the slack motor "
                        f"(motor moved {dm[i]:.3f} rad, pulley {dp[i]:.3f} rad)"
                    )
                sign[i] = 1.0 if dp[i] * dm[i] > 0 else -1.0
            if sign[i] and dm[i] - sign[i] * dp[i] > thresholds[i]:
                taut[i] = True
                taut_motor[i] = r.motor[i]
                taut_pulley[i] = r.pulley[i]
    # hold a moment at the taut point to read the pulley plateau without noise
    plateau = pace.hold(cmd, 0.1)
    taut_pulley = _mean(plateau, "pulley")
    pace.ramp(cmd, slack, speed * 2)
    pace.ramp(slack, here, speed * 2)  # back where it started
    pace.hold(here, 0.1)

    pulley_ref = model.pulley_angle(np.array(params.joint_lower))  # true pulley angle at taut
    pulley_zero = taut_pulley - sign * pulley_ref
    # springs unloaded at the slack sample: true motor == true pulley there
    motor_zero = m0 - sign * (p0 - pulley_zero)
    return ZeroResult(motor_zero, pulley_zero, sign, taut_motor)


def identify_stiffness(
    driver: Driver,
    params: GripperParams = DEFAULT_PARAMS,
    *,
    q_targets: tuple[tuple[float, float, float, float], ...] = (
        (-0.60, 0.20, -0.60, 0.20),
        (-0.40, 0.50, -0.40, 0.50),
        (-0.45, 0.75, -0.45, 0.75),
    ),
    period: float = 0.004,
    settle: float = 0.5,
    speed: float = 1.0,
) -> np.ndarray:
    """[N*m/rad] K_spring per SEA from static holds in free space (see the module docstring).

    ``driver`` must be calibrated (true angles). Leaves the motors where they started.
    q_targets: joint angles [rad] of the holds; each must keep the joints off their open stops
    and the fingertips at least 10 mm from the centre line (checked before moving).
    """
    from seagrip.controllers.sea import SeaModel

    model = SeaModel(params)
    k_ext = np.array([params.joint(i).extension_stiffness for i in range(4)])
    q_rest = np.array([params.joint(i).extension_rest for i in range(4)])
    for q in q_targets:
        for finger in (0, 1):
            qp, qd = q[2 * finger], q[2 * finger + 1]
            clearance = fingertip_clearance(params, qp, qd)
            if clearance < 0.01:
                raise CalibrationError(
                    f"q_targets {q}: finger {finger + 1}'s tip would come within "
                    f"{clearance * 1e3:.1f} mm of the centre line (the other finger)"
                )
            lo = (params.joint(2 * finger).lower, params.joint(2 * finger + 1).lower)
            if qp <= lo[0] + 0.05 or qd <= lo[1] + 0.05:
                raise CalibrationError(f"q_targets {q}: a joint would rest on its open stop")
    pace = _Pacer(driver, period)
    start = np.asarray(driver.read().motor, dtype=float)
    cmd = start.copy()
    xs, ys = [], []
    for q in q_targets:
        q_vec = np.asarray(q, dtype=float)
        target = model.motor_for_joint(q_vec, k_ext * (q_vec - q_rest))
        pace.ramp(cmd, target, speed)
        cmd = target
        samples = pace.hold(cmd, settle)[-25:]
        motor, pulley = _mean(samples, "motor"), _mean(samples, "pulley")
        q_meas = model.joint_angle(pulley)
        xs.append((motor - pulley) * model.joint_pulley_radius / model.sea_pulley_radius)
        ys.append(k_ext * (q_meas - q_rest))
    pace.ramp(cmd, start, speed)
    pace.hold(start, 0.1)
    x, y = np.array(xs), np.array(ys)
    if np.any(np.abs(x).max(axis=0) < 1e-3):
        raise CalibrationError("spring deflection too small to identify the stiffness")
    return np.sum(x * y, axis=0) / np.sum(x * x, axis=0)


def fingertip_clearance(params: GripperParams, q_proximal: float, q_distal: float) -> float:
    """[m] distance of a fingertip from the centre line (minus half a link), straight links."""
    g = params.geometry
    x = (
        g.base_offset_x
        - g.proximal_length * math.sin(q_proximal)
        - g.distal_length * math.sin(q_proximal + q_distal)
    )
    return x - g.link_width / 2


def zeros_to_calibration(
    zeros: ZeroResult,
    motor_counts_per_rev: int,
    pulley_counts_per_rev: int,
    motor_sign: Mapping[str, int] | None = None,
    source: str = "seagrip calibrate",
) -> Calibration:
    """Turn raw-angle results into a calibration in counts."""
    signs = dict(motor_sign or {})
    joints = {}
    for i, name in enumerate(JOINT_NAMES):
        ms = signs.get(name, 1)
        joints[name] = JointCalibration(
            motor_zero=float(ms * zeros.motor_zero[i] * motor_counts_per_rev / (2 * math.pi)),
            motor_sign=ms,
            pulley_zero=float(zeros.pulley_zero[i] * pulley_counts_per_rev / (2 * math.pi))
            % pulley_counts_per_rev,
            pulley_sign=int(zeros.pulley_sign[i]),
        )
    return Calibration(
        joints=joints,
        source=source,
        created=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    )


def with_stiffness(cal: Calibration, stiffness: np.ndarray) -> Calibration:
    joints = {
        n: replace(cal.joints[n], spring_stiffness=float(stiffness[i]))
        for i, n in enumerate(JOINT_NAMES)
    }
    return replace(cal, joints=joints)
