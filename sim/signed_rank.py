"""The Wilcoxon signed-rank test of paired samples, exact.

Differences of zero are dropped (Wilcoxon's convention); the absolute differences are ranked
with tied values sharing their mean rank. Under the null hypothesis each rank's sign is + or -
with probability 1/2, independently: the distribution of ``W+`` (the sum of the positive
differences' ranks) is computed exactly by convolution over the ranks (on doubled ranks, so
that tied half-ranks stay integers), which also makes the test exact in the presence of ties
(conditional on the ranks). The two-sided p-value is twice the smaller tail, capped at 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from seagrip.controllers.errors import ConfigError


def signed_ranks(a: Sequence[float], b: Sequence[float]) -> tuple[list[float], list[int]]:
    """(ranks of ``|a - b|``, their signs ``+1 / -1``) over the non-zero differences."""
    if len(a) != len(b):
        raise ConfigError("samples", f"paired samples differ in length: {len(a)} and {len(b)}")
    diffs = [float(x) - float(y) for x, y in zip(a, b, strict=True)]
    diffs = [d for d in diffs if d != 0.0]
    order = sorted(range(len(diffs)), key=lambda i: abs(diffs[i]))
    ranks = [0.0] * len(diffs)
    k = 0
    while k < len(order):
        j = k
        while j + 1 < len(order) and abs(diffs[order[j + 1]]) == abs(diffs[order[k]]):
            j += 1
        for m in range(k, j + 1):
            ranks[order[m]] = (k + j) / 2.0 + 1.0  # the mean of ranks k+1 .. j+1
        k = j + 1
    return ranks, [1 if d > 0 else -1 for d in diffs]


def wilcoxon_signed_rank(a: Sequence[float], b: Sequence[float]) -> float:
    """Exact two-sided p-value of the Wilcoxon signed-rank test of ``a`` against ``b``
    (paired); 1.0 when no pair differs."""
    ranks, signs = signed_ranks(a, b)
    if not ranks:
        return 1.0
    doubled = [int(round(2 * r)) for r in ranks]
    w_plus = sum(r for r, s in zip(doubled, signs, strict=True) if s > 0)
    dist = np.zeros(sum(doubled) + 1)
    dist[0] = 1.0
    for r in doubled:  # each rank joins W+ or not, with probability 1/2
        shifted = np.zeros_like(dist)
        shifted[r:] = dist[: len(dist) - r]
        dist = 0.5 * (dist + shifted)
    low = float(dist[: w_plus + 1].sum())
    high = float(dist[w_plus:].sum())
    return min(1.0, 2.0 * min(low, high))


__all__ = ["signed_ranks", "wilcoxon_signed_rank"]
