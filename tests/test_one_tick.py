"""One tick for everyone: the same grasp of the same scene (no sensor noise, 500 Hz) through a
real ``seagripd`` and through the experiment runner gives the same result."""

from __future__ import annotations

import math
import time

import numpy as np
from helpers import deployed_daemon

from seagrip.drivers.mujoco.objects import PAPER_OBJECTS
from seagrip.sim.experiment import ControllerLabel, RunnerConfig, TrialSpec, run_trial

HOLD_S = 0.3  # [s] the runner's hold before it scores (RunnerConfig.hold_time)
CONFIG = """
[loop]
rate_hz = 500
[sim]
noise = false
object = "big_cylinder"
location = 0.12
friction = 1.2
"""


def _daemon_grasp(tmp_path) -> tuple[str, float, float]:
    """(outcome, joint torque norm [N*m], pose change [deg]) of a MIMO grasp in seagripd,
    ``HOLD_S`` after it settled; the pose change is measured from the touch event's angles."""
    config = tmp_path / "seagrip.toml"
    config.write_text(CONFIG)
    daemon = deployed_daemon("--config", str(config), gripper_id="onetick")
    with daemon, daemon.gripper(timeout=3.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle", timeout=5.0)
        handle = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0)
        outcome = handle.wait(timeout=20.0)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and not any(
            e["kind"] == "phase" and e["phase"] == "hold" for e in handle.events
        ):
            time.sleep(0.01)
        touch = next(e for e in handle.events if e["kind"] == "touch")
        hold = next(e for e in handle.events if e["kind"] == "phase" and e["phase"] == "hold")
        state = g.wait_state(lambda s: s["t"] >= hold["t"] + HOLD_S, timeout=5.0)
    change = math.degrees(float(np.linalg.norm(np.subtract(state["q"], touch["q"]))))
    return outcome, float(np.linalg.norm(state["tau"])), change


def test_the_daemon_and_the_experiment_runner_grasp_alike(tmp_path):
    spec = TrialSpec(
        index=0,
        experiment="fingertip",
        controller=ControllerLabel("mimo", "mimo"),
        obj=PAPER_OBJECTS["big_cylinder"],
        location=0.12,
        distal_angle=0.0,
        friction=1.2,
        seed=0,
    )
    trial = run_trial(spec, RunnerConfig(control_period=0.002, noise=False, hold_time=HOLD_S))
    outcome, torque, change = _daemon_grasp(tmp_path)
    assert trial.outcome == outcome == "holding"
    assert trial.success
    assert abs(torque - trial.torque_final) <= 0.03 * trial.torque_final, (torque, trial)
    assert abs(change - trial.pose_change_deg) <= 0.5, (change, trial.pose_change_deg)
