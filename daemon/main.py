"""seagripd: the gripper daemon.

    seagripd [--config FILE] [--sim | --driver sim|hardware|hil] [--id ID]
             [--listen EP]... [--connect EP]... [--rate HZ] [--zenoh-config FILE] [--ros2]
    seagripd --check-config --config FILE
    seagripd --version

With no arguments it runs the MuJoCo sim (the big cylinder on the table), listening on
tcp/127.0.0.1:7447 with multicast scouting off, ready to grasp.
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import signal
import sys
import threading
import time
from dataclasses import asdict
from typing import Any

import numpy as np
import zenoh

from seagrip.clients import protocol
from seagrip.clients.protocol import F
from seagrip.clients.transport import first_line
from seagrip.controllers.errors import ConfigError, SeagripError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.plugin_squeeze import load_plugins
from seagrip.controllers.registry import default_registry
from seagrip.controllers.sequencer import GraspConfig
from seagrip.controllers.shell import apply_request, run_tick, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import (
    HALTED_PHASES,
    JOINT_NAMES,
    Controller,
    EventKind,
    ReleaseRequest,
    describe_requests,
)
from seagrip.drivers.base import Driver

from . import config as configuration
from . import journal, wire
from .config import DaemonConfig
from .ecosystem import Ecosystem
from .logsink import LogSink
from .memtrace import MemoryTrace
from .notify import SystemdNotifier
from .preflight import preflight
from .service import ZenohService, expiry_refusal
from .timing import DeadlineClock, LoopStats, RateWatch

log = logging.getLogger("seagripd")

VERSION = "0.1.0"
SWITCH_INTERVAL = 2e-4  # [s] GIL switch interval: the loop thread gets the GIL back quickly


def build_supervisor(cfg: DaemonConfig, driver: Driver) -> Supervisor:
    """The supervisor of an open driver: its calibration, command range and open pose."""
    motor_min, motor_max = driver.motor_limits
    params, grasp = driver.calibrated_params(DEFAULT_PARAMS), GraspConfig.from_mapping(cfg.grasp)
    for bad in load_plugins(params, grasp.plugins):  # every plugin imported now, not in a tick
        log.warning("controller plugin %s (%s) skipped: %s", bad.name, bad.origin, bad.error)
    return Supervisor(
        params,
        motor_min,
        motor_max,
        cfg.loop.period,
        cfg.safety,
        grasp,
        open_pose=driver.open_pose_motor(),
    )


def build_info(cfg: DaemonConfig, driver: Driver, supervisor: Supervisor) -> dict[str, Any]:
    p = supervisor.params
    desc = driver.description
    gains = supervisor.modes.gains
    return {
        "version": VERSION,
        "protocol": protocol.VERSION,
        "id": cfg.id,
        "driver": desc.driver,
        "driver_details": {
            k: v
            for k, v in desc.details.items()
            if isinstance(v, str | int | float | bool | type(None))
        },
        F.RATE_HZ.value: cfg.loop.rate_hz,
        "joint_names": list(JOINT_NAMES),
        "limits": {
            "joint_lower": list(p.joint_lower),
            "joint_upper": list(p.joint_upper),
            "motor_min": [a.motor_min for a in desc.actuators],
            "motor_max": [a.motor_max for a in desc.actuators],
            "torque_max": list(supervisor.limits.tau_max),
            "max_motor_speed": cfg.safety.max_motor_speed,
            "lease_s": cfg.safety.lease_s,
            "max_lease_s": cfg.safety.max_lease_s,
        },
        "requests": describe_requests(),
        "geometry": asdict(p.geometry),  # [m, kg] the link geometry (clients draw the hand)
        "gains": asdict(gains),
        "calibration": {
            "spring_stiffness": [p.spring_stiffness(i) for i in range(4)],
            "driver_calibration": desc.details.get("calibration"),
            "sea_pulley_radius": p.sea.pulley_radius,
            "joint_pulley_radius": [p.joint(i).pulley_radius for i in range(4)],
            "open_pose_motor": list(supervisor.open_pose),
            "motor_counts_per_rev": [a.motor_counts_per_rev for a in desc.actuators],
            "pulley_counts_per_rev": [a.pulley_counts_per_rev for a in desc.actuators],
        },
        "verbs": [v.value for v in protocol.Verb],
        "controllers": default_registry().describe(),  # built-ins and plugins, broken ones too
    }


OPEN_ON_SHUTDOWN_S = 5.0  # [s] longest wait for the hand to open (safety.on_shutdown = "open")
# stats fields of the driver side: ticks run on the last good reading (bad readings, since
# start), and the driver's bus counters (retries, timeouts, crc_errors, lost_writes, ...)
STALE_TICKS = "stale_ticks"
BUS = "bus"

START_ATTEMPTS = 50  # healthy readings awaited at start ...
START_RETRY_S = 0.01  # [s] ... this far apart


def start_supervisor(supervisor: Supervisor, driver: Driver, now: float) -> None:
    """Start the supervisor from the first healthy reading (a sensor may need a few ticks to
    report) and the commands the servos already hold (a grasp held across a restart is
    adopted); raises :class:`DriverError` if no healthy reading comes."""
    details = {"driver": driver.description.driver}
    start_from_driver(
        supervisor, driver, now, details,
        attempts=START_ATTEMPTS, between=lambda: time.sleep(START_RETRY_S),
    )  # fmt: skip
    if supervisor.controller is Controller.ADOPTED:
        log.info(
            "the servos hold an object: adopted (phase hold, controller adopted); "
            "release or grasp to go on"
        )


class Daemon:
    """Driver + supervisor + zenoh service + the fixed-rate loop.

    duration: stop after this long [s] (None: until SIGTERM/SIGINT); log_sink: the log whose
    dropped records the stats count.
    """

    def __init__(
        self, cfg: DaemonConfig, *, duration: float | None = None, log_sink: LogSink | None = None
    ):
        self.cfg = cfg
        self.log_sink = log_sink
        self.duration = duration
        self.stop_requested = threading.Event()
        self.notifier = SystemdNotifier()
        self.hangups = 0  # SIGHUPs received

    def request_stop(self, *_: object) -> None:
        self.stop_requested.set()

    def hang_up(self, *_: object) -> None:
        """SIGHUP: counted here, logged by the loop (a handler must not take the log's lock)."""
        self.hangups += 1

    def install_signal_handlers(self) -> None:
        """SIGTERM and SIGINT stop the loop at a tick boundary; SIGHUP is logged and changes
        nothing (seagripd writes to stderr: it has no log file to reopen); SIGUSR1 and SIGUSR2
        are ignored. Called again once the driver and zenoh are up, in case a library reset
        the dispositions while starting."""
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGHUP, self.hang_up)
        signal.signal(signal.SIGUSR1, signal.SIG_IGN)
        signal.signal(signal.SIGUSR2, signal.SIG_IGN)

    def run(self) -> int:
        """Start, run until told to stop, stop. The start order: check everything that can be
        checked (:func:`~seagrip.daemon.preflight.preflight`), bind zenoh, then open the driver
        (it locks every device before it sends a byte); a start that fails leaves the devices
        as they were (:meth:`~seagrip.drivers.base.Driver.close_after_failed_start`)."""
        cfg = self.cfg
        checked = preflight(cfg)
        driver = checked.driver
        service = ZenohService(cfg.id, cfg.zenoh, clock_skew_s=cfg.safety.clock_skew_s)
        service.bind()
        running = False
        ecosystem = Ecosystem()
        try:
            driver.open()
            supervisor = build_supervisor(cfg, driver)
            info = build_info(cfg, driver, supervisor)
            if checked.recorder_dir:  # the flight recorder's directory, as found at start
                info["recorder"] = {
                    "dir": str(cfg.recorder.directory()),
                    "dir_state": checked.recorder_dir,
                }
            service.serve(info, complete_state=wire.GripperFields(supervisor.params))
            start_supervisor(supervisor, driver, time.monotonic())
            ecosystem = Ecosystem.start(cfg, service, supervisor, driver, VERSION)
            # what start-up built (modules, the sim model, the ROS 2 type store) lives as long
            # as the daemon: keep the collector's full passes from walking it inside a tick
            gc.collect()
            gc.freeze()
            if threading.current_thread() is threading.main_thread():
                self.install_signal_handlers()
            self._ready_status = f"running {driver.description.driver} at {cfg.loop.rate_hz:g} Hz"
            log.info(
                "seagripd %s: %s driver, %g Hz, id %s, listen %s",
                VERSION,
                cfg.driver,
                cfg.loop.rate_hz,
                cfg.id,
                ",".join(cfg.zenoh.listen),
            )
            running = True
            self._loop(supervisor, driver, service, ecosystem)
        finally:
            self.notifier.stopping()
            if running:
                journal.stopping(supervisor.phase, "signal" if self.stop_requested.is_set() else "")
                self._leave_devices(supervisor, driver, service)
            ecosystem.close()
            service.close()
            self.notifier.close()
            if not running:  # a failed start: the devices hold what they held
                driver.close_after_failed_start()
            driver.close(hold=cfg.safety.on_shutdown == "hold")
        log.info("stopped")
        return 0

    def _leave_devices(self, supervisor: Supervisor, driver: Driver, service: ZenohService) -> None:
        """What ``safety.on_shutdown`` says: ``hold`` leaves the servos holding their last
        commands (torque on: a held object stays held, the next start adopts it), ``open``
        opens the hand first and then turns torque off, ``torque_off`` turns it off at once.
        Devices that went away are skipped (logged); nothing here raises for them."""
        action = self.cfg.safety.on_shutdown
        if action == "open" and supervisor.started and supervisor.phase not in HALTED_PHASES:
            try:
                self._open_hand(supervisor, driver, service)
            except Exception as exc:  # noqa: BLE001 - the devices are left safe all the same
                log.warning("opening the hand failed: %s: %s", type(exc).__name__, exc)
        elif action == "open":
            log.warning("on_shutdown = open: not opening from phase %s", supervisor.phase)
        if action == "hold":
            log.info("on_shutdown = hold: the servos keep holding their last commands")
        driver.close(hold=action == "hold")

    def _open_hand(self, supervisor: Supervisor, driver: Driver, service: ZenohService) -> None:
        """Run the loop until the hand is open (``release``), at most ``OPEN_ON_SHUTDOWN_S``."""
        cfg = self.cfg.loop
        reply = supervisor.apply(ReleaseRequest(), time.monotonic())
        if not reply.ok or reply.fields.get(F.ALREADY_OPEN.value):
            return
        log.info("on_shutdown = open: opening the hand")
        clock = DeadlineClock(cfg.period, cfg.spin_us * 1e-6)
        end = time.monotonic() + OPEN_ON_SHUTDOWN_S
        while time.monotonic() < end:
            clock.wait()
            now = time.monotonic()
            out = run_tick(supervisor, driver, now)
            service.publish_state(wire.state_message(out.state))
            for event in out.events:
                service.publish_event(wire.event_message(event))
            if out.events:
                journal.events(out.events)
            if self.notifier.watchdog_interval is not None:
                self.notifier.watchdog()
            kinds = {e.kind for e in out.events}
            if kinds & {EventKind.POSE_REACHED, EventKind.STALLED}:
                return
            if supervisor.phase in HALTED_PHASES:
                log.warning("opening the hand stopped: phase %s", supervisor.phase)
                return
        log.warning("the hand did not open within %g s", OPEN_ON_SHUTDOWN_S)

    def _loop(
        self,
        supervisor: Supervisor,
        driver: Driver,
        service: ZenohService,
        ecosystem: Ecosystem | None = None,
    ) -> None:
        cfg = self.cfg.loop
        hand_over = ecosystem.tick if ecosystem is not None and ecosystem.active else None
        clock = DeadlineClock(cfg.period, cfg.spin_us * 1e-6)
        watch = RateWatch(cfg.rate_hz, cfg.min_rate_fraction)
        stats = LoopStats(window=max(10, int(cfg.rate_hz * cfg.stats_period_s)))
        state_every = (
            1 if cfg.state_rate_hz <= 0 else max(1, round(cfg.rate_hz / cfg.state_rate_hz))
        )
        next_stats = time.monotonic() + cfg.stats_period_s
        started = time.monotonic()
        watchdog_every = self.notifier.watchdog_interval
        next_watchdog = started
        applied = 0
        hangups_logged = 0
        requests = service.requests
        end = None if self.duration is None else started + self.duration
        while not self.stop_requested.is_set():
            _, lateness = clock.wait()
            start = time.perf_counter()
            now = time.monotonic()
            out = run_tick(supervisor, driver, now)
            slow = watch.tick(now)
            if slow is not None:
                supervisor.loop_slow(now, watch.measured_hz, fault=slow == "fault")
            if not service.scene_requests.empty():
                service.serve_scene(driver.scene_description())
            if not requests.empty():  # requests apply at the tick boundary
                applied += self._apply_requests(supervisor, driver, service, now)
            stats.record(start, time.perf_counter(), lateness)
            seq = out.state.seq
            if seq % state_every == 0:
                service.publish_state(wire.state_message(out.state))
            events = [wire.event_message(e) for e in out.events] if out.events else ()
            for event in events:
                service.publish_event(event)
            if out.events:
                journal.events(out.events)
            if hand_over is not None:  # flight recorder, ROS 2: appends only
                hand_over(out.state, events)
            if now >= next_stats:
                next_stats += cfg.stats_period_s
                journal.REFUSALS.flush()
                if self.hangups != hangups_logged:
                    hangups_logged = self.hangups
                    log.warning(
                        "SIGHUP: ignored (seagripd logs to stderr, it has no log file to "
                        "reopen); running on in phase %s",
                        supervisor.phase,
                    )
                service.publish_stats(
                    self._stats(
                        cfg,
                        stats,
                        clock,
                        now - started,
                        applied,
                        service,
                        supervisor,
                        driver,
                        self.log_sink,
                        ecosystem.stats() if ecosystem is not None else None,
                    )
                )
            if seq == 1:  # the first tick ran: announce the gripper and tell systemd
                service.announce()
                self.notifier.ready(self._ready_status)
            if watchdog_every is not None and now >= next_watchdog:
                self.notifier.watchdog()
                next_watchdog = now + watchdog_every
            if end is not None and now >= end:
                break

    def _apply_requests(
        self, supervisor: Supervisor, driver: Driver, service: ZenohService, now: float
    ) -> int:
        """Apply the queued requests (refusing, ``expired``, those that come too late for
        their sender); how many were applied."""
        applied = 0
        skew = self.cfg.safety.clock_skew_s
        requests = service.requests
        while not requests.empty():
            pending = requests.get_nowait()
            late = expiry_refusal(pending, skew, time.time(), time.monotonic())
            if late is not None:
                service.reply(pending, protocol.error_reply(late.code, late.message))
                journal.refused(pending.request.verb, late.code, late.message)
                continue
            reply = apply_request(supervisor, driver, pending.request, now)
            service.reply(pending, wire.reply_message(reply))
            applied += 1
            if not reply.ok:
                journal.refused(pending.request.verb, reply.code, reply.message)
        return applied

    @staticmethod
    def _stats(
        cfg,
        stats: LoopStats,
        clock: DeadlineClock,
        uptime: float,
        applied: int,
        service: ZenohService,
        supervisor: Supervisor,
        driver: Driver,
        log_sink: LogSink | None = None,
        extra: dict[str, Any] | None = None,
    ) -> dict[str, Any]:
        extra = extra or {}
        return {
            F.T.value: time.monotonic(),
            F.RATE_HZ.value: cfg.rate_hz,
            F.MEASURED_RATE_HZ.value: round(stats.measured_rate(), 2),
            F.PERIOD_US.value: stats.summary_us(stats.periods),
            F.EXEC_US.value: stats.summary_us(stats.exec_times),
            F.LATENESS_US.value: stats.summary_us(stats.lateness),
            F.OVERRUNS.value: clock.overruns,
            F.MISSED.value: clock.missed,
            F.TICKS.value: stats.ticks,
            F.WINDOW_S.value: cfg.stats_period_s,
            F.REQUESTS.value: applied,
            F.REJECTED.value: service.rejected,
            F.DROPPED.value: service.dropped,
            F.LOG_DROPPED.value: 0 if log_sink is None else log_sink.dropped,
            F.LOG_SUMMARISED.value: journal.REFUSALS.summarised,
            **extra,
            F.UPTIME_S.value: round(uptime, 3),
            F.PHASE.value: supervisor.phase.value,
            STALE_TICKS: supervisor.readings.bad_ticks,
            BUS: driver.counters(),
        }


