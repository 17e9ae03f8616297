"""Hardware-in-the-loop: the real :class:`HardwareDriver` against the byte-level emulators,
backed by the MuJoCo sim, so ``seagripd --driver hil`` needs no other argument.

``HilDriver(**cfg)`` builds (does not open) a :class:`HilDriver`. On open it starts the
emulators, in a subprocess (``seagrip emulate``, the default: its own interpreter, so the
emulated buses do not compete with the daemon for the GIL) or in threads of this process
(``emulator = "thread"``, which also exposes the emulators for fault injection and the sim's
ground truth), and then opens the hardware driver on their pty paths. The calibration is the
emulated mounting's, as if the bench calibration had been run; ``calibrate = true`` runs the
real routine instead.

Config keys (``[driver]`` section with ``driver = "hil"``): ``emulator`` ("subprocess" |
"thread"), ``object`` (a paper object name or "none"), ``location`` [m], ``friction``,
``control_period`` [s], ``servo_model``, ``frame_rate`` [Hz], ``calibrate`` (bool), the fault
injection of ``seagrip emulate`` (``drop_rate``, ``corrupt_rate``, ``latency_ms``,
``encoder_drop_rate``, ``seed``), and any :class:`HardwareDriver` option (``timeout``, ``budget``,
``retries``, ``stale_after``, ...).
"""

from __future__ import annotations

import json
from typing import Any

from seagrip.controllers.errors import ConfigError
from seagrip.controllers.params import DEFAULT_PARAMS

from .calibration import Calibration
from .errors import DeviceNotConnected, DriverConfigError
from .hardware import DEFAULT_ENCODER_IDS, DEFAULT_SERVO_IDS, HardwareDriver

# The emulators share a busy host with the daemon (stalls of 100+ ms were measured on a 2-core
# machine under load 5-9, even at real-time priority): limits of a test rig, not of a U2D2.
HIL_BUS_DEFAULTS = {"timeout": 0.05, "budget": 0.3, "retries": 5, "stale_after": 0.1}


