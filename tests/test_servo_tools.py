"""Hardware bring-up tools against the byte-level servo-bus emulator, through the real serial
driver (``ServoBus`` on a pty): ``seagrip scan``, ``seagrip servo set-id|set-baud|status|reboot``,
and the message a latched hardware alert gives at start-up."""

from __future__ import annotations

import json

import pytest

from seagrip.drivers.cli import main
from seagrip.drivers.emulators.servo_bus import ServoBusEmulator

WINDOW = ["--window", "0.05"]  # the emulator answers at once; hardware needs the default


@pytest.fixture
def bus():
    """A factory-new XL430 (id 1, 57600 baud) and an XM430 at id 7, 1 Mbaud; each servo hears
    only its own baud rate, as on a real bus."""
    emu = ServoBusEmulator(
        {1: "XL430-W250", 7: "XM430-W350"}, check_baud=True, bauds={7: 1_000_000}
    ).start()
    yield emu
    emu.stop()


def run(capsys, *args: str) -> tuple[int, dict]:
    status = main([*args, "--json"])
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert len(lines) == 1, out
    data = json.loads(lines[0])
    assert data["ok"] is (status == 0)
    return status, data


def test_scan_finds_every_servo_at_its_baud(capsys, bus):
    status, data = run(capsys, "scan", "--port", bus.port, *WINDOW)
    assert status == 0
    found = {(s["id"], s["baud"], s["model"], s["firmware"]) for s in data["servos"]}
    assert found == {(1, 57600, "XL430-W250", 45), (7, 1_000_000, "XM430-W350", 45)}
    assert 4_000_000 in data["bauds"] and 57600 in data["bauds"]
    assert main(["scan", "--port", bus.port, "--baud", "57600", *WINDOW]) == 0
    human = capsys.readouterr().out
    assert "id   1" in human and "XL430-W250" in human and "id   7" not in human


def test_set_id_and_set_baud(capsys, bus):
    status, data = run(capsys, "servo", "set-id", "--port", bus.port, "--new-id", "3")
    assert status == 0 and data["new_id"] == 3 and data["baud"] == 57600  # found by itself
    assert set(bus.servos) == {3, 7}
    status, data = run(capsys, "servo", "set-id", "--port", bus.port, "--id", "3", "--new-id", "7")
    assert status == 2 and data["error"]["code"] == "usage"  # taken, even at another baud
    assert "XM430-W350" in data["error"]["message"]
    args = ["servo", "set-baud", "--port", bus.port, "--id", "3", "--baud", "57600"]
    status, data = run(capsys, *args, "--new-baud", "4000000")
    assert status == 0 and data["new_baud"] == 4_000_000
    assert bus.servos[3].baud == 4_000_000
    status, data = run(capsys, "servo", "status", "--port", bus.port, "--id", "3")
    assert data["baud"] == 4_000_000 and data["torque"] is False
    assert main(["servo", "set-baud", "--port", bus.port, "--id", "3", "--new-baud", "12345"]) == 2
    assert "argument --new-baud" in capsys.readouterr().err


def test_a_missing_servo_is_named_with_a_hint(capsys, bus):
    assert main(["servo", "status", "--port", bus.port, "--id", "9", "--baud", "57600"]) == 1
    err = capsys.readouterr().err
    assert "id 9" in err and "seagrip scan" in err and "Traceback" not in err
    status, data = run(capsys, "scan", "--port", "/dev/seagrip-no-such-port", *WINDOW)
    assert status == 1 and data["error"]["code"] == "not_connected"


def test_a_latched_hardware_alert_is_shown_and_cleared_by_a_reboot(capsys, bus):
    bus.raise_hardware_error(1, 0x20)  # overload: torque off, alert bit latched
    _, data = run(capsys, "scan", "--port", bus.port, "--baud", "57600", *WINDOW)
    assert data["servos"][0]["alert"] and data["servos"][0]["hardware_error"] == "overload"
    _, data = run(capsys, "servo", "status", "--port", bus.port, "--id", "1")
    assert data["hardware_error"] == "overload"
    _, data = run(capsys, "servo", "reboot", "--port", bus.port, "--id", "1")
    assert data["hardware_error"] == "none"
    assert not bus.servos[1].hardware_error


def test_the_driver_says_how_to_recover_from_a_latched_alert_at_start_up():
    from seagrip.drivers.emulators import Emulators
    from seagrip.drivers.errors import DriverError
    from seagrip.drivers.registry import make_driver

    with Emulators() as emu:
        emu.servo_bus.raise_hardware_error(2, 0x20)
        cfg = {
            "port": emu.servo_port,
            "can_interface": "slcan",
            "can_channel": emu.can_channel,
            "calibration": emu.calibration(),
            "timeout": 0.05,
            "budget": 0.25,
            "reboot_on_alert": False,  # (the default reboots it, logged)
        }
        drv = make_driver("hardware", cfg)
        with pytest.raises(DriverError) as err:
            drv.open()
    message = str(err.value)
    assert "hardware alert" in message
    assert f"seagrip servo reboot --port {emu.servo_port} --id 2" in message
    assert "docs/hardware.md" in message
