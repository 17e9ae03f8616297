"""Percentile summaries of samples, and the tests of success rates (standard library only).

The one summary of timing samples: the daemon's loop statistics (``seagrip/<id>/stats``) and the
benchmarks report ``p50`` / ``p99`` / ``max`` through :func:`summarize`, and print them with
:func:`format_summary`. Percentiles interpolate linearly between the two closest ranks, as
``numpy.percentile`` does by default.

The experiments' success rates carry a :func:`wilson_interval`, and paired comparisons of two
controllers the exact McNemar test, :func:`mcnemar_exact`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

from .errors import ConfigError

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


Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of a binomial proportion (95 % by default).

    Unlike the normal approximation it stays within [0, 1] and keeps its coverage near 0 and 1
    (Newcombe 1998, method 3). ``(0.0, 1.0)`` when there are no trials.
    """
    _check_counts(successes=successes, trials=trials)
    if successes > trials:
        raise ConfigError("successes", f"{successes} is more than the {trials} trials")
    if trials == 0:
        return 0.0, 1.0
    n, p, z2 = trials, successes / trials, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def mcnemar_exact(a_only: int, b_only: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs.

    ``a_only``: pairs where only A succeeded; ``b_only``: only B. Under the null hypothesis each
    discordant pair goes either way with probability 1/2, so this is the two-sided binomial
    (sign) test: ``min(1, 2 * P(X <= min(a_only, b_only)))`` with ``X ~ Bin(a_only + b_only, 1/2)``.
    1.0 without discordant pairs.
    """
    _check_counts(a_only=a_only, b_only=b_only)
    n = a_only + b_only
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(a_only, b_only) + 1))
    return min(1.0, 2.0 * tail / 2**n)


def _check_counts(**counts: int) -> None:
    for name, value in counts.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigError(name, f"expected a count (integer >= 0), got {value!r}")


__all__ = [
    "PERCENTILES",
    "Z95",
    "format_summary",
    "mcnemar_exact",
    "percentile",
    "summarize",
    "wilson_interval",
]