DESCRIPTION = """\
The seagrip gripper daemon: runs the control loop and serves the gripper on zenoh
(seagrip/<id>/...). With no arguments it runs the MuJoCo sim (the big cylinder on the
table) on tcp/127.0.0.1:7447, ready to grasp."""
EPILOG = """\
exit status: 0 stopped cleanly (SIGTERM, SIGINT), 1 a start or run failure (a busy
endpoint or device, a device that does not answer), 2 a config or usage error.

signals: SIGTERM and SIGINT stop at a tick boundary and leave the servos as
[safety] on_shutdown says; SIGHUP is logged and ignored (the daemon writes to stderr
and owns no log file to reopen); SIGUSR1 and SIGUSR2 are ignored; SIGKILL leaves the
servos holding their last commands, and the next start adopts them.

examples:
  seagripd                                     the sim, on loopback
  seagripd --config /etc/seagrip/seagrip.toml  the configured driver
  seagripd --check-config --config FILE        check FILE; opens nothing
  seagripd --driver hil                        real drivers on emulated buses"""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="seagripd",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--version", action="version", version=f"seagripd {VERSION} (wire protocol v1)"
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="TOML config file (every key and its default: deploy/seagrip.toml); "
        "default: the built-in defaults (the sim driver)",
    )
    parser.add_argument(
        "--check-config",
        action="store_true",
        help="check the config (every key, type and range, and the files it names: zenoh "
        "config, credentials, TLS, calibration, recorder directory) and exit 0 if it is "
        "good, 2 naming the field if not; opens no device and no zenoh port",
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--sim",
        action="store_const",
        const="sim",
        dest="driver",
        help="use the MuJoCo sim driver (the default)",
    )
    group.add_argument(
        "--driver",
        choices=configuration.DRIVER_NAMES,
        help="sim: the MuJoCo model; hardware: the servo bus and the CAN encoder board of "
        "the config's [hardware] section; hil: the hardware drivers on emulated buses "
        "backed by the sim (default: the config's driver, else sim)",
    )
    parser.add_argument(
        "--id",
        dest="gripper_id",
        metavar="ID",
        help=f"gripper id: keys are seagrip/<id>/... (default {protocol.DEFAULT_ID})",
    )
    parser.add_argument(
        "--listen",
        action="append",
        metavar="EP",
        help=f"zenoh endpoint to listen on (default {protocol.DEFAULT_ENDPOINT}); repeatable",
    )
    parser.add_argument(
        "--connect", action="append", metavar="EP", help="zenoh endpoint to connect to; repeatable"
    )
    parser.add_argument(
        "--rate", type=float, metavar="HZ", help="control rate, 100-1000 Hz (default 500)"
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="zenoh JSON5 config (TLS, user/password, access control)",
    )
    parser.add_argument(
        "--ros2",
        action="store_true",
        default=None,
        help="also speak ROS 2 over rmw_zenoh: <ns>/joint_states and the GripperCommand action "
        "<ns>/gripper_cmd (needs the ros2 extra; see docs/ros2.md)",
    )
    parser.add_argument(
        "--log-level", default="INFO", type=str.upper,
        choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="log verbosity",
    )  # fmt: skip
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    # seagripd never renders: keep mujoco (sim and hil drivers) from loading an OpenGL backend
    os.environ["MUJOCO_GL"] = "disable"
    args = parse_args(sys.argv[1:] if argv is None else argv)
    log_sink = LogSink(args.log_level.upper()).start()
    try:
        if args.check_config:
            return _check_config(args)
        return _run(args, log_sink)
    finally:
        log_sink.stop()  # writes out what is still queued


