"""The deployment files: the systemd unit is valid and has what the daemon relies on; the zenoh
configs parse; the example seagrip config loads (see also test_daemon_config)."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from seagrip.clients.transport import zenoh_config

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


def unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str
    parser.read_string((DEPLOY / "seagripd.service").read_text())
    return parser


def test_unit_contract():
    service = unit()["Service"]
    assert service["Type"] == "notify"
    assert service["NotifyAccess"] == "main"
    assert service["WatchdogSec"] == "2s"
    assert service["Restart"] == "on-failure"
    assert service["ExecStart"].split()[0].endswith("/seagripd")
    assert "--config" in service["ExecStart"]
    assert service["NoNewPrivileges"] == "yes" and service["ProtectSystem"] == "strict"
    assert service["SupplementaryGroups"] == "dialout"
    text = (DEPLOY / "seagripd.service").read_text()
    assert "DeviceAllow=char-ttyUSB rw" in text and "DevicePolicy=closed" in text


def _verify(tmp_path: Path, text: str) -> list[str]:
    """``systemd-analyze verify`` of the unit ``text`` with ExecStart pointing at this venv's
    seagripd (verify wants the binary to exist); the lines that name the unit."""
    seagripd = Path(sys.executable).with_name("seagripd")
    assert seagripd.is_file(), f"{seagripd}: install the package (pip install -e .)"
    text = text.replace("/opt/seagrip/venv/bin/seagripd", str(seagripd))
    path = tmp_path / "seagripd.service"
    path.write_text(text)
    out = subprocess.run(
        ["systemd-analyze", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    return [line for line in (out.stdout + out.stderr).splitlines() if "seagripd.service" in line]


NO_SYSTEMD_ANALYZE = "systemd-analyze is not installed (package systemd): the unit is not verified"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason=NO_SYSTEMD_ANALYZE)
def test_unit_verifies(tmp_path):
    assert _verify(tmp_path, (DEPLOY / "seagripd.service").read_text()) == []


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason=NO_SYSTEMD_ANALYZE)
def test_verify_would_catch_a_broken_unit(tmp_path):
    """The verification above can fail: a misspelt directive and a bad value are reported."""
    text = (DEPLOY / "seagripd.service").read_text()
    broken = text.replace("Restart=on-failure", "Restart=on-failur").replace(
        "NoNewPrivileges=yes", "NoNewPrivilegs=yes"
    )
    problems = _verify(tmp_path, broken)
    assert any("NoNewPrivilegs" in line for line in problems), problems
    assert any("on-failur" in line for line in problems), problems


def test_unit_allows_what_the_drivers_open():
    """socketcan encoders need AF_CAN, zenoh AF_INET/AF_INET6/AF_UNIX."""
    families = unit()["Service"]["RestrictAddressFamilies"].split()
    assert {"AF_CAN", "AF_INET", "AF_INET6", "AF_UNIX"} <= set(families)


def test_credentials_example_is_what_zenoh_reads():
    """zenoh reads every line of the dictionary as ``user:password``: no comments, no blanks,
    and the users the ACL names."""
    lines = (DEPLOY / "credentials.example").read_text().splitlines()
    assert lines and all(line.count(":") == 1 and not line.startswith("#") for line in lines)
    users = {line.split(":")[0] for line in lines}
    acl = (DEPLOY / "zenoh-acl.json5").read_text()
    assert users == {"operator", "observer"} and all(f'"{u}"' in acl for u in users)


@pytest.mark.parametrize("name", ["zenoh-acl.json5", "zenoh-tls.json5", "zenoh-client-tls.json5"])
def test_zenoh_configs_parse(name):
    """They load as the base of the one config builder (the daemon's peer, or a client)."""
    mode = "client" if "client" in name else "peer"
    conf = zenoh_config(mode=mode, config_file=DEPLOY / name)
    assert conf.get_json("transport") is not None
    assert conf.get_json("mode") == f'"{mode}"'
    assert conf.get_json("scouting/multicast/enabled") == "false"


def test_udev_rule_sets_the_latency_timer():
    rules = (DEPLOY / "99-seagrip-serial.rules").read_text()
    assert 'ATTR{latency_timer}="1"' in rules and 'DRIVERS=="ftdi_sio"' in rules
