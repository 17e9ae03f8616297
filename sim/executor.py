"""Where the trials of a sweep run: local worker processes (the default) or a Ray cluster.

Every trial is :func:`~seagrip.sim.experiment.run_trial` of a picklable
:class:`~seagrip.sim.experiment.TrialSpec` and :class:`~seagrip.sim.experiment.RunnerConfig`,
seeded by its spec alone, so the executor changes where and how fast trials run, never their
rows (apart from ``wall_s``).

* ``process``: ``jobs`` forked worker processes on this machine (``jobs = 1``: in this process).
* ``ray``: Ray tasks of a few trials each. The cluster is the one at ``ray_address`` or
  ``RAY_ADDRESS`` (``host:port`` of its head, ``auto``, or ``ray://host:port`` with Ray Client);
  without either, a local Ray instance with ``jobs`` CPUs is started and stopped again. Every
  node must have the same seagrip installed (``pip install 'seagrip[sim,cluster]'``), and the
  same plugin controllers: nothing of the package is shipped to the workers, and a node that
  runs another version, or lacks a plugin, is refused.

An executor is a context manager that keeps its workers between :meth:`TrialExecutor.map` calls
(``seagrip tune`` runs many sweeps through one). :func:`run_trials` is the one-shot form.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import multiprocessing
import os
import socket
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from seagrip.controllers.errors import ConfigError, RequestRejected, SeagripError
from seagrip.controllers.registry import default_registry, fingerprint_difference

from .experiment import run_trial
from .trial import RunnerConfig, TrialResult, TrialSpec

EXECUTORS: tuple[str, ...] = ("process", "ray")
Progress = Callable[[int, int], None]

PROCESS_CHUNK_MAX = 8  # trials per submission to a local worker ...
PROCESS_CHUNKS_PER_JOB = 16  # ... and at least this many submissions per worker
RAY_CONNECT_TIMEOUT_S = 5.0  # [s] a head that does not answer within this is unreachable
RAY_CHUNKS_PER_CPU = 16  # tasks per cluster CPU: load balance against per-task overhead
RAY_OBJECT_STORE_BYTES = 128 * 1024**2  # a local instance's object store (results are small)


class ExecutorError(SeagripError):
    """The workers went away during a sweep (a killed process, a lost Ray node)."""


def run_trials(
    specs: Sequence[TrialSpec],
    config: RunnerConfig | None = None,
    jobs: int = 1,
    progress: Progress | None = None,
    executor: str = "process",
    ray_address: str | None = None,
) -> list[TrialResult]:
    """Run ``specs``; results in the order of ``specs``. ``progress(done, total)`` is called
    as trials finish. See :func:`open_executor` for ``executor``, ``jobs`` and ``ray_address``."""
    with open_executor(executor, jobs, ray_address) as pool:
        return pool.map(specs, config or RunnerConfig(), progress)


def open_executor(
    executor: str = "process", jobs: int = 1, ray_address: str | None = None
) -> TrialExecutor:
    """An executor by name: ``process`` (``jobs`` local worker processes) or ``ray``
    (``ray_address``, else ``RAY_ADDRESS``, else a local instance with ``jobs`` CPUs).

    Raises :class:`ConfigError` naming ``executor``, ``jobs`` or ``ray_address``: an unknown
    executor, Ray not installed, no cluster answering at the address, workers that cannot run
    this seagrip."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError("jobs", f"must be an integer >= 1, got {jobs!r}")
    if executor == "process":
        if ray_address is not None:
            raise ConfigError("ray_address", "only with executor 'ray'")
        return ProcessExecutor(jobs)
    if executor == "ray":
        return RayExecutor(jobs, ray_address)
    raise ConfigError("executor", f"{executor!r} is not one of {list(EXECUTORS)}")


