"""DYNAMIXEL Protocol 1.0 packets (ROBOTIS e-manual, docs/en/dxl/protocol1), for older servos
and X-series servos switched to Protocol Type 1. The hardware driver speaks 2.0; this codec is
here because it falls out of the same structure and lets a bench tool talk to both.

Packet: ``FF FF | ID | LEN | INST or ERR | PARAM ... | CHECKSUM`` with ``LEN = params + 2`` and
``CHECKSUM = ~(ID + LEN + INST/ERR + params) & 0xFF``. No byte stuffing.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import IntEnum
from typing import NamedTuple

from ..errors import DriverConfigError
from .protocol2 import LengthError, ProtocolError, sync_write_params

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    SYNC_WRITE = 0x83
    BULK_READ = 0x92


# Status ERR bits (actuator errors, not the 2.0 error numbers)
ERROR_BITS = {
    0: "input voltage error",
    1: "angle limit error",
    2: "overheating error",
    3: "range error",
    4: "checksum error",
    5: "overload error",
    6: "instruction error",
}


class ChecksumError(ProtocolError):
    """A Protocol 1.0 packet whose checksum does not match."""


class Packet1(NamedTuple):
    id: int
    code: int  # instruction (instruction packet) or ERR byte (status packet)
    params: bytes


def checksum(body: bytes) -> int:
    """``~(ID + LEN + INST + params)``, low byte (``body`` starts at the ID)."""
    return ~sum(body) & 0xFF


def encode(device_id: int, code: int, params: bytes = b"") -> bytes:
    """An instruction packet (``code`` = instruction) or a status packet (``code`` = ERR)."""
    if not 0 <= device_id <= 0xFE:
        raise DriverConfigError("id", f"{device_id} outside 0..254")
    if len(params) + 2 > 0xFF:
        raise DriverConfigError("params", f"packet too long ({len(params)} parameter bytes)")
    body = bytes([device_id, len(params) + 2, code]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])


def decode(packet: bytes) -> Packet1:
    if len(packet) < 6 or packet[:2] != HEADER:
        raise ProtocolError(f"packet: not a Protocol 1.0 packet: {packet.hex(' ')}")
    length = packet[3]
    if length + 4 != len(packet):
        raise LengthError(f"packet: length field {length} but {len(packet) - 4} bytes follow it")
    if checksum(packet[2:-1]) != packet[-1]:
        raise ChecksumError(
            f"packet: checksum 0x{packet[-1]:02X} != computed 0x{checksum(packet[2:-1]):02X}"
        )
    return Packet1(packet[2], packet[4], bytes(packet[5:-1]))


def describe_error(err: int) -> str:
    return ", ".join(text for bit, text in ERROR_BITS.items() if err & (1 << bit)) or "ok"


def ping(device_id: int) -> bytes:
    return encode(device_id, Instruction.PING)


def read(device_id: int, address: int, length: int) -> bytes:
    return encode(device_id, Instruction.READ, bytes([address, length]))


def write(device_id: int, address: int, data: bytes) -> bytes:
    return encode(device_id, Instruction.WRITE, bytes([address]) + bytes(data))


def sync_write(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    params = sync_write_params(bytes([address, length]), length, data)
    return encode(BROADCAST_ID, Instruction.SYNC_WRITE, params)
