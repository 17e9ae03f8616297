"""What the ``seagrip`` commands print for people: the state, events, loop stats and info, in
degrees, millimetres, N*m and N, each with its unit. ``--json`` prints the wire maps instead (SI).
"""

from __future__ import annotations

import json
import math
from typing import Any

from . import protocol
from .protocol import F

DEG = 180.0 / math.pi

# how a field of an event is shown: (scale from SI, unit)
_ANGLES = {"q", "motor", "pulley", "cmd", "distal_angle", "angle", "setpoint_rad", "open_q"}
_LENGTHS = {"aperture", "location", "diameter", "size_x", "size_y", "fingertips", "width"}
_TORQUES = {"tau", "torque", "tau_max"}
_TIMES = {"t", "t_grasp", "lease", "lease_s", "after_s", "seconds"}
_FORCES = {"grip_force", "force"}


def _unit_of(key: str) -> tuple[float, str] | None:
    if key in _ANGLES or key.endswith("_rad"):
        return DEG, "deg"
    if key == "qd":
        return DEG, "deg/s"
    if key in _LENGTHS or key.endswith("_m"):
        return 1e3, "mm"
    if key in _TORQUES:
        return 1.0, "N*m"
    if key in _TIMES or key.endswith("_s"):
        return 1.0, "s"
    if key in _FORCES:
        return 1.0, "N"
    return None


def _deg(values: Any) -> str:
    if not values:
        return "-"
    return " ".join(f"{v * DEG:7.1f}" for v in values)


def _num(values: Any, fmt: str = "7.3f") -> str:
    if not values:
        return "-"
    return " ".join(format(v, fmt) for v in values)


def mm(value: float | None) -> str:
    """``12.3 mm`` of a length in metres (``-`` for None)."""
    return "-" if value is None else f"{value * 1e3:.1f} mm"


CLOSED_APERTURE = 0.0005  # [m] an aperture this small means the pads touch (it stops at 0)


def aperture_text(aperture: float | None, grasped: bool | None = None) -> str:
    """The aperture for people: ``77.2 mm``, and at 0 what it means (the aperture is the gap
    between the pads, 0 once they touch or cross, as the fingertips of an enveloping grasp may
    around the object)."""
    if aperture is None or aperture > CLOSED_APERTURE:
        return mm(aperture)
    if grasped:
        return f"{mm(aperture)} (the fingertips meet around the object: enveloping)"
    return f"{mm(aperture)} (the fingertips touch)"


def newtons(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} N"


def format_state(state: Any) -> str:
    """The state for people: degrees, mm, N."""
    extra = ""
    if state.request is not None:
        extra += f"  request {state.request}"
    if state.lease is not None:
        extra += f"  lease {state.lease:.2f} s"
    lines = [
        f"phase {state.phase}  controller {state.controller}  seq {state.seq}  t {state.t:.3f} s"
        + extra,
    ]
    if state.aperture is not None or state.grasped is not None:
        lines.append(
            f"aperture {aperture_text(state.aperture, state.grasped)}  "
            f"grip force {newtons(state.grip_force)}  "
            f"grasped {'yes' if state.grasped else 'no'}"
        )
    lines += [
        "               " + " ".join(f"{n:>7}" for n in protocol.JOINT_NAMES),
        f"q      [deg]   {_deg(state.q)}",
        f"qd   [deg/s]   {_deg(state.qd)}",
        f"tau    [N*m]   {_num(state.tau)}",
        f"motor  [deg]   {_deg(state.motor)}",
        f"pulley [deg]   {_deg(state.pulley)}",
        f"cmd    [deg]   {_deg(state.cmd)}",
        f"sea modes      {' '.join(str(m) for m in state.sea_modes)}",
    ]
    if any(state.limited):
        names = [n for n, x in zip(protocol.JOINT_NAMES, state.limited, strict=False) if x]
        lines.append(f"limited        {' '.join(names)}")
    if state.fault:
        lines.append(f"FAULT          {state.fault.get(F.CODE)}: {state.fault.get(F.MESSAGE)}")
    return "\n".join(lines)


def shown_value(key: str, value: Any) -> str:
    """One detail of an event for people: in deg, mm, N*m, s or N by its name, with the unit."""
    unit = _unit_of(key)
    if unit is not None and _numeric(value):
        scale, name = unit
        return f"{_scaled(value, scale)} {name}"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
        return ",".join(value) if value else "-"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return str(value)


def _numeric(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    return isinstance(value, list | tuple) and len(value) > 0 and all(_numeric(v) for v in value)


def _scaled(value: Any, scale: float) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_scaled(v, scale) for v in value) + "]"
    number = value * scale
    return f"{number:.1f}" if scale != 1.0 else f"{number:.3g}"


def format_event(event: Any) -> str:
    """One line per event: time, kind, request and details (deg, mm, N*m, s, with units)."""
    details = "  ".join(f"{k} {shown_value(k, v)}" for k, v in event.details.items())
    request = "" if event.request is None else f" [request {event.request}]"
    return f"event {event.t:10.3f} s  {event.kind}{request}  {details}".rstrip()


def format_stats(stats: dict[str, Any]) -> str:
    """Loop statistics on one line."""
    period = stats.get(F.PERIOD_US) or {}
    lateness = stats.get(F.LATENESS_US) or {}
    return (
        f"stats rate {stats.get(F.MEASURED_RATE_HZ, 0.0):.1f}/{stats.get(F.RATE_HZ)} Hz  "
        f"period p99 {period.get('p99', 0.0):.0f} us  "
        f"lateness p99 {lateness.get('p99', 0.0):.0f} us  "
        f"overruns {stats.get(F.OVERRUNS)}  missed {stats.get(F.MISSED)}  "
        f"requests {stats.get(F.REQUESTS)} (rejected {stats.get(F.REJECTED)})  "
        f"uptime {stats.get(F.UPTIME_S, 0.0):.0f} s"
    )


def format_info(info: dict[str, Any]) -> str:
    limits = info.get("limits", {})
    lines = [
        f"seagripd {info.get('version')}  protocol v{info.get('protocol')}  id {info.get('id')}",
        f"driver {info.get('driver')}  rate {info.get(F.RATE_HZ)} Hz",
        "joints             " + " ".join(f"{n:>7}" for n in info.get("joint_names", [])),
        f"joint lower [deg]  {_deg(limits.get('joint_lower'))}",
        f"joint upper [deg]  {_deg(limits.get('joint_upper'))}",
        "  (the joints' stops; q is inferred from the pulley encoders through the cable, so at a",
        "  stop it can read past it by the cable's stretch: 0.4 deg at rest in the default sim)",
    ]
    if limits.get("open_q"):
        lines.append(f"open pose   [deg]  {_deg(limits.get('open_q'))}")
    lines += [
        f"torque max [N*m]   {_num(limits.get('torque_max'))}",
        f"lease {limits.get('lease_s')} s (max {limits.get('max_lease_s')} s)",
        f"verbs {' '.join(info.get('verbs', []))}",
    ]
    for c in info.get("controllers", []):
        broken = "" if c.get("ok", True) else f"  BROKEN: {c.get('error')}"
        lines.append(f"controller {c.get('name')} ({c.get('origin')}){broken}")
    return "\n".join(lines)


__all__ = [
    "DEG",
    "aperture_text",
    "format_event",
    "format_info",
    "format_state",
    "format_stats",
    "mm",
    "newtons",
    "shown_value",
]
