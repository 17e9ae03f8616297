"""``seagrip sim ...`` and ``seagrip experiment ...``: simulation commands of the CLI."""

from __future__ import annotations

import argparse
import os
import sys

from seagrip.controllers.errors import ConfigError, SeagripError


def _snapshot(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; before mujoco is imported
    from seagrip.controllers.safety import SafetyConfig
    from seagrip.controllers.supervisor import Supervisor, run_tick
    from seagrip.controllers.vocabulary import LEASE, SeaMode, SeaRequest
    from seagrip.drivers.sim import SimDriver

    from .render import render_png
    from .scene import scene_from_options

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
            supervisor.start(driver.read(), 0.0)
            torque = SeaRequest((SeaMode.TORQUE,) * 4, (args.close_torque,) * 4, LEASE.high)
            reply = supervisor.apply(torque, 0.0)
            if not reply.ok:
                raise ConfigError("--close-torque", reply.message)
            for k in range(int(args.settle / dt)):
                run_tick(supervisor, driver, (k + 1) * dt)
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
    from .objects import PAPER_OBJECTS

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
    snap.add_argument("--width", type=int, default=960)
    snap.add_argument("--height", type=int, default=720)
    snap.set_defaults(run=_snapshot)
    return parser


def _experiment_run(args: argparse.Namespace) -> int:
    import json
    import time
    from pathlib import Path

    os.environ.setdefault("MUJOCO_GL", "disable")  # trials render nothing (figures: matplotlib)
    from .experiment import ProgressBar, RunnerConfig, run_trials, write_outputs
    from .scenario import resolve_scenario

    if args.jobs < 1:
        raise ConfigError("--jobs", f"must be >= 1, got {args.jobs}")
    if args.seed is not None and args.seed < 0:
        raise ConfigError("--seed", f"must be >= 0, got {args.seed}")
    scenario = resolve_scenario(args.scenario)  # validated before any trial runs
    seed = scenario.seed if args.seed is None else args.seed
    specs = scenario.trials(seed)
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - set(scenario.labels)
        if unknown:
            raise ConfigError("--only", f"{sorted(unknown)} not in {scenario.labels}")
        specs = [s for s in specs if s.controller.label in wanted]
    if not 50 <= args.rate <= 2000:
        raise ConfigError("--rate", f"must be within [50, 2000] Hz, got {args.rate}")
    config = RunnerConfig(
        grasp=scenario.grasp, noise=not args.no_noise, control_period=1.0 / args.rate
    )
    labels = [c for c in scenario.labels if any(s.controller.label == c for s in specs)]
    bar = None if args.quiet else ProgressBar(f"{scenario.name} ({len(specs)} trials)")
    start = time.perf_counter()
    results = run_trials(specs, config, jobs=args.jobs, progress=bar)
    wall = time.perf_counter() - start
    summary = write_outputs(
        Path(args.out), scenario.name, scenario.experiment, labels, results, wall, args.jobs,
        seed, figures=not args.no_figures,
    )  # fmt: skip
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        print(f"outputs in {args.out}")
    return 0


def format_summary(summary: dict) -> str:
    """The summary as a human-readable table (degrees and N*m)."""
    rows = [
        f"{'controller':<16}{'trials':>7}{'success':>9}{'fingertip':>10}{'envelop':>9}"
        f"{'limit':>7}{'pose chg':>10}{'|tau| 0':>9}{'|tau| 1':>9}"
    ]
    for label, c in summary["controllers"].items():
        o = c["outcomes"]

        def fmt(v, spec):
            return format(v, spec) if v is not None else "-"

        rows.append(
            f"{label:<16}{c['trials']:>7}{c['success_rate'] * 100:>8.1f}%"
            f"{o['fingertip'] * 100:>9.1f}%{o['enveloping'] * 100:>8.1f}%"
            f"{o['joint_limit'] * 100:>6.1f}%{fmt(c['pose_change_deg_mean'], '>8.2f'):>8} deg"
            f"{fmt(c['torque_initial_mean'], '>9.3f'):>9}{fmt(c['torque_final_mean'], '>9.3f'):>9}"
        )
    rows.append(
        f"wall {summary['wall_s']:.1f} s for {summary['sim_s']:.1f} s simulated "
        f"({summary['trials']} trials, {summary['jobs']} jobs)"
    )
    return "\n".join(rows)


def build_experiment_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="seagrip experiment", description="Reproduce the paper's experiments in simulation."
    )
    sub = parser.add_subparsers(dest="action", required=True)
    run = sub.add_parser("run", help="run a sweep: built-in name or scenario file")
    run.add_argument(
        "scenario", help="paper-fingertip | paper-envelop | paper-transition | FILE.toml"
    )
    run.add_argument("--out", required=True, help="output directory")
    run.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    run.add_argument("--seed", type=int, default=None, help="base noise seed (default: scenario)")
    run.add_argument(
        "--rate", type=float, default=250.0,
        help="control rate [Hz] of the simulated loop (default 250; the daemon runs 500)",
    )  # fmt: skip
    run.add_argument("--only", default=None, help="comma-separated controller labels to run")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument("--no-noise", action="store_true", help="quantisation only, no sensor noise")
    run.add_argument("--json", action="store_true", help="print summary.json instead of a table")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(run=_experiment_run)
    return parser


def main(argv: list[str]) -> int:
    """Entry point: ``argv`` starts with the command word (``sim`` or ``experiment``)."""
    command, rest = argv[0], argv[1:]
    if command == "sim":
        parser = build_parser()
    elif command == "experiment":
        parser = build_experiment_parser()
    else:
        print(f"seagrip: unknown command {command!r}", file=sys.stderr)
        return 2
    args = parser.parse_args(rest)
    try:
        return args.run(args)
    except SeagripError as exc:
        print(f"seagrip {command}: error: {exc}", file=sys.stderr)
        return 1
