"""What seagripd adds next to its own keys: the flight recorder (``[recorder]``) and the ROS 2
node (``[ros2]``, ``--ros2``). The loop calls :meth:`Ecosystem.tick` once per tick with the
state and the events it has already built; everything else runs on their own threads.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from seagrip.controllers.outputs import GripperState
from seagrip.controllers.supervisor import Supervisor
from seagrip.drivers.base import Driver

from .config import DaemonConfig, ros2_extra_missing
from .recorder import FlightRecorder
from .service import ZenohService
from .wire import GripperFields

log = logging.getLogger("seagripd")


class Ecosystem:
    """The flight recorder and the ROS 2 node of one daemon (either may be off)."""

    def __init__(self, recorder: FlightRecorder | None = None, ros2: Any = None):
        self.recorder = recorder
        self.ros2 = ros2

    @property
    def active(self) -> bool:
        return self.recorder is not None or self.ros2 is not None

    @classmethod
    def start(
        cls,
        cfg: DaemonConfig,
        service: ZenohService,
        supervisor: Supervisor,
        driver: Driver,
        version: str,
    ) -> Ecosystem:
        """Start what the config turns on, on the service's (open) session."""
        out = cls()
        try:
            if cfg.recorder.enabled:
                out.recorder = FlightRecorder(
                    cfg.id,
                    cfg.recorder,
                    cfg.loop.rate_hz,
                    {"driver": driver.description.driver, "rate_hz": repr(cfg.loop.rate_hz),
                     "version": version},
                    complete_state=GripperFields(supervisor.params),
                )  # fmt: skip
                out.recorder.on_failure = service.publish_event  # clients see the event
                out.recorder.start(service.session)
            if cfg.ros2.enabled:
                try:
                    from .ros2 import Ros2Node
                except ImportError as exc:
                    raise ros2_extra_missing(exc) from None
                out.ros2 = Ros2Node(
                    service, cfg.ros2, cfg.id, supervisor.params, list(supervisor.open_pose)
                )
                out.ros2.start()
        except BaseException:
            out.close()
            raise
        return out

    def stats(self) -> dict[str, Any]:
        """What ``stats`` says of the recorder (``{}`` when it is off)."""
        return {} if self.recorder is None else {"recorder": self.recorder.describe()}

    def tick(self, state: GripperState, events: Sequence[dict[str, Any]]) -> None:
        """From the loop: hand the tick over (appends and stores only)."""
        if self.recorder is not None:
            self.recorder.append(state, events)
        if self.ros2 is not None:
            self.ros2.offer(state, events)

    def close(self) -> None:
        """Stop the ROS 2 node, then the recorder (it writes a pending fault recording)."""
        if self.ros2 is not None:
            try:
                self.ros2.close()
            except Exception:
                log.exception("closing the ROS 2 node")
            self.ros2 = None
        if self.recorder is not None:
            try:
                self.recorder.close()
            except Exception:
                log.exception("closing the flight recorder")
            self.recorder = None


__all__ = ["Ecosystem"]