class HilDriver(HardwareDriver):
    """A HardwareDriver that starts and stops its own emulators."""

    name = "hil"

    def __init__(
        self,
        emulator: str = "subprocess",
        object: str | None = None,  # noqa: A002 - config key
        location: float | None = None,
        friction: float | None = None,
        control_period: float = 0.002,
        servo_model: str = "XL430-W250",
        frame_rate: float = 1000.0,
        calibrate: bool = False,
        drop_rate: float = 0.0,
        corrupt_rate: float = 0.0,
        latency_ms: float = 0.0,
        encoder_drop_rate: float = 0.0,
        seed: int | None = None,
        servo_faults=None,
        encoder_faults=None,
        **hardware: Any,
    ):
        if emulator not in ("subprocess", "thread"):
            raise DriverConfigError("emulator", f"{emulator!r}; choose 'subprocess' or 'thread'")
        for key in ("port", "can_interface", "can_channel", "calibration"):
            if key in hardware:
                raise DriverConfigError(key, "is set by the hil driver itself")
        for key, value in HIL_BUS_DEFAULTS.items():
            hardware.setdefault(key, value)
        self.emulator_mode = emulator
        self._scene = {"object": object, "location": location, "friction": friction}
        self._sim_kwargs = {
            "scene": _scene(object, location, friction),
            "control_period": control_period,
        }
        self._frame_rate = frame_rate
        self._servo_model = servo_model
        self._run_calibration = bool(calibrate)
        for key, value in (("drop_rate", drop_rate), ("corrupt_rate", corrupt_rate),
                           ("encoder_drop_rate", encoder_drop_rate)):  # fmt: skip
            if not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise DriverConfigError(key, f"must be within [0, 1], got {value!r}")
        if not isinstance(latency_ms, int | float) or not 0.0 <= latency_ms <= 1000.0:
            raise DriverConfigError(
                "latency_ms", f"must be within [0, 1000] ms, got {latency_ms!r}"
            )
        self._fault_args = {
            "--drop-rate": drop_rate,
            "--corrupt-rate": corrupt_rate,
            "--latency-ms": latency_ms,
            "--encoder-drop-rate": encoder_drop_rate,
        }
        self._seed = seed
        if servo_faults is None:
            from .emulators.faults import ServoFaults

            servo_faults = ServoFaults(drop_rate, corrupt_rate, latency_ms / 1e3, seed=seed)
        if encoder_faults is None:
            from .emulators.faults import EncoderFaults

            encoder_faults = EncoderFaults(drop_rate=encoder_drop_rate, seed=seed)
        self._faults = (servo_faults, encoder_faults)
        self.emulators = None  # the in-process Emulators (emulator = "thread")
        self._process = None  # the EmulatorProcess (emulator = "subprocess")
        super().__init__(
            port="(started on open)",
            can_interface="slcan",
            can_channel="(started on open)",
            servo_model=servo_model,
            calibration=mounting_calibration(),
            **hardware,
        )

    def _start_emulators(self) -> dict[str, Any]:
        if self.emulator_mode == "thread":
            from .emulators import Emulators

            self.emulators = Emulators(
                sim_kwargs=self._sim_kwargs,
                servo_ids=self.servo_ids,
                encoder_ids=self.encoder_ids,
                servo_model=self._servo_model,
                frame_rate=self._frame_rate,
                servo_faults=self._faults[0],
                encoder_faults=self._faults[1],
            ).start()
            return self.emulators.describe()
        argv = [
            "--servo-model", self._servo_model,
            "--frame-rate", str(self._frame_rate),
            "--control-period", str(self._sim_kwargs["control_period"]),
            "--nice", "10",
            "--exit-with-parent",
            "--realtime",
        ]  # fmt: skip
        if self._scene["object"] is not None:
            argv += ["--object", self._scene["object"]]
        if self._scene["location"] is not None:
            argv += ["--location", str(self._scene["location"])]
        if self._scene["friction"] is not None:
            argv += ["--friction", str(self._scene["friction"])]
        argv += [
            "--servo-ids",
            json.dumps(self.servo_ids),
            "--encoder-ids",
            json.dumps(self.encoder_ids),
        ]
        for flag, value in self._fault_args.items():
            if value:
                argv += [flag, str(value)]
        if self._seed is not None:
            argv += ["--seed", str(self._seed)]
        from .emulators.process import EmulatorProcess

        self._process = EmulatorProcess(argv)
        try:
            return self._process.start().info
        except DeviceNotConnected as exc:
            self._process = None
            raise DeviceNotConnected(f"hil: {exc}") from None

    def _stop_emulators(self) -> None:
        if self.emulators is not None:
            self.emulators.stop()
            self.emulators = None
        if self._process is not None:
            process, self._process = self._process, None
            process.stop()

    def _open(self) -> None:
        info = self._start_emulators()
        self.bus.port = info["servo_port"]
        self.encoders.channel = info["can_channel"]
        self._description = self._describe()
        try:
            if self._run_calibration:
                self._calibrate()
            super()._open()
        except BaseException:
            self._stop_emulators()
            raise

    def _reopen(self) -> None:
        """The emulators went away (their process died): start new ones (fresh physics, the
        scene set up again) and open the hardware driver on them, as a replug does."""
        self._stop_emulators()
        super()._reopen()

    def _calibrate(self) -> None:
        from .calibration import calibrate_zeros, zeros_to_calibration

        self.set_calibration(Calibration.identity())
        super()._open()
        self._is_open = True
        try:
            zeros = calibrate_zeros(self, self.params)
        finally:
            self._is_open = False
            super()._close()
        self.set_calibration(
            zeros_to_calibration(zeros, self.model.counts_per_rev, 16384, source="hil calibrate")
        )

    def _close(self) -> None:
        try:
            super()._close()
        finally:
            self._stop_emulators()

    @property
    def evaluator(self):
        """Ground truth of the emulated sim (thread mode only), for scoring tests."""
        if self.emulators is None:
            raise DeviceNotConnected(
                "hil: ground truth needs emulator = 'thread' and an open driver"
            )
        return self.emulators.sim.evaluator

    def open_pose_motor(self) -> list[float]:
        """[rad] motor commands of the emulated scene's open pose."""
        from seagrip.drivers.mujoco.scene import scene_open_pose

        return scene_open_pose(DEFAULT_PARAMS, self._sim_kwargs["scene"]).tolist()


def _scene(obj: str | None, location: float | None, friction: float | None):
    """The emulated scene (see :func:`seagrip.drivers.mujoco.scene.scene_from_options`)."""
    from seagrip.drivers.mujoco.scene import scene_from_options

    try:
        return scene_from_options(obj, location, friction)
    except ConfigError as exc:
        raise DriverConfigError(exc.field, exc.reason) from None


def mounting_calibration() -> Calibration:
    """The calibration that matches the emulators' default mounting (what the bench
    calibration finds on them)."""
    from .emulators.plant import Mounting

    return Mounting().calibration()


__all__ = [
    "DEFAULT_ENCODER_IDS",
    "DEFAULT_SERVO_IDS",
    "HIL_BUS_DEFAULTS",
    "HilDriver",
    "mounting_calibration",
]
