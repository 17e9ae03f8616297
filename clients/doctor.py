"""``seagrip doctor``: what a first run needs, one line per check with its fix.

    seagrip doctor [--connect EP] [--id ID] [--serial PORT] [--json]

Checks Python, seagrip itself, MuJoCo and its GL backend (in a child process: a broken GL driver
cannot take this one down), the optional extras, the zenoh endpoint (something listens there), a
seagripd answering with this id, and for each serial port (``--serial``, or every USB serial
adapter found) that this user may open it and that its latency timer is 1 ms. Each line reads
``ok``, ``warn`` (works, with a cost), ``FAIL`` (a first run will not work) or ``skip`` (not
relevant here); exit 1 when a check fails. ``--json``: one object, ``{"ok", "checks": [{"name",
"status", "detail", "fix"}]}``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import socket
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from .cli_run import (
    Failure,
    Output,
    Parser,
    check_id,
    common_options,
    endpoints,
    gripper,
    run_main,
)
from .errors import SeagripError
from .protocol import Code

OK, WARN, FAIL, SKIP = "ok", "warn", "FAIL", "skip"
PYTHON_MIN = (3, 11)
GL_TIMEOUT_S = 30.0  # [s] importing MuJoCo and rendering one frame, in a child process
LATENCY_TIMER_MS = 1  # what the udev rule in deploy/ sets on FTDI adapters
UDEV_RULE = "deploy/99-seagrip-serial.rules"
# extra -> (the modules it brings, what needs it)
EXTRAS: dict[str, tuple[tuple[str, ...], str]] = {
    "sim": (("mujoco", "matplotlib"), "the sim driver, seagrip demo, experiments, figures"),
    "hardware": (("can", "serial"), "the hardware driver (servo bus, CAN encoder board)"),
    "foxglove": (("foxglove",), "seagrip foxglove"),
    "ros2": (("rosbags",), "seagripd --ros2"),
    "tune": (("optuna",), "seagrip tune"),
    "cluster": (("ray",), "--executor ray"),
}
_GL_PROBE = """
import mujoco
model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="0.1"/></worldbody></mujoco>')
with mujoco.Renderer(model, 8, 8) as renderer:
    renderer.update_scene(mujoco.MjData(model))
    renderer.render()
