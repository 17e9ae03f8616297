"""Argument checks shared by the controllers: every one raises :class:`ConfigError` naming the
field, so a bad value never escapes as a bare ``ValueError`` or ``TypeError``."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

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


def four(field: str, values: np.ndarray | Sequence[float], *, copy: bool = False) -> np.ndarray:
    """``values`` as a float array of shape (4,) (a new one with ``copy``)."""
    try:
        out = np.array(values, dtype=float) if copy else np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(field, f"expected 4 numbers, got {values!r}") from None
    if out.shape != (4,):
        raise ConfigError(field, f"expected 4 numbers, got shape {out.shape}")
    return out
