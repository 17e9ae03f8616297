"""``seagrip demo``: the main job on the MuJoCo sim, end to end.

Starts ``seagripd`` (sim driver, the big cylinder 120 mm from the palm) as a subprocess on a
loopback endpoint, then through the Python client: a fingertip grasp with the MIMO controller,
the transition to an enveloping grasp, and the release, printing what happened. Angles are shown
in degrees (human output only); the wire and the code use radians.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import threading
import time

from seagrip.clients import Gripper
from seagrip.clients.cli_format import aperture_text, format_event
from seagrip.clients.errors import SeagripError
from seagrip.clients.launch import DaemonProcess

DEG = 180.0 / math.pi


def _deg(values) -> str:
    return "[" + ", ".join(f"{v * DEG:6.1f}" for v in values) + "] deg"


def _torques(values) -> str:
    return "[" + ", ".join(f"{v:5.2f}" for v in values) + "] N*m"


class _Printer:
    """Prints the daemon's events as they arrive, with the time since the demo started;
    :meth:`until_phase` waits until the phase event of a step is printed, so that each event
    is shown under its own heading."""

    def __init__(self, t0: float):
        self.t0 = t0
        self._phases: list[str] = []
        self._seen = threading.Condition()

    def until_phase(self, phase: str, timeout: float = 10.0) -> None:
        """Return once a ``phase`` event into ``phase`` was printed (at most ``timeout`` [s])."""
        with self._seen:
            self._seen.wait_for(lambda: phase in self._phases, timeout)
            self._phases.clear()

    def __call__(self, event: dict) -> None:
        self._print(event)
        if event.get("kind") == "phase":
            with self._seen:
                self._phases.append(str(event.get("phase")))
                self._seen.notify_all()

    def _print(self, event: dict) -> None:
        kind = event.get("kind")
        t = time.monotonic() - self.t0
        if kind == "phase":
            print(f"  {t:6.2f} s  phase {event.get('previous')} -> {event.get('phase')}")
        elif kind == "touch":
            print(f"  {t:6.2f} s  touch at q = {_deg(event['q'])}, tau = {_torques(event['tau'])}")
        elif kind == "grasp_done":
            reason = f" ({event['reason']})" if event.get("reason") else ""
            print(f"  {t:6.2f} s  {event.get('stage', 'grasp')} done: {event['outcome']}{reason}")
        elif kind == "pose_reached":
            print(f"  {t:6.2f} s  open: aperture {event['aperture'] * 1e3:.1f} mm")
        elif kind in ("object_lost", "stalled", "fault", "estop", "lease_expired"):
            print(f"  {t:6.2f} s  {format_event(event)}")


def _report(g: Gripper, what: str) -> None:
    s = g.state()
    print(f"  {what}: phase {s.phase}, controller {s.controller}")
    print(f"    joint angles  q   = {_deg(s.q)}   ([p1, d1, p2, d2])")
    print(f"    joint torques tau = {_torques(s.tau)}")
    if s.aperture is not None:
        force = "-" if s.grip_force is None else f"{s.grip_force:.2f} N"
        held = "holding an object" if s.grasped else "empty"
        print(f"    aperture {aperture_text(s.aperture, s.grasped)}, grip force {force}, {held}")


def run(args: argparse.Namespace) -> int:
    daemon = DaemonProcess(
        "--sim", "--rate", str(args.rate), gripper_id=args.id, port=args.port or None
    )
    print(f"starting seagripd on {daemon.endpoint} (sim: big cylinder at 120 mm, {args.rate:g} Hz)")
    try:
        daemon.start()
    except SeagripError as exc:
        print(f"demo failed: {exc}", file=sys.stderr)
        return 1
    with daemon:
        try:
            with daemon.gripper(timeout=3.0) as g:
                return _demo(g, daemon)
        except SeagripError as exc:
            print(f"demo failed: {exc}", file=sys.stderr)
            print(daemon.output(3000), file=sys.stderr)
            return 1


def _demo(g: Gripper, daemon: DaemonProcess) -> int:
    info = daemon.info or g.info()
    print(
        f"seagripd {info['version']} up: driver {info['driver']}, {info['rate_hz']:g} Hz,"
        f" joints {' '.join(info['joint_names'])}"
    )
    g.wait_state(lambda s: s.phase == "idle", timeout=10.0)
    _report(g, "before")
    printer = _Printer(time.monotonic())
    print("\ngrasp: fingertip, MIMO controller, distal angle 0 deg")
    g.on_event(printer)
    handle = g.grasp(type="fingertip", controller="mimo", distal_angle=0.0)
    result = handle.wait(timeout=30.0)
    printer.until_phase("hold" if result.ok else "idle")
    _report(g, f"grasp outcome {result.outcome!r}")
    if not result.ok:
        print("the grasp did not hold; releasing")
        _release(g)
        return 1
    print("\ntransition: fingertip -> enveloping, distal/proximal torque ratio 0.5")
    result = g.transition(ratio=0.5).wait(timeout=30.0)
    printer.until_phase("hold" if result.ok else "idle")
    _report(g, f"transition outcome {result.outcome!r}")
    outcome = result.outcome
    print("\nrelease")
    released = g.release().wait(timeout=15.0)  # returns once the hand is open
    printer.until_phase("idle")
    _report(g, "after")
    if not released.ok:
        print(f"release: {released.message}")
    stats = g.info()  # still answering
    print(
        f"\ndone: grasp held, transition {outcome}, released; seagripd "
        f"{stats['version']} on {daemon.endpoint}"
    )
    return 0 if outcome == "holding" else 1


def _release(g: Gripper) -> None:
    with contextlib.suppress(SeagripError):
        g.release().wait(timeout=15.0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "demo":
        argv = argv[1:]
    parser = argparse.ArgumentParser(prog="seagrip demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=500.0, help="control rate [Hz]")
    parser.add_argument("--port", type=int, default=0, help="loopback port (default: a free one)")
    parser.add_argument("--id", default="demo", help="gripper id")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0), or a usage error naming the argument (2)
        return exc.code if isinstance(exc.code, int) else 2
    return run(args)


if __name__ == "__main__":
    raise SystemExit(main())
