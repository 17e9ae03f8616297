"""The hardware driver's configuration (the daemon's ``[hardware]`` section, as keyword arguments
of the hardware driver, ``HardwareDriver``; every key is documented in
``docs/hardware.md``): the option names, the default ids and the checks that name the option."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from seagrip.controllers.vocabulary import JOINT_NAMES

from .calibration import Calibration, load_calibration
from .dynamixel.tables import MODELS, Model
from .errors import DriverConfigError

DEFAULT_SERVO_IDS = {"p1": 1, "d1": 2, "p2": 3, "d2": 4}
DEFAULT_ENCODER_IDS = {"p1": 0, "d1": 1, "p2": 2, "d2": 3}
TICK_SHARE = 0.75  # of the control period: what read() may spend on the servo bus per tick
OPTIONS = {
    "port", "baud", "servo_ids", "servo_model", "protocol", "can_interface", "can_channel",
    "can_bitrate", "can_base_id", "encoder_ids", "calibration", "operating_mode",
    "profile_velocity", "return_delay", "timeout", "retries", "budget", "control_period",
    "tick_budget", "stale_after", "encoder_timeout", "reboot_on_alert", "can_options",
}  # fmt: skip


def check_options(
    unknown: Mapping[str, Any],
    *,
    port: Any,
    protocol: Any,
    servo_model: str,
    baud: int,
    operating_mode: str,
    return_delay: float,
    control_period: float | None,
    tick_budget: float | None,
) -> tuple[Model, float | None]:
    """Check the options that need no device; the servo model and the tick budget [s] (None:
    no limit). Raises :class:`DriverConfigError` naming the option."""
    if unknown:
        key = sorted(unknown)[0]
        raise DriverConfigError(key, f"unknown hardware driver option; valid: {sorted(OPTIONS)}")
    if not isinstance(port, str) or not port:
        raise DriverConfigError("port", "the servo bus serial port is required, e.g. /dev/ttyUSB0")
    if protocol not in (2, 2.0):
        raise DriverConfigError(
            "protocol", f"only DYNAMIXEL Protocol 2.0 is supported, got {protocol!r}"
        )
    if servo_model not in MODELS:
        raise DriverConfigError("servo_model", f"{servo_model!r}; choose one of {sorted(MODELS)}")
    model = MODELS[servo_model]
    if baud not in model.baud_rates:
        raise DriverConfigError(
            "baud", f"{baud}; {servo_model} supports {sorted(model.baud_rates)}"
        )
    if operating_mode not in ("position", "extended_position"):
        raise DriverConfigError(
            "operating_mode", f"{operating_mode!r}; choose 'position' or 'extended_position'"
        )
    if not 0 <= return_delay <= 254 * model.return_delay_unit:
        raise DriverConfigError("return_delay", f"must be within [0, 508e-6] s, got {return_delay}")
    for key, value in (("control_period", control_period), ("tick_budget", tick_budget)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int | float) or value <= 0
        ):
            raise DriverConfigError(key, f"must be a positive number of seconds, got {value!r}")
    if tick_budget is None and control_period is not None:
        tick_budget = TICK_SHARE * control_period
    return model, tick_budget


def calibration_of(value: str | Path | Calibration | None) -> Calibration:
    """The ``calibration`` option: a calibration, a file to load it from, or None (identity)."""
    if isinstance(value, Calibration):
        return value
    if value is None:
        return Calibration.identity()
    return load_calibration(value)


def joint_ids(value: Any, field: str, default: Mapping[str, int]) -> dict[str, int]:
    """A ``{joint name: id}`` table with exactly the four joints and distinct ids."""
    if value is None:
        return dict(default)
    if not isinstance(value, Mapping):
        raise DriverConfigError(field, f"must be a table of joint name -> id, got {value!r}")
    missing = [n for n in JOINT_NAMES if n not in value]
    extra = sorted(set(value) - set(JOINT_NAMES))
    if missing or extra:
        raise DriverConfigError(field, f"needs exactly the joints {list(JOINT_NAMES)}")
    out = {}
    for n in JOINT_NAMES:
        v = value[n]
        if isinstance(v, bool) or not isinstance(v, int):
            raise DriverConfigError(f"{field}.{n}", f"must be an integer id, got {v!r}")
        out[n] = v
    if len(set(out.values())) != 4:
        raise DriverConfigError(field, f"ids must differ, got {out}")
    return out


__all__ = [
    "DEFAULT_ENCODER_IDS",
    "DEFAULT_SERVO_IDS",
    "OPTIONS",
    "TICK_SHARE",
    "calibration_of",
    "check_options",
    "joint_ids",
]
