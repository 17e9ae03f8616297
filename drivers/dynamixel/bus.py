"""``ServoBus``: Protocol 2.0 transactions on a serial port (pyserial), with retries inside a
time budget.

Each transaction (ping, read, write, sync read, reboot) is sent, answered and checked; a timeout,
CRC or length error (and a servo reporting a CRC error in the instruction it got) is retried
while the budget lasts and then raised as :class:`DriverTimeout` (nothing arrived in time) or
:class:`CorruptReply` (bytes arrived but none valid in time: a timeout and a bus fault at once).
A caller with a deadline of its own (the control tick) passes it: no attempt waits past it, and
a retry starts only while its wire time and half an attempt's ``timeout`` are left before it. A
status packet whose error number is set otherwise raises :class:`ServoError` at once: the servo
understood and refused, so retrying would not help. The hardware-alert bit is not an error of
the transaction: it is recorded in :attr:`ServoBus.alerts` for the caller to decode and report.

Every OS error of the port (open, read, write, close) is a :class:`DeviceNotConnected`, and so is
a port that reports data and returns none (a hung-up tty: the adapter was unplugged).

Sync write has no reply (broadcast), so the bus cannot know whether it arrived; the hardware
driver reads the goal back in the next tick's sync read to find out.
"""

from __future__ import annotations

import contextlib
import os
import select
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NoReturn

from ..devlock import DeviceLock
from ..errors import BusFault, DeviceNotConnected, DriverConfigError, DriverTimeout
from . import protocol2 as p2
from .tables import Item

BITS_PER_BYTE = 10  # 8N1


class CorruptReply(DriverTimeout, BusFault):
    """Replies came, but none valid (CRC, length or framing errors) within the time allowed:
    as transient as a timeout (retried, counted), and a bus fault."""


class ServoError(BusFault):
    """A servo answered with an error number in its status packet. With the hardware alert
    set, the message says how to recover (the alert latches until a reboot)."""

    def __init__(self, device_id: int, error: p2.StatusError, what: str, port: str = "PORT"):
        self.device_id = device_id
        self.error = error
        text = f"servo {device_id}: {what}: {error.describe()}"
        if error.alert:
            where = f"--port {port} --id {device_id}"
            text += (
                f"; the servo has latched a hardware error: read it with `seagrip servo status "
                f"{where}`, remove its cause, then clear it with `seagrip servo reboot {where}` "
                "or a power cycle (docs/hardware.md)"
            )
        super().__init__(text)


@dataclass
class BusStats:
    """Counters since the bus was opened."""

    transactions: int = 0
    retries: int = 0
    timeouts: int = 0  # attempts that ran out of time
    corrupt: int = 0  # attempts that got CRC, length or framing errors
    crc_errors: int = 0  # ... of which CRC errors (a reply's, or one a servo reported)
    failures: int = 0  # transactions that raised after their retries
    skipped_bytes: int = 0  # garbage discarded while looking for headers
    unexpected: int = 0  # packets from ids that were not asked (or echoes)
    last_failure: str = ""


@dataclass
class _Attempt:
    kind: str  # "timeout" | "corrupt"
    message: str


def _check_shapes(
    replies: dict[int, p2.Packet], reply_params: int | None, got: dict, what: str, port: str
) -> None:
    """Raise the transient error of a status the servo answered corrupted (a CRC error in
    our request, a wrong parameter count), dropping it from ``got`` so a retry waits for a
    well-formed one; a wrong count with an error number set is that servo's error."""
    for device_id, reply in list(replies.items()):
        err = reply.status_error
        if err.number == p2.ErrorNumber.CRC:
            got.pop(device_id, None)
            raise p2.CrcError(f"servo {device_id} reports a CRC error in the request")
        if reply_params is not None and len(reply.params) != reply_params:
            if err.number:
                raise ServoError(device_id, err, what, port)
            got.pop(device_id, None)
            raise p2.LengthError(
                f"status from id {device_id}: {len(reply.params)} parameter bytes, "
                f"expected {reply_params}"
            )


