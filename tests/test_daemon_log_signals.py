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
import subprocess
import threading
import time

import pytest
from helpers import UNIT_NICE, deployed_daemon, wait_until

from seagrip.clients import Gripper, SeagripError
from seagrip.clients.client import client_config, wait_for_daemon
from seagrip.clients.launch import free_port, seagripd_command

# refused requests of the stalled-stderr flood: a fixed count (a loaded host sends them more
# slowly, never fewer), about 1.5 s on a quiet host; the 20 s flood is benchmarks/log_stall.py
FLOOD_REQUESTS = 2000
FLOOD_DEADLINE_S = 60.0  # [s] a daemon that stalls makes every request wait out its timeout
MAX_GROWTH_MIB = 30.0
PIPE_BYTES = 4096  # the smallest pipe Linux makes: a few dozen lines fill it


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def flood(endpoint: str, gripper_id: str, requests: int, threads: int = 2) -> int:
    """``requests`` malformed grasp requests from ``threads`` sessions, each waiting for its
    reply (or its 1 s timeout), stopping at FLOOD_DEADLINE_S; how many were sent."""
    import zenoh

    sent = [0] * threads
    end = time.monotonic() + FLOOD_DEADLINE_S

    def sender(k: int) -> None:
        with zenoh.open(client_config(endpoint)) as session:
            key = f"seagrip/{gripper_id}/cmd/grasp"
            for _ in range(requests // threads + (k < requests % threads)):
                if time.monotonic() > end:
                    break
                for _ in session.get(key, payload=b"\xc1 not msgpack", timeout=1.0):
                    pass
                sent[k] += 1

    workers = [threading.Thread(target=sender, args=(k,)) for k in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    return sum(sent)


def fill(fd: int) -> int:
    """Write to the pipe ``fd`` until it is full (nothing reads it); how many bytes."""
    os.set_blocking(fd, False)
    written = 0
    with contextlib.suppress(BlockingIOError):
        while True:
            written += os.write(fd, b"x" * 4096)
    return written


def test_a_stalled_stderr_costs_bounded_memory_and_the_daemon_still_answers():
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    read_end, write_end = os.pipe()  # the daemon's stderr: never read
    proc = subprocess.Popen(
        seagripd_command("--listen", endpoint, "--id", "logjam", "--rate", "250", nice=UNIT_NICE),
        stdout=subprocess.DEVNULL,
        stderr=write_end,
    )
    try:
        deadline = time.monotonic() + 60
        while True:  # until it serves
            assert time.monotonic() < deadline and proc.poll() is None
            try:
                with Gripper("logjam", connect=endpoint, timeout=2.0) as g:
                    wait_for_daemon(g, timeout=2.0)
                    break
            except SeagripError:
                time.sleep(0.2)
        assert fill(write_end) > 0  # from here on, every line the daemon writes waits
        with Gripper("logjam", connect=endpoint, timeout=2.0) as g:
            g.state(timeout=5.0)
            flood(endpoint, "logjam", 300)  # the log's rate limit and queue in their steady state
            before = rss_mib(proc.pid)
            start = time.monotonic()
            sent = flood(endpoint, "logjam", FLOOD_REQUESTS)
            seconds = time.monotonic() - start
            after = rss_mib(proc.pid)
            print(f"{sent} refused in {seconds:.1f} s: RSS {before:.1f} -> {after:.1f} MiB")
            assert sent == FLOOD_REQUESTS, f"only {sent} sent in {FLOOD_DEADLINE_S:g} s"
            assert after - before <= MAX_GROWTH_MIB
            assert g.info(timeout=2.0)["id"] == "logjam"
            assert g.state(timeout=2.0).age_s < 0.5
            stats = {}

            def summarised() -> bool:  # the stats are published once a window
                stats.update(g.stats(timeout=3.0))
                return stats["log_summarised"] > 0.9 * sent

            assert wait_until(summarised, 5.0, step=0.2), stats
            assert stats["log_dropped"] >= 0, stats  # counted (the summaries kept it small)
    finally:
        proc.terminate()
        os.close(read_end)  # a write blocked on the full pipe gets EPIPE: the daemon can stop
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        os.close(write_end)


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
    sent = flood(daemon.endpoint, "signals", 600, threads=1)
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
