"""The shell around the supervisor: what the daemon loop, the trial runner, the snapshot tool,
the benchmarks and the tests share to start it from a driver and tick it.

    start_from_driver(supervisor, driver, now)   # first healthy reading + the held command
    out = run_tick(supervisor, driver, now)      # read -> step -> write
    run = run_for(supervisor, driver, seconds)   # ticks without a clock (sim, tests)
    reply = apply_request(supervisor, driver, request, now)   # at a tick boundary

No clock here: time comes in as ``now`` [s]; a real-time loop (the daemon's) calls
:func:`run_tick` on its own schedule.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol

from .base import ReadFailure, Reading
from .errors import ConfigError, DriverError, DriverTimeout, RequestRejected
from .outputs import Reply, TickOutput
from .supervisor import Supervisor
from .vocabulary import HALTED_PHASES, ClearFaultRequest, Code, Phase, Request, ResetRequest


class DriverPort(Protocol):
    """What the shells need of a driver (:class:`seagrip.drivers.base.Driver` is one)."""

    def read(self) -> Reading: ...

    def write(self, motor_cmd: Sequence[float]) -> None: ...

    def clear_faults(self) -> None: ...

    def held_command(self) -> list[float] | None: ...

    def reset_scene(self, request: ResetRequest, *, keep_hand: bool) -> None: ...


def start_from_driver(
    supervisor: Supervisor,
    driver: DriverPort,
    now: float,
    details: Mapping[str, Any] | None = None,
    *,
    attempts: int = 1,
    between: Callable[[], None] | None = None,
) -> None:
    """Start ``supervisor`` from the driver: its first healthy reading and the commands its
    devices hold (``held_command``: a grasp held across a restart is adopted, see
    :meth:`Supervisor.start`). A driver that needs a few reads to report gets ``attempts`` of
    them, ``between()`` called between two (a real-time caller sleeps there). Raises the last
    :class:`DriverError` if no healthy reading comes."""
    for attempt in range(attempts):
        try:
            supervisor.start(driver.read(), now, details, held=driver.held_command())
            return
        except DriverError:
            if attempt == attempts - 1:
                raise
            if between is not None:
                between()


class Run(NamedTuple):
    """What :func:`run_for` did: the last tick's output, its time [s] and the ticks run."""

    last: TickOutput | None
    now: float
    ticks: int


def run_for(
    supervisor: Supervisor,
    driver: DriverPort,
    seconds: float,
    start: float = 0.0,
    until: Callable[[TickOutput, float], bool] | None = None,
) -> Run:
    """Tick ``supervisor`` over ``driver`` for ``seconds`` of the driver's time without a clock
    (lock-step: a sim driver advances one period per write), from time ``start`` [s]: tick
    ``k`` runs at ``start + k * period``. ``until(out, now)``, if given, sees every tick's
    output and ends the run by returning True."""
    period = supervisor.period
    out: TickOutput | None = None
    now, ticks = start, 0
    for ticks in range(1, int(round(seconds / period)) + 1):  # noqa: B007 - the count is returned
        now = start + ticks * period
        out = run_tick(supervisor, driver, now)
        if until is not None and until(out, now):
            break
    return Run(out, now, ticks)


def run_tick(supervisor: Supervisor, driver: DriverPort, now: float) -> TickOutput:
    """``driver.read()`` -> :meth:`Supervisor.step` -> ``driver.write()``, with driver errors
    handed to the supervisor as faults (the daemon loop and the experiment runner both tick
    through this). A timeout (the bus's retries spent within the tick) is a bad reading: the
    tick runs on the last good one. Nothing a driver raises leaves the tick: an error outside
    the driver error tree is a driver fault too, named by its type."""
    try:
        reading: Reading | ReadFailure = driver.read()
    except DriverTimeout as exc:
        reading = ReadFailure(f"read timed out: {exc}", transient=True)
    except DriverError as exc:
        reading = ReadFailure(f"read: {exc}", transient=False)
    except Exception as exc:  # noqa: BLE001 - a driver bug must not stop the loop either
        reading = ReadFailure(f"read: {type(exc).__name__}: {exc}", transient=False)
    out = supervisor.step(reading, now)
    try:
        driver.write(out.command)
    except Exception as exc:  # noqa: BLE001 - DriverError, or a driver bug: a fault either way
        what = str(exc) if isinstance(exc, DriverError) else f"{type(exc).__name__}: {exc}"
        failed = supervisor.command_failed(f"write: {what}", now)
        return TickOutput(failed.command, failed.state, out.events + failed.events)
    return out


def apply_request(
    supervisor: Supervisor, driver: DriverPort, request: Request, now: float
) -> Reply:
    """:meth:`Supervisor.apply`, plus what needs the driver: the device reset a ``clear_fault``
    of a fault needs (reopen a bus that went away, reboot a servo in hardware error; a reset
    that fails refuses the request with what the driver said), after which the supervisor
    starts again from a fresh reading (:meth:`Supervisor.resume`: no command jump, a held
    object stays held); and the scene a sim driver sets up again for
    ``reset``."""
    if isinstance(request, ResetRequest):
        return _reset_scene(supervisor, driver, request, now)
    if isinstance(request, ClearFaultRequest) and supervisor.phase is Phase.FAULT:
        try:
            driver.clear_faults()
            held = driver.held_command()  # what the devices hold, else what was last sent
            held = supervisor.last_cmd if held is None else held
            return supervisor.resume(driver.read(), now, request, held)
        except Exception as exc:  # noqa: BLE001 - DriverError, or a driver bug: refused either way
            what = str(exc) if isinstance(exc, DriverError) else f"{type(exc).__name__}: {exc}"
            return Reply(False, {}, Code.FAULT_PERSISTS, f"clear_fault: {what}")
    return supervisor.apply(request, now)


def _reset_scene(
    supervisor: Supervisor, driver: DriverPort, request: ResetRequest, now: float
) -> Reply:
    """``reset``: in ``idle`` the whole scene (the hand opens); during a grasp only
    ``object = "none"``, which takes the object out of the hand."""
    phase = supervisor.phase
    if phase in HALTED_PHASES:
        return Reply(False, {}, Code.WRONG_PHASE, f"reset: in phase {phase}; clear_fault first")
    keep_hand = supervisor.sequencer is not None
    if keep_hand and (
        request.object != "none" or request.location is not None or request.friction is not None
    ):
        return Reply(
            False,
            {},
            Code.WRONG_PHASE,
            f"reset: a grasp is in progress ({phase}); only object = 'none' (take it away)",
        )
    try:
        driver.reset_scene(request, keep_hand=keep_hand)
        return supervisor.restart(driver.read(), now, request)
    except RequestRejected as exc:
        return Reply(False, {}, exc.code, exc.message)
    except ConfigError as exc:
        return Reply(False, {}, Code.OUT_OF_RANGE, f"reset: {exc}")
    except DriverError as exc:
        return Reply(False, {}, Code.FAULT, f"reset: {exc}")
    except ValueError as exc:  # a scene the simulator cannot build (e.g. a sub-micron object)
        return Reply(False, {}, Code.OUT_OF_RANGE, f"reset: the scene cannot be built: {exc}")
