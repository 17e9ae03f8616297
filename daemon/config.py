"""seagripd configuration: a TOML file with documented defaults, then command-line overrides.

Every section and key, with its default (``deploy/seagrip.toml`` is the annotated example)::

    id = "gripper"               # key prefix seagrip/<id>/
    driver = "sim"               # sim | hardware | hil

    [loop]
    rate_hz = 500.0              # control rate, 100..1000 Hz
    spin_us = 200.0              # sleep until this long before each deadline, then spin
    state_rate_hz = 0.0          # state publish rate; 0 = every tick
    stats_period_s = 1.0         # stats publish period
    min_rate_fraction = 0.25     # a second under this x rate_hz: slow_loop event; two: fault

    [zenoh]
    listen = ["tcp/127.0.0.1:7447"]   # endpoints seagripd listens on
    connect = []                 # endpoints (routers/peers) to connect to
    config_file = ""             # a zenoh JSON5 config (TLS, auth, ACL); listen/connect still apply
    shared_memory = false        # zenoh shared memory transport

    [safety]
    lease_s = 0.5                # default validity of streamed `sea` setpoints [s]
    max_lease_s = 5.0            # longest lease a client may ask for [s]
    max_motor_speed = 6.0        # motor command slew limit [rad/s] (servo speed)
    torque_limit_fraction = 1.2  # joint torque cap, as a fraction of the SEA's stall joint torque
    joint_margin = 0.05          # travel beyond a joint limit before flexion is blocked [rad]
    stale_ticks = 10             # consecutive stale/failed readings that raise a fault
    on_shutdown = "hold"         # hold | open | torque_off: what SIGTERM leaves the servos doing
    adopt_torque = 0.1           # [N*m] above the spring's torque at start: adopt a grasp
    open_speed = 1.5             # speed of the return to the open pose [rad/s]
    clock_skew_s = 0.25          # [s] how far a client's clock may be behind this host's: a
                                 # request applied later than its `expires` plus this is refused

    [sim]                        # passed to SimDriver
    seed = 0
    noise = true
    object = "big_cylinder"      # "" = empty scene; a name from PAPER_OBJECTS, or a table
                                 # { name, shape, diameter | size_x, size_y | sides, mass, yaw_deg }
    location = 0.12              # [m] from the palm
    friction = 1.2               # fingertip friction
    # control_period = 0.002     # physics time per tick [s]; default 1/rate_hz (real time)

    [hardware]                   # passed verbatim to the hardware driver
    [hil]                        # passed verbatim to the hil driver factory
    [grasp]                      # grasp sequencer thresholds, timeouts and gains
                                 # (controllers.sequencer.GraspConfig; [grasp.mimo] for MIMO;
                                 # [grasp.<name>] the config of plugin controller <name>)
    [recorder]                   # the flight recorder; see seagrip.daemon.ecosystem_config
    [ros2]                       # ROS 2 over rmw_zenoh (--ros2); seagrip.daemon.ecosystem_config
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from seagrip.clients import protocol
from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.plugin_squeeze import check_plugin_tables
from seagrip.controllers.safety import SafetyConfig
from seagrip.controllers.sequencer import GraspConfig
from seagrip.controllers.vocabulary import LEASE
from seagrip.drivers.toml_files import read_toml

from .ecosystem_config import RecorderConfig, Ros2Config

DRIVER_NAMES = ("sim", "hardware", "hil")


@dataclass(frozen=True)
class LoopConfig:
    rate_hz: float = 500.0  # [Hz]
    spin_us: float = 200.0  # [us]
    state_rate_hz: float = 0.0  # [Hz]; 0 = every tick
    stats_period_s: float = 1.0  # [s]
    min_rate_fraction: float = 0.25  # [-] a second under this x rate_hz warns, two in a row fault

    @property
    def period(self) -> float:
        """Tick period [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class ZenohConfig:
    listen: tuple[str, ...] = (protocol.DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    config_file: str = ""
    shared_memory: bool = False


@dataclass(frozen=True)
class DaemonConfig:
    id: str = protocol.DEFAULT_ID
    driver: str = "sim"
    loop: LoopConfig = field(default_factory=LoopConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    sim: Mapping[str, Any] = field(
        default_factory=lambda: {
            "seed": 0,
            "noise": True,
            "object": "big_cylinder",
            "location": 0.12,
        }
    )
    hardware: Mapping[str, Any] = field(default_factory=dict)
    hil: Mapping[str, Any] = field(default_factory=dict)
    grasp: Mapping[str, Any] = field(default_factory=dict)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    ros2: Ros2Config = field(default_factory=Ros2Config)

    def driver_section(self) -> Mapping[str, Any]:
        return {"sim": self.sim, "hardware": self.hardware, "hil": self.hil}[self.driver]

    def validate(self) -> DaemonConfig:
        """Raise :class:`ConfigError` naming the field if anything is out of range."""
        if not protocol.valid_id(self.id):
            raise ConfigError("id", f"{self.id!r} must be one key chunk without / * $ ? # @")
        if self.driver not in DRIVER_NAMES:
            raise ConfigError("driver", f"{self.driver!r} is not one of {', '.join(DRIVER_NAMES)}")
        _range("loop.rate_hz", self.loop.rate_hz, 100.0, 1000.0)
        _range("loop.spin_us", self.loop.spin_us, 0.0, 5000.0)
        _range("loop.state_rate_hz", self.loop.state_rate_hz, 0.0, self.loop.rate_hz)
        _range("loop.stats_period_s", self.loop.stats_period_s, 0.1, 60.0)
        _range("loop.min_rate_fraction", self.loop.min_rate_fraction, 0.0, 0.99)
        s = self.safety
        _range("safety.max_lease_s", s.max_lease_s, LEASE.low, LEASE.high)
        _range("safety.lease_s", s.lease_s, LEASE.low, s.max_lease_s)
        _range("safety.max_motor_speed", s.max_motor_speed, 0.1, 50.0)
        _range("safety.torque_limit_fraction", s.torque_limit_fraction, 0.05, 2.0)
        _range("safety.joint_margin", s.joint_margin, 0.0, 0.5)
        _range("safety.stale_ticks", s.stale_ticks, 1, 1000)
        _range("safety.open_speed", s.open_speed, 0.05, s.max_motor_speed)
        _range("safety.clock_skew_s", s.clock_skew_s, 0.0, 60.0)
        if not self.zenoh.listen and not self.zenoh.connect and not self.zenoh.config_file:
            raise ConfigError("zenoh.listen", "no listen or connect endpoint and no config_file")
        for name, endpoints in (
            ("zenoh.listen", self.zenoh.listen),
            ("zenoh.connect", self.zenoh.connect),
        ):
            for ep in endpoints:
                if not isinstance(ep, str) or "/" not in ep:
                    raise ConfigError(name, f"{ep!r} is not an endpoint like tcp/127.0.0.1:7447")
        grasp = GraspConfig.from_mapping(dict(self.grasp))  # raises ConfigError("grasp.<key>")
        check_plugin_tables(DEFAULT_PARAMS, grasp.plugins)  # [grasp.<plugin>] tables too
        self.recorder.validate()  # raises ConfigError("recorder.<key>", ...)
        self.ros2.validate(self.loop.rate_hz)  # raises ConfigError("ros2.<key>", ...)
        if self.zenoh.config_file and not Path(self.zenoh.config_file).is_file():
            raise ConfigError("zenoh.config_file", f"{self.zenoh.config_file}: no such file")
        return self


def ros2_extra_missing(exc: ImportError) -> ConfigError:
    """The error for ``ros2.enabled`` where the ros2 extra is not installed."""
    return ConfigError("ros2.enabled", f"needs the ros2 extra (pip install 'seagrip[ros2]'): {exc}")


def _range(name: str, value: Any, low: float, high: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(name, f"expected a finite number, got {value!r}")
    if not low <= value <= high:
        raise ConfigError(name, f"{value} outside [{low}, {high}]")


def _section(cls: type, name: str, data: Any):
    if not isinstance(data, Mapping):
        raise ConfigError(name, "must be a table")
    known = {f.name: f for f in fields(cls)}
    values = {}
    for k, v in data.items():
        if k not in known:
            close = difflib.get_close_matches(str(k), list(known), n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            raise ConfigError(f"{name}.{k}", f"unknown key ({hint}known: {', '.join(known)})")
        default = getattr(cls(), k)
        if isinstance(default, tuple):
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise ConfigError(f"{name}.{k}", "expected a list of strings")
            v = tuple(v)
        elif isinstance(default, bool):
            if not isinstance(v, bool):
                raise ConfigError(f"{name}.{k}", f"expected true or false, got {v!r}")
        elif isinstance(default, int | float):
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"{name}.{k}", f"expected a number, got {v!r}")
            if isinstance(default, int) and not isinstance(v, int):
                raise ConfigError(f"{name}.{k}", f"expected an integer, got {v!r}")
        elif isinstance(default, str) and not isinstance(v, str):
            raise ConfigError(f"{name}.{k}", f"expected a string, got {v!r}")
        values[k] = v
    return cls(**values)


def from_mapping(data: Mapping[str, Any]) -> DaemonConfig:
    """Build and validate a config from a parsed TOML document."""
    base = DaemonConfig()
    values: dict[str, Any] = {}
    sections = {
        "loop": LoopConfig,
        "zenoh": ZenohConfig,
        "safety": SafetyConfig,
        "recorder": RecorderConfig,
        "ros2": Ros2Config,
    }
    for k, v in data.items():
        if k in ("id", "driver"):
            if not isinstance(v, str):
                raise ConfigError(k, f"expected a string, got {v!r}")
            values[k] = v
        elif k in sections:
            values[k] = _section(sections[k], k, v)
        elif k in ("sim", "hardware", "hil", "grasp"):
            if not isinstance(v, Mapping):
                raise ConfigError(k, "must be a table")
            values[k] = {**(base.sim if k == "sim" else {}), **v}
        else:
            raise ConfigError(
                k,
                "unknown key (known: id, driver, loop, zenoh, safety, sim, hardware, hil, grasp, "
                "recorder, ros2)",
            )
    return replace(base, **values).validate()


def load(path: str | Path | None) -> DaemonConfig:
    """Read a TOML config file; ``None`` gives the defaults."""
    if path is None:
        return DaemonConfig().validate()
    return from_mapping(read_toml(path, "config"))


def with_overrides(
    config: DaemonConfig,
    *,
    driver: str | None = None,
    gripper_id: str | None = None,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    rate_hz: float | None = None,
    zenoh_config: str | None = None,
    ros2: bool | None = None,
) -> DaemonConfig:
    """Apply command-line flags on top of the file (flags win)."""
    zenoh = config.zenoh
    if listen:
        zenoh = replace(zenoh, listen=tuple(listen))
    if connect:
        zenoh = replace(zenoh, connect=tuple(connect))
    if zenoh_config:
        zenoh = replace(zenoh, config_file=zenoh_config)
    loop = replace(config.loop, rate_hz=rate_hz) if rate_hz is not None else config.loop
    return replace(
        config,
        driver=driver or config.driver,
        id=gripper_id or config.id,
        zenoh=zenoh,
        loop=loop,
        ros2=config.ros2 if ros2 is None else replace(config.ros2, enabled=ros2),
    ).validate()