def _config(args: argparse.Namespace) -> DaemonConfig:
    """The config file with the command line's overrides; raises :class:`ConfigError`."""
    return configuration.with_overrides(
        configuration.load(args.config),
        driver=args.driver,
        gripper_id=args.gripper_id,
        listen=args.listen,
        connect=args.connect,
        rate_hz=args.rate,
        zenoh_config=args.zenoh_config,
        ros2=args.ros2,
    )


def _check_config(args: argparse.Namespace) -> int:
    """``--check-config``: one line per check on stdout; 0 good, 2 with the field named."""
    if args.config is None:
        print("seagripd: --check-config needs --config FILE", file=sys.stderr)
        return 2
    try:
        checked = preflight(_config(args), create=False)
    except ConfigError as exc:
        print(f"seagripd: config error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(checked.lines))
    if checked.recorder_dir.startswith("unusable"):
        print(f"seagripd: config error: recorder.dir: {checked.recorder_dir}", file=sys.stderr)
        return 2
    print(f"{args.config}: ok")
    return 0


def _run(args: argparse.Namespace, log_sink: LogSink | None = None) -> int:
    try:
        cfg = _config(args)
    except ConfigError as exc:
        print(f"seagripd: config error: {exc}", file=sys.stderr)
        return 2
    sys.setswitchinterval(SWITCH_INTERVAL)
    np.seterr(all="ignore")  # non-finite values are caught by the safety limits
    daemon = Daemon(cfg, log_sink=log_sink)
    trace = MemoryTrace.from_environment()  # a soak's diagnostic, off by default
    daemon.install_signal_handlers()
    try:
        if trace is not None:
            trace.start()
        return daemon.run()
    except ConfigError as exc:
        print(f"seagripd: config error: {exc}", file=sys.stderr)
        return 2
    except SeagripError as exc:
        print(f"seagripd: {exc}", file=sys.stderr)
        return 1
    except zenoh.ZError as exc:
        print(f"seagripd: zenoh: {first_line(exc)}", file=sys.stderr)
        return 1
    finally:
        if trace is not None:
            trace.stop()


if __name__ == "__main__":
    raise SystemExit(main())
