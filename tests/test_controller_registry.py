"""The controller registry over entry points of the ``seagrip.controllers`` group: names checked,
built-ins reserved, lazy loading, broken plugins reported by name and skipped; the squeeze
stage's check of a plugin's commands; grasp requests and [grasp.<name>] tables."""

from __future__ import annotations

import sys
import textwrap
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from seagrip.controllers.errors import ConfigError, RequestRejected
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.plugin_squeeze import checked_command, plugin_squeeze
from seagrip.controllers.registry import ControllerError, ControllerRegistry
from seagrip.controllers.vocabulary import Code, Controller, GraspRequest, plugin_name_problem

GROUP = "seagrip.controllers"


@pytest.fixture
def plugin_module(tmp_path, monkeypatch):
    """A module ``reg_plugin_<n>`` on sys.path whose import is observable."""
    names = []

    def make(body: str) -> str:
        name = f"reg_plugin_{len(names)}_{abs(hash(str(tmp_path))) % 10**6}"
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
        names.append(name)
        return name

    monkeypatch.syspath_prepend(str(tmp_path))
    yield make
    for name in names:
        sys.modules.pop(name, None)


GOOD = """
    import numpy as np
    from seagrip.controllers.base import HandController

    class Hold(HandController):
        def __init__(self, config):
            self.config = dict(config)
        def reset(self, sense, motor_cmd):
            self.cmd = np.array(motor_cmd)
        def step(self, sense, dt):
            return self.cmd

    def factory(params, config):
        if config.get("gain", 1.0) < 0:
            raise ValueError("gain must be >= 0")
        return Hold(config)

    not_a_factory = 3
    def returns_nothing(params, config):
        return None
"""


def test_names_are_checked_and_builtins_reserved():
    assert plugin_name_problem("my_pd2") is None
    for bad in ("MyPD", "2pd", "my-pd", "", "a" * 65, 7):
        assert "not a controller name" in plugin_name_problem(bad)
    for reserved in ("mimo", "torque_ratio", "sea", "open", "hold", "adopted", "ftr", "ua"):
        assert "built-in" in plugin_name_problem(reserved)


def test_listing_loads_nothing_and_reports_bad_entries(plugin_module):
    module = plugin_module(GOOD)
    registry = ControllerRegistry(
        [
            EntryPoint("good", f"{module}:factory", GROUP),
            EntryPoint("Bad-Name", f"{module}:factory", GROUP),
            EntryPoint("mimo", f"{module}:factory", GROUP),
            EntryPoint("twice", f"{module}:factory", GROUP),
            EntryPoint("twice", f"{module}:returns_nothing", GROUP),
        ]
    )
    assert module not in sys.modules  # discovery reads metadata only
    described = registry.describe()
    assert described[0] == {"name": "mimo", "origin": "built-in", "ok": True}
    assert described[1] == {"name": "torque_ratio", "origin": "built-in", "ok": True}
    listed = {c["name"]: c for c in described[2:]}
    assert listed["good"]["ok"] and listed["good"]["entry_point"] == f"{module}:factory"
    assert "not a controller name" in listed["Bad-Name"]["error"]
    assert "registered more than once" in listed["twice"]["error"]
    shadow = [c for c in registry.controllers() if c.name == "mimo" and not c.builtin]
    assert shadow and "built-in name" in shadow[0].error  # the built-in still wins
    assert registry.names() == ("mimo", "torque_ratio", "good")
    assert module not in sys.modules
    registry.load("good")
    assert module in sys.modules  # loaded on first use


def test_a_plugin_that_fails_to_import_is_reported_and_the_others_load(plugin_module):
    good = plugin_module(GOOD)
    broken = plugin_module("import seagrip_no_such_dependency\n")
    registry = ControllerRegistry(
        [
            EntryPoint("broken", f"{broken}:factory", GROUP),
            EntryPoint("good", f"{good}:factory", GROUP),
            EntryPoint("not_callable", f"{good}:not_a_factory", GROUP),
        ]
    )
    bad = {c.name: c for c in registry.load_all()}
    assert set(bad) == {"broken", "not_callable"}
    assert "ModuleNotFoundError" in bad["broken"].error
    assert "seagrip_no_such_dependency" in bad["broken"].error
    assert "not callable" in bad["not_callable"].error
    assert registry.names() == ("mimo", "torque_ratio", "good")
    with pytest.raises(ControllerError, match="'broken'"):
        registry.load("broken")
    with pytest.raises(RequestRejected) as err:
        registry.check_grasp("broken")
    assert err.value.code == Code.CONTROLLER_ERROR and "ModuleNotFoundError" in err.value.message
    with pytest.raises(RequestRejected) as err:
        registry.check_grasp("nobody")
    assert err.value.code == Code.OUT_OF_RANGE
    assert err.value.message == "controller: 'nobody' is not one of mimo, torque_ratio, good"


