"""Argument checks shared by the controllers: every one raises :class:`ConfigError` naming the
field, so a bad value never escapes as a bare ``ValueError`` or ``TypeError``."""

from __future__ import annotations

import math
from collections.abc import Sequence

from .errors import ConfigError


def finite(field: str, value: float) -> float:
    """``value`` as a finite float."""
    try:
        if isinstance(value, str | bytes):
            raise TypeError(value)
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field, f"expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(field, f"not finite: {x}")
    return x


def four(field: str, values: Sequence[float]) -> list[float]:
    """``values`` as a new list of four finite floats."""
    if isinstance(values, str | bytes) or not hasattr(values, "__len__"):
        raise ConfigError(field, f"expected 4 numbers, got {values!r}")
    if len(values) != 4:
        raise ConfigError(field, f"expected 4 numbers, got {len(values)}")
    return [finite(f"{field}[{i}]", v) for i, v in enumerate(values)]
