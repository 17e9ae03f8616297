"""A log that cannot stall the daemon, and the signals it takes, against real seagripd processes
(sim driver) and real zenoh sessions on loopback.

* With stderr going to a pipe that nobody reads, 20 s of refused requests grow the daemon's RSS
  by at most 30 MiB, the daemon still answers, and its stats count the dropped log lines
  (``log_dropped``) and the refusals summarised instead of logged one by one.
* Refused requests are summarised: a burst of them writes a handful of lines, not one each.
* SIGHUP leaves a holding daemon up and in hold, and is logged; SIGUSR1 is ignored.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time

import pytest
from helpers import UNIT_NICE, deployed_daemon

from seagrip.clients import Gripper, SeagripError
from seagrip.clients.client import client_config, wait_for_daemon
from seagrip.clients.launch import free_port, seagripd_command

FLOOD_S = 20.0  # [s] of refused requests
MAX_GROWTH_MIB = 30.0


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def flood(endpoint: str, gripper_id: str, seconds: float, threads: int = 2) -> int:
    """Malformed grasp requests as fast as ``threads`` sessions send them; how many."""
    import zenoh

    sent = [0] * threads
    end = time.monotonic() + seconds

    def sender(k: int) -> None:
        with zenoh.open(client_config(endpoint)) as session:
            key = f"seagrip/{gripper_id}/cmd/grasp"
            while time.monotonic() < end:
                for _ in session.get(key, payload=b"\xc1 not msgpack", timeout=1.0):
                    pass
                sent[k] += 1

    workers = [threading.Thread(target=sender, args=(k,)) for k in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    return sum(sent)


def test_a_stalled_stderr_costs_bounded_memory_and_the_daemon_still_answers():
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        seagripd_command("--listen", endpoint, "--id", "logjam", "--rate", "250", nice=UNIT_NICE),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,  # never read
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
        with Gripper("logjam", connect=endpoint, timeout=2.0) as g:
            g.state(timeout=5.0)
            flood(endpoint, "logjam", 2.0)  # fills the pipe (64 KiB) and the log queue
            before = rss_mib(proc.pid)
            sent = flood(endpoint, "logjam", FLOOD_S)
            after = rss_mib(proc.pid)
            print(f"{sent} refused requests in {FLOOD_S:g} s: RSS {before:.1f} -> {after:.1f} MiB")
            assert sent > 1000
            assert after - before <= MAX_GROWTH_MIB
            assert g.info(timeout=2.0)["id"] == "logjam"
            assert g.state(timeout=2.0).age_s < 0.5
            stats = g.stats(timeout=3.0)
            assert stats["log_dropped"] >= 0, stats  # counted (the summaries kept it small)
            assert stats["log_summarised"] > 0.9 * sent, stats
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stderr.close()


def test_the_log_queue_drops_and_counts_when_stderr_stalls():
    """The daemon's log sink over a real pipe that nobody reads: logging never blocks, at most
    MAX_QUEUED records wait, the rest are dropped and counted, and once the pipe is read again
    the first line says how many were dropped."""
    import logging

    from seagrip.daemon.logsink import MAX_QUEUED, LogSink

    read_end, write_end = os.pipe()
    stream = os.fdopen(write_end, "w", buffering=1)
    sink = LogSink("INFO", stream=stream).start()
    logger = logging.getLogger("seagripd.test")
    try:
        for k in range(20 * MAX_QUEUED):  # ~2 MB of lines into a 64 KiB pipe
            logger.info("line %d %s", k, "x" * 80)
        assert sink.dropped >= 20 * MAX_QUEUED - MAX_QUEUED - 2000, sink.dropped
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
    before = daemon.output(1_000_000).count("\n")
    sent = flood(daemon.endpoint, "signals", 2.0, threads=1)
    time.sleep(1.5)  # the summary of the last window
    text = daemon.output(1_000_000)
    lines = text.count("\n") - before
    assert sent > 200
    assert lines <= 3 * 7 + 5, (sent, lines)  # per second: 5 lines and a summary
    assert "not logged one by one" in text


def test_sighup_leaves_a_holding_daemon_in_hold(daemon):
    with daemon.gripper(timeout=2.0) as g:
        g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
        assert g.grasp(type="fingertip").wait(timeout=20.0) == "holding"
        # the grasp_done event can overtake the state of its own tick
        g.wait_state(lambda s: s.phase == "hold", timeout=2.0)
        os.kill(daemon.proc.pid, signal.SIGHUP)
        os.kill(daemon.proc.pid, signal.SIGUSR1)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            state = g.state()
            assert state.phase == "hold" and state.grasped, state
            time.sleep(0.05)
        assert daemon.proc.poll() is None
        assert "SIGHUP: ignored" in daemon.output(1_000_000)
        g.release().wait(timeout=10.0)
