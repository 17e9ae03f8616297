"""DYNAMIXEL Protocol 2.0 packets, byte-exact to the ROBOTIS e-manual (docs/en/dxl/protocol2).

Packet layout (instruction and status alike; a status adds the ERR byte after INST)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | [ERR] | PARAM ... | CRC_L CRC_H

* ``LEN`` counts the bytes after it: INST, [ERR], params (after byte stuffing) and the CRC.
* Byte stuffing: inside INST..params, every ``FF FF FD`` gets an extra ``FD``
  (``FF FF FD FD``) so a header never appears inside a packet; the CRC covers the stuffed bytes.
* CRC-16: polynomial 0x8005, initial value 0, not reflected, no final XOR (CRC-16/BUYPASS),
  over everything from the first header byte to the last parameter byte, sent low byte first.

This module is pure: bytes in, bytes out. :mod:`.bus` does the I/O.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from enum import IntEnum
from functools import partial
from typing import NamedTuple

from ..errors import BusFault, DriverConfigError

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC  # 0..252 are device ids
MIN_PACKET = 10  # header(4) + id + len(2) + inst + crc(2)
MAX_LENGTH = 1024  # longest LEN field we accept (guards against garbage lengths)


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    BULK_READ = 0x92
    BULK_WRITE = 0x93


class ErrorNumber(IntEnum):
    """Bits 6..0 of a status packet's ERR byte (bit 7 is the hardware alert)."""

    NONE = 0x00
    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07


ALERT_BIT = 0x80

ERROR_TEXT: dict[int, str] = {
    ErrorNumber.RESULT_FAIL: "result fail",
    ErrorNumber.INSTRUCTION: "instruction error",
    ErrorNumber.CRC: "CRC error",
    ErrorNumber.DATA_RANGE: "data range error",
    ErrorNumber.DATA_LENGTH: "data length error",
    ErrorNumber.DATA_LIMIT: "data limit error",
    ErrorNumber.ACCESS: "access error",
}


class ProtocolError(BusFault):
    """Bytes on the servo bus that do not form a valid Protocol 2.0 packet."""


class CrcError(ProtocolError):
    """A packet whose CRC does not match its bytes."""


class LengthError(ProtocolError):
    """A packet whose length field or parameter count is wrong."""


class StatusError(NamedTuple):
    """The ERR byte of a status packet, decoded."""

    alert: bool  # bit 7: the device has a hardware error (see Hardware Error Status)
    number: int  # bits 6..0: processing error of the instruction (0 = none)

    @classmethod
    def from_byte(cls, err: int) -> StatusError:
        return cls(bool(err & ALERT_BIT), err & 0x7F)

    @property
    def ok(self) -> bool:
        return not self.alert and self.number == 0

    def describe(self) -> str:
        parts = []
        if self.number:
            parts.append(ERROR_TEXT.get(self.number, f"unknown error 0x{self.number:02X}"))
        if self.alert:
            parts.append("hardware alert")
        return ", ".join(parts) or "ok"


class Packet(NamedTuple):
    """A decoded packet; ``error`` is None for instruction packets."""

    id: int
    instruction: int
    params: bytes
    error: int | None = None

    @property
    def status_error(self) -> StatusError:
        return StatusError.from_byte(self.error or 0)


# --- CRC-16 -------------------------------------------------------------------------------------
def _make_crc_table(poly: int = 0x8005) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ poly) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 of the Protocol 2.0 (poly 0x8005, init 0, MSB first)."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


