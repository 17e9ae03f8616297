"""A chain of Protocol 2.0 servos on a pseudo-terminal, byte-exact.

Each emulated servo has the control table of its model (EEPROM defaults of a new servo), answers
ping, read, write, sync read, sync write and reboot as the e-manual describes (status packets,
error numbers, return delay, EEPROM lock while torque is on, limits), implements indirect
addressing, and raises the hardware-alert bit and drops torque on an injected hardware error,
as X-series firmware does with the default Shutdown setting. The physics link
(:mod:`.plant`) reads goal positions and writes present positions through the same memory.
"""

from __future__ import annotations

import collections
import fcntl
import struct
import termios
import threading
import time
from collections.abc import Mapping

from ..dynamixel import protocol2 as p2
from ..dynamixel.tables import MODELS, Item, Model
from ..errors import DriverConfigError
from .faults import ServoFaults
from .pty import PtyPair
from .serving import ServingThread

MEMORY_SIZE = 256
FIRMWARE_VERSION = 45


class EmulatedServo:
    """One servo's control table and rules."""

    def __init__(self, device_id: int, model: Model):
        self.id = device_id
        self.model = model
        self.mem = bytearray(MEMORY_SIZE)
        self._items_at: dict[int, tuple[str, Item]] = {}
        for name, item in model.table.items():
            self._items_at[item.address] = (name, item)
        self.reset_ram()
        self._set("model_number", model.number)
        self._set("firmware_version", FIRMWARE_VERSION)
        self._set("id", device_id)
        self._set("baud_rate", 1)
        self._set("return_delay_time", 250)
        self._set("operating_mode", 3)
        self._set("protocol_type", 2)
        self._set("moving_threshold", 10)
        self._set("temperature_limit", 80)
        self._set("max_voltage_limit", 140)
        self._set("min_voltage_limit", 60)
        self._set("pwm_limit", 885)
        self._set("velocity_limit", 265)
        self._set("max_position_limit", 4095)
        self._set("min_position_limit", 0)
        self._set("shutdown", 0x34)  # overheating, electrical shock, overload
        if "current_limit" in model.table:
            self._set("current_limit", 1193)
        for n in range(1, 29):  # factory default: each indirect address points at its own data
            self._set(f"indirect_address_{n}", 224 + n - 1)
        self._update_indirect()
        self.hardware_error = 0

    def reset_ram(self) -> None:
        for _name, item in self.model.table.items():
            if not item.eeprom:
                self.mem[item.address : item.address + item.size] = bytes(item.size)
        self._set("status_return_level", 2)
        self._set("position_p_gain", 800)
        self._set("velocity_p_gain", 100)
        self._set("velocity_i_gain", 1920)
        self._set("present_input_voltage", 120)
        self._set("present_temperature", 30)
        self.hardware_error = 0

    # --- memory -------------------------------------------------------------------------------
    def _set(self, name: str, value: int) -> None:
        item = self.model.table[name]
        self.mem[item.address : item.address + item.size] = int(value).to_bytes(
            item.size, "little", signed=item.signed
        )

    def get(self, name: str) -> int:
        item = self.model.table[name]
        return int.from_bytes(
            self.mem[item.address : item.address + item.size], "little", signed=item.signed
        )

    def _indirect_target(self, address: int) -> int:
        return self._indirect[address - 224]

    def _update_indirect(self) -> None:
        """Cache Indirect Address 1..28 (addresses 168..223, 2 bytes each)."""
        m = self.mem
        self._indirect = [m[168 + 2 * k] | m[169 + 2 * k] << 8 for k in range(28)]

    def read_mem(self, address: int, size: int) -> bytes:
        end = address + size
        if end <= 224 or address >= 252:
            return bytes(self.mem[address:end])
        out = bytearray()
        mem, indirect = self.mem, self._indirect
        for a in range(address, end):
            if 224 <= a < 252:
                target = indirect[a - 224]
                ok = 0 <= target < MEMORY_SIZE and not 224 <= target < 252
                out.append(mem[target] if ok else 0)
            else:
                out.append(mem[a])
        return bytes(out)

    @property
    def torque_enabled(self) -> bool:
        return bool(self.mem[64])

    # --- instructions -------------------------------------------------------------------------
    def error_byte(self, number: int = 0) -> int:
        return number | (p2.ALERT_BIT if self.hardware_error else 0)

    def handle_read(self, address: int, size: int) -> tuple[int, bytes]:
        if size == 0 or address + size > MEMORY_SIZE:
            return self.error_byte(p2.ErrorNumber.ACCESS), b""
        self.mem[70] = self.hardware_error
        return self.error_byte(), self.read_mem(address, size)

    def handle_write(self, address: int, data: bytes) -> int:
        """Apply a write; returns the ERR byte (the write is all-or-nothing)."""
        end = address + len(data)
        if not data or end > MEMORY_SIZE:
            return self.error_byte(p2.ErrorNumber.ACCESS)
        writes: list[tuple[str, Item, int, int]] = []  # name, item, target address, value
        a = address
        while a < end:
            if 224 <= a < 252:
                target = self._indirect_target(a)
                entry = self._items_at.get(target)
                if entry is None or entry[1].size != 1:
                    # multi-byte targets through indirect data: write byte-wise into memory
                    if not 0 <= target < MEMORY_SIZE:
                        return self.error_byte(p2.ErrorNumber.ACCESS)
                    writes.append(("", Item(target, 1, "RW"), target, data[a - address]))
                    a += 1
                    continue
            entry = self._items_at.get(a)
            if entry is None:
                return self.error_byte(p2.ErrorNumber.ACCESS)
            name, item = entry
            if a + item.size > end:
                return self.error_byte(p2.ErrorNumber.DATA_LENGTH)
            if item.access != "RW":
                return self.error_byte(p2.ErrorNumber.ACCESS)
            if item.eeprom and self.torque_enabled:
                return self.error_byte(p2.ErrorNumber.ACCESS)  # ROM lock
            raw = data[a - address : a - address + item.size]
            value = int.from_bytes(raw, "little", signed=item.signed)
            number = self._check(name, value)
            if number:
                return self.error_byte(number)
            writes.append((name, item, item.address, value))
            a += item.size
        for name, item, target, value in writes:
            if name == "torque_enable" and value and self.hardware_error:
                return self.error_byte(p2.ErrorNumber.RESULT_FAIL)
            if name == "torque_enable" and value and not self.torque_enabled:
                # the servo holds where it is: Goal Position takes Present Position
                self._set("goal_position", self.get("present_position"))
            self.mem[target : target + item.size] = int(value).to_bytes(
                item.size, "little", signed=item.signed
            )
        if address < 224 and end > 168:
            self._update_indirect()
        return self.error_byte()

    def _check(self, name: str, value: int) -> int:
        if name == "operating_mode" and value not in self.model.operating_modes.values():
            return p2.ErrorNumber.DATA_RANGE
        if name == "baud_rate" and value not in self.model.baud_rates.values():
            return p2.ErrorNumber.DATA_RANGE
        if name == "id" and not 0 <= value <= p2.MAX_ID:
            return p2.ErrorNumber.DATA_RANGE
        if name in ("torque_enable", "led") and value not in (0, 1):
            return p2.ErrorNumber.DATA_RANGE
        lo, hi = self.get("min_position_limit"), self.get("max_position_limit")
        position_mode = self.get("operating_mode") == 3
        if name == "goal_position" and position_mode and not lo <= value <= hi:
            return p2.ErrorNumber.DATA_LIMIT
        if name == "profile_velocity" and not 0 <= value <= 32767:
            return p2.ErrorNumber.DATA_RANGE
        return 0

    def raise_hardware_error(self, bits: int) -> None:
        self.hardware_error |= bits
        if bits & self.get("shutdown"):
            self.mem[64] = 0  # torque off

    def reboot(self) -> None:
        self.reset_ram()

    @property
    def baud(self) -> int:
        """[baud] the line rate its Baud Rate item selects."""
        value = self.get("baud_rate")
        return next(b for b, v in self.model.baud_rates.items() if v == value)

    # --- physics link -------------------------------------------------------------------------
    def goal_counts(self) -> int:
        return self.get("goal_position")

    def set_present(self, counts: int, velocity_counts: int = 0) -> None:
        self._set("present_position", counts)
        self._set("present_velocity", velocity_counts)
        self._set("position_trajectory", counts)
        tick = (self.get("realtime_tick") + 1) % 32768
        self._set("realtime_tick", tick)


