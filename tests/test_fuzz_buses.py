"""Property-based fuzzing of the bus parsers (hypothesis): whatever bytes come off a servo bus or
a CAN adapter, the driver side answers with a typed error (``DriverError`` and its leaves, from
``controllers/errors.py``) or a valid result, never another exception.

* DYNAMIXEL Protocol 2.0 status packets (``decode``, the ``PacketReader`` framer) and 1.0
  packets; the real ``ServoBus`` over a pty whose far end answers each request with fuzzed
  bytes (garbage, truncated, corrupted or valid status packets).
* Encoder CAN frames (``unpack_frame``) and the reader's folding of any frame sequence; the real
  ``EncoderReader`` on python-can's slcan over a pty fed fuzzed adapter lines.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from seagrip.controllers.errors import DriverError
from seagrip.drivers.dynamixel import protocol1 as p1
from seagrip.drivers.dynamixel import protocol2 as p2
from seagrip.drivers.dynamixel.bus import ServoBus
from seagrip.drivers.emulators.pty import PtyPair
from seagrip.drivers.encoders import (
    DEFAULT_BASE_ID,
    EncoderFrame,
    EncoderReader,
    FrameError,
    pack_frame,
    unpack_frame,
)

FUZZ = settings(deadline=None)  # max_examples: the profile's (tests/conftest.py)
SLOW_FUZZ = settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def status_packets(params_size: int | None = None):
    """Valid status packets (any id, error byte and parameters)."""
    params = (
        st.binary(max_size=40)
        if params_size is None
        else st.binary(min_size=params_size, max_size=params_size)
    )
    return st.builds(p2.encode_status, st.integers(0, p2.MAX_ID), st.integers(0, 255), params)


def garbled(packets):
    """``packets`` with bytes flipped, cut or inserted (or left alone)."""

    @st.composite
    def build(draw):
        data = bytearray(draw(packets))
        for _ in range(draw(st.integers(0, 3))):
            kind = draw(st.sampled_from(["flip", "cut", "insert"]))
            at = draw(st.integers(0, len(data)))
            if kind == "flip" and at < len(data):
                data[at] ^= draw(st.integers(1, 255))
            elif kind == "cut":
                del data[at:]
            else:
                data[at:at] = draw(st.binary(min_size=1, max_size=8))
        return bytes(data)

    return build()


# --- DYNAMIXEL ----------------------------------------------------------------------------------
@FUZZ
@given(
    data=st.binary(max_size=64) | garbled(status_packets()), status=st.sampled_from([None, True])
)
def test_protocol2_decode_any_bytes(data, status):
    try:
        packet = p2.decode(data, status=status)
    except p2.ProtocolError as exc:
        assert isinstance(exc, DriverError)
        return
    assert 0 <= packet.id <= 0xFF and isinstance(packet.params, bytes)


@FUZZ
@given(
    device_id=st.integers(0, p2.MAX_ID), error=st.integers(0, 255), params=st.binary(max_size=80)
)
def test_protocol2_status_round_trip(device_id, error, params):
    packet = p2.decode(p2.encode_status(device_id, error, params), status=True)
    assert (packet.id, packet.error, packet.params) == (device_id, error, params)


@FUZZ
@given(
    chunks=st.lists(
        st.binary(max_size=24) | status_packets() | garbled(status_packets()), max_size=12
    ),
    split=st.integers(1, 17),
)
def test_protocol2_framer_never_stalls_on_any_stream(chunks, split):
    """Any stream, fed in any pieces: packets out or LengthError, and the framer keeps at most a
    bounded tail (it never waits forever on garbage)."""
    stream = b"".join(chunks)
    reader = p2.PacketReader()
    for at in range(0, len(stream), split):
        reader.feed(stream[at : at + split])
        for _ in range(len(stream) + 2):  # each call consumes bytes or waits for more
            try:
                raw = reader.next_packet()
            except p2.LengthError:
                continue
            if raw is None:
                break
            with contextlib.suppress(p2.ProtocolError):
                p2.decode(raw)
    assert reader.pending <= max(p2.MAX_LENGTH + 7, 3)


@FUZZ
@given(packets=st.lists(status_packets(), min_size=1, max_size=6), split=st.integers(1, 13))
def test_protocol2_framer_recovers_every_packet_of_a_clean_stream(packets, split):
    stream = b"".join(packets)
    reader = p2.PacketReader()
    out = []
    for at in range(0, len(stream), split):
        reader.feed(stream[at : at + split])
        while (raw := reader.next_packet()) is not None:
            out.append(raw)
    assert out == packets


@FUZZ
@given(
    data=st.binary(max_size=40)
    | garbled(
        st.builds(p1.encode, st.integers(0, 0xFE), st.integers(0, 255), st.binary(max_size=20))
    )
)
def test_protocol1_decode_any_bytes(data):
    try:
        packet = p1.decode(data)
    except p2.ProtocolError as exc:
        assert isinstance(exc, DriverError)
        return
    assert p1.decode(p1.encode(packet.id, packet.code, packet.params)) == packet


class FuzzedServo(threading.Thread):
    """The far end of a pty: answers every request with ``response`` (bytes)."""

    def __init__(self, pty: PtyPair):
        super().__init__(daemon=True)
        self.pty = pty
        self.response = b""
        self.requests = 0
        self.stopped = False

    def run(self) -> None:
        while not self.stopped:
            ready, _, _ = select.select([self.pty.master], [], [], 0.05)
            if not ready:
                continue
            try:
                if not os.read(self.pty.master, 4096):
                    continue
            except OSError:
                time.sleep(0.005)
                continue
            self.requests += 1
            if self.response:
                self.pty.write_all(self.response)


@pytest.fixture(scope="module")
def servo_bus():
    pty = PtyPair()
    servo = FuzzedServo(pty)
    servo.start()
    bus = ServoBus(pty.path, baudrate=1_000_000, timeout=0.002, budget=0.008)
    bus.open()
    yield bus, servo
    servo.stopped = True
    bus.close()
    pty.close()


READ_SIZE = 4


@SLOW_FUZZ
@given(
    response=st.binary(max_size=40)
    | garbled(status_packets(READ_SIZE))
    | status_packets(READ_SIZE)
    | st.builds(p2.encode_status, st.just(1), st.integers(0, 255), st.binary(max_size=8))
)
@example(response=p2.encode_status(1, 0, b"\x01\x02\x03\x04"))
@example(response=b"")
def test_servo_bus_read_any_answer(servo_bus, response):
    """A read through the real ServoBus returns the 4 bytes of a good answer, or raises a
    DriverError (timeout, corruption, servo error) after its retries: nothing else."""
    bus, servo = servo_bus
    servo.response = response
    try:
        data = bus.read(1, 132, READ_SIZE)
    except DriverError:
        return
    assert len(data) == READ_SIZE


# --- encoders on CAN ----------------------------------------------------------------------------
@FUZZ
@given(can_id=st.integers(0, 0x7FF), data=st.binary(max_size=8))
def test_unpack_frame_any_frame(can_id, data):
    try:
        frame = unpack_frame(can_id, data)
    except FrameError as exc:
        assert isinstance(exc, DriverError)
        return
    assert pack_frame(frame) == (can_id, data)


frames = st.builds(
    EncoderFrame,
    st.integers(0, 15),
    st.integers(0, 0x3FFF),
    st.integers(0, 255),
    st.integers(0, 255),
)


@FUZZ
@given(
    steps=st.lists(st.tuples(frames, st.floats(0.0, 0.01)), max_size=40),
    stale_after=st.floats(0.0005, 0.05),
)
def test_the_reader_folds_any_frame_sequence(steps, stale_after):
    reader = EncoderReader("virtual", "unused", [0, 1, 2, 3], stale_after=stale_after)
    now = 0.0
    for frame, dt in steps:
        now += dt
        reader.accept(frame, now)
        reading = reader.reading(now)
        assert len(reading.angles) == 4 and len(reading.stale) == 4
        for angle, stale in zip(reading.angles, reading.stale, strict=True):
            assert stale or abs(angle) < 1e6  # a fresh channel has a finite angle


def slcan_frame(can_id: int, data: bytes) -> str:
    return f"t{can_id:03X}{len(data)}{data.hex().upper()}\r"


slcan_lines = (
    st.builds(
        slcan_frame,
        st.integers(DEFAULT_BASE_ID - 2, DEFAULT_BASE_ID + 18),
        st.binary(max_size=8),
    )
    | st.builds(lambda f: slcan_frame(*pack_frame(f)), frames)
    | st.text(alphabet="tTrRdDbBxz0123456789ABCDEFabcdef\x07\r", max_size=24)
    | st.binary(max_size=24).map(lambda b: b.decode("latin-1"))
)


@pytest.fixture(scope="module")
def slcan_reader():
    pty = PtyPair()
    reader = EncoderReader("slcan", pty.path, [0, 1, 2, 3], stale_after=0.05)
    reader.open()
    yield reader, pty
    reader.close()
    pty.close()


@SLOW_FUZZ
@given(lines=st.lists(slcan_lines, min_size=1, max_size=12))
@example(lines=["t28A\r"])  # a frame line cut before its length digit
def test_slcan_reader_any_adapter_lines(slcan_reader, lines):
    """Fuzzed adapter lines through python-can's slcan parser and the reader's poll: frames are
    used or counted as bad; an error is a DriverError."""
    reader, pty = slcan_reader
    pty.write_all(("".join(lines) + "\r").encode("latin-1"))
    time.sleep(0.002)
    try:
        for _ in range(3):
            reader.poll()
        reader.reading()
    except DriverError:
        pass