class TrialExecutor(ABC):
    """Runs lists of trials; a context manager that closes its workers on exit."""

    @abstractmethod
    def map(
        self, specs: Sequence[TrialSpec], config: RunnerConfig, progress: Progress | None = None
    ) -> list[TrialResult]:
        """Run every spec under ``config``; results in the order of ``specs``."""

    @property
    @abstractmethod
    def workers(self) -> int:
        """Trials that run at once."""

    @abstractmethod
    def close(self) -> None:
        """Stop the workers (idempotent)."""

    def __enter__(self) -> TrialExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class _TrialFailure:
    """A trial's exception, carried back from a worker as plain data (seagrip's errors keep
    their fields apart from their message, which pickle does not restore)."""

    index: int
    kind: str  # the exception's class name
    message: str
    field: str | None = None  # ConfigError's or RequestRejected's field
    code: str | None = None  # RequestRejected's code

    def error(self) -> SeagripError:
        if self.kind == "ConfigError" and self.field is not None:
            return ConfigError(self.field, self.message)
        if self.code is not None:
            return RequestRejected(self.code, self.message, self.field)
        return ExecutorError(f"trial {self.index} failed in a worker: {self.kind}: {self.message}")


def _run_guarded(spec: TrialSpec, config: RunnerConfig) -> TrialResult | _TrialFailure:
    try:
        return run_trial(spec, config)
    except ConfigError as exc:
        return _TrialFailure(spec.index, "ConfigError", exc.reason, field=exc.field)
    except RequestRejected as exc:
        return _TrialFailure(spec.index, type(exc).__name__, exc.message, exc.field, exc.code)
    except Exception as exc:  # noqa: BLE001 - reported to the caller, typed
        return _TrialFailure(spec.index, type(exc).__name__, str(exc))


def _run_chunk(
    specs: Sequence[TrialSpec], config: RunnerConfig
) -> list[TrialResult | _TrialFailure]:
    return [_run_guarded(spec, config) for spec in specs]


def _checked(result: TrialResult | _TrialFailure) -> TrialResult:
    if isinstance(result, _TrialFailure):
        raise result.error()
    return result


