"""The absolute-deadline clock: no drift, overruns counted, missed periods skipped."""

from __future__ import annotations

import contextlib
import os
import threading
import time

import pytest
from helpers import UNIT_NICE

from seagrip.controllers.errors import ConfigError
from seagrip.daemon.timing import DeadlineClock, LoopStats


@contextlib.contextmanager
def deployed_priority():
    """This thread at the daemon's priority (its systemd unit's ``Nice=``) while the clock runs,
    as the daemon's loop thread runs it; unchanged where that is not permitted (not root)."""
    tid = threading.get_native_id()
    before = os.getpriority(os.PRIO_PROCESS, tid)
    with contextlib.suppress(PermissionError):
        os.setpriority(os.PRIO_PROCESS, tid, UNIT_NICE)
    try:
        yield
    finally:
        os.setpriority(os.PRIO_PROCESS, tid, before)  # back up: always permitted


def test_deadlines_stay_on_the_grid_and_do_not_drift():
    deadlines, lateness = [], []
    with deployed_priority():
        clock = DeadlineClock(0.001, spin=200e-6)
        for _ in range(300):
            deadline, late = clock.wait()
            deadlines.append(deadline)
            lateness.append(late)
    assert min(lateness) >= 0.0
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
    # what a loaded host made the first ticks miss is not this stall's
    before, overruns, missed = clock.next_deadline, clock.overruns, clock.missed
    time.sleep(0.0105)  # a host stall of ~5 periods
    deadline, lateness = clock.wait()
    assert clock.overruns - overruns == 1
    assert clock.missed - missed >= 4
    assert 0.0 <= lateness < clock.period  # we run the current slot, not the missed ones
    skipped = clock.missed - missed
    assert deadline == pytest.approx(before + skipped * clock.period, abs=1e-9)
    missed = clock.missed
    next_deadline, _ = clock.wait()  # the next slot (or, on a loaded host, a later one)
    later = clock.missed - missed
    assert next_deadline == pytest.approx(deadline + (1 + later) * clock.period, abs=1e-9)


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


def test_rate_watch_warns_then_faults_and_a_good_window_resets_it():
    from seagrip.daemon.timing import RateWatch

    watch = RateWatch(rate_hz=500.0, fraction=0.5, window=1.0, windows=2)
    t, verdicts = 0.0, []

    def run(seconds: float, hz: float) -> None:
        nonlocal t
        for _ in range(int(seconds * hz)):
            t += 1.0 / hz
            verdict = watch.tick(t)
            if verdict:
                verdicts.append((round(t, 1), verdict))

    run(2.0, 500.0)  # on time
    assert verdicts == []
    run(1.05, 200.0)  # under half the rate for a window: a warning
    assert [v for _, v in verdicts] == ["slow"] and watch.measured_hz < 250.0
    run(1.0, 500.0)  # back on time: the count starts again
    run(1.05, 200.0)
    run(1.05, 200.0)  # two slow windows in a row: a fault
    assert [v for _, v in verdicts] == ["slow", "slow", "fault"]
    assert RateWatch(500.0, 0.0).tick(1.0) is None  # 0 switches it off


def test_rate_watch_refuses_a_fraction_outside_its_range():
    from seagrip.controllers.errors import ConfigError
    from seagrip.daemon.timing import RateWatch

    with pytest.raises(ConfigError) as err:
        RateWatch(500.0, 1.5)
    assert err.value.field == "loop.min_rate_fraction"
