"""The one percentile summary (controllers/statistics.py, standard library only; the daemon's
loop statistics and the benchmarks use it), checked against numpy's percentile."""

from __future__ import annotations

import random

import numpy as np
import pytest

from seagrip.controllers.statistics import format_summary, percentile, summarize


@pytest.mark.parametrize("n", [1, 2, 3, 10, 101, 1000])
def test_percentiles_match_numpy(n):
    rng = random.Random(n)
    samples = [rng.expovariate(1e3) for _ in range(n)]
    summary = summarize(samples, scale=1e6, percentiles=(0, 50, 90, 99, 99.9, 100))
    a = np.asarray(samples) * 1e6
    for q in (0, 50, 90, 99, 99.9, 100):
        assert summary[f"p{q:g}"] == pytest.approx(float(np.percentile(a, q)), rel=1e-12)
    assert summary["max"] == pytest.approx(float(a.max()), rel=1e-12)
    assert list(summary) == ["p0", "p50", "p90", "p99", "p99.9", "p100", "max"]


def test_defaults_empty_rounding_and_format():
    assert summarize([]) == {"p50": 0.0, "p99": 0.0, "max": 0.0}
    assert percentile([], 50) == 0.0
    assert percentile([1.0, 2.0], 150) == 2.0  # q is clamped to [0, 100]
    s = summarize([0.001, 0.002, 0.003], scale=1e6, ndigits=1)
    assert s == {"p50": 2000.0, "p99": 2980.0, "max": 3000.0}
    assert (
        format_summary(s, width=6, precision=0) == "p50   2000 us   p99   2980 us   max   3000 us"
    )
