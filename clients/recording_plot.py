"""``seagrip plot F.mcap --out F.png``: a figure of a recording (``seagrip record``, ``seagrip
dump`` or a fault recording of the flight recorder).

Joint angles [deg], joint torques [N*m] and motor commands against the measured motor angles
[deg] over time in seconds from the start, finger 1 solid and finger 2 dashed, the phases shaded
(with their legend) and the events named in a strip of their own above the plots. Reads the MCAP
file with the ``mcap`` library and decodes the JSON messages itself; needs matplotlib
(``seagrip[sim]``).
"""

from __future__ import annotations

import argparse
import json
import math
import struct
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError

from .cli_run import Failure, Output, Parser, result_line, run_main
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


# finger 1 solid, finger 2 dashed; proximal dark, distal light: four lines told apart in print
JOINT_STYLE = {
    "p1": {"color": "#1f4e9c", "linestyle": "-", "label": "p1 (finger 1, proximal)"},
    "d1": {"color": "#5fa8e8", "linestyle": "-", "label": "d1 (finger 1, distal)"},
    "p2": {"color": "#b8400e", "linestyle": "--", "label": "p2 (finger 2, proximal)"},
    "d2": {"color": "#f39a4a", "linestyle": "--", "label": "d2 (finger 2, distal)"},
}
QUIET_EVENTS = ("phase", "limit", "request")  # shown by the shading, or too frequent to label
DPI = 200


def plot(path: str | Path, out: str | Path, gripper_id: str | None = None) -> dict[str, Any]:
    """Draw the recording at ``path`` into ``out`` (PNG at 200 dpi, PDF or SVG by suffix); a
    summary. Time runs in seconds from the recording's first state. The recording is read
    (and refused) before matplotlib loads, which takes seconds."""
    recording = read_recording(path)
    if not recording:
        raise ValueError(f"{path}: no seagrip channels")
    gid = gripper_id or sorted(recording)[0]
    if gid not in recording:
        raise ValueError(f"{path}: no gripper {gid!r} (has {', '.join(sorted(recording))})")
    states = recording[gid].get("state", [])
    events = [e for e in recording[gid].get("event", []) if e.get("kind") not in QUIET_EVENTS]
    if not states:
        raise ValueError(f"{path}: no states of {gid!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first, last = states[0].get("seq"), states[-1].get("seq")
    fig = figure(states, events, f"seagrip {gid}: {Path(path).name} (ticks {first}..{last})")
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return {"id": gid, "states": len(states), "events": len(events), "seconds": _span(states)}


def _span(states: list[dict[str, Any]]) -> float:
    return states[-1]["t"] - states[0]["t"]


def figure(states: list[dict[str, Any]], events: list[dict[str, Any]], title: str):
    """The matplotlib figure of a recording's states and events (wire maps, in time order)."""
    import matplotlib.pyplot as plt

    t0 = states[0]["t"]
    t = [s["t"] - t0 for s in states]
    fig, axes = plt.subplots(
        4, 1, sharex=True, figsize=(10, 9), gridspec_kw={"height_ratios": [0.6, 3, 3, 3]}
    )
    strip, angle_ax, torque_ax, motor_ax = axes

    def series(key: str, i: int, scale: float = 1.0) -> list[float]:
        return [
            (s[key][i] * scale if s.get(key) and s[key][i] is not None else math.nan)
            for s in states
        ]

    deg = 180.0 / math.pi
    for i, name in enumerate(JOINTS):
        style = JOINT_STYLE[name]
        angle_ax.plot(t, series("q", i, deg), linewidth=1.0, **style)
        torque_ax.plot(t, series("tau", i), linewidth=1.0, **style)
        motor_ax.plot(t, series("cmd", i, deg), linewidth=1.0, **style)
        motor_ax.plot(t, series("motor", i, deg), color=style["color"], linestyle=":",
                      linewidth=0.8)  # fmt: skip
    angle_ax.set_ylabel("joint angle q [deg]")
    torque_ax.set_ylabel("joint torque tau [N*m]")
    motor_ax.set_ylabel("motor [deg]\ncommand / measured (dotted)")
    motor_ax.set_xlabel("time [s] from the start of the recording")
    phases: list[str] = []
    for ax in axes:
        phases = _shade_phases(ax, states, t)
        for event in events:
            ax.axvline(event["t"] - t0, color="black", linewidth=0.6, alpha=0.5)
    for ax in axes[1:]:
        ax.grid(True, alpha=0.3)
    _label_events(strip, events, t0, t[-1])
    angle_ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, title="joint",
                    title_fontsize=7)  # fmt: skip
    handles = [
        plt.Rectangle((0, 0), 1, 1, color=PHASE_COLOURS[p], alpha=0.6, label=p) for p in phases
    ]
    if handles:
        torque_ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                         fontsize=7, title="phase", title_fontsize=7)  # fmt: skip
    strip.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def _label_events(strip, events: list[dict[str, Any]], t0: float, span: float) -> None:
    """The events' names in a strip of their own above the plots, on up to three rows so that
    close events do not write over each other."""
    strip.set_yticks([])
    strip.set_ylim(0, 3)
    for side in ("left", "right", "top"):
        strip.spines[side].set_visible(False)
    rows_end = [-math.inf] * 3  # [s] where each row's last label ends
    for event in events:
        x = event["t"] - t0
        kind = str(event.get("kind", "?"))
        row = next((r for r in range(3) if rows_end[r] <= x), None)
        if row is None:
            row = min(range(3), key=lambda r: rows_end[r])
        rows_end[row] = x + (len(kind) + 2) * span / 140  # about a character per 1/140 of 10 in
        strip.annotate(kind, (x, 2.5 - row), fontsize=6.5, ha="left", va="center",
                       xytext=(2, 0), textcoords="offset points")  # fmt: skip


def _shade_phases(ax, states: list[dict[str, Any]], t: list[float]) -> list[str]:
    """Shade each phase's span; returns the phases shaded, in order of first appearance."""
    start, seen = 0, []
    for i in range(1, len(states) + 1):
        if i == len(states) or states[i]["phase"] != states[start]["phase"]:
            phase = states[start]["phase"]
            colour = PHASE_COLOURS.get(phase)
            if colour is not None:
                ax.axvspan(t[start], t[i - 1], color=colour, alpha=0.6, linewidth=0)
                if phase not in seen:
                    seen.append(phase)
            start = i
    return seen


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
    return run_main(_parser(), argv, _plot)


__all__ = ["figure", "main", "plot", "read_recording"]
