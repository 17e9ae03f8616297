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


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_unit_verifies(tmp_path):
    seagripd = Path(sys.executable).with_name("seagripd")
    text = (DEPLOY / "seagripd.service").read_text()
    text = text.replace("/opt/seagrip/venv/bin/seagripd", str(seagripd))
    path = tmp_path / "seagripd.service"
    path.write_text(text)
    out = subprocess.run(
        ["systemd-analyze", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    problems = [
        line for line in (out.stdout + out.stderr).splitlines() if "seagripd.service" in line
    ]
    assert problems == [], problems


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
