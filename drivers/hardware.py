"""The real gripper: four DYNAMIXEL servos on one Protocol 2.0 bus and the pulley encoder board
on CAN, behind the :class:`~seagrip.drivers.base.Driver` interface.

One tick is two servo-bus transactions and a CAN drain:

* ``read()``: one sync read of 8 bytes per servo through indirect addresses 1..8, which the
  setup maps to Goal Position (116) and Present Position (132); then every waiting encoder
  frame. The goal echo tells whether the previous tick's sync write arrived: a lost write is
  reported (and repaired by the next write) instead of leaving a stale goal unnoticed.
* ``write()``: one sync write of the four goal positions (broadcast, no reply).

Setup on open, per servo: ping (model check), torque off, return delay 0, operating mode,
position limits from the calibrated motor limits, indirect addresses, profile velocity, torque
on. Torque off on close. Config (the daemon's ``[hardware]`` section, as keyword arguments;
every key is documented in ``docs/hardware.md``)::

    [hardware]
    port = "/dev/ttyUSB0"
    baud = 4000000
    servo_model = "XL430-W250"
    servo_ids = { p1 = 1, d1 = 2, p2 = 3, d2 = 4 }
    can_interface = "socketcan"
    can_channel = "can0"
    encoder_ids = { p1 = 0, d1 = 1, p2 = 2, d2 = 3 }
    calibration = "/etc/seagrip/calibration.toml"
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES

from .base import ActuatorSpec, Driver, DriverStatus, HardwareDescription, Reading
from .calibration import Calibration, load_calibration
from .dynamixel.bus import ServoBus, ServoError
from .dynamixel.tables import MODELS, MODELS_BY_NUMBER, describe_hardware_error
from .encoders import DEFAULT_BASE_ID, EncoderCalibration, EncoderReader
from .errors import BusFault, DriverConfigError, DriverError

log = logging.getLogger(__name__)

DEFAULT_SERVO_IDS = {"p1": 1, "d1": 2, "p2": 3, "d2": 4}
DEFAULT_ENCODER_IDS = {"p1": 0, "d1": 1, "p2": 2, "d2": 3}
ECHO_ADDRESS = 224  # Indirect Data 1: [goal position (4), present position (4)]
ECHO_SIZE = 8
GOAL_ADDRESS = 116  # Goal Position, 4 bytes, X430 family


def _ids(value: Any, field: str, default: Mapping[str, int]) -> dict[str, int]:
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


class HardwareDriver(Driver):
    """Servo bus + encoder board. Keyword arguments are the ``[driver]`` config section."""

    name = "hardware"

    def __init__(
        self,
        port: str | None = None,
        baud: int = 4_000_000,
        servo_ids: Mapping[str, int] | None = None,
        servo_model: str = "XL430-W250",
        protocol: int | float = 2,
        can_interface: str = "socketcan",
        can_channel: str = "can0",
        can_bitrate: int = 1_000_000,
        can_base_id: int = DEFAULT_BASE_ID,
        encoder_ids: Mapping[str, int] | None = None,
        calibration: str | Path | Calibration | None = None,
        operating_mode: str = "position",
        profile_velocity: float | None = None,
        return_delay: float = 0.0,
        timeout: float = 0.001,
        retries: int = 2,
        budget: float = 0.004,
        stale_after: float = 0.005,
        encoder_timeout: float = 1.0,
        can_options: Mapping[str, Any] | None = None,
        params: GripperParams = DEFAULT_PARAMS,
        **unknown: Any,
    ):
        super().__init__()
        if unknown:
            key = sorted(unknown)[0]
            raise DriverConfigError(
                key, f"unknown hardware driver option; valid: {sorted(_OPTIONS)}"
            )
        if not isinstance(port, str) or not port:
            raise DriverConfigError(
                "port", "the servo bus serial port is required, e.g. /dev/ttyUSB0"
            )
        if protocol not in (2, 2.0):
            raise DriverConfigError(
                "protocol", f"only DYNAMIXEL Protocol 2.0 is supported, got {protocol!r}"
            )
        if servo_model not in MODELS:
            raise DriverConfigError(
                "servo_model", f"{servo_model!r}; choose one of {sorted(MODELS)}"
            )
        self.model = MODELS[servo_model]
        if baud not in self.model.baud_rates:
            raise DriverConfigError(
                "baud", f"{baud}; {servo_model} supports {sorted(self.model.baud_rates)}"
            )
        if operating_mode not in ("position", "extended_position"):
            raise DriverConfigError(
                "operating_mode", f"{operating_mode!r}; choose 'position' or 'extended_position'"
            )
        if not 0 <= return_delay <= 254 * self.model.return_delay_unit:
            raise DriverConfigError(
                "return_delay", f"must be within [0, 508e-6] s, got {return_delay}"
            )
        self.params = params
        self.servo_ids = _ids(servo_ids, "servo_ids", DEFAULT_SERVO_IDS)
        self.encoder_ids = _ids(encoder_ids, "encoder_ids", DEFAULT_ENCODER_IDS)
        if isinstance(calibration, Calibration):
            self.calibration = calibration
        elif calibration is None:
            self.calibration = Calibration.identity()
        else:
            self.calibration = load_calibration(calibration)
        self.calibrated = not self.calibration.is_identity
        self.operating_mode = operating_mode
        speed = params.servo.max_speed if profile_velocity is None else float(profile_velocity)
        if speed < 0:
            raise DriverConfigError("profile_velocity", f"must be >= 0 rad/s, got {speed}")
        self.profile_velocity_counts = min(32767, round(speed / self.model.velocity_unit))
        self.return_delay_counts = round(return_delay / self.model.return_delay_unit)
        self.bus = ServoBus(port, baud, timeout=timeout, retries=retries, budget=budget)
        self.encoders = EncoderReader(
            can_interface,
            can_channel,
            [self.encoder_ids[n] for n in JOINT_NAMES],
            names=list(JOINT_NAMES),
            bitrate=can_bitrate,
            base_id=can_base_id,
            stale_after=stale_after,
            calibration=self._encoder_calibration(),
            bus_kwargs=can_options,
        )
        self.encoder_timeout = float(encoder_timeout)
        self._ids = [self.servo_ids[n] for n in JOINT_NAMES]
        self._last_sent: dict[int, int] | None = None
        self._hw_errors: dict[int, int] = {}
        self._cache_conversions()
        self._description = self._describe()

    # --- description --------------------------------------------------------------------------
    def _describe(self) -> HardwareDescription:
        servo, sea = self.params.servo, self.params.sea
        if self.calibrated:
            lo, hi = servo.min_angle, servo.max_angle
            limits = [(lo, hi)] * 4
        else:  # raw counts as angles: the whole position-mode range
            limits = []
            for n in JOINT_NAMES:
                a = 2 * math.pi * 4095 / self.model.counts_per_rev
                limits.append((0.0, a) if self.calibration.joint(n).motor_sign > 0 else (-a, 0.0))
        return HardwareDescription(
            driver=self.name,
            actuators=tuple(
                ActuatorSpec(n, self.model.counts_per_rev, sea.encoder_counts_per_rev, *limits[i])
                for i, n in enumerate(JOINT_NAMES)
            ),
            details={
                "port": self.bus.port,
                "baud": self.bus.baudrate,
                "servo_model": self.model.name,
                "servo_ids": dict(self.servo_ids),
                "can_interface": self.encoders.interface,
                "can_channel": self.encoders.channel,
                "encoder_ids": dict(self.encoder_ids),
                "calibration": self.calibration.summary(),
            },
        )

    @property
    def description(self) -> HardwareDescription:
        return self._description

    def _encoder_calibration(self) -> list[EncoderCalibration]:
        return [
            EncoderCalibration(
                self.calibration.joint(n).pulley_zero, self.calibration.joint(n).pulley_sign
            )
            for n in JOINT_NAMES
        ]

    def calibrated_params(self, params: GripperParams) -> GripperParams:
        """``params`` with the spring rates the calibration identified, if it has them."""
        stiffness = self.calibration.stiffness()
        if not stiffness:
            return params
        return params.with_changes(
            spring_stiffness_calibrated=tuple(float(stiffness[n]) for n in JOINT_NAMES)
        )

    def set_calibration(self, calibration: Calibration) -> None:
        """Use a new calibration (after ``seagrip calibrate``); servo position limits follow on
        the next open. ``Calibration.identity()`` switches to raw counts as angles."""
        self.calibration = calibration
        self.calibrated = not calibration.is_identity
        self._cache_conversions()
        self.encoders.set_calibration(self._encoder_calibration())
        self._description = self._describe()

    # --- conversions --------------------------------------------------------------------------
    def _cache_conversions(self) -> None:
        joints = [self.calibration.joint(n) for n in JOINT_NAMES]
        self._zero = [j.motor_zero for j in joints]
        self._sign = [j.motor_sign for j in joints]
        self._rad_per_count = 2 * math.pi / self.model.counts_per_rev

    def _to_angle(self, i: int, counts: int) -> float:
        return self._sign[i] * (counts - self._zero[i]) * self._rad_per_count

    def _to_counts(self, i: int, angle: float) -> int:
        return round(self._zero[i] + self._sign[i] * angle / self._rad_per_count)

    # --- lifecycle ----------------------------------------------------------------------------
    def _open(self) -> None:
        self.bus.open()
        try:
            self._setup_servos()
            self.encoders.open()
            self.encoders.wait_for_frames(self.encoder_timeout)
        except BaseException:
            self._torque_off_quietly()
            self.bus.close()
            self.encoders.close()
            raise
        self._last_sent = None

    def _setup_servos(self) -> None:
        with self.bus.relaxed():
            self._setup_servos_now()

    def _setup_servos_now(self) -> None:
        t = self.model.table
        for i, sid in enumerate(self._ids):
            name = JOINT_NAMES[i]
            model_number, _fw = self.bus.ping(sid)
            found = MODELS_BY_NUMBER.get(model_number)
            if found is None or found.table is not self.model.table:
                raise DriverConfigError(
                    f"servo_ids.{name}",
                    f"id {sid} is model number {model_number}"
                    f" ({found.name if found else 'unknown'}), config says {self.model.name}",
                )
            self.bus.write_item(sid, t["torque_enable"], 0)
            self.bus.write_item(sid, t["return_delay_time"], self.return_delay_counts)
            self.bus.write_item(
                sid, t["operating_mode"], self.model.operating_modes[self.operating_mode]
            )
            if self.operating_mode == "position":
                lo, hi = sorted(
                    (
                        self._to_counts(i, self._description.actuators[i].motor_min),
                        self._to_counts(i, self._description.actuators[i].motor_max),
                    )
                )
                if lo < 0 or hi > self.model.counts_per_rev - 1:
                    raise DriverConfigError(
                        "operating_mode",
                        f"{name}: the motor range maps to counts {lo}..{hi}, outside the "
                        "position mode's 0..4095; use 'extended_position' or re-zero the horn",
                    )
                self.bus.write_item(sid, t["min_position_limit"], lo)
                self.bus.write_item(sid, t["max_position_limit"], hi)
            for k in range(4):
                self.bus.write_item(
                    sid, t[f"indirect_address_{k + 1}"], t["goal_position"].address + k
                )
                self.bus.write_item(
                    sid, t[f"indirect_address_{k + 5}"], t["present_position"].address + k
                )
            self.bus.write_item(sid, t["profile_velocity"], self.profile_velocity_counts)
            self.bus.write_item(sid, t["torque_enable"], 1)
        self._hw_errors.clear()

    def _close(self) -> None:
        try:
            for failure in self._torque_off_quietly():
                log.warning("torque off failed: %s", failure)
        finally:
            self.bus.close()
            self.encoders.close()

    def _torque_off_quietly(self) -> list[str]:
        failed = []
        item = self.model.table["torque_enable"]
        with self.bus.relaxed():
            for sid in self._ids:
                try:
                    self.bus.write_item(sid, item, 0)
                except DriverError as exc:
                    failed.append(f"id {sid}: {exc}")
        return failed

    def _clear_faults(self) -> None:
        """Reboot servos with a hardware error (that clears it) and set them up again."""
        with self.bus.relaxed():
            for sid in sorted(set(self._hw_errors) | set(self.bus.alerts)):
                self.bus.reboot(sid)
        time.sleep(0.05)
        self._setup_servos()
        self._last_sent = None

    # --- I/O ----------------------------------------------------------------------------------
    def _read(self) -> Reading:
        t = time.monotonic()
        data = self.bus.sync_read(ECHO_ADDRESS, ECHO_SIZE, self._ids)
        faults: list[str] = []
        stale = [False] * 4
        motor = np.empty(4)
        for i, sid in enumerate(self._ids):
            raw = data[sid]
            goal = int.from_bytes(raw[0:4], "little", signed=True)
            present = int.from_bytes(raw[4:8], "little", signed=True)
            motor[i] = self._to_angle(i, present)
            if self._last_sent is not None and goal != self._last_sent[sid]:
                faults.append(
                    f"{JOINT_NAMES[i]}: goal not applied (servo holds {goal}, last sent "
                    f"{self._last_sent[sid]}); resent next write"
                )
                stale[i] = True
        self._check_alerts(faults, stale)
        self.encoders.poll()
        enc = self.encoders.reading()
        pulley = np.array(enc.angles, dtype=float)
        stale = [a or b for a, b in zip(stale, enc.stale, strict=True)]
        faults += enc.faults
        ok = not any(stale)
        return Reading(t, motor, pulley, DriverStatus(ok, tuple(faults), tuple(stale)))  # type: ignore[arg-type]

    def _check_alerts(self, faults: list[str], stale: list[bool]) -> None:
        item = self.model.table["hardware_error_status"]
        for sid in list(self.bus.alerts):
            if sid not in self._hw_errors:
                try:
                    self._hw_errors[sid] = self.bus.read_item(sid, item)
                except (BusFault, ServoError):
                    self._hw_errors[sid] = -1
        for sid in list(self._hw_errors):
            if sid not in self.bus.alerts:
                del self._hw_errors[sid]  # cleared (rebooted)
        for i, sid in enumerate(self._ids):
            if sid in self._hw_errors:
                bits = self._hw_errors[sid]
                text = describe_hardware_error(bits) if bits >= 0 else "unreadable"
                faults.append(f"{JOINT_NAMES[i]}: servo hardware error: {text} (torque off)")
                stale[i] = True

    def _write(self, motor_cmd: np.ndarray) -> None:
        cmd = motor_cmd.tolist()
        counts = {sid: self._to_counts(i, cmd[i]) for i, sid in enumerate(self._ids)}
        data = {sid: c.to_bytes(4, "little", signed=True) for sid, c in counts.items()}
        self.bus.sync_write(GOAL_ADDRESS, 4, data)
        self._last_sent = counts

    # --- raw access for calibration and diagnostics -------------------------------------------
    def servo_item(self, name: str, item: str) -> int:
        """Read control-table ``item`` of the servo of joint ``name``."""
        return self.bus.read_item(self.servo_ids[name], self.model.table[item])


_OPTIONS = {
    "port", "baud", "servo_ids", "servo_model", "protocol", "can_interface", "can_channel",
    "can_bitrate", "can_base_id", "encoder_ids", "calibration", "operating_mode",
    "profile_velocity", "return_delay", "timeout", "retries", "budget", "stale_after",
    "encoder_timeout",
    "can_options",
}  # fmt: skip
