"""``seagrip plot F.mcap --out F.png``: a figure of a recording (``seagrip record``, ``seagrip
dump`` or a fault recording of the flight recorder).

Joint angles [deg], joint torques [N*m] and motor commands against the measured motor angles
[deg] over time, with the phases shaded and the events marked. Reads the MCAP file with the
``mcap`` library and decodes the JSON messages itself; needs matplotlib (``seagrip[sim]``).
"""

from __future__ import annotations

import argparse
import json
import math
import struct
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError

from .cli_run import Failure, Output, Parser, parse, result_line, run
from .protocol import Code

JOINTS = ("p1", "d1", "p2", "d2")
MCAP_MAGIC = b"\x89MCAP0\r\n"
PHASE_COLOURS = {
    "approach": "#fff2cc",
    "squeeze": "#fde0c5",
    "hold": "#d9ead3",
    "transition": "#d0e0f5",
    "release": "#eeeeee",
    "stopped": "#f4cccc",
    "fault": "#ea9999",
}


def read_recording(path: str | Path) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """``{gripper id: {"state": [...], "event": [...], "stats": [...]}}`` of a recording, each
    list in log-time order."""
    from mcap.reader import make_reader

    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    with open(path, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ValueError(f"{path}: not an MCAP recording (it does not start with MCAP's magic)")
        f.seek(0)
        try:
            reader = make_reader(f)
            for _, channel, message in reader.iter_messages(log_time_order=True):
                parts = channel.topic.strip("/").split("/")
                if len(parts) != 3 or parts[0] != "seagrip" or channel.message_encoding != "json":
                    continue
                kinds = out.setdefault(parts[1], {})
                kinds.setdefault(parts[2], []).append(json.loads(message.data))
        except (McapError, struct.error, EOFError, ValueError) as exc:
            raise ValueError(f"{path}: a damaged MCAP recording ({exc})") from None
    return out


def plot(path: str | Path, out: str | Path, gripper_id: str | None = None) -> dict[str, Any]:
    """Draw the recording at ``path`` into ``out`` (PNG, PDF, SVG by suffix); a summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recording = read_recording(path)
    if not recording:
        raise ValueError(f"{path}: no seagrip channels")
    gid = gripper_id or sorted(recording)[0]
    if gid not in recording:
        raise ValueError(f"{path}: no gripper {gid!r} (has {', '.join(sorted(recording))})")
    states = recording[gid].get("state", [])
    events = recording[gid].get("event", [])
    if not states:
        raise ValueError(f"{path}: no states of {gid!r}")
    t0 = states[0]["t"]
    t = [s["t"] - t0 for s in states]
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(10, 8), constrained_layout=True)

    def series(key: str, i: int, scale: float = 1.0) -> list[float]:
        return [
            (s[key][i] * scale if s.get(key) and s[key][i] is not None else math.nan)
            for s in states
        ]

    deg = 180.0 / math.pi
    for i, name in enumerate(JOINTS):
        axes[0].plot(t, series("q", i, deg), label=name)
        axes[1].plot(t, series("tau", i), label=name)
        line = axes[2].plot(t, series("cmd", i, deg), label=f"cmd {name}")[0]
        axes[2].plot(t, series("motor", i, deg), color=line.get_color(), linestyle=":")
    axes[0].set_ylabel("joint angle [deg]")
    axes[1].set_ylabel("joint torque [N*m]")
    axes[2].set_ylabel("motor cmd (-) / measured (:) [deg]")
    axes[2].set_xlabel(f"time [s] from seq {states[0]['seq']}")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _shade_phases(ax, states, t)
        for event in events:
            if event.get("kind") in ("phase", "limit"):
                continue
            x = event["t"] - t0
            ax.axvline(x, color="black", linewidth=0.6, alpha=0.5)
    for event in events:
        if event.get("kind") not in ("phase", "limit"):
            axes[0].annotate(
                event.get("kind", "?"), (event["t"] - t0, 1.0), xycoords=("data", "axes fraction"),
                rotation=90, fontsize=7, va="top", ha="right",
            )  # fmt: skip
    axes[0].legend(loc="upper right", ncol=4, fontsize=8)
    axes[0].set_title(f"seagrip {gid}: {Path(path).name}")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return {"id": gid, "states": len(states), "events": len(events), "seconds": t[-1]}


def _shade_phases(ax, states: list[dict[str, Any]], t: list[float]) -> None:
    start = 0
    for i in range(1, len(states) + 1):
        if i == len(states) or states[i]["phase"] != states[start]["phase"]:
            colour = PHASE_COLOURS.get(states[start]["phase"])
            if colour is not None:
                ax.axvspan(t[start], t[i - 1], color=colour, alpha=0.6, linewidth=0)
            start = i


def _parser() -> Parser:
    parser = Parser(
        prog="seagrip plot",
        description="A figure of a recording (seagrip record, seagrip dump, or a fault "
        "recording of the flight recorder): joint angles, torques and motor commands over time, "
        "the phases shaded and the events marked.",
    )
    parser.add_argument("command", choices=["plot"], help=argparse.SUPPRESS)
    parser.add_argument("recording", metavar="F.mcap", help="the recording")
    parser.add_argument(
        "--out", required=True, metavar="F.png", help="the figure (.png, .pdf or .svg)"
    )
    parser.add_argument("--id", default=None, help="gripper id (default: the first recorded)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    return parser


def _plot(args: argparse.Namespace, out: Output) -> int:
    try:
        summary = plot(args.recording, args.out, args.id)
    except ValueError as exc:
        raise Failure(Code.ERROR, str(exc)) from None
    details = (
        f"{args.out}: {summary['states']} states, {summary['events']} events, "
        f"{summary['seconds']:.1f} s of {summary['id']}"
    )
    out.ok(result_line("plot", "written", details), out=str(args.out), **summary)
    return 0


def main(argv: list[str]) -> int:
    parser = _parser()
    args = parse(parser, argv)
    if isinstance(args, int):
        return args
    return run("plot", args, lambda out: _plot(args, out), parser)


__all__ = ["main", "plot", "read_recording"]
