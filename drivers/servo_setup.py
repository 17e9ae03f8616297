"""The hardware driver's servo set-up on open: model check, EEPROM items written only where they
differ (logged), latched alerts cleared by a reboot or refused with what to do, torque on, and
the goals read back.

``ServoSetup`` is a base of the hardware driver (``HardwareDriver``): it works on
the driver's bus, model, ids and settings, and keeps the set-up counters."""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping

from seagrip.controllers.vocabulary import JOINT_NAMES

from .dynamixel.tables import MODELS_BY_NUMBER, Item, describe_hardware_error
from .errors import DriverConfigError, DriverError, DriverTimeout

log = logging.getLogger(__package__ + ".hardware")  # the hardware driver's log

ECHO_ADDRESS = 224  # Indirect Data 1: [goal position (4), present position (4)]
ECHO_SIZE = 8
# read on open, per servo: (address, size) of the EEPROM area, of RAM from Torque Enable to Goal
# Position, and of Indirect Address 1..8 (the items the setup checks)
_SETUP_BLOCKS = ((0, 64), (64, 56), (168, 16))
REBOOT_TIMEOUT = 1.0  # [s] for a rebooted servo to answer again


def _value(item: Item, blocks: Mapping[int, bytes]) -> int:
    """``item``'s value out of control-table ``blocks`` (start address -> bytes)."""
    for base, data in blocks.items():
        if base <= item.address and item.address + item.size <= base + len(data):
            raw = data[item.address - base : item.address - base + item.size]
            return int.from_bytes(raw, "little", signed=item.signed)
    raise KeyError(f"address {item.address} is not in the blocks read")


