"""Byte-level emulators of the gripper's buses, backed by the MuJoCo sim.

:class:`Emulators` starts a Protocol 2.0 servo bus on one pty and the encoder board as slcan on
another, with a :class:`~.plant.SimPlant` stepping the physics in real time between them. The
real drivers (:class:`~seagrip.drivers.hardware.HardwareDriver`) connect to ``servo_port`` and
``can_channel`` exactly as they would to a U2D2 and a USB-CAN adapter.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Mapping
from typing import Any

from seagrip.controllers.vocabulary import JOINT_NAMES

from ..errors import DriverConfigError
from .encoder_board import EncoderBoardEmulator
from .faults import EncoderFaults, ServoFaults
from .plant import Mounting, SimPlant
from .servo_bus import ServoBusEmulator

DEFAULT_SERVO_IDS: dict[str, int] = {"p1": 1, "d1": 2, "p2": 3, "d2": 4}
DEFAULT_ENCODER_IDS: dict[str, int] = {"p1": 0, "d1": 1, "p2": 2, "d2": 3}

__all__ = [
    "DEFAULT_ENCODER_IDS",
    "DEFAULT_SERVO_IDS",
    "EncoderBoardEmulator",
    "EncoderFaults",
    "Emulators",
    "Mounting",
    "ServoBusEmulator",
    "ServoFaults",
    "SimPlant",
]


class Emulators:
    """Servo bus + encoder board + real-time sim. Use as a context manager.

    sim_kwargs: arguments of :class:`~seagrip.drivers.mujoco.driver.SimDriver` (scene,
        control_period, ...)
    servo_model: control table of every emulated servo
    frame_rate: encoder frames per second per encoder [Hz]
    servo_link, can_link: stable paths (symlinks) to the two ptys, given to drivers instead of
    the pty names, so that emulators started again come back on the same paths (a replug)
    """

    def __init__(
        self,
        *,
        sim_kwargs: Mapping[str, Any] | None = None,
        servo_ids: Mapping[str, int] | None = None,
        encoder_ids: Mapping[str, int] | None = None,
        servo_model: str = "XL430-W250",
        frame_rate: float = 1000.0,
        mounting: Mounting | None = None,
        servo_faults: ServoFaults | None = None,
        encoder_faults: EncoderFaults | None = None,
        servo_link: str | None = None,
        can_link: str | None = None,
    ):
        from ..mujoco.driver import SimDriver

        self.servo_ids = dict(servo_ids or DEFAULT_SERVO_IDS)
        self.encoder_ids = dict(encoder_ids or DEFAULT_ENCODER_IDS)
        for name in JOINT_NAMES:
            for field, ids in (("servo_ids", self.servo_ids), ("encoder_ids", self.encoder_ids)):
                if name not in ids:
                    raise DriverConfigError(field, f"missing joint {name!r}")
        self.mounting = mounting or Mounting()
        self.sim = SimDriver(**dict(sim_kwargs or {}))
        self.servo_bus = ServoBusEmulator(
            {self.servo_ids[n]: servo_model for n in JOINT_NAMES},
            faults=servo_faults,
            link=servo_link,
        )
        try:
            self.encoder_board = EncoderBoardEmulator(
                [self.encoder_ids[n] for n in JOINT_NAMES],
                frame_rate=frame_rate,
                faults=encoder_faults,
                link=can_link,
            )
        except BaseException:
            self.servo_bus.stop()
            raise
        self.plant = SimPlant(
            self.sim,
            self.servo_bus,
            self.encoder_board,
            [self.servo_ids[n] for n in JOINT_NAMES],
            [self.encoder_ids[n] for n in JOINT_NAMES],
            self.mounting,
        )
        self._started = False

    @property
    def servo_port(self) -> str:
        return self.servo_bus.port

    @property
    def can_channel(self) -> str:
        return self.encoder_board.channel

    def describe(self) -> dict[str, Any]:
        """The JSON line ``seagrip emulate`` prints."""
        return {
            "servo_port": self.servo_port,
            "can_interface": "slcan",
            "can_channel": self.can_channel,
            "servo_pty": self.servo_bus.pty_path,
            "can_pty": self.encoder_board.pty_path,
            "servo_ids": self.servo_ids,
            "encoder_ids": self.encoder_ids,
        }

    def calibration(self):
        """The calibration that matches the emulated mounting (what a bench calibration finds)."""
        return self.mounting.calibration()

    def threads(self) -> list[threading.Thread]:
        """The running threads of the emulators and the plant."""
        return [*self.servo_bus.threads(), *self.encoder_board.threads(), *self.plant.threads()]

    def start(self) -> Emulators:
        # The bus threads must get the GIL within a fraction of a tick (default switch: 5 ms).
        sys.setswitchinterval(min(sys.getswitchinterval(), 0.0002))
        self.servo_bus.start()
        self.encoder_board.start()
        self.plant.start()
        self._started = True
        return self

    def stop(self) -> None:
        if not self._started:
            return
        self._started = False
        self.plant.stop()
        self.encoder_board.stop()
        self.servo_bus.stop()
        self.sim.close()

    def __enter__(self) -> Emulators:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
