"""Fault injection settings shared by the emulators. Thread-safe enough for the emulators'
use: single attribute reads and writes, counters consumed under a lock."""

from __future__ import annotations

import random
import threading
from dataclasses import dataclass, field


@dataclass
class ServoFaults:
    """Faults of the emulated servo bus.

    drop_rate: probability that an instruction packet is ignored (no effect, no reply)
    corrupt_rate: probability that a reply has one byte flipped (the CRC then fails)
    request_corrupt_rate: probability that an instruction packet arrives with one bit flipped
    (the servo's CRC check fails: it answers a CRC error, or nothing to a broadcast)
    latency: extra delay before each reply [s]
    hardware_error: servo id -> Hardware Error Status bits to raise (alert bit, torque off)
    """

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    latency: float = 0.0
    hardware_error: dict[int, int] = field(default_factory=dict)
    seed: int | None = None
    request_corrupt_rate: float = 0.0
    _drop_next: int = 0
    _corrupt_next: int = 0
    _corrupt_request_next: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def drop_next(self, n: int = 1) -> None:
        """Ignore the next ``n`` instruction packets."""
        with self._lock:
            self._drop_next += n

    def corrupt_next(self, n: int = 1) -> None:
        """Corrupt the next ``n`` replies."""
        with self._lock:
            self._corrupt_next += n

    def corrupt_request_next(self, n: int = 1) -> None:
        """Corrupt the next ``n`` instruction packets on their way to the servos."""
        with self._lock:
            self._corrupt_request_next += n

    def take_corrupt_request(self) -> bool:
        with self._lock:
            if self._corrupt_request_next:
                self._corrupt_request_next -= 1
                return True
        return self.request_corrupt_rate > 0 and self._rng.random() < self.request_corrupt_rate

    def take_drop(self) -> bool:
        with self._lock:
            if self._drop_next:
                self._drop_next -= 1
                return True
        return self.drop_rate > 0 and self._rng.random() < self.drop_rate

    def take_corrupt(self) -> bool:
        with self._lock:
            if self._corrupt_next:
                self._corrupt_next -= 1
                return True
        return self.corrupt_rate > 0 and self._rng.random() < self.corrupt_rate

    def corrupt(self, data: bytes) -> bytes:
        out = bytearray(data)
        k = self._rng.randrange(7, len(out))  # past header, id and length: the CRC fails
        out[k] ^= 1 << self._rng.randrange(8)
        return bytes(out)


@dataclass
class EncoderFaults:
    """Faults of the emulated encoder board.

    stalled: encoder ids that stop sending frames
    frozen: encoder ids that keep sending their last frame unchanged (same sequence number)
    drop_rate: probability that a frame is lost (the receiver sees a sequence gap)
    status: encoder id -> status bits to report (e.g. 0x01 magnet too weak)
    latency: extra delay before each batch of frames [s]
    """

    stalled: set[int] = field(default_factory=set)
    frozen: set[int] = field(default_factory=set)
    drop_rate: float = 0.0
    status: dict[int, int] = field(default_factory=dict)
    latency: float = 0.0
    seed: int | None = None

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def take_drop(self) -> bool:
        return self.drop_rate > 0 and self._rng.random() < self.drop_rate
