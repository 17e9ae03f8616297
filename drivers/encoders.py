"""Pulley encoders on CAN (python-can, any interface: socketcan, slcan, virtual, ...).

The encoder board reads one 14-bit absolute magnetic encoder per SEA pulley and sends one
classic CAN frame per encoder, free-running at its sample rate (1 kHz by default). Frame layout:

=========  ===========================================================================
CAN id     11-bit standard id ``base_id + encoder_id`` (default ``0x280 + n``, n = 0..15)
DLC        4
byte 0     angle bits 7..0
byte 1     bits 5..0: angle bits 13..8; bits 7..6: reserved, 0
byte 2     status bits (below); 0 = healthy
byte 3     rolling sequence counter, +1 per frame of that encoder, wraps 255 -> 0
=========  ===========================================================================

Status bits: bit 0 magnet too weak, bit 1 magnet too strong, bit 2 sensor error (CORDIC
overflow or SPI parity), bit 3 board restarted (set in the first frames after power-up);
bits 7..4 reserved, 0. The angle counts 0..16383 per turn, increasing with the pulley's
positive direction after the mounting sign of the calibration is applied.

:class:`EncoderReader` drains the bus each tick, keeps the newest frame per encoder, unwraps
turns, applies the calibration (zero offset in counts and sign) and flags encoders whose
newest frame is older than ``stale_after`` (stalled or missing), repeated sequence numbers
(a board that stopped sampling) and sequence gaps (lost frames).
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from .devlock import DeviceLock
from .errors import BusFault, DeviceNotConnected, DriverConfigError

COUNTS_PER_REV = 16384
ANGLE_MASK = 0x3FFF
DEFAULT_BASE_ID = 0x280
FRAME_DLC = 4
MAX_ENCODER_ID = 15

STATUS_MAGNET_WEAK = 0x01
STATUS_MAGNET_STRONG = 0x02
STATUS_SENSOR_ERROR = 0x04
STATUS_BOARD_RESTART = 0x08
STATUS_TEXT = {
    STATUS_MAGNET_WEAK: "magnet too weak",
    STATUS_MAGNET_STRONG: "magnet too strong",
    STATUS_SENSOR_ERROR: "sensor error",
    STATUS_BOARD_RESTART: "board restarted",
}
STATUS_RESERVED = 0xF0


class FrameError(BusFault):
    """A CAN frame in the encoder id range that does not follow the layout."""


class EncoderFrame(NamedTuple):
    encoder_id: int  # 0..15
    angle: int  # [counts] 0..16383
    status: int  # status bits
    seq: int  # 0..255


def describe_status(status: int) -> str:
    names = [text for bit, text in STATUS_TEXT.items() if status & bit]
    if status & STATUS_RESERVED:
        names.append(f"reserved bits 0x{status & STATUS_RESERVED:02X}")
    return ", ".join(names) or "ok"


def pack_frame(frame: EncoderFrame, base_id: int = DEFAULT_BASE_ID) -> tuple[int, bytes]:
    """(arbitration id, 4 data bytes) of one encoder frame."""
    if not 0 <= frame.encoder_id <= MAX_ENCODER_ID:
        raise DriverConfigError("encoder_id", f"{frame.encoder_id} outside 0..{MAX_ENCODER_ID}")
    if not 0 <= frame.angle <= ANGLE_MASK:
        raise DriverConfigError("angle", f"{frame.angle} outside 0..{ANGLE_MASK}")
    if not 0 <= frame.status <= 0xFF or not 0 <= frame.seq <= 0xFF:
        raise DriverConfigError("status", "status and seq are single bytes")
    data = bytes([frame.angle & 0xFF, frame.angle >> 8, frame.status, frame.seq])
    return base_id + frame.encoder_id, data


def unpack_frame(arbitration_id: int, data: bytes, base_id: int = DEFAULT_BASE_ID) -> EncoderFrame:
    """Decode one frame; raises :class:`FrameError` naming the bad field."""
    encoder_id = arbitration_id - base_id
    if not 0 <= encoder_id <= MAX_ENCODER_ID:
        raise FrameError(f"can id 0x{arbitration_id:03X}: not an encoder id")
    if len(data) != FRAME_DLC:
        raise FrameError(f"encoder {encoder_id}: dlc {len(data)}, expected {FRAME_DLC}")
    if data[1] & 0xC0:
        raise FrameError(
            f"encoder {encoder_id}: reserved angle bits set in byte 1 (0x{data[1]:02X})"
        )
    angle = data[0] | ((data[1] & 0x3F) << 8)
    return EncoderFrame(encoder_id, angle, data[2], data[3])


@dataclass(frozen=True)
class EncoderCalibration:
    """Mounting of one pulley encoder: ``angle = sign * (counts - zero) * 2 pi / 16384``."""

    zero: float = 0.0  # [counts] raw reading at pulley angle 0
    sign: int = 1  # +1 or -1


@dataclass
class _Track:
    """What the reader knows about one encoder."""

    unwrapped: float | None = None  # [counts] raw reading with turns added
    last_raw: int = 0
    last_seq: int | None = None
    last_rx: float = -math.inf  # [s] host monotonic time of the newest fresh frame
    status: int = 0
    frames: int = 0
    gaps: int = 0  # frames missed (sum of sequence gaps)
    repeats: int = 0  # frames with an unchanged sequence number
    pending_gap: int = 0  # missed frames since the last reading


class EncoderReading(NamedTuple):
    angles: tuple[float, ...]  # [rad] calibrated pulley angles (nan where never received)
    stale: tuple[bool, ...]
    faults: tuple[str, ...]


class EncoderReader:
    """Reads the encoder board through a python-can bus.

    encoder_ids: board-side encoder number of each channel, in the driver's order
    names: label of each channel in fault messages (e.g. the joint names)
    stale_after: a channel whose newest frame is older than this is stale [s]
    bus_kwargs: extra keyword arguments for ``can.Bus`` (``sleep_after_open`` for slcan, ...)
    """

    def __init__(
        self,
        interface: str,
        channel: str,
        encoder_ids: Sequence[int],
        *,
        names: Sequence[str] | None = None,
        bitrate: int = 1_000_000,
        base_id: int = DEFAULT_BASE_ID,
        stale_after: float = 0.005,
        calibration: Sequence[EncoderCalibration] | None = None,
        bus_kwargs: Mapping[str, Any] | None = None,
    ):
        ids = list(encoder_ids)
        if len(set(ids)) != len(ids):
            raise DriverConfigError("encoder_ids", f"duplicate ids in {ids}")
        for i in ids:
            if not 0 <= int(i) <= MAX_ENCODER_ID:
                raise DriverConfigError("encoder_ids", f"{i} outside 0..{MAX_ENCODER_ID}")
        if stale_after <= 0:
            raise DriverConfigError("stale_after", f"must be positive, got {stale_after}")
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self.base_id = base_id
        self.encoder_ids = [int(i) for i in ids]
        self.names = list(names) if names is not None else [f"enc{i}" for i in ids]
        self.stale_after = stale_after
        self.calibration = list(calibration or [EncoderCalibration()] * len(ids))
        if len(self.calibration) != len(ids):
            raise DriverConfigError("calibration", "one entry per encoder id")
        self.bus_kwargs = dict(bus_kwargs or {})
        self._index = {eid: k for k, eid in enumerate(self.encoder_ids)}
        self._tracks = [_Track() for _ in ids]
        self._bus = None
        self.lock = DeviceLock.for_can(interface, channel)  # None: no lock (virtual)
        self.bad_frames = 0
        self.last_bad_frame = ""

    # --- lifecycle ----------------------------------------------------------------------------
    def lock_channel(self) -> None:
        """Take the channel's lock (:class:`~seagrip.drivers.devlock.DeviceBusy` if another
        process holds it) without opening it; :meth:`open` takes it too."""
        if self.lock is not None:
            self.lock.acquire()

    def open(self) -> None:
        """Lock the channel, then open it (an slcan adapter gets its set-up commands)."""
        import can

        self.lock_channel()
        kwargs = dict(self.bus_kwargs)
        buffered = kwargs.pop("buffered", True)
        if self.interface == "slcan":
            kwargs.setdefault("sleep_after_open", 0.0)  # default waits 2 s
        filters = [{"can_id": self.base_id, "can_mask": 0x7F0, "extended": False}]
        try:
            if self.interface == "slcan" and buffered:
                # slcan adapters do not filter: python-can would only filter in Python, and
                # poll() checks the ids anyway
                self._bus = make_buffered_slcan(
                    channel=self.channel, bitrate=self.bitrate, **kwargs
                )
            else:
                self._bus = can.Bus(
                    interface=self.interface,
                    channel=self.channel,
                    bitrate=self.bitrate,
                    can_filters=filters,
                    **kwargs,
                )
        except (can.CanError, OSError, ValueError) as exc:
            self._unlock()
            raise DeviceNotConnected(f"CAN {self.interface}:{self.channel}: {exc}") from exc
        self._tracks = [_Track() for _ in self.encoder_ids]

    def close(self) -> None:
        """Shut the CAN bus down; :class:`DeviceNotConnected` if that fails (an adapter that
        went away): the reader is closed all the same."""
        if self._bus is not None:
            import can

            bus, self._bus = self._bus, None
            try:
                bus.shutdown()
            except (can.CanError, OSError, ValueError) as exc:
                raise DeviceNotConnected(
                    f"CAN {self.interface}:{self.channel}: close: {exc}"
                ) from exc
            finally:
                self._unlock()
        else:
            self._unlock()

    def _unlock(self) -> None:
        if self.lock is not None:
            self.lock.release()

    @property
    def is_open(self) -> bool:
        return self._bus is not None

    # --- I/O ----------------------------------------------------------------------------------
    def poll(self, now: float | None = None) -> int:
        """Take every frame waiting on the bus; returns how many encoder frames were used.

        now: reception time to stamp the frames with [s] (default: the monotonic clock as each
        frame is taken)
        """
        if self._bus is None:
            raise DeviceNotConnected("encoder bus is not open")
        import can

        used = 0
        clock = time.monotonic
        while True:
            try:
                msg = self._bus.recv(timeout=0)
            except OSError as exc:  # the adapter went away (pyserial's errors are OSErrors)
                raise DeviceNotConnected(
                    f"CAN {self.interface}:{self.channel}: {exc} (the adapter was unplugged "
                    "or lost power)"
                ) from exc
            except can.CanError as exc:
                if isinstance(exc.__cause__ or exc.__context__, OSError):
                    raise DeviceNotConnected(
                        f"CAN {self.interface}:{self.channel}: {exc} (the adapter was "
                        "unplugged or lost power)"
                    ) from exc
                raise BusFault(f"CAN {self.interface}:{self.channel}: {exc}") from exc
            except (ValueError, IndexError) as exc:  # a garbled or cut adapter line (slcan)
                self.bad_frames += 1
                self.last_bad_frame = f"unparsable adapter line: {exc}"
                continue
            if msg is None:
                return used
            if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
                continue
            try:
                frame = unpack_frame(msg.arbitration_id, bytes(msg.data), self.base_id)
            except FrameError as exc:
                if 0 <= msg.arbitration_id - self.base_id <= MAX_ENCODER_ID:
                    self.bad_frames += 1
                    self.last_bad_frame = str(exc)
                continue
            if self.accept(frame, clock() if now is None else now):
                used += 1

    def accept(self, frame: EncoderFrame, now: float) -> bool:
        """Fold one frame into its channel's track; False if ignored (unknown id, repeat)."""
        k = self._index.get(frame.encoder_id)
        if k is None:
            return False
        track = self._tracks[k]
        if track.last_seq is not None:
            step = (frame.seq - track.last_seq) & 0xFF
            if step == 0:
                track.repeats += 1  # the board resent an old sample: not fresh
                return False
            if step > 1 and not frame.status & STATUS_BOARD_RESTART:
                track.gaps += step - 1
                track.pending_gap += step - 1
        if track.unwrapped is None:
            zero = self.calibration[k].zero
            # Start on the turn that puts the calibrated angle nearest zero.
            track.unwrapped = zero + _wrap(frame.angle - zero)
        else:
            track.unwrapped += _wrap(frame.angle - track.last_raw)
        track.last_raw = frame.angle
        track.last_seq = frame.seq
        track.last_rx = now
        track.status = frame.status
        track.frames += 1
        return True

    def wait_for_frames(self, timeout: float) -> None:
        """Poll until every channel has sent a frame; DeviceNotConnected naming the silent ones."""
        end = time.monotonic() + timeout
        while True:
            self.poll()
            silent = [self.names[k] for k, t in enumerate(self._tracks) if t.unwrapped is None]
            if not silent:
                return
            if time.monotonic() > end:
                raise DeviceNotConnected(
                    f"CAN {self.interface}:{self.channel}: no frame from encoder(s) {silent} "
                    f"within {timeout:.2f} s"
                )
            time.sleep(0.002)

    def reading(self, now: float | None = None) -> EncoderReading:
        """Calibrated angles of every channel, with stale flags and fault messages."""
        now = time.monotonic() if now is None else now
        angles, stale, faults = [], [], []
        for k, track in enumerate(self._tracks):
            name = self.names[k]
            if track.unwrapped is None:
                angles.append(math.nan)
                stale.append(True)
                faults.append(f"{name}: no encoder frame received")
                continue
            cal = self.calibration[k]
            angles.append(cal.sign * (track.unwrapped - cal.zero) * 2 * math.pi / COUNTS_PER_REV)
            age = now - track.last_rx
            is_stale = age > self.stale_after
            if is_stale:
                faults.append(f"{name}: encoder stale ({age * 1e3:.1f} ms since last frame)")
            if track.status & ~STATUS_BOARD_RESTART:
                is_stale = True
                faults.append(f"{name}: encoder {describe_status(track.status)}")
            if track.pending_gap:
                faults.append(f"{name}: {track.pending_gap} encoder frame(s) lost")
                track.pending_gap = 0
            stale.append(is_stale)
        return EncoderReading(tuple(angles), tuple(stale), tuple(faults))

    def set_calibration(self, calibration: Sequence[EncoderCalibration]) -> None:
        if len(calibration) != len(self.encoder_ids):
            raise DriverConfigError("calibration", "one entry per encoder id")
        self.calibration = list(calibration)
        for track in self._tracks:
            track.unwrapped = None  # re-pick the turn against the new zero
            track.last_seq = None

    @property
    def counters(self) -> dict[str, list[int]]:
        return {
            "frames": [t.frames for t in self._tracks],
            "gaps": [t.gaps for t in self._tracks],
            "repeats": [t.repeats for t in self._tracks],
        }


