"""The ``[recorder]`` and ``[ros2]`` sections of the seagripd config (standard library only, so the
config loads without the optional extras)::

    [recorder]                   # the flight recorder (seagrip/<id>/recorder, fault recordings)
    enabled = true
    seconds = 30.0               # every tick's state and every event of the last this many [s]
    on_fault = true              # write an MCAP recording by itself on every fault
    fault_post_s = 1.0           # ... this long after the fault, so it shows the aftermath [s]
    dir = ""                     # where; "" = $STATE_DIRECTORY/recordings under systemd
                                 # (/var/lib/seagrip/recordings), else
                                 # $XDG_STATE_HOME/seagrip/recordings (~/.local/state/...)
    max_files = 100              # keep the newest this many fault recordings (0 = all)

    [ros2]                       # rmw_zenoh topics and action (seagripd --ros2; extra [ros2])
    enabled = false
    domain_id = 0                # ROS_DOMAIN_ID of the ROS 2 system
    namespace = ""               # "" = /<id>; "/" = the root namespace
    node_name = "seagripd"
    joint_prefix = ""            # JointState names: <prefix>p1, <prefix>d1, ...
    rate_hz = 100.0              # joint_states [Hz]; 0 = every published state
    open_position = 0.2          # [m] GripperCommand goals at or above this fingertip gap open
    goal_tolerance = 0.01        # [m] reached_goal: |gap - goal| within this
    feedback_rate_hz = 10.0      # action feedback while a goal runs
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seagrip.controllers.errors import ConfigError

_NAME_OK = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


def _range(name: str, value: Any, low: float, high: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(name, f"expected a finite number, got {value!r}")
    if not low <= value <= high:
        raise ConfigError(name, f"{value} outside [{low}, {high}]")


@dataclass(frozen=True)
class RecorderConfig:
    enabled: bool = True
    seconds: float = 30.0  # [s]
    on_fault: bool = True
    fault_post_s: float = 1.0  # [s]
    dir: str = ""
    max_files: int = 100

    def validate(self) -> RecorderConfig:
        _range("recorder.seconds", self.seconds, 1.0, 600.0)
        _range("recorder.fault_post_s", self.fault_post_s, 0.0, self.seconds / 2)
        _range("recorder.max_files", self.max_files, 0, 100_000)
        return self

    def directory(self) -> Path:
        """Where fault recordings go (see the module docstring)."""
        return recordings_dir(self.dir)


def recordings_dir(configured: str = "", env: dict[str, str] | None = None) -> Path:
    """``configured``, else ``$STATE_DIRECTORY/recordings`` (systemd's ``StateDirectory=``; the
    first entry), else ``$XDG_STATE_HOME/seagrip/recordings`` or
    ``~/.local/state/seagrip/recordings``."""
    env = dict(os.environ) if env is None else env
    if configured:
        return Path(configured).expanduser()
    state = env.get("STATE_DIRECTORY", "").split(":")[0]
    if state:
        return Path(state) / "recordings"
    xdg = env.get("XDG_STATE_HOME", "")
    base = Path(xdg) if xdg else Path.home() / ".local" / "state"
    return base / "seagrip" / "recordings"


@dataclass(frozen=True)
class Ros2Config:
    enabled: bool = False
    domain_id: int = 0
    namespace: str = ""
    node_name: str = "seagripd"
    joint_prefix: str = ""
    rate_hz: float = 100.0  # [Hz]
    open_position: float = 0.2  # [m]
    goal_tolerance: float = 0.01  # [m]
    feedback_rate_hz: float = 10.0  # [Hz]

    def validate(self, loop_rate_hz: float = 1000.0) -> Ros2Config:
        _range("ros2.domain_id", self.domain_id, 0, 232)
        if self.namespace not in ("", "/"):
            parts = self.namespace.strip("/").split("/")
            if not self.namespace.startswith("/") or not all(
                p and set(p) <= _NAME_OK and not p[0].isdigit() for p in parts
            ):
                raise ConfigError(
                    "ros2.namespace", f"{self.namespace!r} is not a ROS 2 namespace like /gripper"
                )
        if not self.node_name or not set(self.node_name) <= _NAME_OK or self.node_name[0].isdigit():
            raise ConfigError("ros2.node_name", f"{self.node_name!r} is not a ROS 2 node name")
        if not set(self.joint_prefix) <= _NAME_OK | {"/"}:
            raise ConfigError("ros2.joint_prefix", f"{self.joint_prefix!r}: letters, digits, _")
        _range("ros2.rate_hz", self.rate_hz, 0.0, loop_rate_hz)
        _range("ros2.open_position", self.open_position, 0.0, 1.0)
        _range("ros2.goal_tolerance", self.goal_tolerance, 0.0, 0.1)
        _range("ros2.feedback_rate_hz", self.feedback_rate_hz, 0.5, 100.0)
        return self

    def resolved_namespace(self, gripper_id: str) -> str:
        """The namespace in use: ``/<id>`` when none is configured."""
        if self.namespace == "":
            name = "".join(c if c in _NAME_OK else "_" for c in gripper_id)
            return f"/{'g' + name if name[:1].isdigit() else name}"
        return self.namespace


__all__ = ["RecorderConfig", "Ros2Config", "recordings_dir"]
