"""Shared fixtures: the real sim driver under the daemon's supervisor, ticked without a clock."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "egl")

# hypothesis profiles, chosen with HYPOTHESIS_PROFILE (default ci): ci runs every fuzzer's full
# example count on a fixed seed (a red run repeats); dev a few dozen random examples, for a
# quick local loop. The fuzzers leave max_examples to the profile (helpers.FUZZ).
settings.register_profile("ci", max_examples=200, derandomize=True, print_blob=True)
settings.register_profile("dev", max_examples=25)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_collection_modifyitems(config, items):
    """Under ``pytest -n N --dist loadgroup`` (``make test``) a module's tests stay on one
    worker, so its module-scoped daemons start once; a module can join a named group instead
    (``pytestmark = pytest.mark.xdist_group(...)``) to run one after another with the other
    modules of that group, never side by side on two cores: ``"ray"`` for the modules that
    start Ray clusters, ``"rig"`` for those that run an emulator process beside a real-time
    daemon)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


class SimLoop:
    """A sim driver run by the daemon's supervisor (``run_tick``), with streamed SEA requests."""

    LEASE_S = 5.0  # [s] the longest lease the default safety settings allow

    def __init__(self, driver):
        from seagrip.controllers.shell import start_from_driver
        from seagrip.controllers.supervisor import Supervisor

        self.driver = driver
        low, high = driver.motor_limits
        self.supervisor = Supervisor(
            driver.params, low, high, driver.control_period, open_pose=driver.open_pose_motor()
        )
        self.now = 0.0
        start_from_driver(self.supervisor, driver, self.now)
        self.commands: list[list[float]] = []

    @property
    def sense(self):
        return self.supervisor.sense

    @property
    def model(self):
        return self.supervisor.model

    def sea(self, modes, setpoints=None) -> None:
        """Apply a ``sea`` request: four modes, four setpoints (``None``: hold what it measures)."""
        from seagrip.controllers.vocabulary import SeaRequest

        setpoints = [None] * 4 if setpoints is None else [float(x) for x in setpoints]
        request = SeaRequest(tuple(modes), tuple(setpoints), lease=self.LEASE_S)
        reply = self.supervisor.apply(request, self.now)
        assert reply.ok, reply

    def run(self, seconds: float):
        from seagrip.controllers.shell import run_for

        def keep(out, now) -> bool:
            self.commands.append(out.command)
            return False

        self.now = run_for(self.supervisor, self.driver, seconds, self.now, keep).now
        return self.sense


@pytest.fixture
def sim_loop():
    from seagrip.drivers.mujoco.driver import SimDriver
    from seagrip.drivers.mujoco.scene import SceneSpec

    opened = []

    def make(**scene_kwargs):
        driver = SimDriver(SceneSpec(**scene_kwargs))
        driver.open()
        opened.append(driver)
        return SimLoop(driver)

    yield make
    for driver in opened:
        driver.close()


@pytest.fixture(scope="session")
def plugin_site(tmp_path_factory):
    """The example plugin controller (examples/pd_squeeze) and the failing test plugins
    (tests/plugins/faulty), pip-installed once per session into a directory of their own."""
    from plugin_packages import EXAMPLE, FAULTY, pip_install

    return pip_install([EXAMPLE, FAULTY], tmp_path_factory.mktemp("plugins"))


@pytest.fixture(scope="module")
def installed_plugins(plugin_site):
    """The plugins of ``plugin_site`` on ``sys.path`` for one test module (so modules that do
    not ask for them, such as a Ray cluster's, see none); yields the directory (subprocesses
    need it as ``PYTHONPATH``)."""
    import sys

    from seagrip.controllers.registry import rediscover

    sys.path.insert(0, str(plugin_site))
    rediscover()
    yield plugin_site
    sys.path.remove(str(plugin_site))
    rediscover()


@pytest.fixture(scope="session")
def sim_daemon():
    """One seagripd on the sim driver with the default configuration, shared by every test
    module that needs nothing else (started on first use, stopped at the end of the session).
    Modules take it through their own fixture, which hands it over restored
    (``helpers.restore_default_scene``): idle, open, the big cylinder at 120 mm. It runs at
    ``helpers.DEFAULT_RATE_HZ``, which the rate checks of those modules take as given."""
    from helpers import DEFAULT_RATE_HZ, deployed_daemon

    with deployed_daemon(gripper_id="shared") as daemon:
        assert daemon.info["rate_hz"] == DEFAULT_RATE_HZ
        yield daemon


@pytest.fixture(scope="module")
def daemon(sim_daemon):
    """``sim_daemon`` for one test module, handed over restored and restored again after it
    (``helpers.restore_default_scene``). A module that needs more defines its own ``daemon``."""
    from helpers import restore_default_scene

    restore_default_scene(sim_daemon)
    yield sim_daemon
    restore_default_scene(sim_daemon)
