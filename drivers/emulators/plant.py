"""The physics behind the emulated buses: a :class:`SimDriver` stepped in real time by a thread.

Every ``control_period`` the plant takes the goal positions out of the emulated servos (through
their mounting: zero offset and direction), advances the MuJoCo sim by one period, and writes
the sensed motor angles back as Present Position and the pulley angles into the encoder board.
A servo with torque off holds where it is (the sim has no limp servo).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..mujoco.driver import SimDriver
from .encoder_board import EncoderBoardEmulator
from .serving import ServingThread
from .servo_bus import ServoBusEmulator

MOTOR_COUNTS = 4096


@dataclass(frozen=True)
class Mounting:
    """How the emulated hardware is assembled: the truth a calibration has to find."""

    motor_zero: tuple[int, int, int, int] = (2048, 2048, 2048, 2048)  # [counts] at motor 0 rad
    motor_sign: tuple[int, int, int, int] = (1, 1, 1, 1)
    pulley_zero: tuple[int, int, int, int] = (5000, 12000, 300, 9000)  # [counts] at pulley 0 rad
    pulley_sign: tuple[int, int, int, int] = (1, -1, 1, -1)  # mirrored encoders on finger sides

    def motor_counts(self, i: int, angle: float) -> int:
        return round(self.motor_zero[i] + self.motor_sign[i] * angle * MOTOR_COUNTS / (2 * math.pi))

    def motor_angle(self, i: int, counts: int) -> float:
        return self.motor_sign[i] * (counts - self.motor_zero[i]) * 2 * math.pi / MOTOR_COUNTS

    def calibration(self):
        """The calibration that matches this mounting (what a bench calibration finds)."""
        from seagrip.controllers.vocabulary import JOINT_NAMES

        from ..calibration import Calibration, JointCalibration

        return Calibration(
            joints={
                name: JointCalibration(
                    motor_zero=float(self.motor_zero[i]),
                    motor_sign=self.motor_sign[i],
                    pulley_zero=float(self.pulley_zero[i]),
                    pulley_sign=self.pulley_sign[i],
                )
                for i, name in enumerate(JOINT_NAMES)
            },
            source="emulator mounting",
        )


class SimPlant(ServingThread):
    """Steps ``sim`` in real time and links it to the two emulators."""

    thread_name = "sim-plant"

    def __init__(
        self,
        sim: SimDriver,
        servo_bus: ServoBusEmulator,
        encoder_board: EncoderBoardEmulator,
        servo_ids: Sequence[int],
        encoder_ids: Sequence[int],
        mounting: Mounting | None = None,
    ):
        self.sim = sim
        self.servo_bus = servo_bus
        self.board = encoder_board
        self.servo_ids = list(servo_ids)
        self.encoder_ids = list(encoder_ids)
        self.mounting = mounting or Mounting()
        self.period = sim.control_period
        self.ticks = 0
        self.overruns = 0  # periods skipped because the host stalled
        super().__init__()
        self.lock = threading.Lock()  # held while the sim steps (for the evaluator)

    def start(self) -> SimPlant:
        if not self.sim.is_open:
            self.sim.open()
        self._cmd = np.asarray(self.sim.open_pose_motor(), dtype=float)
        self._publish(self.sim.read())
        return super().start()

    def _serve(self) -> None:
        next_t = time.perf_counter()
        while not self._stop.is_set():
            next_t += self.period
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)  # no spinning: the bus threads of this process need the GIL
            lag = time.perf_counter() - next_t
            if lag > 5 * self.period:
                skipped = int(lag / self.period)
                self.overruns += skipped
                next_t += skipped * self.period  # skip, never drift
            self.step()

    def step(self) -> None:
        """One period: goals in, physics, sensors out."""
        m = self.mounting
        lo = np.array([a.motor_min for a in self.sim.description.actuators])
        hi = np.array([a.motor_max for a in self.sim.description.actuators])
        with self.servo_bus.lock:
            for i, sid in enumerate(self.servo_ids):
                servo = self.servo_bus.servos[sid]
                if servo.torque_enabled:
                    self._cmd[i] = m.motor_angle(i, servo.goal_counts())
        cmd = np.clip(self._cmd, lo, hi)
        with self.lock:
            self.sim.write(cmd.tolist())
            reading = self.sim.read()
        self._publish(reading)
        self.ticks += 1

    def _publish(self, reading) -> None:
        m = self.mounting
        with self.servo_bus.lock:
            for i, sid in enumerate(self.servo_ids):
                servo = self.servo_bus.servos[sid]
                servo.set_present(m.motor_counts(i, float(reading.motor[i])))
                if not servo.torque_enabled:
                    self._cmd[i] = float(reading.motor[i])
        for i, eid in enumerate(self.encoder_ids):
            self.board.set_angle(eid, float(reading.pulley[i]), m.pulley_zero[i], m.pulley_sign[i])