class ProcessExecutor(TrialExecutor):
    """``jobs`` forked worker processes (spawned on Windows); one in-process loop for 1."""

    def __init__(self, jobs: int = 1):
        self.jobs = jobs
        self._pool: ProcessPoolExecutor | None = None

    @property
    def workers(self) -> int:
        return self.jobs

    def map(self, specs, config, progress=None):
        total = len(specs)
        if progress:
            progress(0, total)
        results: list[TrialResult | None] = [None] * total
        if self.jobs == 1:
            for k, spec in enumerate(specs):
                results[k] = run_trial(spec, config)
                if progress:
                    progress(k + 1, total)
            return results  # type: ignore[return-value]
        if self._pool is None:
            method = "fork" if sys.platform != "win32" else "spawn"
            context = multiprocessing.get_context(method)
            self._pool = ProcessPoolExecutor(self.jobs, mp_context=context)
        # chunks of a few trials: one submission (and one pickled config) per chunk, enough
        # chunks per worker that the last ones balance the load
        size = max(1, min(PROCESS_CHUNK_MAX, total // (self.jobs * PROCESS_CHUNKS_PER_JOB)))
        try:
            pending = {
                self._pool.submit(_run_chunk, specs[k : k + size], config): k
                for k in range(0, total, size)
            }
            done_count = 0
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    start = pending.pop(future)
                    chunk = future.result()
                    results[start : start + len(chunk)] = [_checked(r) for r in chunk]
                    done_count += len(chunk)
                if progress:
                    progress(done_count, total)
        except BrokenProcessPool:
            self.close()
            raise ExecutorError(
                "a trial worker process died (killed, or out of memory); no results"
            ) from None
        except BaseException:
            self.close()
            raise
        return results  # type: ignore[return-value]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayExecutor(TrialExecutor):
    """Trials as Ray tasks of a few trials each (``RAY_CHUNKS_PER_CPU`` tasks per CPU).

    Joins the cluster at ``address`` (else ``RAY_ADDRESS``) or starts a local instance with
    ``jobs`` CPUs; a Ray session already open in this process is used as it is. Only what this
    executor started is shut down by :meth:`close`."""

    def __init__(self, jobs: int = 1, address: str | None = None):
        if address not in (None, "local"):
            # the most telling error first (even in a session), and before Ray's seconds of import
            _check_reachable(address)
        try:
            import ray
        except ImportError:
            raise ConfigError(
                "executor", "'ray' needs Ray: pip install 'seagrip[cluster]'"
            ) from None
        self._ray = ray
        self.jobs = jobs
        self._owned = False
        if ray.is_initialized():
            if address is not None:
                raise ConfigError(
                    "ray_address", "this process is already in a Ray session; leave it out"
                )
            self.address = None  # the session's own
        else:
            from_environment = address is None
            if from_environment:
                address = os.environ.get("RAY_ADDRESS") or None
            self.address = address
            joining = address not in (None, "local")
            if joining and from_environment:
                _check_reachable(address, "RAY_ADDRESS ")
            self._init(address)
            self._owned = True
            if joining:
                try:
                    self._check_workers()
                except BaseException:
                    self.close()
                    raise
        self._task = ray.remote(num_cpus=1)(_run_chunk)

    @property
    def workers(self) -> int:
        """CPUs of the cluster (the tasks that run at once)."""
        return max(1, int(self._ray.cluster_resources().get("CPU", 1)))

    def _init(self, address: str | None) -> None:
        ray = self._ray
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no prompt, no report home
        quiet = {"log_to_driver": False, "logging_level": "ERROR", "configure_logging": True}
        if address in (None, "local"):
            ray.init(
                address="local",
                num_cpus=self.jobs,
                include_dashboard=False,
                object_store_memory=RAY_OBJECT_STORE_BYTES,
                **quiet,
            )
            return
        # a port that answers but is no Ray head: fail after seconds, not Ray's retries for
        # minutes (Ray reads these once, at its first init in the process)
        for name, value in (
            ("RAY_py_gcs_connect_timeout_s", RAY_CONNECT_TIMEOUT_S),
            ("RAY_gcs_rpc_server_connect_timeout_s", RAY_CONNECT_TIMEOUT_S),
            ("RAY_gcs_server_port_wait_time_s", 1),
        ):
            os.environ.setdefault(name, str(int(value)))
        try:
            ray.init(address=address, **quiet)
        except Exception as exc:  # noqa: BLE001 - whatever stops the join, it is the address's
            raise ConfigError(
                "ray_address", f"cannot join the Ray cluster at {address!r}: {_first_line(exc)}"
            ) from None

    def _check_workers(self) -> None:
        """Every alive node runs the same seagrip, MuJoCo and NumPy as this process."""
        ray = self._ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        mine = runtime_fingerprint()
        probe = ray.remote(num_cpus=0)(_fingerprint_probe())
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        refs = [
            (
                f"{n['NodeManagerAddress']} ({n['NodeID'][:8]})",
                probe.options(
                    scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)
                ).remote(),
            )
            for n in nodes
        ]
        for node, ref in refs:
            try:
                theirs = ray.get(ref, timeout=60)
            except Exception as exc:  # noqa: BLE001 - any failure of the probe is the node's
                raise ConfigError(
                    "executor", f"the Ray node {node} cannot run seagrip: {_first_line(exc)}"
                ) from None
            if theirs != mine:
                diff = {k: (mine.get(k), theirs.get(k)) for k in mine if mine[k] != theirs.get(k)}
                if set(diff) == {"controllers"}:  # the same seagrip, not the same plugins
                    missing = fingerprint_difference(mine["controllers"], theirs["controllers"])
                    raise ConfigError(
                        "executor", f"the Ray node {node}: {missing}; install the same plugin "
                        "controllers on every node",
                    )  # fmt: skip
                raise ConfigError(
                    "executor",
                    f"the Ray node {node} runs another build (here, there): {diff}; install "
                    "the same seagrip on every node",
                )

    def map(self, specs, config, progress=None):
        ray = self._ray
        total = len(specs)
        if progress:
            progress(0, total)
        results: list[TrialResult | None] = [None] * total
        if not total:
            return []
        n_chunks = min(total, self.workers * RAY_CHUNKS_PER_CPU)
        config_ref = ray.put(config)
        # strided chunks: each mixes controllers and objects, so chunks take similar times
        positions = {
            self._task.remote([specs[k] for k in range(c, total, n_chunks)], config_ref): range(
                c, total, n_chunks
            )
            for c in range(n_chunks)
        }
        done_count = 0
        try:
            while positions:
                ready, _ = ray.wait(list(positions), num_returns=1)
                for ref in ready:
                    where = positions.pop(ref)
                    for k, result in zip(where, ray.get(ref), strict=True):
                        results[k] = _checked(result)
                    done_count += len(where)
                if progress:
                    progress(done_count, total)
        except BaseException as exc:
            for ref in positions:
                ray.cancel(ref)
            if isinstance(exc, ray.exceptions.RayError):
                raise ExecutorError(f"the Ray cluster lost trials: {_first_line(exc)}") from None
            raise
        return results  # type: ignore[return-value]

    def close(self) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False


def _check_reachable(address: str, source: str = "") -> None:
    """A TCP connection to the head's ``host:port`` within the timeout, else ConfigError
    (``source``: where the address came from, for the message)."""
    if address == "auto":
        return  # Ray finds the latest local cluster itself
    target = address.removeprefix("ray://")
    host, sep, port_text = target.rpartition(":")
    if not sep or not host or not port_text.isdigit():
        raise ConfigError(
            "ray_address", f"{source}{address!r} is not host:port, ray://host:port or auto"
        )
    try:
        with socket.create_connection((host, int(port_text)), timeout=RAY_CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else exc.strerror or str(exc)
        raise ConfigError(
            "ray_address", f"no Ray cluster answers at {source}{address}: {reason}"
        ) from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:300]


def runtime_fingerprint() -> dict[str, str]:
    """What must match on every worker for trials to give the same rows: the versions of
    Python, seagrip, MuJoCo and NumPy, a digest of seagrip's sources, and the plugin
    controllers with the distributions that provide them."""
    import mujoco
    import numpy

    import seagrip.controllers
    import seagrip.drivers
    import seagrip.sim

    digest = hashlib.sha256()
    for package in (seagrip.controllers, seagrip.drivers, seagrip.sim):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return {
        "python": ".".join(map(str, sys.version_info[:2])),
        "seagrip": importlib.metadata.version("seagrip"),
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
        "sources": digest.hexdigest()[:16],
        "controllers": default_registry().fingerprint(),
    }


def _fingerprint_probe() -> Callable[[], dict[str, str]]:
    """A function pickled by value (it is local), so a node without seagrip reports that
    instead of failing to unpickle a reference into the package."""

    def probe() -> dict[str, str]:
        from seagrip.sim.executor import runtime_fingerprint

        return runtime_fingerprint()

    return probe


class ProgressBar:
    """A one-line progress bar on a stream (stderr by default): ``progress(done, total)``.
    ``note`` (a callable giving a short text) is shown after the counts."""

    def __init__(self, label: str, stream=None, width: int = 30, note=None):
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.note = note
        self.start = time.perf_counter()

    def __call__(self, done: int, total: int) -> None:
        frac = done / total if total else 1.0
        filled = int(round(self.width * frac))
        elapsed = time.perf_counter() - self.start
        bar = "#" * filled + "." * (self.width - filled)
        note = f" {self.note()}" if self.note else ""
        self.stream.write(f"\r{self.label} [{bar}] {done}/{total} {elapsed:5.1f} s{note}")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


__all__ = [
    "EXECUTORS",
    "ExecutorError",
    "ProcessExecutor",
    "ProgressBar",
    "RayExecutor",
    "TrialExecutor",
    "open_executor",
    "run_trials",
    "runtime_fingerprint",
]