# --- byte stuffing ------------------------------------------------------------------------------
def stuff(body: bytes) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` (applied to INST..params)."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    run_ff = 0
    for byte in body:
        out.append(byte)
        if byte == 0xFD and run_ff >= 2:
            out.append(0xFD)
            run_ff = 0
        elif byte == 0xFF:
            run_ff += 1
        else:
            run_ff = 0
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the ``FD`` inserted by :func:`stuff`.

    In a stuffed stream every ``FF FF FD`` is followed by a stuffing ``FD``, so a left-to-right,
    non-overlapping replacement of ``FF FF FD FD`` by ``FF FF FD`` undoes it exactly.
    """
    return bytes(body).replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


# --- encoding -----------------------------------------------------------------------------------
def _check_id(device_id: int, *, broadcast_ok: bool = True) -> None:
    if not 0 <= device_id <= MAX_ID and not (broadcast_ok and device_id == BROADCAST_ID):
        raise DriverConfigError("id", f"{device_id} is not a device id (0..252) or broadcast (254)")


def encode(
    device_id: int, instruction: int, params: bytes = b"", error: int | None = None
) -> bytes:
    """One packet: instruction packet when ``error`` is None, else a status packet."""
    _check_id(device_id)
    body = bytes([instruction]) + (bytes([error]) if error is not None else b"") + bytes(params)
    body = stuff(body)
    length = len(body) + 2
    if length > 0xFFFF:
        raise DriverConfigError("params", f"packet too long ({length} bytes)")
    head = HEADER + bytes([device_id, length & 0xFF, length >> 8])
    packet = head + body
    crc = crc16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])


def encode_status(device_id: int, error: int, params: bytes = b"") -> bytes:
    """A status (return) packet, as a device sends it."""
    return encode(device_id, Instruction.STATUS, params, error=error)


def u16(value: int) -> bytes:
    return int(value).to_bytes(2, "little")


def ping(device_id: int) -> bytes:
    return encode(device_id, Instruction.PING)


def read(device_id: int, address: int, length: int) -> bytes:
    _check_id(device_id, broadcast_ok=False)
    return encode(device_id, Instruction.READ, u16(address) + u16(length))


def write(device_id: int, address: int, data: bytes) -> bytes:
    return encode(device_id, Instruction.WRITE, u16(address) + bytes(data))


def reboot(device_id: int) -> bytes:
    return encode(device_id, Instruction.REBOOT)


def sync_read(address: int, length: int, ids: Sequence[int]) -> bytes:
    if not ids:
        raise DriverConfigError("ids", "sync read needs at least one id")
    for i in ids:
        _check_id(i, broadcast_ok=False)
    return encode(BROADCAST_ID, Instruction.SYNC_READ, u16(address) + u16(length) + bytes(ids))


def sync_write(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    if not data:
        raise DriverConfigError("data", "sync write needs at least one id")
    unicast = partial(_check_id, broadcast_ok=False)
    params = sync_write_params(u16(address) + u16(length), length, data, check_id=unicast)
    return encode(BROADCAST_ID, Instruction.SYNC_WRITE, params)


def sync_write_params(
    head: bytes,
    length: int,
    data: Mapping[int, bytes],
    check_id: Callable[[int], None] | None = None,
) -> bytes:
    """A sync write's parameters (both protocols): ``head`` (address and length), then each
    id and its ``length`` bytes; each id passes ``check_id`` first, and a payload of another
    length is refused, naming its id."""
    params = bytearray(head)
    for device_id, payload in data.items():
        if check_id is not None:
            check_id(device_id)
        if len(payload) != length:
            raise DriverConfigError(
                f"data[{device_id}]", f"{len(payload)} bytes, expected {length}"
            )
        params.append(device_id)
        params += payload
    return bytes(params)


# --- decoding -----------------------------------------------------------------------------------
def decode(packet: bytes, *, status: bool | None = None) -> Packet:
    """Decode one complete packet (header to CRC). ``status`` None: decide by the INST byte."""
    if len(packet) < MIN_PACKET:
        raise LengthError(f"packet: {len(packet)} bytes, shorter than the minimum {MIN_PACKET}")
    if packet[:4] != HEADER:
        raise ProtocolError(f"packet: bad header {packet[:4].hex(' ')}")
    length = packet[5] | (packet[6] << 8)
    if length + 7 != len(packet):
        raise LengthError(f"packet: length field {length} but {len(packet) - 7} bytes follow it")
    crc = packet[-2] | (packet[-1] << 8)
    if crc16(packet[:-2]) != crc:
        raise CrcError(f"packet: CRC 0x{crc:04X} != computed 0x{crc16(packet[:-2]):04X}")
    body = unstuff(packet[7:-2])
    instruction = body[0]
    is_status = instruction == Instruction.STATUS if status is None else status
    if is_status:
        if instruction != Instruction.STATUS:
            raise ProtocolError(
                f"packet: expected a status packet, got instruction 0x{instruction:02X}"
            )
        if len(body) < 2:
            raise LengthError("packet: status packet without an ERR byte")
        return Packet(packet[4], instruction, bytes(body[2:]), body[1])
    return Packet(packet[4], instruction, bytes(body[1:]))


class PacketReader:
    """Incremental framer: feed bytes as they arrive, take complete packets out.

    Garbage before a header is skipped (and counted); a frame that fails its CRC is
    reported by raising from :meth:`next_packet` after it has been consumed, so the
    stream resynchronises on the next header.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped = 0  # bytes discarded while hunting for a header

    def feed(self, data: bytes) -> None:
        self._buf += data

    def clear(self) -> None:
        self._buf.clear()

    @property
    def pending(self) -> int:
        return len(self._buf)

    def next_packet(self) -> bytes | None:
        """The next complete raw packet, or None if more bytes are needed."""
        buf = self._buf
        start = buf.find(HEADER)
        if start < 0:
            keep = 3 if len(buf) >= 3 else len(buf)  # a header may straddle reads
            self.skipped += len(buf) - keep
            del buf[: len(buf) - keep]
            return None
        if start:
            self.skipped += start
            del buf[:start]
        if len(buf) < 7:
            return None
        length = buf[5] | (buf[6] << 8)
        if length < 3 or length > MAX_LENGTH:
            del buf[:1]  # not a real header: skip it and hunt again
            self.skipped += 1
            raise LengthError(f"packet: implausible length field {length}")
        if len(buf) < 7 + length:
            return None
        raw = bytes(buf[: 7 + length])
        del buf[: 7 + length]
        return raw
