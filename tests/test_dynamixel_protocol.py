"""DYNAMIXEL Protocol 2.0: the codec byte for byte against the ROBOTIS e-manual, and ServoBus
transactions over a real pty against the emulated servo chain.

Every ``MANUAL_*`` constant is copied from the worked examples of the e-manual page
"DYNAMIXEL Protocol 2.0" (https://emanual.robotis.com/docs/en/dxl/protocol2/, section
"Instruction Details"; conditions as stated there: XM430-W210, model number 1030, firmware 38).
The 2.0 page gives no worked example of a status packet with a non-zero error nor of a stuffed
packet; for those the expected bytes follow the manual's rules (Error field: bit 7 alert,
bits 6..0 error number; "Packet Process": ``FF FF FD`` -> ``FF FF FD FD``, length and CRC over
the stuffed bytes), with the CRC checked by an independent bit-by-bit CRC-16 (poly 0x8005).
The Protocol 1.0 page (https://emanual.robotis.com/docs/en/dxl/protocol1/) does have a status
packet with an error (``FF FF 01 02 24 D8``, overload + overheating): see the 1.0 tests at the end.
"""

from __future__ import annotations

import sys
import time

import pytest

from seagrip.drivers.dynamixel import protocol2 as p2
from seagrip.drivers.dynamixel.bus import ServoBus, ServoError
from seagrip.drivers.dynamixel.tables import XL430_W250, XM430_W350, describe_hardware_error
from seagrip.drivers.emulators.faults import ServoFaults
from seagrip.drivers.emulators.servo_bus import ServoBusEmulator
from seagrip.drivers.errors import BusFault, DriverTimeout


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# Ping, Example 1 (ID 1) and Example 2 (broadcast; status of ID 2)
MANUAL_PING_1 = h("FF FF FD 00 01 03 00 01 19 4E")
MANUAL_PING_1_STATUS = h("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
MANUAL_PING_BROADCAST = h("FF FF FD 00 FE 03 00 01 31 42")
MANUAL_PING_2_STATUS = h("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D")
# Read: Present Position (132, 4 bytes) of ID 1 = 166
MANUAL_READ = h("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
MANUAL_READ_STATUS = h("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
# Write: 512 to Goal Position (116, 4 bytes) of ID 1
MANUAL_WRITE = h("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")
MANUAL_WRITE_STATUS = h("FF FF FD 00 01 04 00 55 00 A1 0C")
# Sync Read: Present Position of ID 1 (166) and ID 2 (2079)
MANUAL_SYNC_READ = h("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA")
MANUAL_SYNC_READ_STATUS_1 = h("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
MANUAL_SYNC_READ_STATUS_2 = h("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE")
# Sync Write: Goal Position 150 to ID 1 and 170 to ID 2
MANUAL_SYNC_WRITE = h("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
# Reboot ID 1
MANUAL_REBOOT = h("FF FF FD 00 01 03 00 08 2F 4E")
# Other examples of the page (generic encoder): Reg Write, Action, Factory Reset, Clear, Bulk Read
MANUAL_OTHERS = [
    (0x01, 0x04, h("68 00 C8 00 00 00"), h("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E")),
    (0x01, 0x05, b"", h("FF FF FD 00 01 03 00 05 02 CE")),
    (0x01, 0x06, h("01"), h("FF FF FD 00 01 04 00 06 01 A1 E6")),
    (0x01, 0x10, h("01 44 58 4C 22"), h("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC")),
    (
        0xFE,
        0x92,
        h("01 90 00 02 00 02 92 00 01 00"),
        h("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"),
    ),
]


def reference_crc(data: bytes) -> int:
    """CRC-16 as the e-manual's CRC page defines it, bit by bit (no table)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


# --- encoding -------------------------------------------------------------------------------------
def test_ping_matches_manual():
    assert p2.ping(1) == MANUAL_PING_1
    assert p2.ping(p2.BROADCAST_ID) == MANUAL_PING_BROADCAST
    assert p2.encode_status(1, 0, h("06 04 26")) == MANUAL_PING_1_STATUS
    assert p2.encode_status(2, 0, h("06 04 26")) == MANUAL_PING_2_STATUS


def test_read_matches_manual():
    assert p2.read(1, 132, 4) == MANUAL_READ
    assert p2.encode_status(1, 0, (166).to_bytes(4, "little")) == MANUAL_READ_STATUS


def test_write_matches_manual():
    assert p2.write(1, 116, (512).to_bytes(4, "little")) == MANUAL_WRITE
    assert p2.encode_status(1, 0) == MANUAL_WRITE_STATUS


def test_sync_read_matches_manual():
    assert p2.sync_read(132, 4, [1, 2]) == MANUAL_SYNC_READ
    assert p2.encode_status(1, 0, (166).to_bytes(4, "little")) == MANUAL_SYNC_READ_STATUS_1
    assert p2.encode_status(2, 0, (2079).to_bytes(4, "little")) == MANUAL_SYNC_READ_STATUS_2


def test_sync_write_matches_manual():
    data = {1: (150).to_bytes(4, "little"), 2: (170).to_bytes(4, "little")}
    assert p2.sync_write(116, 4, data) == MANUAL_SYNC_WRITE


def test_reboot_matches_manual():
    assert p2.reboot(1) == MANUAL_REBOOT


@pytest.mark.parametrize("device_id,instruction,params,expected", MANUAL_OTHERS)
def test_other_manual_examples(device_id, instruction, params, expected):
    assert p2.encode(device_id, instruction, params) == expected


def test_crc_table_matches_bitwise_definition_on_every_manual_packet():
    packets = [MANUAL_PING_1, MANUAL_PING_1_STATUS, MANUAL_READ, MANUAL_READ_STATUS,
               MANUAL_WRITE, MANUAL_SYNC_READ, MANUAL_SYNC_WRITE, MANUAL_REBOOT]  # fmt: skip
    for packet in packets + [e[3] for e in MANUAL_OTHERS]:
        crc = packet[-2] | packet[-1] << 8
        assert reference_crc(packet[:-2]) == crc == p2.crc16(packet[:-2])


# --- decoding -------------------------------------------------------------------------------------
def test_decode_manual_status_packets():
    ping = p2.decode(MANUAL_PING_1_STATUS)
    assert (ping.id, ping.instruction, ping.error) == (1, 0x55, 0)
    assert ping.params == h("06 04 26")  # model 1030 (0x0406), firmware 38
    read2 = p2.decode(MANUAL_SYNC_READ_STATUS_2)
    assert read2.id == 2 and int.from_bytes(read2.params, "little") == 2079
    write = p2.decode(MANUAL_WRITE_STATUS)
    assert write.params == b"" and write.status_error.ok


def test_decode_manual_instruction_packets():
    sync = p2.decode(MANUAL_SYNC_WRITE)
    assert sync.id == p2.BROADCAST_ID and sync.instruction == p2.Instruction.SYNC_WRITE
    assert sync.error is None
    assert sync.params == h("74 00 04 00 01 96 00 00 00 02 AA 00 00 00")


@pytest.mark.parametrize(
    "err,alert,number,text",
    [
        (0x00, False, 0, "ok"),
        (0x01, False, 1, "result fail"),
        (0x03, False, 3, "CRC error"),
        (0x07, False, 7, "access error"),
        (0x80, True, 0, "hardware alert"),
        (0x86, True, 6, "data limit error, hardware alert"),
    ],
)
def test_status_error_byte(err, alert, number, text):
    packet = p2.encode_status(1, err)
    # the manual's Write status with the ERR byte changed: CRC recomputed per the CRC rule
    assert packet[:8] == MANUAL_WRITE_STATUS[:8] and packet[8] == err
    assert packet[-2] | packet[-1] << 8 == reference_crc(packet[:-2])
    status = p2.decode(packet).status_error
    assert (status.alert, status.number, status.describe()) == (alert, number, text)


def test_status_with_access_error_and_alert_bytes():
    # ERR = 0x87: alert + Access Error, no parameters (as the manual says for a bad read)
    assert p2.encode_status(1, 0x87) == h("FF FF FD 00 01 04 00 55 87 B3 0F")
    assert reference_crc(h("FF FF FD 00 01 04 00 55 87")) == 0x0FB3


def test_byte_stuffing_per_manual_rule():
    # Write FF FF FD 00 to address 116: the params contain the header pattern
    packet = p2.write(1, 116, h("FF FF FD 00"))
    assert packet == h("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7")
    assert packet[5] == 0x0A  # LEN counts the stuffing byte (9 + 1)
    assert reference_crc(packet[:-2]) == 0xE721  # CRC over the stuffed bytes
    assert p2.decode(packet).params == h("74 00 FF FF FD 00")
    status = p2.encode_status(1, 0, h("FF FF FD 00"))
    assert status == h("FF FF FD 00 01 09 00 55 00 FF FF FD FD 00 D8 9C")
    assert p2.decode(status).params == h("FF FF FD 00")


@pytest.mark.parametrize(
    "raw",
    [h("FF FF FD"), h("FF FF FD FF FF FD"), h("FF FF FF FD"), h("00 FF FF FD FD 01"), h("FD FD")],
)
def test_stuff_unstuff_round_trip(raw):
    stuffed = p2.stuff(raw)
    assert b"\xff\xff\xfd" not in stuffed.replace(b"\xff\xff\xfd\xfd", b"")
    assert p2.unstuff(stuffed) == raw


def test_decode_rejects_corrupt_packets():
    bad_crc = bytearray(MANUAL_READ_STATUS)
    bad_crc[9] ^= 0x01
    with pytest.raises(p2.CrcError):
        p2.decode(bytes(bad_crc))
    with pytest.raises(p2.LengthError):
        p2.decode(MANUAL_READ_STATUS[:-1])
    with pytest.raises(p2.LengthError):
        p2.decode(h("FF FF FD 00 01"))
    with pytest.raises(p2.ProtocolError):
        p2.decode(b"\x00" + MANUAL_READ_STATUS[1:])
    with pytest.raises(BusFault):  # the protocol errors are bus faults
        p2.decode(bytes(bad_crc))


def test_reader_frames_split_and_noisy_streams():
    reader = p2.PacketReader()
    stream = b"\x00\x13" + MANUAL_SYNC_READ_STATUS_1 + MANUAL_SYNC_READ_STATUS_2
    for k in range(0, len(stream), 3):  # arrives in 3-byte chunks
        reader.feed(stream[k : k + 3])
    assert reader.next_packet() == MANUAL_SYNC_READ_STATUS_1
    assert reader.next_packet() == MANUAL_SYNC_READ_STATUS_2
    assert reader.next_packet() is None
    assert reader.skipped == 2


def test_reader_keeps_stuffed_payload_inside_one_packet():
    packet = p2.encode_status(3, 0, h("FF FF FD 00 FF FF FD 00"))
    reader = p2.PacketReader()
    reader.feed(packet)
    assert p2.decode(reader.next_packet()).params == h("FF FF FD 00 FF FF FD 00")


def test_builders_validate_arguments():
    with pytest.raises(ValueError, match="id"):
        p2.ping(253)
    with pytest.raises(ValueError, match="ids"):
        p2.sync_read(132, 4, [])
    with pytest.raises(ValueError, match=r"data\[2\]"):
        p2.sync_write(116, 4, {1: b"\x00" * 4, 2: b"\x00" * 3})


def test_control_tables_are_data():
    assert XM430_W350.table["goal_position"].address == 116
    assert XM430_W350.table["present_position"] == XL430_W250.table["present_position"]
    assert XM430_W350.table["present_current"].address == 126
    assert "present_current" not in XL430_W250.table and "present_load" in XL430_W250.table
    assert XL430_W250.number == 1060 and XM430_W350.number == 1020
    assert XL430_W250.baud_rates[4_000_000] == 6
    assert describe_hardware_error(0x24) == "overheating, overload"


# --- ServoBus over a pty against the emulated servos ----------------------------------------------
@pytest.fixture
def chain():
    faults = ServoFaults(seed=1)
    emu = ServoBusEmulator({1: "XM430-W350", 2: "XL430-W250"}, faults=faults)
    # generous limits: a retry caused by a stalled host would eat one of the drops a test injects
    with emu, ServoBus(emu.port, 4_000_000, timeout=0.05, budget=0.3, retries=2) as bus:
        for sid in (1, 2):  # factory return delay is 500 us; make the tests fast
            bus.write_item(sid, XL430_W250.table["return_delay_time"], 0)
        yield emu, bus


def test_bus_ping_read_write(chain):
    emu, bus = chain
    assert bus.ping(1) == (1020, 45)
    assert bus.ping(2) == (1060, 45)
    goal = XM430_W350.table["goal_position"]
    bus.write_item(1, XM430_W350.table["torque_enable"], 1)
    bus.write_item(1, goal, 3000)
    assert bus.read_item(1, goal) == 3000
    assert emu.servos[1].get("goal_position") == 3000


def test_bus_sync_read_and_sync_write(chain):
    emu, bus = chain
    with emu.lock:
        emu.servos[1].set_present(166)
        emu.servos[2].set_present(2079)
    data = bus.sync_read(132, 4, [1, 2])
    assert data == {1: (166).to_bytes(4, "little"), 2: (2079).to_bytes(4, "little")}
    bus.sync_write(116, 4, {1: (150).to_bytes(4, "little"), 2: (170).to_bytes(4, "little")})
    assert bus.sync_read(116, 4, [1, 2]) == {1: h("96 00 00 00"), 2: h("AA 00 00 00")}


def test_bus_reports_servo_error_without_retrying(chain):
    emu, bus = chain
    retries = bus.stats.retries
    with pytest.raises(ServoError, match="access error") as info:
        bus.write_item(1, XM430_W350.table["present_position"]._replace(access="RW"), 5)
    assert info.value.device_id == 1 and info.value.error.number == p2.ErrorNumber.ACCESS
    bus.write_item(1, XM430_W350.table["torque_enable"], 1)
    with pytest.raises(ServoError, match="access error"):  # EEPROM is locked with torque on
        bus.write_item(1, XM430_W350.table["operating_mode"], 4)
    with pytest.raises(ServoError, match="data limit error"):
        bus.write_item(1, XM430_W350.table["goal_position"], 5000)
    assert bus.stats.retries == retries


def test_bus_retries_dropped_and_corrupted_replies(chain):
    emu, bus = chain
    emu.faults.drop_next(1)
    assert bus.ping(1) == (1020, 45)
    emu.faults.corrupt_next(1)
    assert bus.sync_read(132, 4, [1, 2])
    assert bus.stats.timeouts == 1 and bus.stats.corrupt == 1 and bus.stats.retries == 2


def test_bus_raises_typed_errors_after_retries(chain):
    emu, bus = chain
    emu.faults.drop_next(3)
    with pytest.raises(DriverTimeout, match="no status from id"):
        bus.sync_read(132, 4, [1, 2])
    emu.faults.corrupt_next(3)
    with pytest.raises(BusFault, match="CRC"):
        bus.read(1, 132, 4)
    assert bus.stats.failures == 2
    assert bus.ping(2) == (1060, 45)  # the bus recovers once the faults stop


def test_bus_records_hardware_alert_and_reboot_clears_it(chain):
    emu, bus = chain
    emu.raise_hardware_error(2, 0x20)  # overload
    bus.read(2, 132, 4)
    assert bus.alerts == {2}
    assert bus.read_item(2, XL430_W250.table["hardware_error_status"]) == 0x20
    assert bus.read_item(2, XL430_W250.table["torque_enable"]) == 0  # shut down
    bus.reboot(2)
    bus.write_item(2, XL430_W250.table["return_delay_time"], 0)
    bus.read(2, 132, 4)
    assert bus.alerts == set()


# --- Protocol 1.0 (e-manual docs/en/dxl/protocol1, worked examples with an RX-64) ---
def test_protocol1_matches_manual_examples():
    from seagrip.drivers.dynamixel import protocol1 as p1

    assert p1.encode(1, 0x03, h("0C 64 AA")) == h("FF FF 01 05 03 0C 64 AA DC")  # checksum text
    assert p1.ping(1) == h("FF FF 01 02 01 FB")
    assert p1.encode(1, 0x00) == h("FF FF 01 02 00 FC")  # its status
    assert p1.read(1, 0x2B, 1) == h("FF FF 01 04 02 2B 01 CC")
    assert p1.encode(1, 0x00, h("20")) == h("FF FF 01 03 00 20 DB")  # 32 degC
    assert p1.write(0xFE, 3, h("01")) == h("FF FF FE 04 03 03 01 F6")
    assert p1.encode(1, p1.Instruction.REG_WRITE, h("1E F4 01")) == h("FF FF 01 05 04 1E F4 01 E2")
    assert p1.encode(0xFE, p1.Instruction.ACTION) == h("FF FF FE 02 05 FA")
    assert p1.encode(0, p1.Instruction.FACTORY_RESET) == h("FF FF 00 02 06 F7")
    sync = p1.sync_write(0x1E, 4, {0: h("10 00 50 01"), 1: h("20 02 60 03")})
    assert sync == h("FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67")
    bulk = p1.encode(0xFE, p1.Instruction.BULK_READ, h("00 02 01 1E 02 02 24"))
    assert bulk == h("FF FF FE 09 92 00 02 01 1E 02 02 24 1D")


def test_protocol1_status_with_error_from_manual():
    from seagrip.drivers.dynamixel import protocol1 as p1

    status = p1.decode(h("FF FF 01 02 24 D8"))  # the manual's error example
    assert status == p1.Packet1(1, 0x24, b"")
    assert p1.describe_error(status.code) == "overheating error, overload error"
    with pytest.raises(p1.ChecksumError):
        p1.decode(h("FF FF 01 02 24 D9"))
    with pytest.raises(p2.LengthError):
        p1.decode(h("FF FF 01 03 24 D8"))


# --- the official ROBOTIS DynamixelSDK against the emulated servos --------------------------------
def test_crc_matches_the_official_sdk():
    sdk = pytest.importorskip("dynamixel_sdk")
    import random

    ph = sdk.PacketHandler(2.0)
    rng = random.Random(4)
    for n in (1, 7, 16, 64, 300):
        blob = bytes(rng.randrange(256) for _ in range(n))
        assert p2.crc16(blob) == ph.updateCRC(0, list(blob), n)


@pytest.fixture
def short_gil_switch():
    """The SDK busy-polls the port holding the GIL; let the emulator thread in promptly."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield
    sys.setswitchinterval(before)


def test_official_sdk_talks_to_the_emulated_servos_byte_for_byte(short_gil_switch, monkeypatch):
    sdk = pytest.importorskip("dynamixel_sdk")
    # the SDK waits 2 x its USB latency timer (16 ms) + 2 ms for a reply; this host is shared
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 200)
    emu = ServoBusEmulator({1: "XM430-W350", 2: "XL430-W250"})
    with emu:
        for servo in emu.servos.values():
            servo.mem[9] = 0  # Return Delay Time 0
        port = sdk.PortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        try:
            assert ph.ping(port, 1) == (1020, sdk.COMM_SUCCESS, 0)
            assert emu.log[-1] == p2.ping(1) == MANUAL_PING_1
            assert ph.write1ByteTxRx(port, 1, 64, 1) == (sdk.COMM_SUCCESS, 0)
            assert ph.write4ByteTxRx(port, 1, 116, 512) == (sdk.COMM_SUCCESS, 0)
            assert emu.log[-1] == p2.write(1, 116, (512).to_bytes(4, "little")) == MANUAL_WRITE
            assert ph.read4ByteTxRx(port, 1, 116) == (512, sdk.COMM_SUCCESS, 0)
            # an error status: Present Position is read-only
            assert ph.write4ByteTxRx(port, 1, 132, 5)[1] == p2.ErrorNumber.ACCESS
            with emu.lock:
                emu.servos[1].set_present(166)
                emu.servos[2].set_present(2079)
            group = sdk.GroupSyncRead(port, ph, 132, 4)
            assert group.addParam(1) and group.addParam(2)
            assert group.txRxPacket() == sdk.COMM_SUCCESS
            assert emu.log[-1] == p2.sync_read(132, 4, [1, 2]) == MANUAL_SYNC_READ
            assert group.getData(1, 132, 4) == 166 and group.getData(2, 132, 4) == 2079
            writer = sdk.GroupSyncWrite(port, ph, 116, 4)
            writer.addParam(1, list((150).to_bytes(4, "little")))
            writer.addParam(2, list((170).to_bytes(4, "little")))
            assert writer.txPacket() == sdk.COMM_SUCCESS
            deadline = time.monotonic() + 2
            while emu.log[-1] != MANUAL_SYNC_WRITE and time.monotonic() < deadline:
                time.sleep(0.005)
            assert emu.log[-1] == MANUAL_SYNC_WRITE
            assert ph.read4ByteTxRx(port, 2, 116) == (170, sdk.COMM_SUCCESS, 0)
            # stuffing: a goal whose bytes contain FF FF FD (extended position mode has no limits)
            value = int.from_bytes(h("FF FF FD 00"), "little")
            assert ph.write4ByteTxRx(port, 1, 116, value)[1] == p2.ErrorNumber.DATA_LIMIT
            assert ph.write1ByteTxRx(port, 1, 64, 0) == (sdk.COMM_SUCCESS, 0)
            assert ph.write1ByteTxRx(port, 1, 11, 4) == (sdk.COMM_SUCCESS, 0)
            assert ph.write1ByteTxRx(port, 1, 64, 1) == (sdk.COMM_SUCCESS, 0)
            assert ph.write4ByteTxRx(port, 1, 116, value) == (sdk.COMM_SUCCESS, 0)
            # SDK 4.1's txPacket drops the result of its own addStuffing (the list it returns
            # is new when the packet grows), so on the wire its packet is unstuffed; the
            # emulator, like a servo, takes LEN bytes after the header and accepts it
            unstuffed = h("FF FF FD 00 01 09 00 03 74 00 FF FF FD 00")
            crc = reference_crc(unstuffed)
            assert emu.log[-1] == unstuffed + bytes([crc & 0xFF, crc >> 8])
            # the SDK's stuffer itself, used as an oracle, agrees with ours byte for byte
            stuffed = ph.addStuffing(list(unstuffed) + [0, 0])
            crc = ph.updateCRC(0, stuffed, len(stuffed) - 2)
            stuffed[-2:] = [crc & 0xFF, crc >> 8]
            assert bytes(stuffed) == p2.write(1, 116, h("FF FF FD 00"))
            # and the stuffed status packet of the read comes back through the SDK unstuffed
            assert ph.read4ByteTxRx(port, 1, 116) == (value, sdk.COMM_SUCCESS, 0)
            assert ph.reboot(port, 1) == (sdk.COMM_SUCCESS, 0)
            assert emu.log[-1] == MANUAL_REBOOT
        finally:
            port.closePort()
