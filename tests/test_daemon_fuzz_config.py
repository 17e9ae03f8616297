"""Property-based fuzzing of the daemon's config (``daemon/config.py``, then the driver it
builds; hypothesis, with the strategies of ``test_fuzz_files.py``): any document, any value of any
type, garbled copies of ``deploy/seagrip.toml``. The answer is a config, or one ``ConfigError``
naming the field, never another exception.
"""

from __future__ import annotations

import datetime
import tomllib

import pytest
from helpers import FUZZ, REPO, garbled_text, keys_of, section, toml_values
from hypothesis import given
from hypothesis import strategies as st

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.safety import SafetyConfig
from seagrip.controllers.sequencer import GraspConfig
from seagrip.daemon import config as configuration
from seagrip.daemon.ecosystem_config import RecorderConfig, Ros2Config
from seagrip.daemon.preflight import build_driver
from seagrip.drivers.hardware import HardwareDriver
from seagrip.drivers.hil import HilDriver
from seagrip.drivers.mujoco.driver import make_sim_driver

SECTIONS = {
    "loop": keys_of(configuration.LoopConfig),
    "zenoh": keys_of(configuration.ZenohConfig),
    "safety": keys_of(SafetyConfig),
    "recorder": keys_of(RecorderConfig),
    "ros2": keys_of(Ros2Config),
    "grasp": keys_of(GraspConfig),
    "sim": keys_of(make_sim_driver),
    "hardware": keys_of(HardwareDriver),
    "hil": keys_of(HilDriver),
}
config_documents = st.fixed_dictionaries(
    {},
    optional={
        "id": st.sampled_from(["left", "a/b", ""]) | toml_values,
        "driver": st.sampled_from(["sim", "hardware", "hil", "usb"]) | toml_values,
        **{name: section(keys) | toml_values for name, keys in SECTIONS.items()},
    },
)


def build_config(data: dict):
    """The config and, for an accepted one, its driver (built, not opened)."""
    try:
        cfg = configuration.from_mapping(data)
    except ConfigError as exc:
        assert exc.field and "\n" not in str(exc)
        return None
    try:
        build_driver(cfg)
    except ConfigError as exc:
        assert exc.field.startswith(f"{cfg.driver}."), exc.field
    return cfg


@FUZZ
@given(data=config_documents)
def test_any_config_document_is_a_config_or_a_config_error(data):
    build_config(data)


@FUZZ
@given(text=garbled_text(REPO / "deploy" / "seagrip.toml") | st.text(max_size=200))
def test_garbled_config_files_are_a_config_or_a_config_error(tmp_path, text):
    path = tmp_path / "seagrip.toml"
    path.write_text(text)
    try:
        cfg = configuration.load(path)
    except ConfigError as exc:
        assert exc.field
        return
    build_config(tomllib.loads(path.read_text()))  # as load() read it (newlines translated)
    assert cfg.driver in configuration.DRIVER_NAMES


def test_toml_dates_are_refused_like_any_wrong_type():
    with pytest.raises(ConfigError) as err:
        configuration.from_mapping({"loop": {"rate_hz": datetime.date(2024, 1, 1)}})
    assert err.value.field == "loop.rate_hz"
