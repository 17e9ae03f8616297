"""A held grasp keeps its grip: a MIMO fingertip grasp held in a real ``seagripd`` (sim).

Starts ``seagripd`` (MuJoCo sim, the big cylinder at 120 mm) as a subprocess, grasps with MIMO
at a distal touch angle, and samples the state through the Python client every 0.1 s while
the hand holds. Prints the grip force [N] and the joint-torque norm [N*m] 1 s after
``grasp_done`` and at the end of the hold, their ratios (the goal: both >= 0.8), the lowest
values on the way, and whether the phase stayed ``hold`` throughout. Then an empty-hand grasp
(the table cleared with ``reset``): its outcome and how long it took (the goal: ``failed``
within 8 s).

    .venv/bin/python benchmarks/hold_grip.py [--seconds 60] [--distal-deg 30]
"""

from __future__ import annotations

import argparse
import math
import os
import time

from seagrip.clients.launch import DaemonProcess


def hold(g, seconds: float, distal_deg: float) -> dict:
    """Grasp, then sample ``seconds`` of hold; returns the figures (see the module doc)."""
    handle = g.grasp(type="fingertip", controller="mimo", distal_angle=math.radians(distal_deg))
    outcome = handle.wait(timeout=20.0)
    done = time.monotonic()
    time.sleep(max(0.0, done + 1.0 - time.monotonic()))
    first = g.state(max_age=0.2)
    grip0, tau0 = first["grip_force"], math.hypot(*first["tau"])
    phases, low_grip, low_tau = set(), grip0, tau0
    last = first
    while time.monotonic() < done + seconds:
        time.sleep(0.1)
        last = g.state(max_age=0.5)
        phases.add(last["phase"])
        low_grip, low_tau = (
            min(low_grip, last["grip_force"]),
            min(low_tau, math.hypot(*last["tau"])),
        )
    g.release().wait(timeout=10.0)
    return {
        "outcome": outcome,
        "grip_1s_N": grip0,
        "tau_norm_1s_Nm": tau0,
        "grip_end_N": last["grip_force"],
        "tau_norm_end_Nm": math.hypot(*last["tau"]),
        "grip_ratio": last["grip_force"] / grip0,
        "tau_ratio": math.hypot(*last["tau"]) / tau0,
        "grip_low_ratio": low_grip / grip0,
        "tau_low_ratio": low_tau / tau0,
        "phases": sorted(phases),
        "grip_lost_events": sum(1 for e in handle.events if e["kind"] == "grip_lost"),
    }


def empty_hand(g) -> tuple[str, float]:
    """An empty-hand grasp: (outcome, seconds from the request to it)."""
    g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
    g.reset(object="none").wait(timeout=10.0)
    start = time.monotonic()
    handle = g.grasp(type="fingertip", controller="mimo", distal_angle=math.radians(60))
    return handle.wait(timeout=20.0), time.monotonic() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="hold [s]")
    parser.add_argument("--distal-deg", type=float, default=30.0, help="touch angle [deg]")
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    daemon = DaemonProcess("--log-level", "WARNING", gripper_id="holdgrip", capture=False)
    with daemon as d, d.gripper(timeout=5.0) as g:
        g.wait_state(lambda s: s["phase"] == "idle", timeout=10.0)
        figures = hold(g, args.seconds, args.distal_deg)
        outcome, took = empty_hand(g)
    print(
        f"MIMO fingertip grasp of the big cylinder at 120 mm, distal {args.distal_deg:g} deg, "
        f"held {args.seconds:g} s in seagripd (sim):"
    )
    for key, value in figures.items():
        print(f"  {key:18s} {value:.3f}" if isinstance(value, float) else f"  {key:18s} {value}")
    print(f"empty hand (distal 60 deg): {outcome} after {took:.2f} s")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
