"""A restart keeps the grasp.

* The supervisor, started from servos that hold a grasp (the real sim, grasped by one
  supervisor, taken over by a fresh one), adopts it: phase ``hold``, controller ``adopted``, the
  first command equal to what the servos hold; ``release`` and a new ``grasp`` work from there.
  Started from servos that hold nothing, it opens as it always did, from their commands.
* The hardware driver adopts servos that are set up already (in-process emulators): nothing
  that needs torque off is written, EEPROM items are written only where they differ (logged),
  ``close(hold=True)`` leaves torque on.
* End to end (``seagrip emulate`` as its own process, which keeps the physics, and ``seagripd
  --driver hardware`` on it): after a grasp, SIGKILL and restart, then SIGTERM (default
  ``on_shutdown = "hold"``) and restart: each time the joint angles stay within 2 deg and the
  joint torque norm at 70 % or more; ``on_shutdown = "open"`` opens the hand, then turns torque
  off.
"""

from __future__ import annotations

import json
import logging
import math
import time

import numpy as np
import pytest
from helpers import deployed_daemon

from seagrip.clients.launch import DaemonProcess
from seagrip.controllers.safety import SafetyConfig
from seagrip.controllers.shell import apply_request, run_tick
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import GraspRequest, ReleaseRequest
from seagrip.drivers.calibration import dump_calibration
from seagrip.drivers.dynamixel import protocol2 as p2
from seagrip.drivers.dynamixel.bus import ServoBus
from seagrip.drivers.dynamixel.tables import XL430_W250
from seagrip.drivers.emulators import Emulators
from seagrip.drivers.emulators.process import EmulatorProcess, hardware_config
from seagrip.drivers.hardware import HardwareDriver
from seagrip.drivers.hil import HIL_BUS_DEFAULTS, mounting_calibration
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.scene import SceneSpec

# emulated rigs (an emulator process in real time beside a daemon, both at raised priority):
# one at a time, not one on each of the two cores
pytestmark = pytest.mark.xdist_group("rig")

DT = 0.002
MOTOR_Q = 2 * math.pi / 4096
BUS = {"timeout": 0.05, "budget": 0.25, "retries": 2, "stale_after": 0.1}


class Loop:
    """A supervisor over a driver, ticked without a clock (``run_tick``, ``apply_request``)."""

    def __init__(self, driver, held=None, safety: SafetyConfig | None = None):
        self.driver = driver
        low, high = driver.motor_limits
        self.supervisor = Supervisor(
            driver.params, low, high, DT, safety, open_pose=driver.open_pose_motor()
        )
        self.t = 0.0
        self.supervisor.start(driver.read(), self.t, held=held)
        self.events = [e.kind for e in self.supervisor.drain_events()]

    def tick(self, n: int = 1) -> list:
        states = []
        for _ in range(n):
            self.t += DT
            out = run_tick(self.supervisor, self.driver, self.t)
            self.events += [e.kind for e in out.events]
            states.append(out.state)
        return states

    def apply(self, request):
        reply = apply_request(self.supervisor, self.driver, request, self.t)
        self.events += [e.kind for e in self.supervisor.drain_events()]
        return reply

    def until(self, predicate, seconds: float):
        for _ in range(int(seconds / DT)):
            state = self.tick()[0]
            if predicate(state):
                return state
        raise AssertionError(f"not reached in {seconds} s: phase {self.supervisor.phase}")


@pytest.fixture
def sim():
    driver = SimDriver(SceneSpec(), control_period=DT, seed=0)
    driver.open()
    yield driver
    driver.close()


def grasped(driver) -> np.ndarray:
    """Grasp the big cylinder with one supervisor; the command it leaves the servos with."""
    first = Loop(driver)
    assert first.apply(GraspRequest()).ok
    first.until(lambda s: s.phase == "hold", 8.0)
    first.tick(100)
    return first.supervisor.last_cmd.copy()


def test_a_fresh_supervisor_adopts_a_held_grasp_then_releases_without_a_jump(sim):
    held = grasped(sim)
    before = sim.read()
    loop = Loop(sim, held=held)
    assert loop.supervisor.phase == "hold" and loop.supervisor.controller == "adopted"
    first = loop.tick()[0]
    assert first.cmd == list(held)  # the first command is what the servos hold
    assert first.grasped and first.sea_modes == ["motor_position"] * 4
    states = loop.tick(250)  # half a second: the grasp stays as it was
    np.testing.assert_allclose(states[-1].q, first.q, atol=math.radians(0.5))
    assert np.linalg.norm(states[-1].tau) >= 0.9 * np.linalg.norm(
        loop.supervisor.model.joint_torque(before.motor, before.pulley)
    )
    assert all(s.cmd == list(held) for s in states)
    reply = loop.apply(ReleaseRequest())
    assert reply.ok and reply.fields["request"] is not None
    states = loop.tick(2000)
    assert states[0].phase == "idle" and states[0].controller == "open"
    steps = np.abs(np.diff([list(held)] + [s.cmd for s in states], axis=0))
    assert steps.max() <= SafetyConfig().open_speed * DT + 1e-9  # no jump, the open speed
    assert "pose_reached" in loop.events
    np.testing.assert_allclose(states[-1].cmd, loop.supervisor.open_pose, atol=1e-6)


