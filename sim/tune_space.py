"""What ``seagrip tune`` searches, and the candidates it makes of it.

Tuning MIMO (``--controller mimo``, the default), the space is the baselines ``mimo.b1..b6``
(log, /4..x4 around the start), the off-diagonal weights ``mimo.w2`` and ``mimo.w4`` (log, up to
1; ``w1`` and ``w3`` stay: scaling them is the same as scaling the baselines), the reference
torque ramp ``mimo.ramp_time``, and the thresholds of the sequencer's touch and settle detectors
(shared by every controller). Groups: ``mimo``, ``thresholds``.

Tuning a plugin controller (``--controller NAME``), the space is the numeric keys of its
``[grasp.<NAME>]`` table, as ``NAME.<key>`` (the group ``NAME``; ``thresholds`` may be added).
Each ranges over the bounds of its table's ``tune`` sub-table, or of ``--bounds``, which win::

    [grasp.pd_squeeze]
    stiffness = 0.4
    ki = 12
    [grasp.pd_squeeze.tune]               # seagrip tune's bounds (the controller never sees them)
    stiffness = [0.05, 2.0]               # [low, high]; log scale when low > 0
    ki = [2, 40, "linear"]                # optional third item: "log" or "linear"

A key without bounds ranges /4..x4 around a positive start (log), and needs bounds otherwise.
An integer key is searched over integers. The bounds hold the start, which is evaluation 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.registry import TUNE_KEY
from seagrip.controllers.sequencer import GraspConfig

from .gains import apply_gains

MIMO = "mimo"
SCALES = ("log", "linear")


@dataclass(frozen=True)
class Param:
    """One tuned number: ``mimo.b1`` .. ``mimo.b6``, ``mimo.w2``, ``mimo.w4``,
    ``mimo.ramp_time``, a :class:`GraspConfig` field, or ``<plugin>.<key>``; searched in
    ``[low, high]`` (integers only when ``integer``)."""

    name: str
    low: float
    high: float
    log: bool = True
    integer: bool = False

    def value(self, config: GraspConfig) -> float:
        """This parameter's value in ``config``."""
        group, _, key = self.name.partition(".")
        if not key:
            return float(getattr(config, self.name))
        if group != MIMO:
            return config.plugins[group][key]
        if key == "ramp_time":
            return float(config.mimo.ramp_time)
        vector = config.mimo.baselines if key[0] == "b" else config.mimo.weights
        return float(vector[int(key[1:]) - 1])


# name -> (factor below and above the start value, log scale, absolute cap or None)
_RANGES: dict[str, tuple[float, bool, float | None]] = {
    **{f"mimo.b{i}": (4.0, True, None) for i in range(1, 7)},
    "mimo.w2": (4.0, True, 1.0),  # coupling to the other joints, at most the own weight
    "mimo.w4": (4.0, True, 1.0),
    "mimo.ramp_time": (3.0, True, None),
    "touch_band": (3.0, True, None),  # [rad] touch: proximal angles still within this ...
    "touch_dwell": (3.0, True, None),  # [s] ... for this long
    "touch_torque_fraction": (1.5, False, 0.98),  # ... while pulling this x approach torque
    "settle_torque_band": (3.0, True, None),  # [N*m] settled: torques within this ...
    "settle_angle_band": (3.0, True, None),  # [rad] ... angles within this ...
    "settle_dwell": (3.0, True, None),  # [s] ... for this long
}
_TRANSITION_RANGES: dict[str, tuple[float, bool, float | None]] = {
    "transition_pull_ratio": (2.0, False, 1.0),  # distal/proximal ratio of the pull-in
    "transition_pull_torque": (2.0, True, None),  # [N*m] its proximal torque
    "transition_pull_time": (2.0, True, None),  # [s] its longest time
    "transition_torque": (2.0, True, None),  # [N*m] proximal torque of the final grasp
}
GROUPS: dict[str, tuple[str, ...]] = {
    "mimo": tuple(n for n in _RANGES if n.startswith("mimo.")),
    "thresholds": tuple(n for n in _RANGES if not n.startswith("mimo.")),
    "transition": tuple(_TRANSITION_RANGES),  # seagrip tune dev-transition --params transition
}
_RANGES.update(_TRANSITION_RANGES)
PLUGIN_FACTOR = 4.0  # a plugin key without bounds ranges /4..x4 around a positive start


