"""The absolute-deadline clock: no drift, overruns counted, missed periods skipped."""

from __future__ import annotations

import time

import pytest

from seagrip.controllers.errors import ConfigError
from seagrip.daemon.timing import DeadlineClock, LoopStats


def test_deadlines_stay_on_the_grid_and_do_not_drift():
    clock = DeadlineClock(0.001, spin=200e-6)
    deadlines, lateness = [], []
    for _ in range(300):
        deadline, late = clock.wait()
        deadlines.append(deadline)
        lateness.append(late)
        assert late >= 0.0
    for deadline in deadlines:
        slot = round((deadline - clock.t0) / clock.period)
        assert deadline == pytest.approx(clock.t0 + slot * clock.period, abs=1e-12)
    # the 300th tick is scheduled 299 periods (plus skipped ones) after t0: lateness never adds up
    assert deadlines[-1] - clock.t0 == pytest.approx((299 + clock.missed) * clock.period, abs=1e-9)
    assert sorted(lateness)[150] < 0.5e-3


def test_a_stall_is_an_overrun_and_skips_whole_periods():
    clock = DeadlineClock(0.002, spin=200e-6)
    for _ in range(5):
        clock.wait()
    before = clock.next_deadline
    time.sleep(0.0105)  # a host stall of ~5 periods
    deadline, lateness = clock.wait()
    assert clock.overruns >= 1
    assert clock.missed >= 4
    assert 0.0 <= lateness < clock.period  # we run the current slot, not the missed ones
    assert deadline == pytest.approx(before + clock.missed * clock.period, abs=1e-12)
    next_deadline, _ = clock.wait()
    assert next_deadline == pytest.approx(deadline + clock.period, abs=1e-12)


def test_fake_clock_overrun_without_skip():
    now = [0.0]
    clock = DeadlineClock(0.01, spin=0.0, now=lambda: now[0])
    now[0] = 0.0
    assert clock.wait() == (0.0, 0.0)
    now[0] = 0.0105  # late by half a period for the deadline at 0.01
    deadline, lateness = clock.wait()
    assert deadline == pytest.approx(0.01) and lateness == pytest.approx(0.0005)
    assert (clock.overruns, clock.missed) == (1, 0)


def test_stats_summary():
    stats = LoopStats(window=100)
    for k in range(101):
        stats.record(k * 0.002, k * 0.002 + 0.0003, 1e-5)
    summary = LoopStats.summary_us(stats.periods)
    assert summary["p50"] == pytest.approx(2000.0, abs=0.1)
    assert stats.measured_rate() == pytest.approx(500.0)
    assert LoopStats.summary_us(stats.exec_times)["max"] == pytest.approx(300.0, abs=0.1)
    assert LoopStats.summary_us([]) == {"p50": 0.0, "p99": 0.0, "max": 0.0}


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: DeadlineClock(0.0), "period"),
        (lambda: DeadlineClock(float("nan")), "period"),
        (lambda: LoopStats(window=0), "window"),
    ],
)
def test_bad_arguments_are_config_errors_naming_the_field(make, field):
    with pytest.raises(ConfigError) as err:
        make()
    assert err.value.field == field
