"""The safety supervisor on the real sim driver: limits every tick, faults, clear_fault, leases.

The core is driven tick by tick (no clock, no zenoh). Faults are injected by a subclass of the
real SimDriver whose readings can be made stale or whose bus can fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from seagrip.controllers.base import DriverStatus, Proprioception, Reading
from seagrip.controllers.params import DEFAULT_PARAMS
from seagrip.controllers.safety import SafetyConfig, SafetyLimits
from seagrip.controllers.sea import SeaModel
from seagrip.controllers.shell import apply_request, run_for, start_from_driver
from seagrip.controllers.supervisor import Supervisor
from seagrip.controllers.vocabulary import ClearFaultRequest, ReleaseRequest, SeaRequest
from seagrip.drivers.errors import BusFault, DriverTimeout
from seagrip.drivers.mujoco.driver import SimDriver

DT = 0.002


class FaultySim(SimDriver):
    """The sim driver with injectable faults: stale readings and bus errors."""

    stale = False
    fail_read = False
    time_out = False

    def _read(self) -> Reading:
        if self.fail_read:
            raise BusFault("injected: corrupt status packet from servo 3")
        if self.time_out:
            raise DriverTimeout("injected: no status from id 3 after 3 attempts")
        reading = super()._read()
        if self.stale:
            return reading._replace(
                status=DriverStatus(
                    ok=False, faults=("p2: encoder stale",), stale=(False, False, True, False)
                )
            )
        return reading


class Bench:
    """The supervisor over the faulty sim, ticked through ``run_tick`` without a clock."""

    def __init__(self, driver: FaultySim, safety: SafetyConfig = SafetyConfig(stale_ticks=3)):  # noqa: B008
        self.driver = driver
        low, high = driver.motor_limits
        self.supervisor = Supervisor(
            driver.params, low, high, DT, safety, open_pose=driver.open_pose_motor()
        )
        self.t = 0.0
        start_from_driver(self.supervisor, driver, self.t)
        self.events: list = list(self.supervisor.drain_events())
        self.replies: list = []

    def __getattr__(self, name):  # the supervisor's state: phase, limits, open_pose, ...
        return getattr(self.supervisor, name)


@pytest.fixture
def core():
    driver = FaultySim(control_period=DT, seed=1)
    driver.open()
    yield Bench(driver)
    driver.close()


def tick(core: Bench, n: int = 1, requests=()) -> list[dict]:
    """``n`` ticks; ``requests`` apply at the boundary after the first (their replies go to
    ``core.replies``). Returns the states."""
    states, replies = [], []
    if requests:
        core.replies = replies

    def after(out, now) -> bool:
        nonlocal requests
        core.events.extend(out.events)
        states.append(out.state._asdict())
        replies.extend(apply_request(core.supervisor, core.driver, r, now) for r in requests)
        requests = ()
        return False

    core.t = run_for(core.supervisor, core.driver, n * DT, core.t, after).now
    return states


def sea(modes, setpoints, lease=None):
    return SeaRequest(tuple(modes), tuple(setpoints), lease)


def kinds(core) -> list[str]:
    core.events.extend(core.supervisor.drain_events())
    events, core.events = core.events, []
    return [e.kind for e in events]


def test_idle_holds_the_open_pose(core):
    states = tick(core, 200)
    assert states[-1]["phase"] == "idle" and states[-1]["controller"] == "open"
    assert np.allclose(states[-1]["cmd"], core.open_pose, atol=1e-9)


def test_stale_readings_fault_hold_and_clear_without_a_jump(core):
    tick(core, 20, [sea(["torque"] * 4, [0.3] * 4, 2.0)])
    assert core.replies[0].ok
    s = tick(core, 60)[-1]
    assert s["controller"] == "sea" and max(np.abs(s["qd"])) > 0.05  # fingers closing
    kinds(core)
    core.driver.stale = True
    s1, s2, s3 = tick(core, 3)
    assert s1["phase"] == s2["phase"] == "idle"  # one or two bad readings: hold, no fault yet
    assert s1["cmd"] == s2["cmd"]
    assert s3["phase"] == "fault" and s3["fault"]["code"] == "stale_reading"
    assert "p2: encoder stale" in s3["fault"]["message"]
    assert "fault" in kinds(core)
    hold = s3["cmd"]
    later = tick(
        core,
        20,
        [sea(["torque"] * 4, [0.1] * 4), ClearFaultRequest()],
    )
    assert [r.code for r in core.replies] == ["fault", "fault_persists"]
    assert all(s["cmd"] == hold for s in later)
    core.driver.stale = False
    tick(core, 1, [ClearFaultRequest()])
    s = tick(core, 1)[0]
    # the tendons still pull (the streamed torque closed the fingers): cleared as at start-up,
    # the held goals are adopted rather than the hand opened
    assert core.replies[0].ok and s["fault"] is None
    assert (s["phase"], s["controller"]) == ("hold", "adopted")
    assert "fault_cleared" in kinds(core)
    step = np.max(np.abs(np.subtract(s["cmd"], hold)))
    assert step <= core.safety_config.max_motor_speed * DT + 1e-9  # no jump
    tick(core, 1, [ReleaseRequest()])
    assert core.replies[0].ok
    states = tick(core, 1500)
    assert np.allclose(states[-1]["cmd"], core.open_pose, atol=1e-6)  # back to open, gently
    steps = np.abs(np.diff([st["cmd"] for st in states], axis=0))
    assert steps.max() <= core.safety_config.open_speed * DT + 1e-9


def test_driver_error_faults_with_a_safe_action(core):
    tick(core, 10)
    core.driver.fail_read = True
    s = tick(core, 1)[0]
    assert s["phase"] == "fault" and s["fault"]["code"] == "driver_error"
    assert "servo 3" in s["fault"]["message"]
    # the motors hold where they were last measured
    assert np.allclose(s["cmd"], core.sense.motor)
    core.driver.fail_read = False
    tick(core, 2)
    tick(core, 1, [ClearFaultRequest()])
    assert core.replies[0].ok


def test_read_timeouts_count_as_bad_readings(core):
    tick(core, 10)
    core.driver.time_out = True
    s1, s2 = tick(core, 2)
    assert s1["phase"] == s2["phase"] == "idle" and s1["cmd"] == s2["cmd"]  # held, no fault
    core.driver.time_out = False
    assert tick(core, 1)[0]["phase"] == "idle"  # one good reading resets the count
    core.driver.time_out = True
    s = tick(core, 3)[-1]
    assert s["phase"] == "fault" and s["fault"]["code"] == "stale_reading"
    assert "timed out" in s["fault"]["message"]


def test_lease_expires_and_returns_to_open(core):
    tick(core, 5, [sea(["torque"] * 4, [0.25] * 4, 0.1)])
    assert core.replies[0].fields["lease"] == 0.1
    states = tick(core, 60)  # 120 ms > 100 ms lease
    controllers = [s["controller"] for s in states]
    assert controllers[0] == "sea" and controllers[-1] == "open"
    expired_at = controllers.index("open")
    assert 45 <= expired_at <= 50
    assert "lease_expired" in kinds(core)


def test_renewed_lease_keeps_control(core):
    for _ in range(10):
        tick(core, 25, [sea(["torque"] * 4, [0.2] * 4, 0.1)])
    assert core.controller == "sea"


def test_torque_limit_caps_the_command(core):
    # a 1 N*m setpoint on a servo whose position error the spring turns into more torque
    # than asked: the cap is tighter than the request range here
    tight = Bench(core.driver, SafetyConfig(stale_ticks=3, torque_limit_fraction=0.6))
    tick(tight, 400, [sea(["torque"] * 4, [1.0] * 4, 5.0)])  # above the 0.6 N*m cap
    s = tick(tight, 1)[0]
    assert max(s["tau"]) <= max(tight.limits.tau_max) + 0.05
    assert any(s["limited"])
    assert any(
        e.kind == "limit" and any("torque" in r for r in e.details["limits"]) for e in tight.events
    )


def _sense(q, motor, pulley) -> Proprioception:
    q, motor, pulley = (np.asarray(x, dtype=float) for x in (q, motor, pulley))
    return Proprioception(0.0, motor, pulley, q, np.zeros(4), np.zeros(4))


def test_limits_unit():
    model = SeaModel(DEFAULT_PARAMS)
    limits = SafetyLimits(
        DEFAULT_PARAMS,
        model,
        np.full(4, -0.5),
        np.full(4, 2.5),
        max_motor_speed=5.0,
        torque_limit_fraction=1.0,
        joint_margin=0.05,
    )
    last = np.zeros(4)
    sense = _sense([0.0] * 4, [0.0] * 4, [0.0] * 4)
    out = limits.limit(np.array([1.0, -1.0, 0.001, np.nan]), sense, last, 0.002)
    assert out.cmd == pytest.approx([0.01, -0.01, 0.001, 0.0])
    assert list(out.limited) == [True, True, False, True]
    assert "non_finite:d2" in out.reasons and "slew:p1" in out.reasons
    # torque: deflection capped at tau_max / torque_per_deflection above the pulley
    cap = limits.max_deflection
    out = limits.limit(np.full(4, 2.0), sense, np.full(4, 2.0), 0.002)
    assert out.cmd == pytest.approx(cap)
    # joint beyond its upper limit: no more flexion than last tick
    upper = np.array(DEFAULT_PARAMS.joint_upper)
    sense = _sense(upper + 0.1, [1.0] * 4, [1.0] * 4)
    out = limits.limit(np.full(4, 1.005), sense, np.full(4, 1.0), 0.002)
    assert out.cmd == pytest.approx([1.0] * 4) and "joint:d2" in out.reasons
    # range: never outside what the actuator accepts
    out = limits.limit(
        np.full(4, -0.6), _sense([0] * 4, [0] * 4, [0] * 4), np.full(4, -0.6), 0.002, slew=False
    )
    assert out.cmd == pytest.approx([-0.5] * 4)


def test_a_handler_that_fails_refuses_the_request_and_faults_and_the_loop_goes_on(core):
    """A bug in a request handler (here a request whose field was changed to a string after
    its checks) is a refused request and a ``request_error`` fault, never an exception out of
    ``apply``: the motors are held and the ticks go on."""
    from seagrip.controllers.vocabulary import MoveRequest, StopRequest

    tick(core, 20)
    request = MoveRequest(aperture=0.05)
    object.__setattr__(request, "aperture", "wide")  # what no decoder lets through
    reply = core.supervisor.apply(request, core.t)
    assert not reply.ok and reply.code == "fault" and "TypeError" in reply.message
    states = tick(core, 50)
    assert states[-1]["phase"] == "fault" and states[-1]["fault"]["code"] == "request_error"
    assert all(s["cmd"] == states[0]["cmd"] for s in states)  # held where it was
    assert core.supervisor.apply(StopRequest(), core.t).ok  # requests are still served


def test_clear_fault_has_one_path_from_stopped_and_from_fault(core):
    """From ``stopped`` and from ``fault`` alike: ``fault_cleared`` (with ``adopted``), then the
    phase the start-up rule gives (here nothing is held: the hand opens, phase idle)."""
    from seagrip.controllers.vocabulary import StopRequest

    tick(core, 20)
    for halt in (StopRequest(), None):
        if halt is None:
            core.driver.stale = True
            tick(core, 5)
            core.driver.stale = False
            tick(core, 1)
            assert core.supervisor.phase == "fault"
        else:
            assert core.supervisor.apply(halt, core.t).ok
            tick(core, 1)
        kinds(core)
        tick(core, 1, [ClearFaultRequest()])
        assert core.replies[0].ok, core.replies[0]
        events = [e for e in core.events] + list(core.supervisor.drain_events())
        names = [e.kind for e in events]
        assert names.index("fault_cleared") < names.index("phase"), names
        cleared = next(e for e in events if e.kind == "fault_cleared")
        assert cleared.details["adopted"] is False
        assert core.supervisor.phase == "idle"
        tick(core, 20)
