"""Gains files: a ``[grasp]`` table (with ``[grasp.mimo]`` ``b`` and ``w``) applied over a
grasp configuration.

The same table works in three places: a scenario file's ``[grasp]``, seagripd's config
``[grasp]``, and ``seagrip experiment run SCENARIO --gains FILE``, which applies it over the
scenario's own grasp configuration (the file's keys win; the rest stays the scenario's)::

    [grasp]
    touch_band = 0.004          # any GraspConfig key (SI units)
    [grasp.mimo]
    b = [0.5, 1.25, 0.2, 0.4, 5.0, 5.0]   # baselines b1..b6
    w = [1.0, 0.3, 1.0, 0.5]              # weights w1..w4
    ramp_time = 0.4                       # [s]
    [grasp.pd_squeeze]                    # a plugin controller's table (its own keys)
    stiffness = 0.4

A plugin's table replaces only the keys it names in the base's table of that plugin.
``seagrip tune`` writes such files (``best.toml``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.sequencer import GraspConfig
from seagrip.drivers.toml_files import read_toml

MIMO_NAMES = {"b": "baselines", "w": "weights"}  # file key -> MimoGains field


def load_gains(path: str | Path) -> dict[str, Any]:
    """The ``[grasp]`` table of a gains file, validated (:func:`apply_gains` cannot fail on
    it over the default configuration). Errors name ``gains`` or ``grasp.<key>``."""
    path = Path(path)
    data = read_toml(path, "gains")
    for key in data:
        if key != "grasp":
            raise ConfigError(key, f"unknown key in {path}; a gains file holds one [grasp] table")
    table = data.get("grasp")
    if not isinstance(table, dict) or not table:
        raise ConfigError("grasp", f"{path} has no [grasp] table (or it is empty)")
    apply_gains(GraspConfig(), table)
    return table


def apply_gains(base: GraspConfig, table: dict[str, Any]) -> GraspConfig:
    """``base`` with the keys of a ``[grasp]`` table replaced; ``[grasp.mimo]`` keys replace
    only those gains. Raises :class:`ConfigError` naming ``grasp.<key>``."""
    if not isinstance(table, dict):
        raise ConfigError("grasp", "must be a table")
    try:
        parsed = GraspConfig.from_mapping(table)  # every key and value checked, fields named
    except ConfigError as exc:
        raise exc.renamed(_grasp_field(exc.field)) from None
    changes: dict[str, Any] = {
        k: getattr(parsed, k) for k in table if k != "mimo" and k not in parsed.plugins
    }
    if parsed.plugins:
        plugins = {name: dict(t) for name, t in base.plugins.items()}
        for name, given in parsed.plugins.items():
            plugins[name] = {**plugins.get(name, {}), **given}
        changes["plugins"] = plugins
    if "mimo" in table:
        names = [MIMO_NAMES.get(k, k) for k in table["mimo"]]
        changes["mimo"] = replace(base.mimo, **{n: getattr(parsed.mimo, n) for n in names})
    try:
        return replace(base, **changes)
    except ConfigError as exc:
        raise exc.renamed(_grasp_field(exc.field)) from None


def _grasp_field(field: str) -> str:
    return field if field.startswith("grasp.") else f"grasp.{field}"


def gains_table(
    config: GraspConfig, keys: list[str], plugins: Sequence[str] = ()
) -> dict[str, Any]:
    """The ``[grasp]`` table of ``config``'s values of ``keys`` (GraspConfig fields), with
    its complete ``[grasp.mimo]`` ``b``, ``w`` and ``ramp_time`` and the complete tables of
    the plugin controllers named in ``plugins``."""
    table: dict[str, Any] = {k: getattr(config, k) for k in keys if k != "mimo"}
    for name in plugins:
        table[name] = dict(config.plugins[name])
    mimo = config.mimo
    table["mimo"] = {
        "b": list(mimo.baselines),
        "w": list(mimo.weights),
        "ramp_time": mimo.ramp_time,
    }
    return table


def gains_toml(table: dict[str, Any], comments: list[str] = ()) -> str:
    """A gains file: ``comments`` as ``#`` lines, then the ``[grasp]`` table (numbers written
    so that they read back exactly)."""
    lines = [f"# {c}" if c else "#" for c in comments]
    _toml_table(lines, "grasp", table)
    return "\n".join(lines) + "\n"


def _toml_table(lines: list[str], name: str, table: dict[str, Any]) -> None:
    """``[name]`` with its values, then each sub-table as ``[name.key]`` (``mimo`` first)."""
    if lines and lines[-1] != "" and not lines[-1].startswith("#"):
        lines.append("")
    lines.append(f"[{name}]")
    lines += [f"{k} = {_toml_value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    subs = sorted((k for k, v in table.items() if isinstance(v, dict)), key=lambda k: k != "mimo")
    for key in subs:
        _toml_table(lines, f"{name}.{key}", table[key])


def _toml_value(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, int):
        return str(value)  # a plugin's integer key stays an integer
    if not isinstance(value, float):
        raise ConfigError("grasp", f"cannot write {value!r} as a gain")
    if not math.isfinite(value):
        raise ConfigError("grasp", f"cannot write {value!r}: not finite")
    return repr(float(value))  # repr reads back to the same float; always a TOML float


__all__ = ["apply_gains", "gains_table", "gains_toml", "load_gains"]