def test_a_new_grasp_starts_from_the_adopted_hold(sim):
    loop = Loop(sim, held=grasped(sim))
    assert loop.supervisor.controller == "adopted"
    reply = loop.apply(GraspRequest(controller="torque_ratio"))
    assert reply.ok, reply
    state = loop.until(lambda s: s.phase == "hold", 8.0)
    assert state.controller == "torque_ratio" and state.grasped
    assert "grasp_done" in loop.events


def test_servos_holding_nothing_open_from_their_commands(sim):
    pose = sim.open_pose_motor() + np.array([0.3, 0.2, 0.3, 0.2])  # fingers partly closed, free
    Loop(sim)  # bring the sim up
    for _ in range(300):
        sim.write(pose)
        sim.read()
    loop = Loop(sim, held=pose)
    assert loop.supervisor.phase == "idle" and loop.supervisor.controller == "open"
    assert not loop.supervisor.holds_object()
    states = loop.tick(10)
    assert np.max(np.abs(np.subtract(states[0].cmd, pose))) <= 1.5 * DT + 1e-9  # from them


def test_on_shutdown_and_adopt_torque_are_validated_naming_the_field():
    from seagrip.controllers.errors import ConfigError

    assert SafetyConfig().on_shutdown == "hold"
    for action in ("hold", "open", "torque_off"):
        assert SafetyConfig(on_shutdown=action).on_shutdown == action
    for table, field in (
        ({"on_shutdown": "drop"}, "safety.on_shutdown"),
        ({"on_shutdown": 1}, "safety.on_shutdown"),
        ({"adopt_torque": 5.0}, "safety.adopt_torque"),
        ({"adopt_torque": "x"}, "safety.adopt_torque"),
    ):
        with pytest.raises(ConfigError) as bad:
            SafetyConfig(**table)
        assert bad.value.field == field


# --- the hardware driver on in-process emulators ------------------------------------------------
@pytest.fixture
def emulators():
    emu = Emulators().start()
    yield emu
    emu.stop()


def driver_on(emu) -> HardwareDriver:
    return HardwareDriver(
        port=emu.servo_port, can_interface="slcan", can_channel=emu.can_channel,
        calibration=emu.calibration(), **BUS,
    )  # fmt: skip


def torque_writes(emu, value: int) -> int:
    """Write instructions the emulated bus got that set Torque Enable (64) to ``value``."""
    count = 0
    for raw in list(emu.servo_bus.log):
        packet = p2.decode(raw, status=False)
        if packet.instruction == p2.Instruction.WRITE and packet.params[:3] == bytes(
            [64, 0, value]
        ):
            count += 1
    return count


def test_the_driver_adopts_servos_set_up_already_and_writes_eeprom_only_where_it_differs(
    emulators, caplog
):
    emu = emulators
    first = driver_on(emu)
    with caplog.at_level(logging.INFO, logger="seagrip.drivers.hardware"):
        first.open()
    assert first.eeprom_writes > 0  # factory settings: return delay, limits, indirect
    assert "EEPROM written" in caplog.text
    target = emu.sim.open_pose_motor() + np.array([0.2, 0.3, 0.25, 0.1])
    for _ in range(50):
        first.write(target)
        first.read()
        time.sleep(0.004)
    first.close(hold=True)
    assert all(s.torque_enabled for s in emu.servo_bus.servos.values())
    goals = {i: s.get("goal_position") for i, s in emu.servo_bus.servos.items()}

    emu.servo_bus.log.clear()
    second = driver_on(emu)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="seagrip.drivers.hardware"):
        second.open()
    assert second.eeprom_writes == 0 and "EEPROM written" not in caplog.text
    assert "adopted" in caplog.text
    assert torque_writes(emu, 0) == 0  # torque never went off
    assert {i: s.get("goal_position") for i, s in emu.servo_bus.servos.items()} == goals
    np.testing.assert_allclose(second.held_command(), target, atol=MOTOR_Q)
    second.write(second.held_command())  # the first command: what they hold
    assert {i: s.get("goal_position") for i, s in emu.servo_bus.servos.items()} == goals

    # one EEPROM item off: torque off (logged), only that item written, torque on again
    with emu.servo_bus.lock:
        emu.servo_bus.servos[2].mem[9] = 7  # Return Delay Time of d1
    second.close(hold=True)
    emu.servo_bus.log.clear()
    third = driver_on(emu)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="seagrip.drivers.hardware"):
        third.open()
    assert third.eeprom_writes == 1
    assert "servo 2 (d1): EEPROM written: return_delay_time 7 -> 0\n" in caplog.text
    assert "torque off to write its EEPROM" in caplog.text
    assert torque_writes(emu, 0) == 1
    third.close()  # the default: torque off
    assert not any(s.torque_enabled for s in emu.servo_bus.servos.values())


