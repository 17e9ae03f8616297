"""seagripd configuration: TOML file, documented defaults, command-line overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from seagrip.clients.errors import ConfigError
from seagrip.daemon import config as configuration
from seagrip.daemon.main import parse_args

REPO = Path(__file__).resolve().parents[1]


def test_defaults_are_the_sim_on_loopback():
    cfg = configuration.load(None)
    assert cfg.driver == "sim" and cfg.id == "gripper"
    assert cfg.loop.rate_hz == 500.0
    assert cfg.zenoh.listen == ("tcp/127.0.0.1:7447",)
    assert cfg.zenoh.connect == ()
    assert cfg.sim["object"] == "big_cylinder"


def test_example_config_in_deploy_loads():
    cfg = configuration.load(REPO / "deploy" / "seagrip.toml")
    assert cfg.driver in configuration.DRIVER_NAMES
    assert 100 <= cfg.loop.rate_hz <= 1000


def test_file_values_and_flag_overrides(tmp_path):
    path = tmp_path / "seagrip.toml"
    path.write_text(
        'id = "left"\n[loop]\nrate_hz = 250\n[safety]\nlease_s = 0.2\n'
        '[zenoh]\nlisten = ["tcp/127.0.0.1:9000"]\n[sim]\nobject = "small_box"\n'
    )
    cfg = configuration.load(path)
    assert (cfg.id, cfg.loop.rate_hz, cfg.safety.lease_s) == ("left", 250, 0.2)
    assert cfg.sim["object"] == "small_box" and cfg.sim["location"] == 0.12  # merged defaults
    assert configuration.from_mapping({"grasp": {"approach_timeout": 4.0}}).grasp == {
        "approach_timeout": 4.0
    }
    cfg = configuration.with_overrides(
        cfg, rate_hz=1000.0, listen=["tcp/127.0.0.1:9001"], gripper_id="right"
    )
    assert (cfg.id, cfg.loop.rate_hz, cfg.zenoh.listen) == (
        "right",
        1000.0,
        ("tcp/127.0.0.1:9001",),
    )


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("speed = 3\n", "speed"),
        ("[loop]\nrate_hz = 5000\n", "loop.rate_hz"),
        ("[loop]\nrate_hz = 'fast'\n", "loop.rate_hz"),
        ("[loop]\nrate = 500\n", "loop.rate"),
        ("[safety]\nlease_s = 20.0\n", "safety.lease_s"),
        ("[safety]\nstale_ticks = 2.5\n", "safety.stale_ticks"),
        ("[zenoh]\nlisten = 'tcp/127.0.0.1:1'\n", "zenoh.listen"),
        ("[zenoh]\nlisten = ['localhost']\n", "zenoh.listen"),
        ("[zenoh]\nconfig_file = '/nonexistent.json5'\n", "zenoh.config_file"),
        ("driver = 'usb'\n", "driver"),
        ("id = 'a/b'\n", "id"),
        ("loop = 3\n", "loop"),
        ("[loop\n", "config"),
        ("[grasp]\nsqueeze_torque = -1.0\n", "grasp.squeeze_torque"),
        ("[grasp]\nsqueeze_force = 1.0\n", "grasp.squeeze_force"),
    ],
)
def test_bad_config_names_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        configuration.load(path)
    assert err.value.field == field


def test_missing_file():
    with pytest.raises(ConfigError) as err:
        configuration.load("/nonexistent/seagrip.toml")
    assert err.value.field == "config"


def test_command_line():
    args = parse_args(
        [
            "--sim",
            "--rate",
            "1000",
            "--listen",
            "tcp/127.0.0.1:1",
            "--listen",
            "tcp/127.0.0.1:2",
            "--id",
            "x",
        ]
    )
    assert args.driver == "sim" and args.rate == 1000.0 and args.gripper_id == "x"
    assert args.listen == ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"]
    assert parse_args(["--driver", "hil"]).driver == "hil"
    with pytest.raises(SystemExit):
        parse_args(["--sim", "--driver", "hardware"])


# --- seagripd --check-config, --version, --help (the real command line, in-process) ----------
def _seagripd(capsys, *argv: str) -> tuple[int, str, str]:
    from seagrip.daemon.main import main

    try:
        status = main(list(argv))
    except SystemExit as exc:  # --version and --help exit through argparse
        status = exc.code
    out = capsys.readouterr()
    return status, out.out, out.err


def test_check_config_passes_the_deploy_file_and_names_a_bad_key(capsys, tmp_path):
    deploy = Path(__file__).parent.parent / "deploy" / "seagrip.toml"
    status, out, err = _seagripd(capsys, "--check-config", "--config", str(deploy))
    assert status == 0, err
    assert f"{deploy}: ok" in out and "zenoh: ok" in out and "driver: ok" in out
    bad = tmp_path / "bad.toml"
    bad.write_text(deploy.read_text().replace("rate_hz = 500.0", "rat_hz = 500.0", 1))
    status, out, err = _seagripd(capsys, "--check-config", "--config", str(bad))
    assert status == 2
    assert "loop.rat_hz: unknown key (did you mean rate_hz?" in err


def test_check_config_opens_no_device_and_no_port(capsys, tmp_path):
    """A hardware config whose devices do not exist passes (nothing is opened), a config whose
    credentials file is missing does not (zenoh would fail on it at start)."""
    hw = tmp_path / "hw.toml"
    hw.write_text(
        'driver = "hardware"\n[hardware]\nport = "/dev/seagrip-no-such-port"\n'
        'can_interface = "slcan"\ncan_channel = "/dev/seagrip-no-such-adapter"\n'
        f'[recorder]\ndir = "{tmp_path}"\n[zenoh]\nlisten = ["tcp/127.0.0.1:1"]\n'
    )
    status, out, err = _seagripd(capsys, "--check-config", "--config", str(hw))
    assert status == 0, err
    zenoh_file = tmp_path / "zenoh.json5"
    zenoh_file.write_text(
        '{ transport: { auth: { usrpwd: { dictionary_file: "/nonexistent" } } } }'
    )
    with_credentials = tmp_path / "cred.toml"
    with_credentials.write_text(f'[zenoh]\nconfig_file = "{zenoh_file}"\n')
    status, _, err = _seagripd(capsys, "--check-config", "--config", str(with_credentials))
    assert status == 2 and "dictionary_file: /nonexistent: no such file" in err


def test_version_and_a_help_without_markup(capsys):
    status, out, _ = _seagripd(capsys, "--version")
    assert status == 0 and out.startswith("seagripd 0.") and "protocol v1" in out
    status, out, _ = _seagripd(capsys, "--help")
    assert status == 0 and "``" not in out and ":class:" not in out
    for option in ("--driver", "--check-config", "--listen", "--rate", "--id", "--zenoh-config"):
        line = next(x for x in out.splitlines() if x.strip().startswith(option))
        rest = out[out.index(line) :].split("\n  --", 1)[0]
        assert len(rest.split()) > 3, f"{option} has no help: {rest!r}"
    assert "SIGHUP" in out and "exit status" in out
