"""Control tables of the supported servos, as plain data (from the ROBOTIS e-manual pages of
the XM430-W350 / XM430-W210 and the XL430-W250, firmware 4x).

An item is addressed by name; the bus ids and raw addresses stay inside the driver.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

from ..errors import DriverConfigError


class Item(NamedTuple):
    """One control-table entry."""

    address: int
    size: int  # [bytes] 1, 2 or 4, little-endian
    access: str  # "R" or "RW"
    eeprom: bool = False  # EEPROM items can only be written with torque off
    signed: bool = False


class Model(NamedTuple):
    name: str
    number: int  # Model Number reported by ping / address 0
    table: Mapping[str, Item]
    baud_rates: Mapping[int, int]  # [baud] -> value of the Baud Rate item
    operating_modes: Mapping[str, int]
    counts_per_rev: int = 4096
    velocity_unit: float = 0.229 * 2 * 3.141592653589793 / 60  # [rad/s] per count (0.229 rpm)
    return_delay_unit: float = 2e-6  # [s] per count of Return Delay Time


def _x430_common() -> dict[str, Item]:
    e, r = True, False
    return {
        # EEPROM area
        "model_number": Item(0, 2, "R", e),
        "model_information": Item(2, 4, "R", e),
        "firmware_version": Item(6, 1, "R", e),
        "id": Item(7, 1, "RW", e),
        "baud_rate": Item(8, 1, "RW", e),
        "return_delay_time": Item(9, 1, "RW", e),
        "drive_mode": Item(10, 1, "RW", e),
        "operating_mode": Item(11, 1, "RW", e),
        "secondary_id": Item(12, 1, "RW", e),
        "protocol_type": Item(13, 1, "RW", e),
        "homing_offset": Item(20, 4, "RW", e, True),
        "moving_threshold": Item(24, 4, "RW", e),
        "temperature_limit": Item(31, 1, "RW", e),
        "max_voltage_limit": Item(32, 2, "RW", e),
        "min_voltage_limit": Item(34, 2, "RW", e),
        "pwm_limit": Item(36, 2, "RW", e),
        "velocity_limit": Item(44, 4, "RW", e),
        "max_position_limit": Item(48, 4, "RW", e),
        "min_position_limit": Item(52, 4, "RW", e),
        "startup_configuration": Item(60, 1, "RW", e),
        "shutdown": Item(63, 1, "RW", e),
        # RAM area
        "torque_enable": Item(64, 1, "RW", r),
        "led": Item(65, 1, "RW", r),
        "status_return_level": Item(68, 1, "RW", r),
        "registered_instruction": Item(69, 1, "R", r),
        "hardware_error_status": Item(70, 1, "R", r),
        "velocity_i_gain": Item(76, 2, "RW", r),
        "velocity_p_gain": Item(78, 2, "RW", r),
        "position_d_gain": Item(80, 2, "RW", r),
        "position_i_gain": Item(82, 2, "RW", r),
        "position_p_gain": Item(84, 2, "RW", r),
        "feedforward_2nd_gain": Item(88, 2, "RW", r),
        "feedforward_1st_gain": Item(90, 2, "RW", r),
        "bus_watchdog": Item(98, 1, "RW", r),
        "goal_pwm": Item(100, 2, "RW", r, True),
        "goal_velocity": Item(104, 4, "RW", r, True),
        "profile_acceleration": Item(108, 4, "RW", r),
        "profile_velocity": Item(112, 4, "RW", r),
        "goal_position": Item(116, 4, "RW", r, True),
        "realtime_tick": Item(120, 2, "R", r),
        "moving": Item(122, 1, "R", r),
        "moving_status": Item(123, 1, "R", r),
        "present_pwm": Item(124, 2, "R", r, True),
        "present_velocity": Item(128, 4, "R", r, True),
        "present_position": Item(132, 4, "R", r, True),
        "velocity_trajectory": Item(136, 4, "R", r, True),
        "position_trajectory": Item(140, 4, "R", r, True),
        "present_input_voltage": Item(144, 2, "R", r),
        "present_temperature": Item(146, 1, "R", r),
        **{f"indirect_address_{n}": Item(168 + 2 * (n - 1), 2, "RW", e) for n in range(1, 29)},
        **{f"indirect_data_{n}": Item(224 + (n - 1), 1, "RW", r) for n in range(1, 29)},
    }


_X430_BAUD = {
    9_600: 0,
    57_600: 1,
    115_200: 2,
    1_000_000: 3,
    2_000_000: 4,
    3_000_000: 5,
    4_000_000: 6,
    4_500_000: 7,
}

XM430_W350 = Model(
    name="XM430-W350",
    number=1020,
    table={
        **_x430_common(),
        "current_limit": Item(38, 2, "RW", True),
        "goal_current": Item(102, 2, "RW", False, True),
        "present_current": Item(126, 2, "R", False, True),
    },
    baud_rates=_X430_BAUD,
    operating_modes={
        "current": 0,
        "velocity": 1,
        "position": 3,
        "extended_position": 4,
        "current_based_position": 5,
        "pwm": 16,
    },
)

XM430_W210 = XM430_W350._replace(name="XM430-W210", number=1030)

XL430_W250 = Model(
    name="XL430-W250",
    number=1060,
    table={**_x430_common(), "present_load": Item(126, 2, "R", False, True)},
    baud_rates=_X430_BAUD,
    operating_modes={"velocity": 1, "position": 3, "extended_position": 4, "pwm": 16},
)

MODELS: dict[str, Model] = {m.name: m for m in (XM430_W350, XM430_W210, XL430_W250)}
MODELS_BY_NUMBER: dict[int, Model] = {m.number: m for m in MODELS.values()}

# Hardware Error Status (address 70) bits, identical on the X430 family.
HARDWARE_ERROR_BITS: dict[int, str] = {
    0: "input voltage error",
    2: "overheating",
    3: "motor encoder error",
    4: "electrical shock",
    5: "overload",
}


def describe_hardware_error(status: int) -> str:
    """Human-readable Hardware Error Status, e.g. ``"overload, overheating"``."""
    names = [text for bit, text in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]
    unknown = status & ~sum(1 << b for b in HARDWARE_ERROR_BITS)
    if unknown:
        names.append(f"unknown bits 0x{unknown:02X}")
    return ", ".join(names) or "none"


def model(name: str) -> Model:
    """The model called ``name``; the error lists the valid choices."""
    try:
        return MODELS[name]
    except KeyError:
        raise DriverConfigError(
            "servo_model", f"unknown servo model {name!r}; choose one of {sorted(MODELS)}"
        ) from None