# --- end to end: seagripd --driver hardware on a standalone emulator ----------------------------
# the emulator shares two busy cores with the daemon and the test: generous bus time limits
RIG_BUS = {**HIL_BUS_DEFAULTS, "tick_budget": 0.05}
STALE_TICKS = 250  # 0.5 s at 500 Hz of stale readings before a fault (the default: 10)


@pytest.fixture
def bench(tmp_path):
    """A standalone emulator (it keeps the physics while daemons come and go) and a function
    writing a daemon config for it, with more ``[safety]`` keys."""
    calibration = dump_calibration(mounting_calibration(), tmp_path / "calibration.toml")

    def config(**safety: str | int) -> str:
        path = tmp_path / f"seagrip-{len(list(tmp_path.glob('seagrip-*')))}.toml"
        # a loaded host stalls the emulator for tens of ms and slows the loop: what this test
        # looks for (a grasp kept across restarts) does not depend on either
        safety = {"stale_ticks": STALE_TICKS, **safety}
        lines = [f"{k} = {json.dumps(v)}" for k, v in safety.items()]
        path.write_text(
            hardware_config(emulator.info, calibration, **RIG_BUS)
            + f"\n[recorder]\ndir = {json.dumps(str(tmp_path))}\n[safety]\n"
            + "\n".join(lines)
            + "\n[loop]\nmin_rate_fraction = 0.0\n"
        )
        return str(path)

    with EmulatorProcess(["--nice", "10", "--realtime"]) as emulator:
        yield emulator, config


def held_like(before, after) -> None:
    """``after`` holds what ``before`` held: angles within 2 deg, torque norm >= 70 %."""
    assert after.phase == "hold" and after.controller == "adopted" and after.grasped, after
    assert after.fault is None
    dq = np.degrees(np.abs(np.subtract(after.q, before.q)))
    ratio = np.linalg.norm(after.tau) / np.linalg.norm(before.tau)
    print(f"restart: joint angles moved {dq.max():.3f} deg at most, torque norm {ratio:.1%}")
    assert dq.max() <= 2.0, (before.q, after.q)
    assert ratio >= 0.7, (before.tau, after.tau)


def no_traceback(daemon: DaemonProcess) -> None:
    text = daemon.output(100_000)
    assert "Traceback" not in text, text


def test_a_grasp_survives_sigkill_and_sigterm_and_open_on_shutdown_releases(bench):
    emulator, config = bench
    default = config()
    first = deployed_daemon("--config", default, gripper_id="restart")
    with first, first.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s.phase == "idle" and s.fault is None, timeout=10.0)
        assert g.grasp(type="fingertip", controller="mimo").wait(timeout=20.0) == "holding", (
            first.output(3000)
        )
        time.sleep(0.5)
        before = g.state()
        assert np.linalg.norm(before.tau) > 0.3
        first.proc.kill()  # SIGKILL: nothing of the daemon runs any more
        first.proc.wait()

    second = deployed_daemon("--config", default, gripper_id="restart")
    with second, second.gripper(timeout=3.0) as g:
        held_like(before, g.state())
        time.sleep(0.3)
        before = g.state()
        assert second.stop() == 0  # SIGTERM, on_shutdown = "hold" (the default)
        no_traceback(second)
        assert "on_shutdown = hold" in second.output(100_000)

    third = deployed_daemon("--config", config(on_shutdown="open"), gripper_id="restart")
    with third, third.gripper(timeout=3.0) as g:
        held_like(before, g.state())
        # a new grasp from the adopted hold
        outcome = g.grasp(type="fingertip", controller="torque_ratio").wait(timeout=20.0)
        assert outcome == "holding", (outcome, g.state().fault, third.output(3000))
        assert third.stop() == 0  # on_shutdown = "open": the hand opens, then torque off
        no_traceback(third)
        assert "on_shutdown = open: opening the hand" in third.output(100_000)
    info = emulator.info
    with ServoBus(info["servo_port"], 4_000_000, timeout=0.05, budget=0.5) as bus:
        torque = XL430_W250.table["torque_enable"]
        assert [bus.read_item(i, torque) for i in info["servo_ids"].values()] == [0, 0, 0, 0]
    fourth = deployed_daemon("--config", default, gripper_id="restart")
    with fourth, fourth.gripper(timeout=3.0) as g:
        state = g.state()
        assert state.phase == "idle" and state.controller == "open" and not state.grasped
        assert np.linalg.norm(state.tau) < 0.1  # opened: nothing held
