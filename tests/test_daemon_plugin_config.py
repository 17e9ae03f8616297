"""seagripd's config checks a plugin controller's [grasp.<name>] table (the daemon's unit test)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def test_seagripd_config_checks_plugin_tables(installed_plugins, tmp_path):
    """What ``seagripd --check-config`` reports: a table its plugin refuses, a table of no
    installed controller; a broken plugin's table does not stop the daemon."""
    from seagrip.controllers.errors import ConfigError
    from seagrip.daemon.config import from_mapping

    with pytest.raises(ConfigError) as err:
        from_mapping({"grasp": {"pd_squeeze": {"stiffness": -1.0}}})
    assert err.value.field == "grasp.pd_squeeze.stiffness"
    with pytest.raises(ConfigError) as err:
        from_mapping({"grasp": {"pd_sqeeze": {"stiffness": 0.4}}})
    assert err.value.field == "grasp.pd_sqeeze" and "installed: " in err.value.reason
    assert "pd_squeeze" in err.value.reason
    config = from_mapping({"grasp": {"broken_import": {"gain": 1.0}}})
    assert config.grasp["broken_import"] == {"gain": 1.0}
    config_file = tmp_path / "bad.toml"
    config_file.write_text("[grasp.pd_squeeze]\nki = -3.0\n")
    env = {**os.environ, "PYTHONPATH": str(installed_plugins)}
    check = [sys.executable, "-m", "seagrip.daemon.main", "--check-config"]
    done = subprocess.run(
        [*check, "--config", str(config_file)], capture_output=True, text=True, timeout=60, env=env
    )
    assert done.returncode != 0 and "grasp.pd_squeeze.ki" in done.stderr, done.stderr
