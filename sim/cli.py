"""``seagrip sim ...``, ``seagrip experiment ...`` and ``seagrip tune``: the simulation commands."""

from __future__ import annotations

import argparse
import os
import sys
from typing import TYPE_CHECKING

from seagrip.controllers.errors import ConfigError, SeagripError

if TYPE_CHECKING:
    from seagrip.controllers.sequencer import GraspConfig


def _snapshot(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; before mujoco is imported
    from seagrip.controllers.safety import SafetyConfig
    from seagrip.controllers.shell import run_for, start_from_driver
    from seagrip.controllers.supervisor import Supervisor
    from seagrip.controllers.vocabulary import LEASE, SeaMode, SeaRequest
    from seagrip.drivers.mujoco.driver import SimDriver
    from seagrip.drivers.mujoco.scene import scene_from_options

    from .render import render_png

    if args.connect:
        print(render_png(*_running_scene(args), args.out, args.width, args.height))
        return 0
    if not 0.0 <= args.settle <= LEASE.high:
        raise ConfigError("--settle", f"must be within [0, {LEASE.high:g}] s, got {args.settle}")
    driver = SimDriver(scene_from_options(args.object, args.location, args.friction))
    with driver:
        if args.close_torque > 0:
            # close the fingers under a small joint torque so the picture shows a touch pose
            dt = driver.control_period
            low, high = driver.motor_limits
            safety = SafetyConfig(max_lease_s=LEASE.high)  # one request for the whole settle
            supervisor = Supervisor(
                driver.params, low, high, dt, safety, open_pose=driver.open_pose_motor()
            )
            start_from_driver(supervisor, driver, 0.0)
            torque = SeaRequest((SeaMode.TORQUE,) * 4, (args.close_torque,) * 4, LEASE.high)
            reply = supervisor.apply(torque, 0.0)
            if not reply.ok:
                raise ConfigError("--close-torque", reply.message)
            run_for(supervisor, driver, args.settle)
        out = render_png(driver.mj_model, driver.mj_data, args.out, args.width, args.height)
    print(out)
    return 0


def _running_scene(args: argparse.Namespace):
    """(model, data) of a running sim daemon's scene, from ``seagrip/<id>/scene``."""
    import json

    import msgpack
    import mujoco
    import zenoh

    conf = zenoh.Config()  # a client session to one explicit endpoint, no multicast scouting
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    key = f"seagrip/{args.id}/scene"
    try:
        with zenoh.open(conf) as session:
            replies = [r for r in session.get(key, timeout=5.0) if r.ok is not None]
    except zenoh.ZError as exc:
        raise ConfigError("--connect", f"{args.connect}: {exc}".split(" at ")[0]) from None
    if not replies:
        raise ConfigError("--connect", f"no sim daemon {args.id!r} answers at {args.connect}")
    reply = msgpack.unpackb(replies[0].ok.payload.to_bytes())
    if not reply.get("ok"):
        raise ConfigError("--connect", reply["error"]["message"])
    scene = reply["scene"]
    model = mujoco.MjModel.from_xml_string(scene["mjcf"])
    data = mujoco.MjData(model)
    data.qpos[:] = scene["qpos"]
    data.time = scene["time"]
    mujoco.mj_forward(model, data)
    return model, data


def build_parser() -> argparse.ArgumentParser:
    from seagrip.drivers.mujoco.objects import PAPER_OBJECTS

    parser = argparse.ArgumentParser(prog="seagrip sim", description="Simulation tools.")
    sub = parser.add_subparsers(dest="action", required=True)
    snap = sub.add_parser("snapshot", help="render the simulated gripper and object to a PNG")
    snap.add_argument("--out", required=True, help="PNG file to write")
    snap.add_argument(
        "--object", default="big_cylinder", choices=[*PAPER_OBJECTS, "none"], help="object"
    )
    snap.add_argument("--location", type=float, default=0.12, help="object centre from palm [m]")
    snap.add_argument("--friction", type=float, default=1.2, help="fingertip friction")
    snap.add_argument(
        "--close-torque", type=float, default=0.05,
        help="joint torque [N*m] that closes the fingers before the picture (0: open pose)",
    )  # fmt: skip
    snap.add_argument("--settle", type=float, default=1.0, help="simulated time to settle [s]")
    snap.add_argument(
        "--connect", metavar="EP",
        help="draw the scene of the sim daemon at this zenoh endpoint instead of a new one",
    )  # fmt: skip
    snap.add_argument("--id", default="gripper", help="with --connect: the gripper id")
    snap.add_argument("--width", type=int, default=960, metavar="PX", help="picture width [px]")
    snap.add_argument("--height", type=int, default=720, metavar="PX", help="picture height [px]")
    snap.set_defaults(run=_snapshot)
    return parser


def _executor_options(args: argparse.Namespace):
    """The executor of ``--executor``, ``--jobs`` and ``--ray-address``; errors name the option."""
    from .executor import open_executor

    if args.jobs < 1:
        raise ConfigError("--jobs", f"must be >= 1, got {args.jobs}")
    try:
        return open_executor(args.executor, args.jobs, args.ray_address)
    except ConfigError as exc:
        option = {"executor": "--executor", "ray_address": "--ray-address", "jobs": "--jobs"}
        raise exc.renamed(option.get(exc.field, exc.field)) from None


def _check_trial_options(args: argparse.Namespace) -> None:
    """``--seed`` and ``--replicates`` (None: the scenario's), checked before any trial runs."""
    if args.seed is not None and args.seed < 0:
        raise ConfigError("--seed", f"must be >= 0, got {args.seed}")
    if args.replicates is not None and args.replicates < 1:
        raise ConfigError("--replicates", f"must be >= 1, got {args.replicates}")


def _with_gains(grasp: GraspConfig, path: str | None) -> GraspConfig:
    """``grasp`` with the gains file at ``path`` applied (None: as it is); errors name
    ``--gains``."""
    if not path:
        return grasp
    from .gains import apply_gains, load_gains

    try:
        return apply_gains(grasp, load_gains(path))
    except ConfigError as exc:
        field = "--gains" if exc.field == "gains" else f"--gains {exc.field}"
        raise exc.renamed(field) from None


def _experiment_run(args: argparse.Namespace) -> int:
    import json
    import shutil
    import time
    from dataclasses import replace
    from pathlib import Path

    os.environ.setdefault("MUJOCO_GL", "disable")  # trials render nothing (figures: matplotlib)
    from .executor import ProgressBar
    from .experiment import RunnerConfig, write_outputs
    from .scenario import resolve_scenario

    if args.jobs < 1:
        raise ConfigError("--jobs", f"must be >= 1, got {args.jobs}")
    _check_trial_options(args)
    if not 50 <= args.rate <= 2000:
        raise ConfigError("--rate", f"must be within [50, 2000] Hz, got {args.rate}")
    scenario = resolve_scenario(args.scenario)  # validated before any trial runs
    grasp = _with_gains(scenario.grasp, args.gains)
    if args.gains:
        scenario = replace(scenario, grasp=grasp)
    seed = scenario.seed if args.seed is None else args.seed
    specs = scenario.trials(seed, replicates=args.replicates, ideal=args.ideal)
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - set(scenario.labels)
        if unknown:
            raise ConfigError("--only", f"{sorted(unknown)} not in {scenario.labels}")
        specs = [s for s in specs if s.controller.label in wanted]
    disturbance = scenario.disturbance
    if args.disturbance and disturbance is None:
        from .disturbance import DisturbanceConfig

        disturbance = DisturbanceConfig()
    config = RunnerConfig(
        grasp=grasp, noise=not args.no_noise, control_period=1.0 / args.rate,
        disturbance=disturbance,
    )  # fmt: skip
    labels = [c for c in scenario.labels if any(s.controller.label == c for s in specs)]
    with _executor_options(args) as executor:
        bar = None if args.quiet else ProgressBar(f"{scenario.name} ({len(specs)} trials)")
        start = time.perf_counter()
        results = executor.map(specs, config, progress=bar)
        wall = time.perf_counter() - start
        workers = executor.workers
    out = Path(args.out)
    replicates = scenario.replicates if args.replicates is None else args.replicates
    summary = write_outputs(
        out, scenario.name, scenario.experiment, labels, results, wall, workers, seed,
        figures=not args.no_figures, replicates=replicates,
        nuisance=scenario.nuisance_description(ideal=args.ideal),
    )  # fmt: skip
    if args.gains:  # the outputs keep the gains they were made with
        shutil.copyfile(args.gains, out / "gains.toml")
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        from .console_summary import console_summary
        from .paper_results import paper_values

        print(console_summary(summary, paper_values(results, labels)))
        print(f"outputs in {args.out}")
    return 0


def _torque_target(text: str) -> str | float:
    try:
        return float(text)
    except ValueError:
        return text  # a name, checked with the other settings


def _tune(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "disable")
    from .executor import ProgressBar
    from .scenario import resolve_scenario
    from .tune import TuneSettings, TuneStudy, format_outcome, stderr_note
    from .tune_space import parse_bounds

    _check_trial_options(args)
    if args.budget < 1:
        raise ConfigError("--budget", f"must be >= 1, got {args.budget}")
    scenario = resolve_scenario(args.scenario)
    base = _with_gains(scenario.grasp, args.gains)
    settings = TuneSettings(
        scenario=scenario,
        source=args.scenario,
        budget=args.budget,
        seed=args.seed,
        replicates=args.replicates,
        params=args.params.split(",") if args.params else None,
        torque_tolerance=args.torque_tolerance,
        torque_target=_torque_target(args.torque_target),
        base=base,
        allow_test_set=args.allow_test_set,
        controller=args.controller,
        bounds=parse_bounds(args.bounds),
    )
    try:
        study = TuneStudy(settings, args.out, note=stderr_note)  # everything checked first
    except ConfigError as exc:
        if exc.field in (
            "budget", "torque_tolerance", "torque_target", "params", "out", "seed", "bounds",
            "controller",
        ):  # fmt: skip
            raise exc.renamed("--" + exc.field.replace("_", "-")) from None
        raise
    with _executor_options(args) as executor:
        bar = None
        if not args.quiet:
            bar = ProgressBar(f"tune {scenario.name} (evaluations)", note=study.best_note)
        outcome = study.run(executor, progress=bar)
    print(format_outcome(outcome))
    return 0


def build_experiment_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="seagrip experiment", description="Reproduce the paper's experiments in simulation."
    )
    sub = parser.add_subparsers(dest="action", required=True)
    run = sub.add_parser("run", help="run a sweep: built-in name or scenario file")
    run.add_argument(
        "scenario",
        help="a built-in (the test set: paper-fingertip | paper-envelop | paper-transition; the "
        "development set: dev-fingertip | dev-envelop | dev-transition) or FILE.toml",
    )
    run.add_argument("--out", required=True, help="output directory")
    _add_executor_options(run)
    run.add_argument("--seed", type=int, default=None, help="base seed (default: scenario)")
    run.add_argument(
        "--replicates", type=int, default=None, metavar="N",
        help="trials per condition, each its own seed (default: the scenario's)",
    )  # fmt: skip
    run.add_argument("--ideal", action="store_true", help="the ideal bench: every nuisance off")
    run.add_argument(
        "--gains", metavar="FILE",
        help="a TOML file with a [grasp] table (e.g. seagrip tune's best.toml) applied over "
        "the scenario's",
    )  # fmt: skip
    run.add_argument(
        "--rate", type=float, default=250.0,
        help="control rate [Hz] of the simulated loop (default 250; the daemon runs 500)",
    )  # fmt: skip
    run.add_argument(
        "--disturbance", action="store_true",
        help="after the hold, push each held object direction by direction (pull-out, lateral, "
        "torque) and record the loads it takes (the scenario's [disturbance] table, else its "
        "defaults)",
    )  # fmt: skip
    run.add_argument("--only", default=None, help="comma-separated controller labels to run")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument("--no-noise", action="store_true", help="quantisation only, no sensor noise")
    run.add_argument("--json", action="store_true", help="print summary.json instead of a table")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(run=_experiment_run)
    return parser