@dataclass
class ServoBus:
    """A Protocol 2.0 bus on ``port`` (a device path such as ``/dev/ttyUSB0`` or a pty).

    timeout: time one attempt waits for its answer, on top of the wire time [s]
    retries: extra attempts after a failed one
    budget: longest a transaction may take, retries included [s]
    """

    port: str
    baudrate: int = 4_000_000
    timeout: float = 0.001
    retries: int = 2
    budget: float = 0.004
    low_latency: bool = True
    stats: BusStats = field(default_factory=BusStats)
    alerts: set[int] = field(default_factory=set)  # ids whose last status had the alert bit

    def __post_init__(self) -> None:
        if self.baudrate <= 0:
            raise DriverConfigError("baud", f"must be positive, got {self.baudrate}")
        if self.timeout <= 0 or self.budget <= 0:
            raise DriverConfigError("timeout", "timeout and budget must be positive")
        if self.retries < 0:
            raise DriverConfigError("retries", f"must be >= 0, got {self.retries}")
        self._serial = None
        self._fd = -1
        self.lock = DeviceLock.for_port(f"servo bus {self.port}", self.port, "serial")
        self._reader = p2.PacketReader()
        self.low_latency_active = False

    # --- lifecycle ----------------------------------------------------------------------------
    def open(self) -> None:
        """Lock the port (:class:`~seagrip.drivers.devlock.DeviceBusy` if another process
        holds it; nothing is sent) and open it."""
        import serial  # pyserial; imported here so the codec works without it

        self.lock.acquire()
        try:
            self._serial = serial.Serial(self.port, self.baudrate, timeout=0)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.lock.release()
            raise DeviceNotConnected(f"port {self.port!r}: {exc}") from exc
        if self.low_latency:
            # FTDI adapters (U2D2) buffer 16 ms by default; ptys do not support the ioctl.
            try:
                self._serial.set_low_latency_mode(True)
                self.low_latency_active = True
            except (ValueError, OSError, AttributeError):
                self.low_latency_active = False
        try:
            self._fd = self._serial.fileno()
        except (OSError, ValueError) as exc:
            self._serial = None
            self.lock.release()
            raise DeviceNotConnected(f"port {self.port!r}: {exc}") from exc
        self._reader.clear()

    def set_baudrate(self, baudrate: int) -> None:
        """Switch the port to ``baudrate`` [baud] (at once when open)."""
        if baudrate <= 0:
            raise DriverConfigError("baud", f"must be positive, got {baudrate}")
        if self._serial is not None:
            try:
                self._serial.baudrate = baudrate
            except (ValueError, OSError) as exc:
                raise DriverConfigError("baud", f"{baudrate}: {exc}") from None
            self._reader.clear()
        self.baudrate = baudrate

    def close(self) -> None:
        """Close the port; :class:`DeviceNotConnected` if the OS reports an error (the port is
        released all the same)."""
        if self._serial is not None:
            serial_port, self._serial, self._fd = self._serial, None, -1
            try:
                serial_port.close()
            except (OSError, ValueError) as exc:  # pyserial's SerialException is an OSError
                raise DeviceNotConnected(f"servo bus {self.port!r}: close: {exc}") from exc
            finally:
                self.lock.release()

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def __enter__(self) -> ServoBus:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def relaxed(self, timeout: float = 0.05, budget: float = 0.25) -> Iterator[None]:
        """Longer time limits for transactions outside the control loop (setup, torque off)."""
        saved = self.timeout, self.budget
        self.timeout, self.budget = max(timeout, self.timeout), max(budget, self.budget)
        try:
            yield
        finally:
            self.timeout, self.budget = saved

    # --- timing -------------------------------------------------------------------------------
    def wire_time(self, n_bytes: int) -> float:
        """[s] time ``n_bytes`` take on the wire at the bus baud rate."""
        return n_bytes * BITS_PER_BYTE / self.baudrate

    # --- raw I/O ------------------------------------------------------------------------------
    def _read_ready(self) -> bytes:
        """What is waiting on the port, which select() reported readable: b"" if nothing after
        all; :class:`DeviceNotConnected` for an OS error or a hang-up (readable, yet no data)."""
        try:
            data = os.read(self._fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            raise DeviceNotConnected(f"servo bus {self.port!r}: {exc}") from exc
        if not data:
            raise DeviceNotConnected(
                f"servo bus {self.port!r}: hung up (readable but no data: the adapter was "
                "unplugged or lost power)"
            )
        return data

    def _select(self, timeout: float) -> bool:
        """The port has something to read within ``timeout`` [s]."""
        if self._fd < 0:
            raise DeviceNotConnected(f"servo bus {self.port!r} is not open")
        try:
            ready, _, _ = select.select([self._fd], [], [], timeout)
        except (OSError, ValueError) as exc:
            raise DeviceNotConnected(f"servo bus {self.port!r}: {exc}") from exc
        return bool(ready)

    def _send(self, packet: bytes, drain: bool = True) -> None:
        if self._fd < 0:
            raise DeviceNotConnected(f"servo bus {self.port!r} is not open")
        if drain:
            # Drop whatever a late answer to an earlier transaction left behind.
            self._drain()
        view = memoryview(packet)
        while view:
            try:
                n = os.write(self._fd, view)
            except BlockingIOError:
                select.select([], [self._fd], [], 0.001)
                continue
            except OSError as exc:
                raise DeviceNotConnected(f"servo bus {self.port!r}: {exc}") from exc
            view = view[n:]

    def _drain(self) -> None:
        self._reader.clear()
        while self._select(0) and self._read_ready():
            pass

    def _collect_fixed(
        self, ids: Sequence[int], size: int, deadline: float
    ) -> dict[int, p2.Packet] | None:
        """Fast path for the common case: ``len(ids)`` unstuffed status packets of ``size``
        parameter bytes, back to back, in order. Returns None (the bytes go to the general
        framer) as soon as anything differs: stuffing, an error packet, noise, a missing reply.
        """
        n = 11 + size
        expected = n * len(ids)
        buf = bytearray()
        last_look = False
        while len(buf) < expected:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                if last_look:
                    break
                last_look, remaining = True, 0.0  # see _collect
            if self._select(remaining):
                buf += self._read_ready()
        if len(buf) != expected:
            self._reader.feed(buf)
            return None
        out: dict[int, p2.Packet] = {}
        length_field = bytes([(n - 7) & 0xFF, (n - 7) >> 8, p2.Instruction.STATUS])
        for k, device_id in enumerate(ids):
            chunk = buf[k * n : (k + 1) * n]
            if (
                chunk[:4] != p2.HEADER
                or chunk[4] != device_id
                or chunk[5:8] != length_field
                or p2.crc16(chunk[:-2]) != chunk[-2] | chunk[-1] << 8
                or b"\xff\xff\xfd\xfd" in chunk[7:-2]
            ):
                self._reader.feed(buf)
                return None
            out[device_id] = p2.Packet(
                device_id, p2.Instruction.STATUS, bytes(chunk[9:-2]), chunk[8]
            )
        return out

    def _collect(
        self, ids: Sequence[int], deadline: float, got: dict[int, p2.Packet]
    ) -> dict[int, p2.Packet]:
        """Status packets from each of ``ids`` (any order) into ``got``, until ``deadline``."""
        reader = self._reader
        last_look = False
        while len(got) < len(ids):
            raw = reader.next_packet()
            if raw is None:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    if last_look:
                        missing = [i for i in ids if i not in got]
                        raise _AttemptFailed("timeout", f"no status from id(s) {missing}")
                    # One more look before giving up: if this process was descheduled past
                    # the deadline, the answer may be waiting already.
                    last_look, remaining = True, 0.0
                if self._select(remaining):
                    reader.feed(self._read_ready())
                continue
            packet = p2.decode(raw)
            if packet.error is None or packet.id not in ids or packet.id in got:
                self.stats.unexpected += 1  # an echo, a stray or a duplicate
                continue
            got[packet.id] = packet
        return got

    def _transact(
        self,
        packet: bytes,
        ids: Sequence[int],
        reply_params: int | None,
        what: str,
        deadline: float | None = None,
    ) -> dict[int, p2.Packet]:
        """Send ``packet`` and collect one status from each id, retrying within the budget.

        reply_params: expected parameter count of each status (None: any)
        deadline: ``time.perf_counter()`` by which the transaction must be over, retries
        included (the caller's, e.g. the control tick's); None: the budget alone
        """
        self.stats.transactions += 1
        start = time.perf_counter()
        end = start + self.budget
        hard = deadline is not None
        if hard and deadline < end:
            end = deadline
        reply_bytes = len(ids) * (11 + (reply_params or 0))
        wire = self.wire_time(len(packet) + reply_bytes)
        attempt_time = self.timeout + wire
        last: _Attempt | None = None
        attempts = 0
        got: dict[int, p2.Packet] = {}  # statuses so far, kept across the attempts
        for attempt in range(self.retries + 1):
            now = time.perf_counter()
            if attempt and (now >= end or (hard and end - now < wire + self.timeout / 2)):
                break  # no time left for another attempt to be answered
            if attempt:
                self.stats.retries += 1
            attempts += 1
            # A retry keeps what has arrived: a late answer to the previous attempt of this
            # same transaction is as good as the answer to the retry (same request, no write in
            # between), and waiting for either keeps a slow bus from failing every attempt.
            self._send(packet, drain=attempt == 0)
            if hard:
                attempt_end = min(now + attempt_time, end)
            else:  # the last attempt may overrun the budget by half an attempt
                attempt_end = min(now + attempt_time, max(end, now + attempt_time * 0.5))
            try:
                replies = None
                if reply_params is not None and attempt == 0:
                    replies = self._collect_fixed(ids, reply_params, attempt_end)
                if replies is None:
                    replies = self._collect(ids, attempt_end, got)
                _check_shapes(replies, reply_params, got, what, self.port)
            except _AttemptFailed as exc:
                self.stats.timeouts += 1
                last = _Attempt("timeout", str(exc))
                continue
            except p2.ProtocolError as exc:
                self.stats.corrupt += 1
                if isinstance(exc, p2.CrcError):
                    self.stats.crc_errors += 1
                last = _Attempt("corrupt", str(exc))
                continue
            finally:
                self.stats.skipped_bytes += self._reader.skipped
                self._reader.skipped = 0
            self._note_statuses(replies, what)
            return replies
        assert last is not None  # the first attempt always runs
        self._fail(last, f"{what}: {last.message} after {attempts} attempt(s)", start)

    def _note_statuses(self, replies: dict[int, p2.Packet], what: str) -> None:
        """Track each servo's alert bit; raise :class:`ServoError` for a status error."""
        for device_id, reply in replies.items():
            err = reply.status_error
            if err.alert:
                self.alerts.add(device_id)
            else:
                self.alerts.discard(device_id)
            if err.number:
                raise ServoError(device_id, err, what, self.port)

    def _fail(self, last: _Attempt, message: str, start: float) -> NoReturn:
        """Count a failed transaction and raise its typed error (timeout or corrupt)."""
        self.stats.failures += 1
        message = f"{message} in {(time.perf_counter() - start) * 1e3:.2f} ms"
        self.stats.last_failure = message
        if last.kind == "timeout":
            raise DriverTimeout(message)
        raise CorruptReply(message)

    # --- instructions -------------------------------------------------------------------------
    def ping(self, device_id: int) -> tuple[int, int]:
        """(model number, firmware version) of servo ``device_id``."""
        reply = self._transact(p2.ping(device_id), [device_id], 3, f"ping id {device_id}")
        params = reply[device_id].params
        return params[0] | (params[1] << 8), params[2]

    def broadcast_ping(self, window: float) -> dict[int, tuple[int, int, bool]]:
        """Every servo that answers a broadcast ping within ``window`` [s]: id -> (model number,
        firmware version, hardware alert). Servos answer one after the other (by id), so the
        whole window is waited; a corrupt answer is skipped (and counted)."""
        self.stats.transactions += 1
        self._send(p2.ping(p2.BROADCAST_ID))
        found: dict[int, tuple[int, int, bool]] = {}
        deadline = time.perf_counter() + window
        while True:
            try:
                raw = self._reader.next_packet()
            except p2.ProtocolError:
                self.stats.corrupt += 1
                continue
            if raw is None:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    return found
                if self._select(remaining):
                    self._reader.feed(self._read_ready())
                continue
            try:
                packet = p2.decode(raw)
            except p2.ProtocolError:
                self.stats.corrupt += 1
                continue
            if packet.error is None or len(packet.params) != 3:
                self.stats.unexpected += 1
                continue
            params = packet.params
            alert = packet.status_error.alert
            found[packet.id] = (params[0] | params[1] << 8, params[2], alert)

    def read(self, device_id: int, address: int, size: int, deadline: float | None = None) -> bytes:
        """``size`` bytes of servo ``device_id``'s control table from ``address``; ``deadline``:
        see :meth:`_transact`."""
        packet = p2.read(device_id, address, size)
        what = f"read id {device_id} @{address}"
        return self._transact(packet, [device_id], size, what, deadline)[device_id].params

    def write(self, device_id: int, address: int, data: bytes) -> None:
        packet = p2.write(device_id, address, data)
        self._transact(packet, [device_id], 0, f"write id {device_id} @{address}")

    def reboot(self, device_id: int) -> None:
        self._transact(p2.reboot(device_id), [device_id], 0, f"reboot id {device_id}")

    def sync_read(
        self, address: int, size: int, ids: Sequence[int], deadline: float | None = None
    ) -> dict[int, bytes]:
        """``size`` bytes from ``address`` of each servo of ``ids``, in one transaction;
        ``deadline``: ``time.perf_counter()`` by which it must be over, retries included."""
        packet = p2.sync_read(address, size, ids)
        what = f"sync read @{address} ids {list(ids)}"
        replies = self._transact(packet, ids, size, what, deadline)
        return {i: replies[i].params for i in ids}

    def sync_write(self, address: int, size: int, data: Mapping[int, bytes]) -> None:
        """Broadcast; no servo answers, so nothing is checked here."""
        self.stats.transactions += 1
        self._send(p2.sync_write(address, size, data))

    # --- by control-table item ----------------------------------------------------------------
    def read_item(self, device_id: int, item: Item, deadline: float | None = None) -> int:
        data = self.read(device_id, item.address, item.size, deadline)
        return int.from_bytes(data, "little", signed=item.signed)

    def write_item(self, device_id: int, item: Item, value: int) -> None:
        if item.access != "RW":
            raise DriverConfigError("item", f"the item at address {item.address} is read-only")
        self.write(
            device_id, item.address, int(value).to_bytes(item.size, "little", signed=item.signed)
        )


class _AttemptFailed(Exception):
    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)