def test_factories_are_checked(plugin_module):
    module = plugin_module(GOOD)
    registry = ControllerRegistry(
        [
            EntryPoint("good", f"{module}:factory", GROUP),
            EntryPoint("nothing", f"{module}:returns_nothing", GROUP),
        ]
    )
    ctrl = registry.create("good", DEFAULT_PARAMS, {"gain": 2.0, "tune": {"gain": [0, 4]}})
    assert ctrl.config == {"gain": 2.0}  # the tuner's bounds are not the controller's
    with pytest.raises(ControllerError, match="factory raised ValueError: gain must be >= 0"):
        registry.create("good", DEFAULT_PARAMS, {"gain": -1.0})
    with pytest.raises(ControllerError, match="not a HandController"):
        registry.create("nothing", DEFAULT_PARAMS, {})
    with pytest.raises(ConfigError, match="controller: 'mimo' is not one of"):
        registry.load("mimo")  # the built-ins are the sequencer's own


def test_grasp_requests_take_plugin_names_and_the_sequencer_checks_them(plugin_module):
    assert GraspRequest(controller="mimo").controller is Controller.MIMO
    assert GraspRequest(controller="my_pd").controller == "my_pd"
    for bad in ("My PD", "sea", 3):
        with pytest.raises(RequestRejected) as err:
            GraspRequest(controller=bad)
        assert err.value.field == "controller"
    module = plugin_module(GOOD)
    registry = ControllerRegistry([EntryPoint("good", f"{module}:factory", GROUP)])

    def squeeze(name, tables=None, joint_angles=True):
        return plugin_squeeze(
            DEFAULT_PARAMS, GraspRequest(controller=name), tables or {},
            joint_angles, registry,
        )  # fmt: skip

    assert squeeze("mimo") is None
    assert squeeze("good").sea_modes == ("good",) * 4
    with pytest.raises(RequestRejected) as err:
        squeeze("other")
    assert err.value.code == Code.OUT_OF_RANGE and "mimo, torque_ratio, good" in err.value.message
    with pytest.raises(RequestRejected) as err:
        squeeze("good", {"good": {"gain": -1.0}})
    assert err.value.code == Code.CONTROLLER_ERROR and "gain must be >= 0" in err.value.message
    with pytest.raises(RequestRejected) as err:
        squeeze("good", joint_angles=False)
    assert err.value.code == Code.UNSUPPORTED
    with pytest.raises(RequestRejected) as err:  # a torque it would not use
        plugin_squeeze(
            DEFAULT_PARAMS, GraspRequest(controller="good", torque=0.5), {}, True, registry
        )
    assert err.value.field == "torque" and "[grasp.good] table" in err.value.message


@pytest.mark.parametrize(
    ("command", "why"),
    [
        ([0.1, 0.2, 0.3], r"shape \(3,\)"),
        (np.zeros((2, 2)), r"shape \(2, 2\)"),
        ([0.1, float("nan"), 0.3, 0.4], "non-finite"),
        ([0.1, 0.2, float("inf"), 0.4], "non-finite"),
        (None, r"shape \(\)"),
        ("abcd", "step returned str"),
        ([0.1, 0.2, 1j, 0.4], "step returned list"),
    ],
)
def test_a_bad_command_names_the_controller(command, why):
    with pytest.raises(ControllerError, match=why) as err:
        checked_command("my_pd", command)
    assert str(err.value).startswith("controller 'my_pd': ")


def test_a_good_command_comes_back_as_floats():
    assert checked_command("my_pd", np.array([1, 2, 3, 4])) == [1.0, 2.0, 3.0, 4.0]
    assert checked_command("my_pd", (0.5, 0.25, 0.5, 0.25)) == [0.5, 0.25, 0.5, 0.25]


def test_grasp_tables_of_unknown_controllers_are_refused():
    from seagrip.controllers.sequencer import GraspConfig

    with pytest.raises(ConfigError) as err:
        GraspConfig.from_mapping({"no_such_controller": {"gain": 1.0}})
    assert err.value.field == "grasp.no_such_controller"
    assert "plugin controller's table" in err.value.reason
    with pytest.raises(ConfigError, match="grasp.squeeze_torqe"):
        GraspConfig.from_mapping({"squeeze_torqe": 0.5})


def test_a_plugin_gets_its_own_copy_of_the_sensing():
    from seagrip.controllers.base import HandController, Proprioception
    from seagrip.controllers.plugin_squeeze import PluginSqueeze

    class Meddler(HandController):
        def reset(self, sense, motor_cmd):
            self.cmd = motor_cmd

        def step(self, sense, dt):
            sense.q[0] = sense.tau[1] = 99.0  # changes only its own copy
            return self.cmd

    sense = Proprioception(0.0, [0.1] * 4, [0.1] * 4, [0.2] * 4, [0.0] * 4, [0.3] * 4)
    squeeze = PluginSqueeze("meddler", Meddler())
    squeeze.reset(sense, [0.5, 0.5, 0.5, 0.5])
    command = squeeze.step(sense, 0.002)
    assert sense.q == [0.2] * 4 and sense.tau == [0.3] * 4
    assert command == [0.5] * 4
    command[0] = 7.0  # the tick's command is a new list, not the plugin's own
    assert squeeze.step(sense, 0.002) == [0.5] * 4