def _wrap(counts: float) -> float:
    """Counts wrapped to [-8192, 8192)."""
    half = COUNTS_PER_REV // 2
    return (counts + half) % COUNTS_PER_REV - half


def make_buffered_slcan(**kwargs: Any):
    """python-can's ``slcan`` bus, reading everything waiting in one call.

    The stock ``slcanBus._read`` takes one byte per ``read(1)`` (a select and a read system
    call each); at 4 encoders x 1 kHz that is ~56 bytes per millisecond and costs more than a
    tick here. This subclass keeps python-can's slcan protocol, parsing and filtering and only
    replaces the byte-at-a-time read by a bulk read of what is waiting.
    """
    import select

    from can.interfaces.slcan import slcanBus

    class BufferedSlcanBus(slcanBus):
        def __init__(self, **kw: Any):
            self._lines: collections.deque[str] = collections.deque()
            super().__init__(**kw)

        def _read(self, timeout: float | None) -> str | None:
            lines = self._lines
            if lines:
                return lines.popleft()
            port = self.serialPortOrig
            buf = self._buffer
            deadline = None if timeout is None else time.perf_counter() + timeout
            while True:
                waiting = port.in_waiting
                if waiting:
                    buf.extend(port.read(waiting))
                    # OK (CR) and BELL (error) end a line; keep a partial line for later
                    text = buf.replace(b"\x07", b"\x07\r").decode("ascii", "replace")
                    *complete, rest = text.split("\r")
                    buf[:] = rest.encode("ascii", "replace")
                    for line in complete:
                        lines.append(line if line.endswith("\x07") else line + "\r")
                    if lines:
                        return lines.popleft()
                    continue
                remaining = None if deadline is None else deadline - time.perf_counter()
                if remaining is not None and remaining <= 0:
                    return None
                select.select([port.fileno()], [], [], remaining)

    return BufferedSlcanBus(**kwargs)
