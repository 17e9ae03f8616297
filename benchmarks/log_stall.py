"""A stalled stderr costs the daemon bounded memory: ``seagripd`` (sim driver, 250 Hz, at the
unit's ``Nice=``) writes its stderr to a pipe that is full and that nobody reads, while two zenoh
sessions of this process send malformed grasp requests as fast as they get replies, for
``--seconds`` (20 by default). Prints how many were refused, the daemon's RSS before and after
(the goal: at most 30 MiB more), whether it still answers ``info`` and publishes state, and its
``log_dropped`` and ``log_summarised`` counters. ``tests/test_daemon_log_signals.py`` is the
short run of the same.

    .venv/bin/python benchmarks/log_stall.py [--seconds 20] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import threading
import time
from pathlib import Path

import zenoh

from seagrip.clients import Gripper, SeagripError
from seagrip.clients.client import client_config, wait_for_daemon
from seagrip.clients.launch import free_port, seagripd_command

GOAL_GROWTH_MIB = 30.0
FLOOD_DEADLINE_S = 60.0  # [s] a count-bound flood ends here (a stalled daemon: 1 s a request)
UNIT = Path(__file__).resolve().parents[1] / "deploy" / "seagripd.service"


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def flood(
    endpoint: str,
    gripper_id: str,
    *,
    seconds: float | None = None,
    requests: int | None = None,
    threads: int = 2,
) -> int:
    """Malformed grasp requests from ``threads`` sessions, each waiting for its reply (or its
    1 s timeout): ``requests`` of them (a fixed count, stopping at FLOOD_DEADLINE_S), or as many
    as ``seconds`` [s] allow; how many were sent."""
    end = time.monotonic() + (FLOOD_DEADLINE_S if seconds is None else seconds)
    quota = [
        None if requests is None else requests // threads + (k < requests % threads)
        for k in range(threads)
    ]
    sent = [0] * threads

    def sender(k: int) -> None:
        with zenoh.open(client_config(endpoint)) as session:
            key = f"seagrip/{gripper_id}/cmd/grasp"
            while time.monotonic() < end and (quota[k] is None or sent[k] < quota[k]):
                list(session.get(key, payload=b"\xc1 not msgpack", timeout=1.0))
                sent[k] += 1

    workers = [threading.Thread(target=sender, args=(k,)) for k in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    return sum(sent)


def fill(fd: int) -> int:
    """Write to the pipe ``fd`` until it is full; how many bytes."""
    os.set_blocking(fd, False)
    written = 0
    with contextlib.suppress(BlockingIOError):
        while True:
            written += os.write(fd, b"x" * 4096)
    return written


def run(seconds: float | None = None, requests: int | None = None) -> dict:
    """Start the daemon on a full, unread stderr pipe; flood it for ``seconds`` [s] or with
    ``requests`` refused requests (after a warm-up that brings the log's rate limit and queue to
    their steady state); its figures."""
    nice = int(re.search(r"^Nice=(-?\d+)$", UNIT.read_text(), re.M)[1])
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(
        seagripd_command("--listen", endpoint, "--id", "logjam", "--rate", "250", nice=nice),
        stdout=subprocess.DEVNULL,
        stderr=write_end,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("seagripd did not come up within 60 s")
            try:
                with Gripper("logjam", connect=endpoint, timeout=2.0) as g:
                    wait_for_daemon(g, timeout=2.0)
                    break
            except SeagripError:
                time.sleep(0.2)
        filled = fill(write_end)  # from here on, every line the daemon writes waits
        with Gripper("logjam", connect=endpoint, timeout=2.0) as g:
            g.state(timeout=5.0)
            flood(endpoint, "logjam", requests=300)
            before = rss_mib(proc.pid)
            start = time.monotonic()
            sent = flood(endpoint, "logjam", seconds=seconds, requests=requests)
            took = time.monotonic() - start
            after = rss_mib(proc.pid)
            answers = g.info(timeout=2.0)["id"] == "logjam"
            age = g.state(timeout=2.0).age_s
            end = time.monotonic() + 5.0  # stats are published once a window
            stats = g.stats(timeout=3.0)
            while stats["log_summarised"] <= 0.9 * sent and time.monotonic() < end:
                time.sleep(0.2)
                stats = g.stats(timeout=3.0)
    finally:
        proc.terminate()
        os.close(read_end)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        os.close(write_end)
    return {
        "pipe_filled_bytes": filled,
        "seconds": took,
        "refused": sent,
        "per_s": sent / took,
        "rss_before_mib": before,
        "rss_after_mib": after,
        "growth_mib": after - before,
        "goal_mib": GOAL_GROWTH_MIB,
        "answers_info": answers,
        "state_age_s": age,
        "log_dropped": stats["log_dropped"],
        "log_summarised": stats["log_summarised"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="flood length [s]")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    r = run(args.seconds)
    if args.json:
        print(json.dumps(r))
    else:
        print(
            f"{r['refused']} refused requests in {r['seconds']:g} s ({r['per_s']:.0f}/s): RSS "
            f"{r['rss_before_mib']:.1f} -> {r['rss_after_mib']:.1f} MiB "
            f"(+{r['growth_mib']:.1f}, goal <= {GOAL_GROWTH_MIB:g}); info answered: "
            f"{r['answers_info']}, state age {r['state_age_s'] * 1e3:.0f} ms; log_dropped "
            f"{r['log_dropped']}, log_summarised {r['log_summarised']}"
        )
    ok = r["growth_mib"] <= GOAL_GROWTH_MIB and r["answers_info"] and r["state_age_s"] < 0.5
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
