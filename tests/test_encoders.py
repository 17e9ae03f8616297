"""Pulley encoders on CAN: the frame layout, python-can's slcan over a real pty against the
emulated encoder board, and the reader's unwrapping, calibration, staleness and gap detection."""

from __future__ import annotations

import math
import time

import can
import pytest

from seagrip.drivers.emulators.encoder_board import EncoderBoardEmulator
from seagrip.drivers.emulators.faults import EncoderFaults
from seagrip.drivers.encoders import (
    DEFAULT_BASE_ID,
    EncoderCalibration,
    EncoderFrame,
    EncoderReader,
    FrameError,
    pack_frame,
    unpack_frame,
)


def wait_for(predicate, timeout=3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return False


# --- layout ---------------------------------------------------------------------------------------
def test_frame_layout_bytes():
    can_id, data = pack_frame(EncoderFrame(encoder_id=2, angle=0x2A5C, status=0x01, seq=0xFE))
    assert can_id == 0x282
    assert data == bytes([0x5C, 0x2A, 0x01, 0xFE])  # angle LE (14 bits), status, seq
    assert unpack_frame(can_id, data) == EncoderFrame(2, 0x2A5C, 0x01, 0xFE)


@pytest.mark.parametrize(
    "can_id,data,match",
    [
        (0x282, bytes(3), "dlc 3"),
        (0x282, bytes([0, 0x40, 0, 0]), "reserved angle bits"),
        (0x300, bytes(4), "not an encoder id"),
    ],
)
def test_unpack_rejects_bad_frames(can_id, data, match):
    with pytest.raises(FrameError, match=match):
        unpack_frame(can_id, data)


def test_pack_validates_fields():
    with pytest.raises(ValueError, match="angle"):
        pack_frame(EncoderFrame(0, 16384, 0, 0))
    with pytest.raises(ValueError, match="encoder_id"):
        pack_frame(EncoderFrame(16, 0, 0, 0))


# --- python-can slcan over a pty ------------------------------------------------------------------
def slcan_bus(channel: str) -> can.BusABC:
    return can.Bus(interface="slcan", channel=channel, bitrate=1_000_000, sleep_after_open=0)


def test_board_frames_reach_python_can_slcan():
    with EncoderBoardEmulator([0, 1, 2, 3], frame_rate=500) as board:
        for eid, counts in enumerate((0, 5000, 16383, 8192)):
            board.set_counts(eid, counts)
        bus = slcan_bus(board.channel)
        try:
            assert wait_for(lambda: board.bitrate_code == "S8")  # python-can asked for 1 Mbit/s
            seen: dict[int, EncoderFrame] = {}
            end = time.monotonic() + 3
            while len(seen) < 4 and time.monotonic() < end:
                msg = bus.recv(timeout=0.1)
                if msg is not None and not msg.is_extended_id:
                    frame = unpack_frame(msg.arbitration_id, bytes(msg.data))
                    seen[frame.encoder_id] = frame
        finally:
            bus.shutdown()
        assert {k: f.angle for k, f in seen.items()} == {0: 0, 1: 5000, 2: 16383, 3: 8192}


def test_host_frames_reach_the_board_through_python_can_slcan():
    with EncoderBoardEmulator([0], frame_rate=100) as board:
        bus = slcan_bus(board.channel)
        try:
            can_id, data = pack_frame(EncoderFrame(3, 12345, 0x04, 77))
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            assert wait_for(lambda: board.host_frames)
        finally:
            bus.shutdown()
        got_id, got_data = board.host_frames[0]
        assert unpack_frame(got_id, got_data) == EncoderFrame(3, 12345, 0x04, 77)


def test_reader_over_slcan_calibrates_and_flags_a_stalled_encoder():
    faults = EncoderFaults()
    with EncoderBoardEmulator([0, 1], frame_rate=1000, faults=faults) as board:
        board.set_angle(0, 0.5, zero=5000, sign=1)
        board.set_angle(1, 0.25, zero=12000, sign=-1)
        cal = [EncoderCalibration(5000, 1), EncoderCalibration(12000, -1)]
        reader = EncoderReader(
            "slcan", board.channel, [0, 1], names=["p1", "d1"], calibration=cal, stale_after=0.15
        )
        reader.open()
        try:
            assert wait_for(
                lambda: reader.poll() >= 0 and all(c > 5 for c in reader.counters["frames"])
            )
            r = reader.reading()
            q = 2 * math.pi / 16384
            assert r.angles == pytest.approx((0.5, 0.25), abs=q)
            assert r.stale == (False, False) and r.faults == ()
            faults.stalled.add(1)
            time.sleep(0.4)
            # (polled until p1 is fresh again: a stalled host can age every channel for a moment)
            assert wait_for(lambda: reader.poll() >= 0 and reader.reading().stale == (False, True))
            r = reader.reading()
            assert any(f.startswith("d1: encoder stale") for f in r.faults)
        finally:
            reader.close()


def test_reader_over_slcan_counts_lost_frames():
    faults = EncoderFaults(drop_rate=0.2, seed=3)
    with EncoderBoardEmulator([0], frame_rate=1000, faults=faults) as board:
        reader = EncoderReader("slcan", board.channel, [0], names=["p1"], stale_after=0.05)
        reader.open()
        try:
            assert wait_for(lambda: reader.poll() >= 0 and reader.counters["frames"][0] > 200)
        finally:
            reader.close()
        gaps = reader.counters["gaps"][0]
        assert gaps > 0
        assert gaps <= board.frames_dropped  # every gap is a frame the board really dropped


# --- reader logic on python-can's virtual bus (in-process) ----------------------------------------
@pytest.fixture
def virtual():
    channel = f"enc-{time.monotonic_ns()}"
    sender = can.Bus(interface="virtual", channel=channel)
    reader = EncoderReader(
        "virtual", channel, [0, 1], names=["p1", "d1"], stale_after=0.01,
        calibration=[EncoderCalibration(16000, 1), EncoderCalibration(100, -1)],
    )  # fmt: skip
    reader.open()

    def send(eid, angle, seq, status=0):
        can_id, data = pack_frame(EncoderFrame(eid, angle, status, seq))
        sender.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    yield reader, send, sender
    reader.close()
    sender.shutdown()


def test_reader_unwraps_turns_and_applies_calibration(virtual):
    reader, send, _ = virtual
    q = 2 * math.pi / 16384
    send(0, 16000, 0)  # at the zero
    send(1, 100, 0)
    reader.poll(now=1.0)
    assert reader.reading(now=1.0).angles == pytest.approx((0.0, 0.0))
    send(0, 383, 1)  # crossed 16383 -> 0: +767 counts
    send(1, 16350, 1)  # sign -1: raw went down through 0 by 134 counts -> +134 counts
    reader.poll(now=1.001)
    r = reader.reading(now=1.001)
    assert r.angles == pytest.approx((767 * q, 134 * q))
    send(0, 15000, 2)  # back across the wrap
    reader.poll(now=1.002)
    assert reader.reading(now=1.002).angles[0] == pytest.approx(-1000 * q)


def test_reader_flags_missing_stale_gaps_repeats_and_status(virtual):
    reader, send, sender = virtual
    reader.poll(now=0.0)
    r = reader.reading(now=0.0)
    assert r.stale == (True, True) and "p1: no encoder frame received" in r.faults
    send(0, 0, 10)
    send(1, 0, 10)
    reader.poll(now=1.0)
    assert reader.reading(now=1.0).stale == (False, False)
    send(0, 5, 14)  # frames 11..13 lost
    send(1, 5, 10)  # same sequence number: a frozen board, not fresh
    reader.poll(now=1.02)
    r = reader.reading(now=1.02)
    assert r.stale == (False, True)
    assert "p1: 3 encoder frame(s) lost" in r.faults
    assert reader.counters["gaps"] == [3, 0] and reader.counters["repeats"] == [0, 1]
    assert "p1: 3 encoder frame(s) lost" not in reader.reading(now=1.02).faults  # reported once
    send(0, 6, 15, status=0x01)
    reader.poll(now=1.03)
    r = reader.reading(now=1.03)
    assert r.stale[0] and "p1: encoder magnet too weak" in r.faults
    sender.send(
        can.Message(arbitration_id=DEFAULT_BASE_ID + 1, data=b"\x00\x00", is_extended_id=False)
    )
    reader.poll(now=1.04)
    assert reader.bad_frames == 1 and "dlc 2" in reader.last_bad_frame


def test_reader_rejects_bad_config():
    from seagrip.drivers.errors import DriverConfigError

    with pytest.raises(DriverConfigError, match="encoder_ids"):
        EncoderReader("virtual", "x", [1, 1])
    with pytest.raises(DriverConfigError, match="encoder_ids"):
        EncoderReader("virtual", "x", [16])
    with pytest.raises(DriverConfigError, match="stale_after"):
        EncoderReader("virtual", "x", [0], stale_after=0)
