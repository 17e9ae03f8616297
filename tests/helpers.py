"""What several test modules share (tests never import each other): a scripted joint-space
plant for the controllers, the shipped ACL config made usable, the hypothesis strategies of the
file fuzzers.

:class:`JointPlant` is a small explicit simulation written for the tests: four joints with SEA
springs (tension only), extension springs, damping and limits, servos that follow their
commands at a limited speed, and an "object" that couples the two fingers: when the sum of the
two proximal angles reaches ``object_sum`` the object is squeezed between them (stiff contact),
and it can slide sideways freely. Sensing goes through the real ProprioceptionFilter.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import inspect
import re
import sys
import time
import types
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from seagrip.clients.launch import DaemonProcess
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.sea import SeaModel, nominal_open_pose
from seagrip.controllers.sensing import ProprioceptionFilter

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"
# the daemon's priority in its systemd unit (Nice=)
UNIT_NICE = int(re.search(r"^Nice=(-?\d+)$", (DEPLOY / "seagripd.service").read_text(), re.M)[1])
DEFAULT_RATE_HZ = 500.0  # [Hz] the daemon's default control rate (the session's sim_daemon's)


def deployed_daemon(*args: str, **options) -> DaemonProcess:
    """A :class:`DaemonProcess` at the priority its systemd unit gives it, so that a test of the
    loop's rate measures the daemon as deployed, not the rest of the host's load (other test
    workers included). Takes DaemonProcess's arguments."""
    options.setdefault("nice", UNIT_NICE)
    return DaemonProcess(*args, **options)


