"""What the fixed-ratio "fight" does here: the distal links meeting each other, and the object.

The paper's fixed-ratio failure is the distal links "fighting against each other" for small
objects near the palm, ejecting the object. This script runs fixed-ratio (and MIMO) grasps of
the development set's two smallest objects at its nearest location (``dev-fingertip``, every
touch pose, friction and replicate, the randomised bench) and watches ground truth tick by tick:
the first tick at which the links of the two fingers touch each other (true joint angles,
within 2 mm), and where the object is then: inside the region the palm and the links enclose
(caged) or outside it (ejected). Prints per controller: trials, trials in which the fingers met,
of those caged / ejected at that moment, and the final kinds (ground truth).

    .venv/bin/python benchmarks/finger_fight.py [--labels ftr-0.3,ftr-0.4,ftr-0.5,mimo]
"""

from __future__ import annotations

import argparse
import collections
import os

from seagrip.controllers.touch_geometry import enclosed_room, finger_segments, fingers_closed
from seagrip.drivers.mujoco.driver import SimDriver
from seagrip.drivers.mujoco.scene import SceneSpec
from seagrip.sim.experiment import _calibrated, _for_label, _TrialRun
from seagrip.sim.scenario import resolve_scenario
from seagrip.sim.trial import RunnerConfig

OBJECTS = ("cylinder_44", "octagon_42")  # the development set's smallest
LOCATION = 0.105  # [m] its nearest


def inside_enclosure(params, q, pose) -> bool:
    """The object's centre lies between the palm face and the fingertips, between the fingers."""
    (_, (k1, t1)), (_, (k2, t2)) = finger_segments(params, q)
    x, y = pose[0], pose[1]
    return params.geometry.palm_face_y < y < max(t1[1], t2[1], k1[1], k2[1]) and k1[0] < x < k2[0]


def run(spec, cfg: RunnerConfig) -> tuple[str, str]:
    """(what the object was when the fingers first met: caged / ejected / -, the final kind)."""
    scene = spec.nuisance.scene(SceneSpec(obj=spec.obj, location=spec.location,
                                          friction=spec.friction))  # fmt: skip
    with SimDriver(scene, control_period=cfg.control_period, seed=spec.seed, noise=True,
                   imperfections=spec.nuisance.imperfections()) as driver:  # fmt: skip
        from seagrip.controllers.supervisor import Supervisor

        low, high = driver.motor_limits
        grasp = _calibrated(_for_label(cfg.grasp, spec.controller), spec.nuisance)
        sup = Supervisor(cfg.params, low, high, driver.control_period, grasp=grasp,
                         open_pose=driver.open_pose_motor())  # fmt: skip
        trial = _TrialRun(spec, cfg, driver, sup)
        met = "-"
        original = trial.tick

        def watched():
            nonlocal met
            out = original()
            q = driver.evaluator.joint_angles()
            if met == "-" and fingers_closed(cfg.params, q, 0.002):
                pose = driver.evaluator.object_pose()
                caged = inside_enclosure(cfg.params, q, pose)
                room = enclosed_room(cfg.params, q)
                met = f"caged (room {room * 1000:.0f} mm)" if caged else "ejected"
            return out

        trial.tick = watched
        trial.grasp()
        return met.split(" ")[0], trial.score().kind


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--labels", default="ftr-0.3,ftr-0.4,ftr-0.5,mimo")
    args = parser.parse_args()
    labels = args.labels.split(",")
    scenario = resolve_scenario("dev-fingertip")
    cfg = RunnerConfig(grasp=scenario.grasp)
    specs = [
        s for s in scenario.trials()
        if s.controller.label in labels and s.obj.name in OBJECTS
        and abs(s.location - LOCATION) < 1e-9
    ]  # fmt: skip
    print(f"load average before: {os.getloadavg()}")
    table: dict[str, collections.Counter] = {label: collections.Counter() for label in labels}
    for spec in specs:
        met, kind = run(spec, cfg)
        row = table[spec.controller.label]
        row["trials"] += 1
        row[f"met:{met}"] += 1
        row[f"final:{kind}"] += 1
        if met != "-":
            row[f"met {met} -> {kind}"] += 1
    print(
        f"dev-fingertip, {', '.join(OBJECTS)} at {LOCATION * 1000:.0f} mm, every touch pose, "
        "friction and replicate:"
    )
    for label, row in table.items():
        print(f"  {label}: " + ", ".join(f"{k} {v}" for k, v in sorted(row.items())))
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