def search_space(
    base: GraspConfig,
    names: Sequence[str] | None = None,
    controller: str = MIMO,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> list[Param]:
    """The parameters named (names or groups; default: ``mimo`` and ``thresholds`` for MIMO, a
    plugin's group for a plugin), each ranging around its value in ``base``; ``bounds``
    ``{name: (low, high)}`` replace a range. Raises ConfigError naming ``params`` (an unknown
    name), ``bounds`` or ``grasp.<plugin>...`` (bounds that do not fit)."""
    plugin = _plugin_keys(base, controller) if controller != MIMO else {}
    groups = dict(GROUPS)
    if controller != MIMO:
        groups[controller] = tuple(plugin)
    wanted: list[str] = []
    default = ("mimo", "thresholds") if controller == MIMO else (controller,)
    for name in names or default:
        for member in groups.get(name, (name,)):
            if member not in _RANGES and member not in plugin:
                valid = ", ".join([*groups, *_RANGES, *plugin])
                raise ConfigError("params", f"unknown parameter {name!r}; valid: {valid}")
            if member not in wanted:
                wanted.append(member)
    given = dict(bounds or {})
    for name in given:
        if name not in wanted:
            raise ConfigError("bounds", f"{name!r} is not tuned here (tuned: {wanted})")
    space = []
    for name in wanted:
        start = Param(name, 0.0, 0.0).value(base)
        if name in given:
            space.append(_bounded(name, start, given[name], None, "bounds"))
        elif name in plugin:
            space.append(plugin[name])
        else:
            factor, log, cap = _RANGES[name]
            low, high = start / factor, start * factor
            if cap is not None:
                high = max(min(high, cap), start)
            space.append(Param(name, low, high, log))
    return space


def _plugin_keys(base: GraspConfig, controller: str) -> dict[str, Param]:
    """The numeric keys of ``[grasp.<controller>]`` as parameters, with their table's bounds."""
    table = base.plugins.get(controller)
    where = f"grasp.{controller}"
    if not table:
        raise ConfigError(where, "no table: a plugin is tuned over the numeric keys of its table")
    tune = table.get(TUNE_KEY, {})
    if not isinstance(tune, Mapping):
        raise ConfigError(f"{where}.{TUNE_KEY}", "must be a table of [low, high] bounds")
    numeric = {k: v for k, v in table.items() if _is_number(v)}
    out: dict[str, Param] = {}
    for key, value in numeric.items():
        name = f"{controller}.{key}"
        out[name] = _bounded(name, value, tune.get(key), PLUGIN_FACTOR, f"{where}.{TUNE_KEY}.{key}")
    for key in tune:
        if key not in numeric:
            raise ConfigError(f"{where}.{TUNE_KEY}.{key}", f"bounds of no numeric key of [{where}]")
    if not out:
        raise ConfigError(where, "has no numeric key to tune")
    return out


def _bounded(name: str, start: Any, spec: Any, factor: float | None, where: str) -> Param:
    """``name`` in the bounds ``spec`` (``[low, high]`` or ``[low, high, scale]``), or without
    any /factor..xfactor around a positive ``start``."""
    integer = isinstance(start, int) and not isinstance(start, bool)
    if spec is None:
        if factor is None or not start > 0:
            raise ConfigError(where, f"{name} starts at {start!r}: give its bounds [low, high]")
        low, high, log = start / factor, start * factor, True
    else:
        if not isinstance(spec, list | tuple) or len(spec) not in (2, 3):
            raise ConfigError(where, f"expected [low, high] or [low, high, scale], got {spec!r}")
        low, high = spec[0], spec[1]
        if not (_is_number(low) and _is_number(high) and low < high):
            raise ConfigError(where, f"expected numbers low < high, got {spec!r}")
        scale = spec[2] if len(spec) == 3 else ("log" if low > 0 else "linear")
        if scale not in SCALES or (scale == "log" and low <= 0):
            raise ConfigError(where, f"scale {scale!r}: 'log' (with low > 0) or 'linear'")
        log = scale == "log"
    if integer:
        low, high = math.ceil(low), math.floor(high)
        if low >= high:
            raise ConfigError(where, f"no integers to search in [{low}, {high}]")
    if not low <= start <= high:
        raise ConfigError(where, f"[{low:g}, {high:g}] must hold the start value {start!r}")
    return Param(name, low, high, log, integer)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def parse_bounds(text: str | None) -> dict[str, tuple[float, float]]:
    """``--bounds`` ``NAME=LOW:HIGH,...`` as ``{NAME: (LOW, HIGH)}`` (ConfigError ``--bounds``)."""
    out: dict[str, tuple[float, float]] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, span = item.partition("=")
        low, colon, high = span.partition(":")
        try:
            if not (sep and colon):
                raise ValueError
            out[name.strip()] = (float(low), float(high))
        except ValueError:
            raise ConfigError("--bounds", f"{item!r} is not NAME=LOW:HIGH") from None
    return out


def candidate(base: GraspConfig, values: dict[str, float]) -> GraspConfig:
    """``base`` with the parameters' ``values`` (by :class:`Param` name)."""
    config = apply_gains(base, _table(base, values))
    plugins = {name: dict(table) for name, table in config.plugins.items()}
    for name, value in values.items():
        group, _, key = name.partition(".")
        if key and group != MIMO:
            plugins[group][key] = value
    return replace(config, plugins=plugins)


def _table(base: GraspConfig, values: dict[str, float]) -> dict[str, Any]:
    table: dict[str, Any] = {k: v for k, v in values.items() if "." not in k}
    b, w = list(base.mimo.baselines), list(base.mimo.weights)
    mimo: dict[str, Any] = {}
    for name, value in values.items():
        key = name.removeprefix("mimo.")
        if key == name:
            continue
        if key == "ramp_time":
            mimo["ramp_time"] = value
        elif key[0] == "b":
            b[int(key[1:]) - 1] = value
        else:
            w[int(key[1:]) - 1] = value
    table["mimo"] = {"b": b, "w": w, **mimo}
    return table


__all__ = ["GROUPS", "Param", "candidate", "parse_bounds", "search_space"]