class ServoBusEmulator(ServingThread):
    """Servos on a pty, served by a thread. ``port`` is the path a driver opens."""

    thread_name = "servo-bus-emulator"

    def __init__(
        self,
        servos: Mapping[int, str],
        faults: ServoFaults | None = None,
        *,
        check_baud: bool = False,
        bauds: Mapping[int, int] | None = None,
        link: str | None = None,
    ):
        """servos: id -> model name (e.g. ``{1: "XM430-W350", ...}``).

        link: a stable path (symlink) to the pty to give drivers as ``port`` (see
        :class:`~.pty.PtyPair`); None: the pty's own path.

        check_baud: a servo hears only packets sent at its own Baud Rate (the line rate the
        driver set on the pty), as on a real bus; off, every servo answers at any rate.
        bauds: id -> initial line rate [baud] (default: the factory 57600).
        """
        for model_name in servos.values():
            if model_name not in MODELS:
                raise DriverConfigError(
                    "servo_model", f"{model_name!r}; choose one of {sorted(MODELS)}"
                )
        self.servos = {i: EmulatedServo(i, MODELS[m]) for i, m in servos.items()}
        for i, baud in (bauds or {}).items():
            rates = self.servos[i].model.baud_rates
            if baud not in rates:
                raise DriverConfigError("bauds", f"id {i}: {baud} is not one of {list(rates)}")
            self.servos[i]._set("baud_rate", rates[baud])
        self.check_baud = check_baud
        self.faults = faults or ServoFaults()
        self.lock = threading.Lock()  # guards servo memory against the physics thread
        self._pty = PtyPair(link)
        self.port = self._pty.path
        self.pty_path = self._pty.pty_path
        self._reader = p2.PacketReader()
        super().__init__()
        self.received = 0  # instruction packets received (incl. dropped)
        self.log: collections.deque[bytes] = collections.deque(maxlen=256)  # raw packets in
        self.dropped = 0
        self.corrupted = 0
        self.bad_packets = 0

    def stop(self) -> None:
        super().stop()
        self._pty.close()

    def raise_hardware_error(self, device_id: int, bits: int) -> None:
        with self.lock:
            self.servos[device_id].raise_hardware_error(bits)

    # --- serving ------------------------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.is_set():
            data = self._pty.read_available(4096)
            if not data:
                continue
            self._reader.feed(data)
            while True:
                try:
                    raw = self._reader.next_packet()
                except p2.ProtocolError:
                    self.bad_packets += 1
                    continue
                if raw is None:
                    break
                self._handle_raw(raw)

    def _handle_raw(self, raw: bytes) -> None:
        self.received += 1
        if self.faults.take_corrupt_request():
            raw = self.faults.corrupt(raw)  # noise on the wire: the CRC check below fails
        self.log.append(raw)
        try:
            packet = p2.decode(raw, status=False)
        except p2.CrcError:
            self.bad_packets += 1
            # A servo that recognises its id answers a CRC error; a broadcast gets no answer.
            device_id = raw[4]
            if device_id in self.servos:
                with self.lock:
                    err = self.servos[device_id].error_byte(p2.ErrorNumber.CRC)
                self._reply(device_id, err)
            return
        except p2.ProtocolError:
            self.bad_packets += 1
            return
        for h in self.faults.hardware_error.items():
            device_id, bits = h
            servo = self.servos.get(device_id)
            if servo is not None and (servo.hardware_error & bits) != bits:
                with self.lock:
                    servo.raise_hardware_error(bits)
        if self.faults.take_drop():
            self.dropped += 1
            return
        if self.faults.latency > 0:
            time.sleep(self.faults.latency)
        self._dispatch(packet)

    def line_baud(self) -> int | None:
        """[baud] the rate the driver set on the pty (None: unknown)."""
        try:
            attrs = termios.tcgetattr(self._pty.master)
        except (termios.error, OSError):
            return None
        speed = attrs[5]
        if speed == getattr(termios, "BOTHER", 0o010000):  # a custom rate: ask termios2
            try:
                buf = fcntl.ioctl(self._pty.master, _TCGETS2, bytes(44))
            except OSError:
                return None
            return struct.unpack_from("I", buf, 40)[0]
        return _SPEEDS.get(speed)

    def _listening(self) -> dict[int, EmulatedServo]:
        """The servos that hear the line now: all of them, or those at the line's baud."""
        if not self.check_baud:
            return self.servos
        baud = self.line_baud()
        if baud is None:
            return self.servos
        return {i: s for i, s in self.servos.items() if s.baud == baud}

    def _dispatch(self, packet: p2.Packet) -> None:
        inst, params, target = packet.instruction, packet.params, packet.id
        servos = self._listening()
        servo = servos.get(target)
        if inst == p2.Instruction.PING:
            ids = sorted(servos) if target == p2.BROADCAST_ID else [target] if servo else []
            for i in ids:
                s = servos[i]
                payload = p2.u16(s.model.number) + bytes([FIRMWARE_VERSION])
                self._reply(i, s.error_byte(), payload)
            return
        if inst == p2.Instruction.SYNC_READ:
            if target != p2.BROADCAST_ID or len(params) < 5:
                return
            address = params[0] | params[1] << 8
            size = params[2] | params[3] << 8
            for i in params[4:]:
                s = servos.get(i)
                if s is None:
                    continue  # the chain waits for it, then the rest answer late: not modelled
                with self.lock:
                    err, data = s.handle_read(address, size)
                self._reply(i, err, data)
            return
        if inst == p2.Instruction.SYNC_WRITE:
            if target != p2.BROADCAST_ID or len(params) < 5:
                return
            address = params[0] | params[1] << 8
            size = params[2] | params[3] << 8
            body = params[4:]
            if size == 0 or len(body) % (size + 1):
                return
            with self.lock:
                for k in range(0, len(body), size + 1):
                    s = servos.get(body[k])
                    if s is not None:
                        s.handle_write(address, body[k + 1 : k + 1 + size])
            return
        if servo is None:
            return  # not on this bus (or a broadcast we do not answer)
        if inst == p2.Instruction.READ:
            if len(params) != 4:
                self._reply(target, servo.error_byte(p2.ErrorNumber.DATA_LENGTH))
                return
            with self.lock:
                err, data = servo.handle_read(
                    params[0] | params[1] << 8, params[2] | params[3] << 8
                )
            self._reply(target, err, data)
        elif inst == p2.Instruction.WRITE:
            if len(params) < 3:
                self._reply(target, servo.error_byte(p2.ErrorNumber.DATA_LENGTH))
                return
            with self.lock:
                err = servo.handle_write(params[0] | params[1] << 8, params[2:])
            self._reply(target, err)
            new_id = servo.get("id")
            if new_id != target:  # the ID item changed: the servo answers to its new id
                with self.lock:
                    del self.servos[target]
                    servo.id = new_id
                    self.servos[new_id] = servo
        elif inst == p2.Instruction.REBOOT:
            self._reply(target, servo.error_byte())
            with self.lock:
                servo.reboot()
        else:
            self._reply(target, servo.error_byte(p2.ErrorNumber.INSTRUCTION))

    def _reply(self, device_id: int, error: int, params: bytes = b"", delay: bool = True) -> None:
        servo = self.servos.get(device_id)
        if servo is None:
            return
        if delay:
            wait = servo.get("return_delay_time") * servo.model.return_delay_unit
            if wait > 0:
                _sleep(wait)
        packet = p2.encode_status(device_id, error, params)
        if self.faults.take_corrupt():
            self.corrupted += 1
            packet = self.faults.corrupt(packet)
        self._pty.write_all(packet)


_TCGETS2 = 0x802C542A  # Linux ioctl: struct termios2, whose c_ospeed (offset 40) is the rate
_SPEEDS = {
    getattr(termios, f"B{b}"): b
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
              1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
    if hasattr(termios, f"B{b}")
}  # fmt: skip


def _sleep(seconds: float) -> None:
    """Sleep short intervals accurately (``time.sleep`` overshoots by ~100 us here)."""
    end = time.perf_counter() + seconds
    if seconds > 0.0003:
        time.sleep(seconds - 0.0002)
    while time.perf_counter() < end:
        pass
