"""A log that cannot stall the daemon, and the signals it takes, against real seagripd processes
(sim driver) and real zenoh sessions on loopback.

* With stderr going to a pipe that is full and that nobody reads, a flood of refused requests
  grows the daemon's RSS by at most 30 MiB, the daemon still answers, and its stats count the
  dropped log lines (``log_dropped``) and the refusals summarised instead of logged one by one.
  (A few thousand requests here; ``benchmarks/log_stall.py`` is the 20 s figure.)
* Refused requests are summarised: a burst of them writes a handful of lines, not one each.
* SIGHUP leaves a holding daemon up and in hold, and is logged; SIGUSR1 is ignored.
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import signal
import time

import pytest
from helpers import benchmark, deployed_daemon, wait_until

# the stalled-stderr run is benchmarks/log_stall.py's, with a fixed count of refused requests
# (a loaded host sends them more slowly, never fewer): about 1.5 s on a quiet host
LOG_STALL = benchmark("log_stall")
FLOOD_REQUESTS = 2000
MAX_GROWTH_MIB = LOG_STALL.GOAL_GROWTH_MIB
PIPE_BYTES = 4096  # the smallest pipe Linux makes: a few dozen lines fill it


def test_a_stalled_stderr_costs_bounded_memory_and_the_daemon_still_answers():
    r = LOG_STALL.run(requests=FLOOD_REQUESTS)  # the benchmark's run, with a fixed count
    print(
        f"{r['refused']} refused in {r['seconds']:.1f} s: RSS {r['rss_before_mib']:.1f} -> "
        f"{r['rss_after_mib']:.1f} MiB"
    )
    assert r["pipe_filled_bytes"] > 0
    assert r["refused"] == FLOOD_REQUESTS, f"only {r['refused']} sent in {r['seconds']:.0f} s"
    assert r["growth_mib"] <= MAX_GROWTH_MIB
    assert r["answers_info"]
    assert r["state_age_s"] < 0.5
    assert r["log_summarised"] > 0.9 * r["refused"], r
    assert r["log_dropped"] >= 0, r  # counted (the summaries kept it small)


def test_the_log_queue_drops_and_counts_when_stderr_stalls(monkeypatch):
    """The daemon's log sink over a real pipe that nobody reads: logging never blocks, at most
    MAX_QUEUED records wait, the rest are dropped and counted, and once the pipe is read again
    the first line says how many were dropped."""
    import logging

    # the records still queued when the pipe closes at the end fail to write (EPIPE): quietly
    monkeypatch.setattr(logging, "raiseExceptions", False)
    from seagrip.daemon.logsink import MAX_QUEUED, LogSink

    read_end, write_end = os.pipe()
    fcntl.fcntl(write_end, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    stream = os.fdopen(write_end, "w", buffering=1)
    sink = LogSink("INFO", stream=stream).start()
    logger = logging.getLogger("seagripd.test")
    try:
        for k in range(3 * MAX_QUEUED):  # ~360 KB of lines into a 4 KiB pipe
            logger.info("line %d %s", k, "x" * 80)
        # at most MAX_QUEUED wait, the pipe holds about 35 lines and the writer one: the rest
        # is dropped
        assert sink.dropped >= 3 * MAX_QUEUED - MAX_QUEUED - 100, sink.dropped
        os.set_blocking(read_end, False)
        seen = b""
        deadline = time.monotonic() + 10
        while b"lines dropped" not in seen and time.monotonic() < deadline:
            try:
                seen = (seen + os.read(read_end, 1 << 16))[-(1 << 20) :]
            except BlockingIOError:
                logger.info("more")  # something to write after the drops
                time.sleep(0.01)
        assert b"lines dropped (stderr was not read fast enough" in seen
    finally:
        os.close(read_end)  # a writer blocked on the pipe gets EPIPE and goes on
        sink.stop()
        with contextlib.suppress(OSError):
            stream.close()


@pytest.fixture(scope="module")
def daemon():
    with deployed_daemon("--rate", "250", gripper_id="signals") as d:
        yield d


def test_refused_requests_are_summarised_not_logged_one_by_one(daemon):
    before = daemon.output(1_000_000)
    start = time.monotonic()
    sent = LOG_STALL.flood(daemon.endpoint, "signals", requests=600, threads=1)
    seconds = time.monotonic() - start
    summaries = before.count("not logged one by one")
    # the summary of the last window (written at most a second after it ends)
    assert wait_until(
        lambda: daemon.output(1_000_000).count("not logged one by one") > summaries, 5.0
    ), daemon.output(3000)
    lines = daemon.output(1_000_000).count("\n") - before.count("\n")
    assert sent == 600
    # a burst of 5, then per second at most one line of its own and one summary (margin 5)
    assert lines <= 5 + 2 * math.ceil(seconds + 2) + 5, (sent, seconds, lines)


def test_sighup_leaves_a_holding_daemon_in_hold(daemon):
    with daemon.gripper(timeout=2.0) as g:
        g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
        assert g.grasp(type="fingertip").wait(timeout=20.0) == "holding"
        # the grasp_done event can overtake the state of its own tick
        g.wait_state(lambda s: s.phase == "hold", timeout=2.0)
        os.kill(daemon.proc.pid, signal.SIGUSR1)  # its default action would end the daemon
        os.kill(daemon.proc.pid, signal.SIGHUP)
        assert wait_until(lambda: "SIGHUP: ignored" in daemon.output(1_000_000), 5.0)
        end = time.monotonic() + 1.0  # the loop went on holding, ticks after both signals
        while time.monotonic() < end:
            state = g.state()
            assert state.phase == "hold" and state.grasped, state
            time.sleep(0.05)
        assert daemon.proc.poll() is None
        g.release().wait(timeout=10.0)