def _add_executor_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--jobs", type=int, default=1,
        help="worker processes, or the CPUs of a local Ray instance (default 1)",
    )  # fmt: skip
    parser.add_argument(
        "--executor", choices=("process", "ray"), default="process",
        help="where trials run: local worker processes, or Ray tasks (the cluster of "
        "--ray-address or RAY_ADDRESS, else a local Ray instance; needs seagrip[cluster]) "
        "(default process)",
    )  # fmt: skip
    parser.add_argument(
        "--ray-address", default=None, metavar="HOST:PORT",
        help="with --executor ray: the head of an existing Ray cluster (default: RAY_ADDRESS)",
    )  # fmt: skip


def build_tune_parser() -> argparse.ArgumentParser:
    from .tune import DEFAULT_TORQUE_TOLERANCE, GROUPS

    parser = argparse.ArgumentParser(
        prog="seagrip tune",
        description="Tune a controller on a development scenario, with optuna: the MIMO gains "
        "(b, w, the torque ramp) and the sequencer's touch and settle thresholds, or a plugin "
        "controller's numeric [grasp.NAME] keys (--controller NAME). Success first, then pose "
        "change, at a matched final torque (--torque-target). The study lives in --out: a "
        "stopped run resumes, a larger --budget extends it. Writes best.toml (a [grasp] "
        "table for scenario files, seagripd's config and experiment run --gains) and "
        "evaluations.csv.",
    )
    parser.add_argument("scenario", help="a development scenario file (not a paper-* sweep)")
    parser.add_argument(
        "--budget", type=int, required=True, metavar="N",
        help="evaluations in the study, the starting gains' included",
    )  # fmt: skip
    parser.add_argument("--out", required=True, metavar="DIR", help="study directory")
    _add_executor_options(parser)
    parser.add_argument(
        "--seed", type=int, default=None,
        help="base seed of the trials and of the sampler (default: the scenario's)",
    )  # fmt: skip
    parser.add_argument(
        "--replicates", type=int, default=None, metavar="N",
        help="trials per condition in each evaluation (default: the scenario's)",
    )  # fmt: skip
    parser.add_argument(
        "--controller", default="mimo", metavar="NAME",
        help="the controller to tune: mimo, or a plugin controller of the scenario, over the "
        "numeric keys of its [grasp.NAME] table (default mimo)",
    )  # fmt: skip
    parser.add_argument(
        "--params", default=None, metavar="LIST",
        help="comma-separated parameters or groups to tune ("
        + ", ".join(f"{g}: {' '.join(n)}" for g, n in GROUPS.items())
        + "; a plugin's: NAME, or NAME.KEY; default: the controller's all)",
    )  # fmt: skip
    parser.add_argument(
        "--bounds", default=None, metavar="LIST",
        help="comma-separated PARAM=LOW:HIGH search bounds, over those of the "
        "[grasp.NAME.tune] table (default: /4..x4 around a positive start)",
    )  # fmt: skip
    parser.add_argument(
        "--torque-tolerance", type=float, default=DEFAULT_TORQUE_TOLERANCE, metavar="F",
        help="relative band around the target torque that a candidate's final torque must "
        f"stay in (default {DEFAULT_TORQUE_TOLERANCE})",
    )  # fmt: skip
    parser.add_argument(
        "--torque-target", default="start", metavar="start|baselines|mimo|N",
        help="the final torque to match: the starting configuration's, the scenario's "
        "fixed-ratio baselines' (ftr-R, run once), MIMO's (tuning a plugin; run once), or N "
        "[N*m] (default start)",
    )  # fmt: skip
    parser.add_argument(
        "--gains", metavar="FILE", help="start from this [grasp] table over the scenario's"
    )
    parser.add_argument(
        "--allow-test-set", action="store_true",
        help="tune even on a paper sweep or on its conditions (the results stop being "
        "held-out evidence)",
    )  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=_tune)
    return parser


def main(argv: list[str]) -> int:
    """Entry point: ``argv`` starts with the command word (``sim``, ``experiment``, ``tune``)."""
    command, rest = argv[0], argv[1:]
    if command == "sim":
        parser = build_parser()
    elif command == "experiment":
        parser = build_experiment_parser()
    elif command == "tune":
        parser = build_tune_parser()
    else:
        print(f"seagrip: unknown command {command!r}", file=sys.stderr)
        return 2
    args = parser.parse_args(rest)
    try:
        return args.run(args)
    except SeagripError as exc:
        print(f"seagrip {command}: error: {exc}", file=sys.stderr)
        return 1
