"""Percentile summaries of samples (standard library only).

The one summary of timing samples: the daemon's loop statistics (``seagrip/<id>/stats``) and the
benchmarks report ``p50`` / ``p99`` / ``max`` through :func:`summarize`, and print them with
:func:`format_summary`. Percentiles interpolate linearly between the two closest ranks, as
``numpy.percentile`` does by default.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

PERCENTILES = (50.0, 99.0)


def percentile(ordered: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (``q`` in [0, 100], clamped) of samples sorted ascending.

    Linear interpolation between closest ranks (numpy's default); 0.0 for no samples.
    """
    n = len(ordered)
    if n == 0:
        return 0.0
    rank = min(max(q, 0.0), 100.0) / 100.0 * (n - 1)
    low = math.floor(rank)
    high = min(low + 1, n - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (rank - low)


def summarize(
    samples: Iterable[float],
    *,
    scale: float = 1.0,
    percentiles: Sequence[float] = PERCENTILES,
    ndigits: int | None = None,
) -> dict[str, float]:
    """``{"p50": ..., "p99": ..., "max": ...}`` of ``samples`` times ``scale``.

    One key ``p<q>`` per entry of ``percentiles`` (``p99.9`` for 99.9), then ``max``; every value
    is 0.0 when there are no samples. ``ndigits``: round each value (``round(x, ndigits)``).
    Example: ``summarize(durations_s, scale=1e6)`` gives microseconds.
    """
    ordered = sorted(float(x) * scale for x in samples)
    out = {f"p{q:g}": percentile(ordered, q) for q in percentiles}
    out["max"] = ordered[-1] if ordered else 0.0
    if ndigits is not None:
        out = {k: round(v, ndigits) for k, v in out.items()}
    return out


def format_summary(
    summary: Mapping[str, float], unit: str = "us", *, width: int = 7, precision: int = 1
) -> str:
    """One line of a summary, e.g. ``p50   512.0 us   p99   980.3 us   max  1204.9 us``."""
    return "   ".join(f"{k} {v:{width}.{precision}f} {unit}" for k, v in summary.items())


__all__ = ["PERCENTILES", "format_summary", "percentile", "summarize"]
