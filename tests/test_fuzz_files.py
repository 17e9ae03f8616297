"""Property-based fuzzing of the file parsers (hypothesis): scenario files (``sim/scenario.py``,
then the objects they name); the daemon's config is fuzzed in ``test_daemon_fuzz_config.py`` with
the strategies defined here. Any document, any value of any type, and garbled copies of the
shipped files: the answer is a valid scenario, or one ``ConfigError`` naming the field, never
another exception.

Also, through the real ``seagripd`` command: a config value of the wrong type gets the same
one-line, field-named error as an out-of-range one, and no traceback.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from helpers import FUZZ, garbled_text, keys_of, section, toml_values
from hypothesis import example, given, settings
from hypothesis import strategies as st

from seagrip.clients.launch import free_port, seagripd_command
from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.sequencer import GraspConfig
from seagrip.drivers.mujoco.objects import ObjectSpec
from seagrip.drivers.mujoco.scene import SceneSpec, build_model
from seagrip.sim.scenario import SCENARIO_DIR, load_scenario, parse_object, parse_scenario

# --- scenario files -----------------------------------------------------------------------------
object_tables = st.fixed_dictionaries(
    {"name": st.sampled_from(["big_cylinder", "hex", "b"]) | toml_values},
    optional={
        "shape": st.sampled_from(["cylinder", "box", "prism", "sphere"]) | toml_values,
        "sides": st.integers(-1, 40) | toml_values,
        "diameter": st.floats(0.0, 0.25) | toml_values,
        "size_x": st.floats(0.0, 0.25),
        "size_y": st.floats(0.0, 0.25),
        "mass": st.floats(0.0, 6.0) | toml_values,
        "yaw_deg": st.floats(-720, 720) | toml_values,
    },
)
scenario_documents = st.fixed_dictionaries(
    {},
    optional={
        "experiment": st.sampled_from(["fingertip", "envelop", "transition", "x"]) | toml_values,
        "controllers": st.lists(
            st.sampled_from(["mimo", "ftr-0.4", "ua-0.4", "mimo-then-0.5", "ftr-x", "ua-9"])
            | toml_values,
            max_size=4,
        )
        | toml_values,
        "objects": st.lists(object_tables | toml_values, max_size=3) | toml_values,
        "sweep": st.fixed_dictionaries(
            {},
            optional={
                "locations": st.lists(st.floats(0.0, 0.3) | toml_values, max_size=3),
                "distal_angles_deg": st.lists(st.floats(-10, 100), max_size=3) | toml_values,
                "friction": st.lists(st.floats(0.0, 4.0), max_size=3) | toml_values,
                "speed": toml_values,
            },
        )
        | toml_values,
        "grasp": section(keys_of(GraspConfig)) | toml_values,
        "seed": st.integers(-5, 2**40) | toml_values,
        "name": toml_values,
    },
)


@FUZZ
@given(data=scenario_documents)
def test_any_scenario_document_is_a_scenario_or_a_config_error(data):
    try:
        scenario = parse_scenario(data)
    except ConfigError as exc:
        assert exc.field and "\n" not in str(exc)
        return
    assert scenario.trials()


SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))


@FUZZ
@given(text=st.one_of(*[garbled_text(p) for p in SHIPPED]))
def test_garbled_scenario_files_are_a_scenario_or_a_config_error(tmp_path, text):
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    try:
        load_scenario(path)
    except ConfigError as exc:
        assert exc.field


@settings(max_examples=60, deadline=None)
@given(table=object_tables)
@example(table={"name": "tiny", "shape": "cylinder", "diameter": 1e-7})
@example(table={"name": "light", "shape": "cylinder", "diameter": 0.05, "mass": 1e-12})
@example(table={"name": "speck", "shape": "prism", "sides": 5, "diameter": 1e-6})
def test_every_object_a_file_may_name_builds_a_model(table):
    """An object that parses (scenario ``[[objects]]``, the sim's ``object`` table, a ``reset``)
    is one the simulator builds."""
    try:
        obj = parse_object(table)
    except ConfigError:
        return
    assert isinstance(obj, ObjectSpec)
    build_model(DEFAULT_PARAMS, SceneSpec(obj=obj))


# --- wrong types through the real command -------------------------------------------------------
WRONG_TYPES = [
    ("[sim]\nseed = 'x'\n", "sim", "sim.seed"),
    ("[sim]\nnoise = 3\n", "sim", "sim.noise"),
    ("[sim]\nlocation = 'far'\n", "sim", "sim.location"),
    ("[hardware]\nstale_after = 'x'\n", "hardware", "hardware.stale_after"),
    ("[loop]\nrate_hz = true\n", "sim", "loop.rate_hz"),
    ("[safety]\nlease_s = '0.5'\n", "sim", "safety.lease_s"),
    ("[zenoh]\nshared_memory = 'yes'\n", "sim", "zenoh.shared_memory"),
    ("[grasp]\nsqueeze_torque = 'high'\n", "sim", "grasp.squeeze_torque"),
    ("id = 7\n", "sim", "id"),
    ("[loop]\nrate_hz = 5000\n", "sim", "loop.rate_hz"),  # out of range: the same form
    ("[hil]\nseed = 'x'\n", "hil", "hil.seed"),
]

# The installed ``seagripd`` entry point, called once per command line in one interpreter (an
# interpreter start-up and the daemon's imports once, not once per config); each call's stderr
# is what the command writes to its file descriptor 2. JSON in (argv lists), JSON out.
EVERY_COMMAND_LINE = """
import json, os, sys, tempfile
from importlib.metadata import entry_points

(seagripd,) = entry_points(group="console_scripts", name="seagripd")
main = seagripd.load()
results = []
for argv in json.loads(sys.stdin.read()):
    with tempfile.TemporaryFile("w+") as err:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(err.fileno(), 2)
        try:
            code = main(argv)
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        err.seek(0)
        results.append([code, err.read()])
print(json.dumps(results))
"""


def _command_line(tmp_path, index: int, text: str, driver: str) -> list[str]:
    path = tmp_path / f"seagrip-{index}.toml"
    path.write_text(text)
    listen = f"tcp/127.0.0.1:{free_port()}"
    return ["--config", str(path), "--driver", driver, "--listen", listen]


@pytest.fixture(scope="module")
def every_wrong_type(tmp_path_factory) -> dict[int, tuple[int, str]]:
    """{index in WRONG_TYPES: (seagripd's exit status, its stderr)}."""
    tmp = tmp_path_factory.mktemp("wrong_types")
    argvs = [_command_line(tmp, i, text, driver) for i, (text, driver, _) in enumerate(WRONG_TYPES)]
    done = subprocess.run(
        [sys.executable, "-c", EVERY_COMMAND_LINE],
        input=json.dumps(argvs), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return {i: (code, err) for i, (code, err) in enumerate(json.loads(done.stdout))}


def _one_field_named_line(status: int, stderr: str, field: str) -> None:
    lines = stderr.strip().splitlines()
    assert status == 2, stderr
    assert "Traceback" not in stderr
    assert len(lines) == 1 and lines[0].startswith(f"seagripd: config error: {field}: "), lines


@pytest.mark.parametrize(
    ("index", "field"), [(i, field) for i, (_, _, field) in enumerate(WRONG_TYPES)]
)
def test_a_wrong_type_is_a_one_line_field_named_config_error(every_wrong_type, index, field):
    _one_field_named_line(*every_wrong_type[index], field)


def test_the_seagripd_process_exits_2_with_that_line(tmp_path):
    """The same from a process of its own: exit status 2, the one line on stderr."""
    text, driver, field = WRONG_TYPES[0]
    out = subprocess.run(
        seagripd_command(*_command_line(tmp_path, 0, text, driver)),
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    _one_field_named_line(out.returncode, out.stderr, field)
