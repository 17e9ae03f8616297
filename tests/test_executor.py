"""Where trials run: the local process pool and Ray (an existing cluster started with
``ray start``, and a local instance started for one command) give the same rows for the same
seeds; bad executors, addresses and missing packages are typed errors, fast."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import pytest
from helpers import tiny_scenario
from ray_head import free_port, shared_head

from seagrip.controllers.errors import ConfigError, RequestRejected
from seagrip.sim.cli import main as sim_main
from seagrip.sim.executor import (
    ProcessExecutor,
    ProgressBar,
    RayExecutor,
    open_executor,
    run_trials,
    runtime_fingerprint,
)
from seagrip.sim.experiment import RunnerConfig
from seagrip.sim.scenario import parse_scenario

pytestmark = pytest.mark.xdist_group("ray")  # Ray clusters: one at a time

ray = pytest.importorskip("ray")

# two objects, two touch poses, two replicates on the randomised bench: 12 trials that differ
SCENARIO = {
    "name": "executor-check",
    "experiment": "fingertip",
    "controllers": ["mimo", "ftr-0.4", "ua-0.4"],
    "objects": [
        {"name": "cyl", "shape": "cylinder", "diameter": 0.056},
        {"name": "hex", "shape": "prism", "sides": 6, "diameter": 0.054},
    ],
    "sweep": {"locations": [0.11], "distal_angles_deg": [15, 45], "friction": [0.9]},
}
TOML = tiny_scenario("executor-check", ["mimo", "ftr-0.4"])  # 4 trials, 2 of MIMO
COMMON = ["--no-figures", "--quiet", "--seed", "4"]
RAY_START_TIMED_OUT = "The current node timed out during startup"


def rows(results) -> list[dict]:
    """Everything of each result but its wall time."""
    return [{k: v for k, v in asdict(r).items() if k != "wall_s"} for r in results]


@pytest.fixture(scope="module")
def specs():
    scenario = parse_scenario(SCENARIO)
    out = scenario.trials(3, replicates=2)
    assert len(out) == 20 and len({s.nuisance for s in out}) > 1  # randomised, not identical
    return out[::2]  # 10 trials: every controller, both objects, both replicates


@pytest.fixture(scope="module")
def reference(specs):
    """The rows of one in-process loop, the reference every executor must give."""
    return rows(run_trials(specs, RunnerConfig(), jobs=1))


@pytest.fixture(scope="module")
def cluster(request) -> str:
    """An existing Ray cluster: the session's head, started by ``ray start --block`` (2 CPUs).
    Its address."""
    return shared_head(request)


@pytest.fixture(scope="module")
def on_cluster(cluster):
    """This process joined to the cluster (its workers checked to run this seagrip)."""
    assert not ray.is_initialized()
    executor = RayExecutor(jobs=1, address=cluster)
    yield executor
    executor.close()
    assert not ray.is_initialized()


def test_process_pool_gives_the_rows_of_one_process_in_spec_order(specs, reference):
    shuffled = specs[::-1]
    seen = []
    with ProcessExecutor(jobs=2) as pool:
        first = pool.map(shuffled, RunnerConfig(), progress=lambda d, t: seen.append((d, t)))
        again = pool.map(shuffled[:3], RunnerConfig())  # the pool is kept between maps
    assert rows(first) == reference[::-1]
    assert rows(again) == reference[::-1][:3]
    assert seen[0] == (0, len(specs)) and seen[-1] == (len(specs), len(specs))
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_ray_gives_the_rows_of_the_process_pool(on_cluster, specs, reference):
    assert on_cluster.workers == 2
    seen = []
    results = on_cluster.map(specs, RunnerConfig(), progress=lambda d, t: seen.append(d))
    assert rows(results) == reference
    assert seen[0] == 0 and seen[-1] == len(specs)
    # again on the same workers, a sub-list out of order
    subset = [specs[7], specs[2], specs[5]]
    assert rows(on_cluster.map(subset, RunnerConfig())) == [reference[k] for k in (7, 2, 5)]
    assert on_cluster.map([], RunnerConfig()) == []


def test_a_trial_error_on_a_ray_worker_comes_back_typed(on_cluster, specs):
    from dataclasses import replace

    bad = replace(specs[0], distal_angle=3.0)  # beyond the distal range: the request is refused
    with pytest.raises(RequestRejected) as in_process:
        run_trials([bad], RunnerConfig())
    for executor in (on_cluster, ProcessExecutor(jobs=2)):
        with pytest.raises(RequestRejected) as info:
            executor.map([specs[1], bad], RunnerConfig())
        assert (info.value.code, info.value.field) == ("out_of_range", "distal_angle")
        assert str(info.value) == str(in_process.value)


def test_a_session_already_open_is_used_and_left_open(on_cluster, specs, reference):
    with open_executor("ray", jobs=1) as inner:
        assert rows(inner.map(specs[:2], RunnerConfig())) == reference[:2]
    assert ray.is_initialized()  # not the inner executor's to shut down


def test_bad_executor_arguments_name_their_field():
    for kwargs, field in (
        ({"executor": "dask"}, "executor"),
        ({"jobs": 0}, "jobs"),
        ({"jobs": True}, "jobs"),
        ({"executor": "process", "ray_address": "127.0.0.1:6379"}, "ray_address"),
        ({"executor": "ray", "ray_address": "no-port"}, "ray_address"),
    ):
        with pytest.raises(ConfigError) as info:
            open_executor(**kwargs)
        assert info.value.field == field, kwargs


def test_a_closed_port_is_refused_at_once():
    with socket.socket() as probe:  # a free port, closed again: nothing listens there
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        open_executor("ray", ray_address=f"127.0.0.1:{port}")
    assert info.value.field == "ray_address" and "no Ray cluster answers" in info.value.reason
    assert time.perf_counter() - start < 10


@pytest.fixture(scope="module")
def without_a_session() -> list[str]:
    """One fresh process (no Ray session in it) opens the ray executor twice: with Ray's import
    blocked, then with ``RAY_ADDRESS`` at a port nothing listens on. Its two error lines."""
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from seagrip.sim.executor import open_executor\n"
        "def attempt():\n"
        "    try:\n        open_executor('ray')\n"
        "    except Exception as exc:\n        print(type(exc).__name__, exc.field, exc.reason)\n"
        "attempt()\n"
        "del sys.modules['ray']\n"
        "attempt()\n"
    )
    env = {**os.environ, "RAY_ADDRESS": f"127.0.0.1:{free_port()}"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env,
        check=True,
    )  # fmt: skip
    lines = out.stdout.splitlines()
    assert len(lines) == 2, out
    return lines


def test_without_ray_installed_the_error_says_what_to_install(without_a_session):
    first = without_a_session[0]
    assert first.startswith("ConfigError executor") and "seagrip[cluster]" in first


def test_ray_address_in_the_environment_is_the_cluster_to_join(without_a_session):
    second = without_a_session[1]
    assert second.startswith("ConfigError ray_address no Ray cluster answers at RAY_ADDRESS")


def test_the_progress_bar_draws_one_line():
    import io

    stream = io.StringIO()
    bar = ProgressBar("sweep", stream=stream, width=10, note=lambda: "best 3/4")
    bar(0, 4)
    bar(4, 4)
    text = stream.getvalue()
    assert "[..........] 0/4" in text and "[##########] 4/4" in text and "best 3/4" in text
    assert text.endswith("\n") and text.count("\n") == 1


def test_the_fingerprint_names_what_must_match_on_workers():
    mine = runtime_fingerprint()
    assert set(mine) == {"python", "seagrip", "mujoco", "numpy", "sources", "controllers"}
    assert mine == runtime_fingerprint()


# --- through the command line ---------------------------------------------------------------


def _seagrip(*args: str, env: dict | None = None, timeout: float = 120):
    return subprocess.run(
        [sys.executable, "-m", "seagrip.clients.cli", *args],
        capture_output=True, text=True, timeout=timeout, env={**os.environ, **(env or {})},
    )  # fmt: skip


def _table(path: Path) -> list[dict]:
    with open(path / "trials.csv") as fh:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> tuple[Path, list[dict]]:
    """The scenario file and the rows ``experiment run`` gives in this process (one job), the
    rows every executor must give."""
    root = tmp_path_factory.mktemp("cli")
    scenario = root / "check.toml"
    scenario.write_text(TOML)
    out = root / "local"
    assert sim_main(["experiment", "run", str(scenario), "--out", str(out), *COMMON]) == 0
    assert len(_table(out)) == 4
    return scenario, _table(out)


def test_experiment_and_tune_run_in_the_open_session(on_cluster, local_run, tmp_path, capsys):
    scenario, local = local_run
    remote = tmp_path / "remote"
    run = ["experiment", "run", str(scenario), "--out", str(remote), *COMMON]
    assert sim_main([*run, "--jobs", "2", "--executor", "ray"]) == 0
    assert _table(remote) == local
    study = tmp_path / "study"
    code = sim_main(
        ["tune", str(scenario), "--budget", "2", "--out", str(study), "--quiet",
         "--executor", "ray", "--params", "mimo"]
    )  # fmt: skip
    assert code == 0
    with open(study / "evaluations.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 2
    # an address while this process is in another session is refused, naming the option
    code = sim_main(
        ["experiment", "run", str(scenario), "--out", str(remote), "--executor", "ray",
         "--ray-address", "127.0.0.1:1"]
    )  # fmt: skip
    assert code == 1 and "--ray-address" in capsys.readouterr().err


@pytest.mark.slow
def test_without_an_address_a_local_instance_starts_and_stops(local_run, tmp_path: Path):
    scenario, local = local_run
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    for attempt in range(2):  # Ray's own startup limits (30 s) fail a start on a busy machine
        out = tmp_path / f"ray-{attempt}"
        done = subprocess.run(
            [sys.executable, "-m", "seagrip.clients.cli", "experiment", "run", str(scenario),
             "--out", str(out), *COMMON, "--jobs", "2", "--executor", "ray"],
            capture_output=True, text=True, timeout=180, env=env,
        )  # fmt: skip
        if RAY_START_TIMED_OUT not in done.stderr:
            break
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "WARNING" not in done.stderr
    assert _table(out) == local
    summary = json.loads((out / "summary.json").read_text())
    assert summary["jobs"] == 2


@pytest.mark.slow
def test_a_port_that_is_no_ray_head_fails_within_seconds(local_run, tmp_path: Path):
    scenario, _ = local_run
    with socket.socket() as silent:  # accepts connections, never answers
        silent.bind(("0.0.0.0", 0))
        silent.listen()
        port = silent.getsockname()[1]
        start = time.perf_counter()
        done = _seagrip(
            "experiment", "run", str(scenario), "--out", str(tmp_path / "out"), "--quiet",
            "--executor", "ray", "--ray-address", f"127.0.0.1:{port}",
            env={"RAY_py_gcs_connect_timeout_s": "1", "RAY_gcs_rpc_server_connect_timeout_s": "1"},
            timeout=90,
        )  # fmt: skip
        elapsed = time.perf_counter() - start
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("seagrip experiment: error: --ray-address: cannot join"), done.stderr
    assert elapsed < 60
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written
