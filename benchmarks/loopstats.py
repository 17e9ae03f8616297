"""Shared by the loop benchmarks: the table of a daemon's own loop statistics (one
``seagrip/<id>/stats`` window per run), printed the same way by every script, and the timing of
a client's requests and of the states it receives."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any


def print_loop_table(rows: Iterable[Mapping[str, Any]], label: str, width: int) -> None:
    """One line per run: ``row[label]``, period, lateness and exec p50/p99/max [us], overruns,
    missed deadlines (and their rate when the row has ``miss_rate``)."""
    rows = list(rows)
    print(
        f"{label:{width}} | {'period p50/p99/max [us]':>26} | "
        f"{'lateness p50/p99/max [us]':>26} | {'exec p50/p99 [us]':>17} | "
        f"{'overruns':>8} {'missed':>6} {'miss rate':>9}"
    )
    for r in rows:
        p, lt, e = r["period_us"], r["lateness_us"], r["exec_us"]
        rate = f"{100 * r['miss_rate']:8.2f}%" if "miss_rate" in r else ""
        print(
            f"{str(r[label]):{width}} | {p['p50']:8.1f} {p['p99']:8.1f} {p['max']:8.1f} | "
            f"{lt['p50']:8.1f} {lt['p99']:8.1f} {lt['max']:8.1f} | {e['p50']:8.1f} "
            f"{e['p99']:8.1f} | {r['overruns']:8d} {r['missed']:6d} {rate}"
        )


COUNTERS = ("ticks", "overruns", "missed")  # cumulative since the daemon started


class MeasuredDaemon:
    """``seagripd`` at ``rate`` [Hz] whose stats window is the whole run of ``seconds``, with a
    zenoh session of this process subscribed to its stats; :meth:`window` waits for that window
    and returns the run's figures. A context manager.

    args: more seagripd arguments; extra_toml: more config file lines."""

    def __init__(self, rate: float, seconds: float, *args: str, extra_toml: str = ""):
        import queue
        import tempfile
        from pathlib import Path

        from seagrip.clients.launch import DaemonProcess

        self.seconds = seconds
        self._tmp = tempfile.TemporaryDirectory(prefix="seagrip-bench-")
        config = Path(self._tmp.name) / "seagrip.toml"
        config.write_text(f"[loop]\nstats_period_s = {seconds}\n{extra_toml}")
        self.daemon = DaemonProcess(
            "--config", str(config), "--rate", str(rate), "--log-level", "WARNING", *args,
            gripper_id="bench", capture=False,
        )  # fmt: skip
        self._windows: queue.SimpleQueue = queue.SimpleQueue()

    def __enter__(self) -> MeasuredDaemon:
        from seagrip.clients import protocol
        from seagrip.clients.protocol import Key

        self.daemon.start()
        self.session = self.daemon.session()
        self.session.declare_subscriber(
            protocol.key(self.daemon.gripper_id, Key.STATS),
            lambda s: self._windows.put(protocol.decode(s.payload.to_bytes())),
        )
        return self

    def __exit__(self, *exc: object) -> None:
        self.session.close()
        self.daemon.close()
        self._tmp.cleanup()

    def window(self) -> dict[str, Any]:
        """The run's figures: period/lateness/exec summaries [us], ticks, overruns, missed
        deadlines and their rate, from the first stats window that covers the whole run (the
        counters less those of the window before, if this process subscribed late)."""
        first = self._windows.get(timeout=self.seconds + 30.0)
        base = None
        if first["uptime_s"] >= 1.5 * self.seconds:
            base, first = first, self._windows.get(timeout=self.seconds + 30.0)
        ticks, overruns, missed = (first[k] - (base[k] if base else 0) for k in COUNTERS)
        deadlines = ticks + missed
        return {
            "seconds": first["window_s"],
            "ticks": ticks,
            "period_us": first["period_us"],
            "lateness_us": first["lateness_us"],
            "exec_us": first["exec_us"],
            "overruns": overruns,
            "missed": missed,
            "miss_rate": missed / deadlines if deadlines else 0.0,
            "measured_rate_hz": first["measured_rate_hz"],
        }


def report(results: list[dict[str, Any]], as_json: bool, label: str, width: int, notes=None) -> int:
    """Print the runs as JSON, or as the loop table followed by ``notes(row)`` lines; then the
    load average. Returns the script's exit status."""
    import json
    import os

    if as_json:
        print(json.dumps(results, indent=2))
        return 0
    print_loop_table(results, label, width)
    for row in results:
        line = notes(row) if notes else None
        if line:
            print(line)
    print(f"load average after: {os.getloadavg()}")
    return 0


def seconds_and_rate(doc: str, rate: float) -> Any:
    """The command line of a benchmark that runs a daemon at ``--rate`` [Hz] for ``--seconds``
    [s] (the description is the first paragraph of ``doc``)."""
    import argparse

    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="how long [s]")
    parser.add_argument("--rate", type=float, default=rate, help="control rate [Hz]")
    return parser.parse_args()


def add_deployed_options(parser: Any, rate: float = 500.0) -> None:
    """``--rate``, ``--same-priority`` and ``--json``: the options of every benchmark that runs
    the daemon as deployed (:class:`DeployedPriority`) under a load."""
    parser.add_argument("--rate", type=float, default=rate, help="control rate [Hz]")
    parser.add_argument(
        "--same-priority",
        action="store_true",
        help="no Nice=-10 for seagripd (default: as the unit)",
    )
    parser.add_argument("--json", action="store_true")


DEPLOYED_NICE = -10  # deploy/seagripd.service: Nice=-10


class DeployedPriority:
    """Start what is started inside at the unit's priority (``Nice=-10``, needs root), and this
    process and its later children at the normal one again: the daemon as deployed, the load
    generators as ordinary processes. Without root, everything keeps the normal priority."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.applied = False

    def __enter__(self) -> DeployedPriority:
        if self.enabled:
            try:
                os.nice(DEPLOYED_NICE)
                self.applied = True
            except PermissionError:
                pass
        return self

    def __exit__(self, *exc: object) -> None:
        if self.applied:
            os.nice(-DEPLOYED_NICE)

    def describe(self) -> str:
        return (
            f"seagripd at nice {DEPLOYED_NICE} (as deploy/seagripd.service), load at nice 0"
            if self.applied
            else "seagripd and load at the same priority"
        )


@contextlib.contextmanager
def deployed(run: MeasuredDaemon, priority: DeployedPriority) -> Iterator[MeasuredDaemon]:
    """``with run`` whose daemon was started at the deployed priority."""
    try:
        with priority:
            run.daemon.start()
        with run:
            yield run
    finally:
        run.daemon.close()


def timed(replies: list[float], call: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``call(*args, **kwargs)``; its reply time [s] appended to ``replies``."""
    start = time.perf_counter()
    out = call(*args, **kwargs)
    replies.append(time.perf_counter() - start)
    return out


def max_gap(times: Iterable[float], start: float, end: float) -> float:
    """The largest gap [s] between arrival ``times`` [s] in [``start``, ``end``], the window's
    two ends counted as arrivals (no arrival in it: ``end - start``)."""
    edges = [start, *sorted(t for t in times if start <= t <= end), end]
    return max(b - a for a, b in zip(edges, edges[1:], strict=False))
