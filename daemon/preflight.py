"""Everything a start can fail on that can be checked before a device is touched.

``seagripd`` runs :func:`preflight` before it binds zenoh and opens its driver, and
``seagripd --check-config`` runs it alone: the config's keys, types and ranges (already checked
when it loaded), the zenoh config it builds, the files that config names (credentials, TLS), the
listen endpoints' host names, the driver's options and the files they name (calibration), the
flight recorder's directory and the optional extras the config turns on. Nothing here opens a
device or a zenoh port.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from seagrip.clients.transport import check_files
from seagrip.controllers.errors import ConfigError
from seagrip.drivers.base import Driver
from seagrip.drivers.registry import make_driver

from .config import DaemonConfig, ros2_extra_missing
from .service import session_config

ADDRESSED = ("tcp", "udp", "tls", "quic", "ws")  # endpoint protocols of the form host:port


@dataclass
class Checked:
    """What :func:`preflight` found: the built (not opened) driver and one line per check."""

    driver: Driver
    lines: list[str] = field(default_factory=list)
    recorder_dir: str = ""  # the recorder directory's state ("" when the recorder is off)


def check_endpoint(endpoint: str, field_name: str) -> None:
    """A ``proto/host:port`` endpoint whose host resolves; :class:`ConfigError` if not."""
    proto, _, address = endpoint.partition("/")
    if proto not in ADDRESSED:
        return
    address = address.split("#", 1)[0]
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(field_name, f"{endpoint}: expected {proto}/<host>:<port>")
    try:
        socket.getaddrinfo(host.strip("[]"), int(port), proto=socket.IPPROTO_TCP)
    except socket.gaierror as exc:
        raise ConfigError(
            field_name, f"{endpoint}: cannot resolve {host!r} ({exc.strerror})"
        ) from None


def recorder_directory_state(path: Path, *, create: bool = True) -> str:
    """``ok``, or what is wrong with the recorder's directory (``unusable: ...``). A missing
    one is created (``create``) or its nearest existing parent must be writable."""
    if not path.exists() and not create:
        parent = next((p for p in path.parents if p.exists()), None)
        if parent is None or not os.access(parent, os.W_OK | os.X_OK):
            return f"unusable: {path} is missing and {parent} is not writable by this user"
        return "ok (it will be created)"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"unusable: cannot create {path}: {exc.strerror}"
    if not path.is_dir():
        return f"unusable: {path} is not a directory"
    if not os.access(path, os.W_OK | os.X_OK):
        return f"unusable: {path} is not writable by this user"
    return "ok"


def build_driver(cfg: DaemonConfig) -> Driver:
    """The configured driver (built, not opened); errors name the ``<driver>.<option>``."""
    section: dict[str, Any] = dict(cfg.driver_section())
    if cfg.driver in ("sim", "hil"):
        # lock-step: each tick advances the physics by one control period (real time when it
        # equals the loop period; any period in 0.5-50 ms works)
        section.setdefault("control_period", cfg.loop.period)
    elif cfg.driver == "hardware":
        # the tick the bus retries must fit in (hardware.tick_budget: 0.75 of it by default)
        section.setdefault("control_period", cfg.loop.period)
    try:
        return make_driver(cfg.driver, section)
    except ConfigError as exc:
        if exc.field.startswith(f"{cfg.driver}."):
            raise
        raise exc.renamed(f"{cfg.driver}.{exc.field}") from exc


def preflight(cfg: DaemonConfig, *, create: bool = True) -> Checked:
    """Check what the start needs; raises :class:`ConfigError` naming the field. Returns the
    driver, built from its options but not opened. create: make a missing recorder directory
    (``--check-config`` does not)."""
    lines = [f"config: ok (id {cfg.id}, driver {cfg.driver}, {cfg.loop.rate_hz:g} Hz)"]
    conf = session_config(cfg.zenoh)
    try:
        check_files(conf)
    except ConfigError as exc:
        raise exc.renamed("zenoh.config_file") from None
    for name, endpoints in (("zenoh.listen", cfg.zenoh.listen),):
        for ep in endpoints:
            check_endpoint(ep, name)
    lines.append(
        f"zenoh: ok (listen {', '.join(cfg.zenoh.listen) or '-'}, "
        f"connect {', '.join(cfg.zenoh.connect) or '-'}"
        f"{', config ' + cfg.zenoh.config_file if cfg.zenoh.config_file else ''})"
    )
    driver = build_driver(cfg)
    lines.append(f"driver: ok ({cfg.driver}: options and the files they name)")
    out = Checked(driver, lines)
    if cfg.recorder.enabled:
        out.recorder_dir = recorder_directory_state(cfg.recorder.directory(), create=create)
        lines.append(f"recorder: {cfg.recorder.directory()}: {out.recorder_dir}")
    if cfg.ros2.enabled:
        try:
            import rosbags  # noqa: F401 - the ros2 extra
        except ImportError as exc:
            raise ros2_extra_missing(exc) from None
        lines.append("ros2: ok (the ros2 extra is installed)")
    return out


__all__ = ["Checked", "build_driver", "check_endpoint", "preflight", "recorder_directory_state"]
