"""docs/controllers.md stays true: the files its commands write are valid for the example plugin
(the daemon's config, the development scenario beside MIMO and its tuning space), and the
example package it installs is the one the suite installs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from plugin_packages import EXAMPLE

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = (ROOT / "docs" / "controllers.md").read_text()


def heredocs() -> list[str]:
    """The bodies of the tutorial's ``cat > FILE <<'EOF' ... EOF`` commands, in order."""
    return re.findall(r"<<'EOF'\n(.*?)\nEOF\n", TUTORIAL, re.S)


def test_the_example_package_registers_what_the_tutorial_says():
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())
    points = project["project"]["entry-points"]["seagrip.controllers"]
    assert points == {"pd_squeeze": "pd_squeeze:make_controller"}
    assert 'pd_squeeze = "pd_squeeze:make_controller"' in TUTORIAL
    assert "pip install --no-build-isolation -e examples/pd_squeeze" in TUTORIAL


def test_the_tutorials_files_are_valid(installed_plugins, tmp_path):
    from seagrip.controllers.sequencer import GraspConfig
    from seagrip.sim.scenario import SCENARIO_DIR, parse_scenario
    from seagrip.sim.tune_space import search_space

    daemon_toml, appended = heredocs()
    daemon_config = tmp_path / "pd-seagripd.toml"
    daemon_config.write_text(daemon_toml)
    env = {**os.environ, "PYTHONPATH": str(installed_plugins)}
    check = [sys.executable, "-m", "seagrip.daemon.main", "--check-config"]
    done = subprocess.run(
        [*check, "--config", str(daemon_config)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    grasp = tomllib.loads(daemon_toml)["grasp"]
    assert GraspConfig.from_mapping(grasp).plugins == {"pd_squeeze": {"stiffness": 0.4}}

    # cp dev-fingertip.toml pd-dev.toml; sed the controllers line; append the tables
    sed = re.search(r"sed -i 's/\^controllers = \.\*/(.*?)/' pd-dev\.toml", TUTORIAL).group(1)
    text = (SCENARIO_DIR / "dev-fingertip.toml").read_text()
    text = re.sub(r"(?m)^controllers = .*", sed, text) + "\n" + appended
    scenario = parse_scenario(tomllib.loads(text), "dev-fingertip")
    assert scenario.labels == ["mimo", "pd_squeeze"]
    assert len(scenario.trials()) == 360  # 180 trials each
    space = {p.name: p for p in search_space(scenario.grasp, controller="pd_squeeze")}
    assert set(space) == {"pd_squeeze.stiffness", "pd_squeeze.damping", "pd_squeeze.ki"}
    assert (space["pd_squeeze.stiffness"].low, space["pd_squeeze.stiffness"].high) == (0.05, 2.0)
    assert not space["pd_squeeze.ki"].integer  # ki = 12.0: searched over floats
