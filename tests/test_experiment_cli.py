"""``seagrip experiment run`` options: replicates, the ideal bench, gains files and the executor;
every bad value is an error naming the option, before any trial runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from helpers import tiny_scenario

from seagrip.clients.cli import main as seagrip_main

SCENARIO = tiny_scenario("cli-check", ["mimo", "ua-0.4"])


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "cli-check.toml"
    path.write_text(SCENARIO)
    return path


def run(scenario: Path, out: Path, *extra: str) -> int:
    args = ["experiment", "run", str(scenario), "--out", str(out), "--no-figures", "--quiet"]
    return seagrip_main([*args, *extra])


def rows(out: Path) -> list[dict]:
    with open(out / "trials.csv") as fh:
        return list(csv.DictReader(fh))


def test_replicates_and_the_ideal_bench(scenario: Path, tmp_path: Path, capsys):
    assert run(scenario, tmp_path / "r2", "--replicates", "2", "--jobs", "2") == 0
    randomised = rows(tmp_path / "r2")
    assert len(randomised) == 2 * (2 + 1)  # mimo: 2 touch poses; ua: none
    assert sorted({r["replicate"] for r in randomised}) == ["0", "1"]
    assert len({r["seed"] for r in randomised}) == len(randomised)
    nuisance_columns = [k for k in randomised[0] if k.startswith("nz_")]
    assert nuisance_columns and any(
        randomised[0][k] not in ("", "0", "0.0") for k in nuisance_columns
    )
    summary = json.loads((tmp_path / "r2" / "summary.json").read_text())
    assert summary["replicates"] == 2 and isinstance(summary["nuisance"], dict)

    assert run(scenario, tmp_path / "ideal", "--ideal") == 0
    ideal = rows(tmp_path / "ideal")
    assert len(ideal) == 3 and all(r[k] == "" for r in ideal for k in nuisance_columns)
    assert json.loads((tmp_path / "ideal" / "summary.json").read_text())["nuisance"] == "ideal"


@pytest.mark.parametrize(
    ("extra", "option"),
    [
        (["--replicates", "0"], "--replicates"),
        (["--executor", "ray", "--ray-address", "not-an-address"], "--ray-address"),
        (["--ray-address", "127.0.0.1:6379"], "--ray-address"),  # only with --executor ray
        (["--jobs", "0"], "--jobs"),
        (["--gains", "absent.toml"], "--gains"),
    ],
)
def test_bad_options_are_named_and_nothing_runs(scenario, tmp_path, capsys, extra, option):
    out = tmp_path / "out"
    assert run(scenario, out, *extra) == 1
    assert f"error: {option}" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[grasp.mimo]\nb = [1.0, 2.0]\n", "--gains grasp.mimo.b"),
        ("[grasp]\ntouch_band = 0.0\n", "--gains grasp.touch_band"),
        ("[grasp]\nno_such_key = 1.0\n", "--gains grasp.no_such_key"),
        ("[loop]\nrate_hz = 500.0\n", "--gains loop"),
        ("[grasp\n", "--gains"),
    ],
)
def test_a_bad_gains_file_names_its_field(scenario, tmp_path, capsys, text, field):
    gains = tmp_path / "gains.toml"
    gains.write_text(text)
    assert run(scenario, tmp_path / "out", "--gains", str(gains)) == 1
    assert f"error: {field}: " in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_unknown_executor_is_a_usage_error(scenario, tmp_path, capsys):
    assert run(scenario, tmp_path / "out", "--executor", "dask") == 2
    assert "invalid choice: 'dask'" in capsys.readouterr().err


def test_the_tune_command_is_registered_with_its_help(capsys):
    assert seagrip_main(["tune", "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--budget", "--out", "--executor", "--ray-address", "--allow-test-set"):
        assert option in text