def wait_until(predicate, timeout: float, step: float = 0.02) -> bool:
    """Poll ``predicate()`` every ``step`` [s] until it is true or ``timeout`` [s] passes; its
    last value (for a condition with no event to wait on)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def tiny_scenario(name: str, controllers: list[str], extra: str = "") -> str:
    """A scenario file's text: one 56 mm cylinder at 110 mm, touches at 15 and 45 deg, friction
    0.9 (conditions not in the paper's sweeps), ``controllers`` compared; ``extra``: more TOML
    after the ``[sweep]`` table's keys."""
    listed = ", ".join(f'"{c}"' for c in controllers)
    return (
        f'\nname = "{name}"\nexperiment = "fingertip"\ncontrollers = [{listed}]\n'
        '[[objects]]\nname = "cyl"\nshape = "cylinder"\ndiameter = 0.056\n'
        "[sweep]\nlocations = [0.11]\ndistal_angles_deg = [15, 45]\nfriction = [0.9]\n" + extra
    )


DT = 0.002  # [s] control period


class JointPlant:
    """Scripted joint-space plant of the gripper (see the module docstring)."""

    def __init__(
        self,
        params=DEFAULT_PARAMS,
        object_sum: float | None = -0.6,  # [rad] q_p1 + q_p2 at contact (None: no object)
        distal_walls: float | None = None,  # [rad] distal stop angle (an object face), or None
        contact_stiffness: float = 80.0,  # [N*m/rad]
        substeps: int = 8,
    ):
        self.params = params
        self.model = SeaModel(params)
        self.object_sum = object_sum
        self.distal_walls = distal_walls
        self.k_contact = contact_stiffness
        self.substeps = substeps
        self.inertia = 3e-4  # [kg*m^2]
        self.lower = np.array(params.joint_lower)
        self.upper = np.array(params.joint_upper)
        self.k_ext = np.array([params.joint(i).extension_stiffness for i in range(4)])
        self.rest = np.array([params.joint(i).extension_rest for i in range(4)])
        self.damping = 0.01  # [N*m*s/rad]
        self.q = self.lower.copy()
        self.qd = np.zeros(4)
        self.motor = nominal_open_pose(params)
        self.cmd = self.motor.copy()
        self.t = 0.0
        self.filter = ProprioceptionFilter(self.model)

    def pulley(self) -> np.ndarray:
        """Pulley angles [rad]: the joint map of the joint angles (the tendons do not stretch)."""
        return self.model.pulley_angle(self.q)

    def sense(self):
        return self.filter.update(self.t, self.motor.copy(), self.pulley())

    def contact_torque(self) -> np.ndarray:
        tau = np.zeros(4)
        if self.object_sum is not None:
            pen = self.q[0] + self.q[2] - self.object_sum
            if pen > 0:
                f = self.k_contact * pen + 0.5 * max(self.qd[0] + self.qd[2], 0.0)
                tau[0] = tau[2] = -f
        if self.distal_walls is not None:
            for i in (1, 3):
                pen = self.q[i] - self.distal_walls
                if pen > 0:
                    tau[i] = -(self.k_contact * pen + 0.5 * max(self.qd[i], 0.0))
        return tau

    def step(self, cmd: np.ndarray, dt: float = DT) -> None:
        self.cmd = np.asarray(cmd, dtype=float)
        h = dt / self.substeps
        max_speed = self.params.servo.max_speed
        for _ in range(self.substeps):
            self.motor += np.clip((self.cmd - self.motor) / 0.004, -max_speed, max_speed) * h
            pulley = self.pulley()
            tendon = np.maximum(self.model.joint_torque(self.motor, pulley), 0.0)
            torque = tendon - self.k_ext * (self.q - self.rest) - self.damping * self.qd
            torque += self.contact_torque()
            self.qd += torque / self.inertia * h
            self.q += self.qd * h
            low, high = self.q < self.lower, self.q > self.upper
            self.q = np.clip(self.q, self.lower, self.upper)
            self.qd[low | high] = 0.0
        self.t += dt


def acl_config(tmp_path: Path) -> Path:
    """The shipped ACL config (deploy/zenoh-acl.json5) with its credentials file written to
    ``tmp_path`` (operator ``op-secret``, observer ``obs-secret``)."""
    creds = tmp_path / "credentials.txt"
    shipped = (DEPLOY / "credentials.example").read_text()  # installed as the README says
    creds.write_text(
        shipped.replace("change-me-operator", "op-secret").replace(
            "change-me-observer", "obs-secret"
        )
    )
    text = (DEPLOY / "zenoh-acl.json5").read_text()
    assert "/etc/seagrip/credentials.txt" in text
    config = tmp_path / "zenoh-acl.json5"
    config.write_text(text.replace("/etc/seagrip/credentials.txt", str(creds)))
    return config


def restore_default_scene(daemon, timeout: float = 20.0) -> None:
    """Bring a shared sim daemon back to where a test module expects to find it: no fault,
    nothing held, the default scene (the big cylinder at 120 mm, rubber pads), the hand open."""
    with daemon.gripper(timeout=5.0) as g:
        if g.state(timeout=5.0)["phase"] in ("stopped", "fault"):
            g.clear_fault()
        g.release().wait(timeout=timeout)
        g.wait_state(lambda s: s["phase"] == "idle", timeout=timeout)
        g.reset(object="big_cylinder", location=0.12, friction=1.2).wait(timeout=timeout)
        g.wait_state(lambda s: s["phase"] == "idle" and s["controller"] == "open", timeout=5.0)


@dataclasses.dataclass(frozen=True)
class Row:
    """A trial's row as the summaries and figures read it (the ``TrialResult`` fields they use,
    with a plain held fingertip grasp of the big box by default), for their tests."""

    controller: str
    object: str = "big_box"
    location_mm: float = 120.0
    distal_angle_deg: float | None = 0.0
    friction: float = 1.2
    replicate: int = 0
    experiment: str = "fingertip"
    success: bool = True
    held: bool = True
    kind: str = "fingertip"
    pose_change_deg: float | None = 1.0
    torque_initial: float | None = 0.2
    torque_final: float | None = 1.0
    gave_up: bool = False
    gave_up_while_held: bool = False
    held_before_transition: bool | None = None
    disturbance: dict | None = None


REPO = Path(__file__).resolve().parents[1]


def benchmark(name: str) -> types.ModuleType:
    """``benchmarks/<name>.py`` as a module, its imports of the other benchmark modules (such
    as ``loopstats``) found in that folder: for a test that runs a benchmark's own code."""
    folder = str(REPO / "benchmarks")
    spec = importlib.util.spec_from_file_location(name, f"{folder}/{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, folder)
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(folder)
    return module


# --- the file fuzzers' strategies -------------------------------------------------------------
# the example count comes from the hypothesis profile (tests/conftest.py: ci 200, dev 25)
FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# what tomllib can produce
toml_scalars = (
    st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=16)
    | st.dates()
    | st.datetimes()
    | st.times()
)
toml_values = st.recursive(
    toml_scalars,
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
near_numbers = st.sampled_from([0, 1, -1, 0.0, 0.5, 2, 3, 100, 250.0, 500, 1000, 1e9, -0.0])


def keys_of(cls) -> list[str]:
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    return [p for p in inspect.signature(cls).parameters if p not in ("self", "hardware")]


def section(names: list[str]):
    return st.dictionaries(
        st.sampled_from([*names, "bogus"]), near_numbers | toml_values, max_size=4
    )


def garbled_text(path: Path):
    """The file's text with characters replaced, deleted or inserted."""
    text = path.read_text()

    @st.composite
    def build(draw):
        chars = list(text)
        for _ in range(draw(st.integers(1, 6))):
            at = draw(st.integers(0, len(chars)))
            kind = draw(st.sampled_from(["replace", "delete", "insert"]))
            piece = draw(st.text(alphabet="=[]\"'#.,-0123456789abcxyz \n\t{}", max_size=4))
            if kind == "replace" and at < len(chars):
                chars[at : at + len(piece)] = piece
            elif kind == "delete":
                del chars[at : at + draw(st.integers(1, 20))]
            else:
                chars[at:at] = piece
        return "".join(chars)

    return build()
