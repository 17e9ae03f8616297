"""The real gripper: four DYNAMIXEL servos on one Protocol 2.0 bus and the pulley encoder board
on CAN, behind the :class:`~seagrip.drivers.base.Driver` interface.

One tick is two servo-bus transactions and a CAN drain:

* ``read()``: one sync read of 8 bytes per servo through indirect addresses 1..8, which the
  setup maps to Goal Position (116) and Present Position (132), within ``tick_budget`` (retries
  included); then every waiting encoder frame. The goal echo tells whether the previous tick's
  sync write arrived: a lost write is reported (and repaired by the next write) instead of
  leaving a stale goal unnoticed.
* ``write()``: one sync write of the four goal positions (broadcast, no reply).

Setup on open, per servo: ping (model check), read back the EEPROM items, Torque Enable,
Hardware Error Status and the goal; a latched alert is cleared by a reboot (logged) or refused
(``reboot_on_alert = false``). A servo already set up as configured with torque on is adopted as
it is: nothing is written, its goal stays (a restarted daemon keeps what the gripper holds).
Otherwise: torque off only if an EEPROM item differs, the differing items written (logged:
return delay 0, operating mode, position limits from the calibrated motor limits, indirect
addresses), profile velocity, torque on. Close turns torque off, or leaves the servos holding
(``close(hold=True)``). A bus that goes away (an OS error, a hung-up port) is released and
reported as :class:`DeviceNotConnected`; ``clear_faults()`` opens it again. Config (the
daemon's ``[hardware]`` section, as keyword arguments; every key is documented in
``docs/hardware.md``)::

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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from seagrip.controllers.params import DEFAULT_PARAMS, GripperParams
from seagrip.controllers.vocabulary import JOINT_NAMES

from .base import ActuatorSpec, Driver, DriverStatus, HardwareDescription, Reading
from .calibration import Calibration
from .dynamixel.bus import ServoBus
from .dynamixel.tables import describe_hardware_error
from .encoders import DEFAULT_BASE_ID, EncoderCalibration, EncoderReader
from .errors import DeviceNotConnected, DriverConfigError, DriverError
from .hardware_config import (
    DEFAULT_ENCODER_IDS,
    DEFAULT_SERVO_IDS,
    calibration_of,
    check_options,
    joint_ids,
)
from .servo_setup import ECHO_ADDRESS, ECHO_SIZE, ServoSetup

log = logging.getLogger(__name__)

GOAL_ADDRESS = 116  # Goal Position, 4 bytes, X430 family


class HardwareDriver(ServoSetup, Driver):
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
        control_period: float | None = None,
        tick_budget: float | None = None,
        stale_after: float = 0.005,
        encoder_timeout: float = 1.0,
        reboot_on_alert: bool = True,
        can_options: Mapping[str, Any] | None = None,
        params: GripperParams = DEFAULT_PARAMS,
        **unknown: Any,
    ):
        super().__init__()
        self.model, tick_budget = check_options(
            unknown,
            port=port,
            protocol=protocol,
            servo_model=servo_model,
            baud=baud,
            operating_mode=operating_mode,
            return_delay=return_delay,
            control_period=control_period,
            tick_budget=tick_budget,
        )
        self.tick_budget: float | None = None if tick_budget is None else float(tick_budget)
        self.reboot_on_alert = bool(reboot_on_alert)
        self.params = params
        self.servo_ids = joint_ids(servo_ids, "servo_ids", DEFAULT_SERVO_IDS)
        self.encoder_ids = joint_ids(encoder_ids, "encoder_ids", DEFAULT_ENCODER_IDS)
        self.calibration = calibration_of(calibration)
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
        self._goal: list[int] | None = None  # [counts] the goals read back last
        self._lost_write_streak = 0
        self._hw_errors: dict[int, int] = {}
        self._lost: dict[str, str] = {}  # bus that went away -> what to tell the caller
        self.lost_writes = 0
        self.reopens = 0
        self.reboots = 0
        self.eeprom_writes = 0
        self._enabled_here: list[int] = []  # servos whose torque the last open switched on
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
        """Lock both buses, then open the encoders and wait for their frames, and only then
        send anything to the servos: a start that fails on a busy, missing or silent device
        leaves the servos as they were (holding or limp)."""
        self._lost.clear()
        try:
            self.encoders.lock_channel()
            self.bus.open()  # locks the port, sends nothing
            self.encoders.open()
            self.encoders.wait_for_frames(self.encoder_timeout)
        except BaseException:
            self._close_ports()
            raise
        try:
            self._enabled_here = self._set_up_servos()
        except BaseException:
            self._close_ports()
            raise

    def close_after_failed_start(self) -> None:
        """Torque off on the servos this open switched on; the ones found holding keep
        holding (a failed start never changes what the servos hold)."""
        if self.is_open and "servo bus" not in self._lost:
            for failure in self._torque_off_quietly(self._enabled_here):
                log.warning("torque off failed: %s", failure)
        self.close(hold=True)

    def _close(self) -> None:
        if self._closing_holds:
            if not self._lost:
                log.info("servos left as they are: torque on, holding their last goals")
        elif "servo bus" not in self._lost and "devices" not in self._lost:
            for failure in self._torque_off_quietly():
                log.warning("torque off failed: %s", failure)
        self._close_ports()

    def _close_ports(self) -> None:
        self._close_servo_bus()
        try:
            self.encoders.close()
        except DriverError as exc:
            log.warning("%s", exc)

    def _close_servo_bus(self) -> None:
        try:
            self.bus.close()
        except DriverError as exc:
            log.warning("%s", exc)

    def _torque_off_quietly(self, ids: list[int] | None = None) -> list[str]:
        """Torque Enable 0 on ``ids`` (default: every servo); what failed, not raised."""
        failed = []
        item = self.model.table["torque_enable"]
        with self.bus.relaxed():
            for sid in self._ids if ids is None else ids:
                try:
                    self.bus.write_item(sid, item, 0)
                except DeviceNotConnected as exc:
                    failed.append(f"id {sid}: {exc}")
                    break  # the bus is gone: the others cannot be reached either
                except DriverError as exc:
                    failed.append(f"id {sid}: {exc}")
        return failed

    def _clear_faults(self) -> None:
        """Reopen the buses that went away (adopting what the servos hold), or reboot the
        servos with a latched hardware error and set them up again; nothing to do: nothing
        changes."""
        if self._lost:
            self._reopen()
            return
        alerted = sorted(set(self._hw_errors) | set(self.bus.alerts))
        if not alerted:
            return
        with self.bus.relaxed():
            for sid in alerted:
                i = self._ids.index(sid)
                bits = self._hw_errors.get(sid, -1)
                what = describe_hardware_error(bits) if bits >= 0 else "unread"
                log.warning(
                    "servo %d (%s): hardware error (%s): rebooting it to clear it",
                    sid, JOINT_NAMES[i], what,
                )  # fmt: skip
                self._reboot(sid)
                self._setup_servo(i, sid, may_reboot=False)
            self._read_back_goals()
        self._hw_errors.clear()

    def _reopen(self) -> None:
        """Open the buses again after they went away; on failure they stay lost."""
        lost = {bus: why for bus, why in self._lost.items() if bus != "devices"}
        self._close_ports()
        try:
            self._open()
        except DriverError as exc:
            self._lost = {**lost, "devices": f"reopening failed: {exc}"}
            raise
        self.reopens += 1
        log.info("reopened the servo bus and the encoder bus (%s had gone)", " and ".join(lost))

    def _lose(self, bus: str, exc: DeviceNotConnected) -> DeviceNotConnected:
        """Record that ``bus`` ("servo bus" or "encoder bus") went away, release its port
        (the device can come back under the same name) and return the error to raise."""
        message = f"{exc}; connect it again, then clear_fault reopens it"
        self._lost[bus] = message
        if bus == "servo bus":
            self._close_servo_bus()
        else:
            try:
                self.encoders.close()
            except DriverError as close_exc:
                log.debug("%s", close_exc)
        return DeviceNotConnected(message)

    def _require_bus(self, *buses: str) -> None:
        for bus in (*buses, "devices"):
            if bus in self._lost:
                raise DeviceNotConnected(self._lost[bus])

    # --- I/O ----------------------------------------------------------------------------------
    def _read(self) -> Reading:
        self._require_bus("servo bus", "encoder bus")
        t = time.monotonic()
        deadline = None if self.tick_budget is None else time.perf_counter() + self.tick_budget
        try:
            data = self.bus.sync_read(ECHO_ADDRESS, ECHO_SIZE, self._ids, deadline)
        except DeviceNotConnected as exc:
            raise self._lose("servo bus", exc) from None
        faults: list[str] = []
        stale = [False] * 4
        motor = [0.0] * 4
        goals = [0] * 4
        lost = False
        for i, sid in enumerate(self._ids):
            raw = data[sid]
            goal = int.from_bytes(raw[0:4], "little", signed=True)
            present = int.from_bytes(raw[4:8], "little", signed=True)
            motor[i] = self._to_angle(i, present)
            goals[i] = goal
            if self._last_sent is not None and goal != self._last_sent[sid]:
                lost = True
                faults.append(
                    f"{JOINT_NAMES[i]}: goal not applied (servo holds {goal}, last sent "
                    f"{self._last_sent[sid]}); resent next write"
                )
                # once is a lost broadcast, repaired by the next write; twice in a row, the
                # servo does not follow its commands
                stale[i] = self._lost_write_streak > 0
        self._goal = goals
        if lost:
            self.lost_writes += 1
            self._lost_write_streak += 1
        else:
            self._lost_write_streak = 0
        self._check_alerts(faults, stale, deadline)
        try:
            self.encoders.poll()
        except DeviceNotConnected as exc:
            raise self._lose("encoder bus", exc) from None
        enc = self.encoders.reading()
        pulley = tuple(float(a) for a in enc.angles)
        stale = [a or b for a, b in zip(stale, enc.stale, strict=True)]
        faults += enc.faults
        ok = not any(stale)
        status = DriverStatus(ok, tuple(faults), tuple(stale))  # type: ignore[arg-type]
        return Reading(t, tuple(motor), pulley, status)  # type: ignore[arg-type]

    def _check_alerts(self, faults: list[str], stale: list[bool], deadline: float | None) -> None:
        item = self.model.table["hardware_error_status"]
        for sid in list(self.bus.alerts):
            if self._hw_errors.get(sid, -1) >= 0:
                continue
            if deadline is not None and time.perf_counter() >= deadline:
                self._hw_errors[sid] = -1  # read on a later tick, with time left
                continue
            try:
                self._hw_errors[sid] = self.bus.read_item(sid, item, deadline)
            except DeviceNotConnected as exc:
                raise self._lose("servo bus", exc) from None
            except DriverError:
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

    def _write(self, motor_cmd: Sequence[float]) -> None:
        self._require_bus("servo bus")
        cmd = motor_cmd
        counts = {sid: self._to_counts(i, cmd[i]) for i, sid in enumerate(self._ids)}
        data = {sid: c.to_bytes(4, "little", signed=True) for sid, c in counts.items()}
        try:
            self.bus.sync_write(GOAL_ADDRESS, 4, data)
        except DeviceNotConnected as exc:
            raise self._lose("servo bus", exc) from None
        self._last_sent = counts

    # --- what the loop asks of a driver beyond read and write ---------------------------------
    def held_command(self) -> list[float] | None:
        """[rad] the goals the servos held at the last read (or at open): what the first
        command after a (re)start must equal."""
        if self._goal is None:
            return None
        return [self._to_angle(i, g) for i, g in enumerate(self._goal)]

    def counters(self) -> dict[str, int]:
        """Bus counters since the driver was built (for the daemon's stats)."""
        s = self.bus.stats
        enc = self.encoders.counters
        return {
            "transactions": s.transactions,
            "retries": s.retries,
            "timeouts": s.timeouts,
            "corrupt": s.corrupt,
            "crc_errors": s.crc_errors,
            "failures": s.failures,
            "lost_writes": self.lost_writes,
            "encoder_frames_lost": sum(enc["gaps"]),
            "encoder_bad_frames": self.encoders.bad_frames,
            "reopens": self.reopens,
            "reboots": self.reboots,
            "eeprom_writes": self.eeprom_writes,
        }

    # --- raw access for calibration and diagnostics -------------------------------------------
    def servo_item(self, name: str, item: str) -> int:
        """Read control-table ``item`` of the servo of joint ``name``."""
        return self.bus.read_item(self.servo_ids[name], self.model.table[item])