print(mujoco.__version__)
"""


@dataclass(frozen=True)
class Check:
    """One line of the doctor: ``status`` is ok, warn, FAIL or skip; ``fix`` what to do."""

    name: str
    status: str
    detail: str
    fix: str = ""

    def line(self) -> str:
        text = f"{self.status:<5} {self.name:<16} {self.detail}"
        return text + (f" -> {self.fix}" if self.fix else "")


def check_python() -> Check:
    version = ".".join(map(str, sys.version_info[:3]))
    if sys.version_info[:2] < PYTHON_MIN:
        need = ".".join(map(str, PYTHON_MIN))
        return Check("python", FAIL, f"{version}", f"seagrip needs Python >= {need}")
    return Check("python", OK, f"{version} ({sys.executable})")


def check_seagrip() -> Check:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return Check("seagrip", OK, f"{version('seagrip')} ({Path(__file__).parent.parent})")
    except PackageNotFoundError:
        return Check("seagrip", WARN, "imported but not installed", "pip install -e .")


def _render(env: dict[str, str]) -> tuple[bool, str]:
    """Render one frame in a child process with ``env``: (it worked, the version or the error)."""
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _GL_PROBE],
            capture_output=True,
            text=True,
            timeout=GL_TIMEOUT_S,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return False, f"no frame within {GL_TIMEOUT_S:g} s"
    if probe.returncode == 0:
        return True, probe.stdout.strip().splitlines()[-1]
    lines = probe.stderr.strip().splitlines() or [f"exit status {probe.returncode}"]
    return False, lines[-1][:60] + ("..." if len(lines[-1]) > 60 else "")


def check_mujoco_gl(env: dict[str, str] | None = None) -> list[Check]:
    """MuJoCo importable, and one frame rendered with ``$MUJOCO_GL`` (in a child process).
    Only pictures need rendering (``seagrip sim snapshot``), so a backend that does not render
    is a warning, with the one that does."""
    if importlib.util.find_spec("mujoco") is None:
        return [
            Check("mujoco", FAIL, "not installed", "pip install 'seagrip[sim]'"),
            Check("gl backend", SKIP, "needs mujoco"),
        ]
    env = dict(os.environ if env is None else env)
    backend = env.get("MUJOCO_GL") or "(unset)"
    rendered, text = _render(env)
    if rendered:
        return [Check("mujoco", OK, text), Check("gl backend", OK, f"MUJOCO_GL={backend} renders")]
    if "No module named" in text or "ImportError" in text:
        return [Check("mujoco", FAIL, text, "pip install --force-reinstall mujoco")]
    others = [b for b in ("egl", "osmesa") if b != backend]
    works = next((b for b in others if _render({**env, "MUJOCO_GL": b})[0]), None)
    fix = (
        f"export MUJOCO_GL={works}"
        if works
        else "install libegl1 and export MUJOCO_GL=egl (or libosmesa6 and MUJOCO_GL=osmesa)"
    )
    detail = f"MUJOCO_GL={backend} does not render ({text}); only pictures need it"
    return [Check("mujoco", OK, "imports"), Check("gl backend", WARN, detail, fix)]


def check_extras() -> list[Check]:
    """Each optional extra: installed or not (a missing one only matters for what needs it)."""
    out = []
    for extra, (modules, used_by) in EXTRAS.items():
        missing = [m for m in modules if importlib.util.find_spec(m) is None]
        if missing:
            out.append(
                Check(f"extra {extra}", WARN, f"missing {', '.join(missing)}, for {used_by}",
                      f"pip install 'seagrip[{extra}]'")
            )  # fmt: skip
        else:
            out.append(Check(f"extra {extra}", OK, f"{', '.join(modules)}, for {used_by}"))
    return out


def _host_port(endpoint: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``tcp/`` or ``tls/`` endpoint (None: another transport)."""
    proto, _, address = endpoint.partition("/")
    if proto not in ("tcp", "tls") or ":" not in address:
        return None
    host, _, port = address.rpartition(":")
    try:
        return host.strip("[]"), int(port.split("#")[0])
    except ValueError:
        return None


def check_endpoint(endpoint: str, timeout: float) -> Check:
    """Something accepts TCP connections at the endpoint."""
    where = _host_port(endpoint)
    if where is None:
        return Check("endpoint", SKIP, f"{endpoint}: not tcp/ or tls/, not probed")
    try:
        with socket.create_connection(where, timeout=timeout):
            return Check("endpoint", OK, f"{endpoint} accepts connections")
    except OSError as exc:
        reason = exc.strerror or str(exc)
        return Check(
            "endpoint", FAIL, f"{endpoint}: {reason}",
            "start seagripd (it listens on tcp/127.0.0.1:7447 by default), or pass --connect "
            "with the endpoint it listens on",
        )  # fmt: skip


def check_daemon(args: argparse.Namespace) -> Check:
    """A seagripd with this id answers ``info``."""
    try:
        with gripper(args) as g:
            check_id(args, g)
            info = g.info(timeout=args.timeout)
    except Failure as exc:
        return Check("daemon", FAIL, str(exc), "pass --id with one of the ids listed")
    except SeagripError as exc:
        return Check("daemon", FAIL, str(exc).split(": start seagripd")[0], "start seagripd")
    return Check(
        "daemon", OK,
        f"seagripd {info.get('version')} id {info.get('id')}: driver {info.get('driver')}, "
        f"{info.get('rate_hz')} Hz",
    )  # fmt: skip


def serial_ports(dev: Path = Path("/dev")) -> list[Path]:
    """The USB serial adapters present (``ttyUSB*``, ``ttyACM*``, the udev rule's symlink)."""
    found = sorted(dev.glob("ttyUSB*")) + sorted(dev.glob("ttyACM*"))
    link = dev / "seagrip-servo"
    return ([link] if link.exists() else []) + found


def latency_timer_file(port: Path, sysfs: Path = Path("/sys")) -> Path | None:
    """The ``latency_timer`` attribute of a USB serial adapter (None: the port has none)."""
    name = port.resolve().name
    for candidate in (
        sysfs / "bus" / "usb-serial" / "devices" / name / "latency_timer",
        sysfs / "class" / "tty" / name / "device" / "latency_timer",
    ):
        if candidate.exists():
            return candidate
    return None