class ServoSetup:
    """The set-up steps of the hardware driver (it provides the attributes
    ``bus``, ``model``, ``_ids``, ``reboot_on_alert``, ``operating_mode``,
    ``return_delay_counts``, ``profile_velocity_counts``, ``_description``, ``_to_counts``)."""

    eeprom_writes = 0  # EEPROM items written since the driver was built
    reboots = 0  # servos rebooted to clear a latched alert

    def _set_up_servos(self) -> list[int]:
        """Set every servo up (the bus is open), adopting those already set up; the ids of
        the servos whose torque this switched on. On failure those go limp again."""
        kept: list[str] = []
        enabled: list[int] = []
        try:
            with self.bus.relaxed():
                for i, sid in enumerate(self._ids):
                    if self._setup_servo(i, sid):
                        kept.append(JOINT_NAMES[i])
                    else:
                        enabled.append(sid)
                self._read_back_goals()
        except BaseException:
            self._torque_off_quietly(enabled)
            raise
        self._hw_errors.clear()
        if kept:
            log.info(
                "servos %s were set up already and hold torque: adopted as they are, starting "
                "from the goals they hold",
                ",".join(kept),
            )
        return enabled

    def _setup_servo(self, i: int, sid: int, may_reboot: bool = True) -> bool:
        """Bring servo ``sid`` (joint ``i``) to the configured setup; True when it was set up
        already with torque on and is left as it is (adopted: nothing that needs torque off is
        written, its goal stays). EEPROM items are written only where they differ (logged).
        A latched hardware alert is cleared by a reboot (``reboot_on_alert``, logged) or
        refused with what to do."""
        t = self.model.table
        name = JOINT_NAMES[i]
        model_number, _fw = self.bus.ping(sid)
        found = MODELS_BY_NUMBER.get(model_number)
        if found is None or found.table is not self.model.table:
            raise DriverConfigError(
                f"servo_ids.{name}",
                f"id {sid} is model number {model_number}"
                f" ({found.name if found else 'unknown'}), config says {self.model.name}",
            )
        blocks = {
            base: self.bus.read(sid, base, size) for base, size in _SETUP_BLOCKS
        }  # EEPROM, RAM up to Goal Position, Indirect Address 1..8

        def have(item_name: str) -> int:
            return _value(t[item_name], blocks)

        alert = have("hardware_error_status")
        if alert:
            what = describe_hardware_error(alert)
            if may_reboot and self.reboot_on_alert:
                log.warning(
                    "servo %d (%s): latched hardware error (%s): rebooting it to clear it",
                    sid, name, what,
                )  # fmt: skip
                self._reboot(sid)
                return self._setup_servo(i, sid, may_reboot=False)
            raise DriverError(self._alert_advice(sid, name, what, rebooted=not may_reboot))
        differ = [(n, have(n), want) for n, want in self._wanted_eeprom(i) if have(n) != want]
        torque = bool(have("torque_enable"))
        if differ and torque:
            log.warning(
                "servo %d (%s): torque off to write its EEPROM: it lets go of what it holds",
                sid, name,
            )  # fmt: skip
            self.bus.write_item(sid, t["torque_enable"], 0)
        for item_name, _old, new in differ:
            self.bus.write_item(sid, t[item_name], new)
            self.eeprom_writes += 1
        if differ:
            changes = ", ".join(f"{n} {old} -> {new}" for n, old, new in differ)
            log.info("servo %d (%s): EEPROM written: %s", sid, name, changes)
        if have("profile_velocity") != self.profile_velocity_counts:  # RAM: no torque off
            self.bus.write_item(sid, t["profile_velocity"], self.profile_velocity_counts)
        if torque and not differ:
            return True
        self.bus.write_item(sid, t["torque_enable"], 1)  # holds where it is: Goal := Present
        return False

    def _wanted_eeprom(self, i: int) -> list[tuple[str, int]]:
        """The EEPROM items of servo ``i``'s setup and their configured values, in the order
        they are written."""
        t = self.model.table
        wanted = [
            ("return_delay_time", self.return_delay_counts),
            ("operating_mode", self.model.operating_modes[self.operating_mode]),
        ]
        if self.operating_mode == "position":
            spec = self._description.actuators[i]
            lo, hi = sorted(
                (self._to_counts(i, spec.motor_min), self._to_counts(i, spec.motor_max))
            )
            if lo < 0 or hi > self.model.counts_per_rev - 1:
                raise DriverConfigError(
                    "operating_mode",
                    f"{JOINT_NAMES[i]}: the motor range maps to counts {lo}..{hi}, outside the "
                    "position mode's 0..4095; use 'extended_position' or re-zero the horn",
                )
            wanted += [("min_position_limit", lo), ("max_position_limit", hi)]
        goal, present = t["goal_position"].address, t["present_position"].address
        wanted += [(f"indirect_address_{k + 1}", goal + k) for k in range(4)]
        wanted += [(f"indirect_address_{k + 5}", present + k) for k in range(4)]
        return wanted

    def _alert_advice(self, sid: int, name: str, what: str, rebooted: bool) -> str:
        where = f"--port {self.bus.port} --id {sid}"
        if rebooted:
            return (
                f"servo {sid} ({name}): hardware error ({what}) still latched after a reboot: "
                f"its cause is still there; check it with `seagrip servo status {where}`, "
                "remove the cause (docs/hardware.md: a latched hardware alert), then "
                "clear_fault or restart seagripd"
            )
        return (
            f"servo {sid} ({name}): latched hardware error ({what}), a hardware alert; read it "
            f"with `seagrip servo status {where}`, remove its cause, then clear it with `seagrip "
            f"servo reboot {where}` or a power cycle, or set hardware.reboot_on_alert = true to "
            "let seagripd reboot it (docs/hardware.md)"
        )

    def _reboot(self, sid: int) -> None:
        """Reboot servo ``sid`` (clears a latched alert; its RAM, torque included, resets) and
        wait until it answers again."""
        self.bus.reboot(sid)
        self.reboots += 1
        end = time.monotonic() + REBOOT_TIMEOUT
        time.sleep(0.05)
        while True:
            try:
                self.bus.ping(sid)
                return
            except DriverTimeout:
                if time.monotonic() > end:
                    raise

    def _read_back_goals(self) -> None:
        """The goals the servos hold now (one sync read of the echo): the first command
        written must equal them."""
        data = self.bus.sync_read(ECHO_ADDRESS, ECHO_SIZE, self._ids)
        self._goal = [int.from_bytes(data[sid][0:4], "little", signed=True) for sid in self._ids]
        self._last_sent = dict(zip(self._ids, self._goal, strict=True))
        self._lost_write_streak = 0


__all__ = ["ECHO_ADDRESS", "ECHO_SIZE", "ServoSetup"]
