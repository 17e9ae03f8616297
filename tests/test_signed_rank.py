"""The exact Wilcoxon signed-rank test against the published table of critical values."""

from __future__ import annotations

import itertools

import pytest

from seagrip.controllers.errors import ConfigError
from seagrip.sim.signed_rank import signed_ranks, wilcoxon_signed_rank

# Two-sided alpha = 0.05: the largest T (sum of the ranks of the rarer sign) that rejects, for
# n = 6..20 pairs without ties (e.g. Siegel & Castellan, Nonparametric Statistics, Table H;
# the same values in most textbooks' tables of the Wilcoxon signed-rank test).
CRITICAL_05 = {6: 0, 7: 2, 8: 3, 9: 5, 10: 8, 11: 10, 12: 13, 13: 17, 14: 21, 15: 25,
               16: 29, 17: 34, 18: 40, 19: 46, 20: 52}  # fmt: skip


def _with_negative_rank_sum(n: int, t: int) -> tuple[list[float], list[float]]:
    """Pairs whose differences have ranks 1..n, the negative ones summing to ``t``."""
    negative, left = set(), t
    for r in range(n, 0, -1):
        if r <= left:
            negative.add(r)
            left -= r
    assert left == 0
    a = [float(-r if r in negative else r) for r in range(1, n + 1)]
    return a, [0.0] * n


@pytest.mark.parametrize(("n", "critical"), sorted(CRITICAL_05.items()))
def test_critical_values_of_the_published_table(n, critical):
    assert wilcoxon_signed_rank(*_with_negative_rank_sum(n, critical)) <= 0.05
    assert wilcoxon_signed_rank(*_with_negative_rank_sum(n, critical + 1)) > 0.05


def test_exact_against_enumeration_with_ties():
    a = [3.0, 1.0, 2.0, 2.0, -1.0, 5.0, 0.0, 4.0]
    b = [0.0] * len(a)
    ranks, signs = signed_ranks(a, b)
    assert sorted(ranks) == [1.5, 1.5, 3.5, 3.5, 5, 6, 7]  # the zero dropped, ties share
    w = sum(r for r, s in zip(ranks, signs, strict=True) if s > 0)
    sums = [sum(c) for k in range(len(ranks) + 1) for c in itertools.combinations(ranks, k)]
    tail = min(sum(s <= w for s in sums), sum(s >= w for s in sums)) / len(sums)
    assert wilcoxon_signed_rank(a, b) == pytest.approx(min(1.0, 2 * tail))


def test_symmetric_and_degenerate_cases():
    assert wilcoxon_signed_rank([1.0, 2.0], [1.0, 2.0]) == 1.0  # no pair differs
    assert wilcoxon_signed_rank([2.0] * 5, [1.0] * 5) == pytest.approx(2 / 32)
    a, b = [5.0, 1.0, 7.0, 2.0], [1.0, 3.0, 2.0, 9.0]
    assert wilcoxon_signed_rank(a, b) == pytest.approx(wilcoxon_signed_rank(b, a))
    with pytest.raises(ConfigError, match="length"):
        wilcoxon_signed_rank([1.0], [1.0, 2.0])