def check_serial(port: Path, sysfs: Path = Path("/sys")) -> list[Check]:
    """This user may open ``port`` for reading and writing; its latency timer is 1 ms."""
    name = f"serial {port.name}"
    out = []
    if not port.exists():
        return [Check(name, FAIL, f"{port}: no such device", "plug the adapter in, or pass "
                      "--serial with its path (ls /dev/ttyUSB* /dev/ttyACM*)")]  # fmt: skip
    try:
        fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        os.close(fd)
        out.append(Check(name, OK, f"{port}: opens for reading and writing"))
    except OSError as exc:
        fix = (
            "add yourself to its group (sudo usermod -aG dialout $USER, then log in again) or "
            f"install {UDEV_RULE}"
        )
        out.append(Check(name, FAIL, f"{port}: {exc.strerror}", fix))
    timer = latency_timer_file(port, sysfs)
    if timer is None:
        out.append(Check(f"latency {port.name}", SKIP, "no latency timer (not an FTDI adapter)"))
        return out
    try:
        ms = int(timer.read_text().strip())
    except (OSError, ValueError) as exc:
        out.append(Check(f"latency {port.name}", WARN, f"{timer}: unreadable ({exc})"))
        return out
    if ms <= LATENCY_TIMER_MS:
        out.append(Check(f"latency {port.name}", OK, f"latency timer {ms} ms"))
    else:
        out.append(
            Check(f"latency {port.name}", WARN,
                  f"latency timer {ms} ms: every servo reply waits up to {ms} ms",
                  f"echo {LATENCY_TIMER_MS} | sudo tee {timer}, or install {UDEV_RULE}")
        )  # fmt: skip
    return out


def run_checks(args: argparse.Namespace) -> list[Check]:
    """Every check, in the order a first run meets them."""
    checks = [check_python(), check_seagrip(), *check_mujoco_gl(), *check_extras()]
    endpoint = endpoints(args)[0]
    checks.append(check_endpoint(endpoint, min(args.timeout, 2.0)))
    if checks[-1].status == FAIL:
        checks.append(Check("daemon", SKIP, "nothing listens at the endpoint"))
    else:
        checks.append(check_daemon(args))
    ports = [Path(p) for p in args.serial] if args.serial else serial_ports()
    if not ports:
        checks.append(Check("serial", SKIP, "no USB serial adapter (only the hardware needs one)"))
    for port in ports:
        checks.extend(check_serial(port))
    return checks


def _parser() -> Parser:
    parser = Parser(
        prog="seagrip doctor",
        parents=[common_options()],
        description="Check what a first run needs: Python, MuJoCo and its GL backend, the "
        "extras, the endpoint, a daemon answering, the serial ports' permissions and latency "
        "timer. One line per check with its fix; exit 1 when one fails.",
    )
    parser.add_argument("command", choices=["doctor"], help=argparse.SUPPRESS)
    parser.add_argument(
        "--serial",
        action="append",
        metavar="PORT",
        help="a serial port to check, repeatable (default: every USB serial adapter found)",
    )
    return parser


def _doctor(args: argparse.Namespace, out: Output) -> int:
    checks = run_checks(args)
    failed = [c for c in checks if c.status == FAIL]
    summary = (
        f"doctor: {len(failed)} of {len(checks)} checks failed"
        if failed
        else f"doctor: ok, {len(checks)} checks ({sum(c.status == WARN for c in checks)} warn)"
    )
    if out.json:
        body = {"checks": [asdict(c) for c in checks]}
        if failed:
            raise Failure(Code.ERROR, summary.removeprefix("doctor: "), **body)
        out.ok(summary, **body)
        return 0
    print("\n".join(c.line() for c in checks))
    if failed:
        raise Failure(Code.ERROR, summary.removeprefix("doctor: "))
    out.ok(summary)
    return 0


def main(argv: list[str]) -> int:
    return run_main(_parser(), argv, _doctor)


__all__ = ["Check", "check_serial", "latency_timer_file", "main", "run_checks", "serial_ports"]
