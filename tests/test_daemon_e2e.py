"""End-to-end: a real seagripd process on the MuJoCo sim, real zenoh sessions on loopback.

Covers: raw-zenoh decoding of state, every kind of bad input answered without disturbing the loop,
the e-stop taking effect on the next tick, and the lease of a killed streaming client expiring.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import signal
import subprocess
import sys
import textwrap
import time

import msgpack
import pytest
from helpers import DEFAULT_RATE_HZ as RATE
from helpers import wait_until
from mcap.reader import make_reader

from seagrip.clients import Gripper
from seagrip.clients.cli import main as seagrip
from seagrip.clients.errors import RequestRejected


def collect(session, key: str, n: int, timeout: float = 5.0) -> list[dict]:
    """Receive ``n`` msgpack samples on ``key`` with a raw zenoh subscriber."""
    q: queue.SimpleQueue = queue.SimpleQueue()
    sub = session.declare_subscriber(key, lambda s: q.put(msgpack.unpackb(s.payload.to_bytes())))
    out = []
    deadline = time.monotonic() + timeout
    try:
        while len(out) < n and time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                out.append(q.get(timeout=0.1))
    finally:
        sub.undeclare()
    return out


def recorded_states(daemon, path, seconds: float) -> dict[int, dict]:
    """The daemon's own record of its last ``seconds`` of ticks (``seagrip dump``: every tick,
    where a subscriber on a loaded host may miss a sample), by ``seq``."""
    connect = ["--connect", daemon.endpoint, "--id", daemon.gripper_id]
    assert seagrip(["dump", *connect, "--last", str(seconds), "--out", str(path)]) == 0
    with open(path, "rb") as f:
        return {
            state["seq"]: state
            for _, channel, message in make_reader(f).iter_messages()
            if channel.topic.endswith("/state") and (state := json.loads(message.data))
        }


@pytest.fixture
def gripper(daemon):
    with Gripper(daemon.gripper_id, connect=daemon.endpoint, timeout=3.0) as g:
        g.state(timeout=5.0)
        if g.state()["phase"] in ("stopped", "fault"):
            g.clear_fault()
        g.wait_state(lambda s: s["phase"] == "idle" and s["controller"] == "open", timeout=5.0)
        yield g


def test_raw_subscriber_decodes_state_with_only_zenoh_and_msgpack(daemon):
    # deliberately no seagrip import (not even its zenoh config builder): what a third party
    # in any language needs is zenoh, msgpack and docs/protocol.md
    code = textwrap.dedent(f"""
        import sys
        baseline = set(sys.modules)
        import json, time, zenoh, msgpack
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", '["{daemon.endpoint}"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        got = []
        with zenoh.open(conf) as s:
            sub = s.declare_subscriber("seagrip/{daemon.gripper_id}/state",
                                       lambda x: got.append(msgpack.unpackb(x.payload.to_bytes())))
            t = time.monotonic()
            while len(got) < 20 and time.monotonic() - t < 10:
                time.sleep(0.01)
            sub.undeclare()
        third_party = sorted({{m.split(".")[0] for m in set(sys.modules) - baseline}}
                             - set(sys.stdlib_module_names) - {{"zenoh", "msgpack"}}
                             - {{"cython_runtime"}})
        third_party = [m for m in third_party if not m.startswith("_cython")]
        print(json.dumps({{"states": got[:20], "third_party": third_party}}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["third_party"] == [], result["third_party"]
    states = result["states"]
    assert len(states) == 20
    for s in states:
        assert s["v"] == 1
        for field in (
            "seq",
            "t",
            "phase",
            "controller",
            "sea_modes",
            "q",
            "qd",
            "tau",
            "motor",
            "pulley",
            "cmd",
            "fault",
        ):
            assert field in s
        assert len(s["q"]) == len(s["tau"]) == len(s["cmd"]) == 4
        assert all(isinstance(x, float) for x in s["q"])
    seqs = [s["seq"] for s in states]
    assert seqs == sorted(seqs) and seqs[-1] - seqs[0] >= 19


BAD_REQUESTS = [
    # (verb, raw payload, expected code)
    ("grasp", b"\xc1\xc1\xc1", "malformed"),
    ("grasp", b"\x93\x01\x02\x03", "malformed"),  # a msgpack array, not a map
    ("grasp", msgpack.packb({"type": "fingertip"}), "bad_version"),
    ("grasp", msgpack.packb({"v": 2}), "bad_version"),
    ("squeeze_harder", msgpack.packb({"v": 1}), "unknown_verb"),
    ("grasp", msgpack.packb({"v": 1, "force": 3.0}), "unknown_field"),
    ("grasp", msgpack.packb({"v": 1, "type": 7}), "bad_type"),
    ("grasp", msgpack.packb({"v": 1, "type": "pinch"}), "out_of_range"),
    ("grasp", msgpack.packb({"v": 1, "ratio": float("nan")}), "bad_type"),
    ("grasp", msgpack.packb({"v": 1, "ratio": float("inf")}), "bad_type"),
    ("grasp", msgpack.packb({"v": 1, "distal_angle": 7.0}), "out_of_range"),
    ("grasp", msgpack.packb({"v": 1, "ratio": True}), "bad_type"),
    ("sea", msgpack.packb({"v": 1, "setpoints": [0.1, 0.1]}), "bad_type"),
    (
        "sea",
        msgpack.packb({"v": 1, "modes": ["torque"] * 4, "setpoints": [0.1, 0.1, 9.0, 0.1]}),
        "out_of_range",
    ),
    ("sea", msgpack.packb({"v": 1, "modes": ["warp"] * 4, "setpoints": [0.0] * 4}), "out_of_range"),
    (
        "sea",
        msgpack.packb({"v": 1, "modes": ["torque"] * 4, "setpoints": [0.0] * 4, "lease": 60.0}),
        "out_of_range",
    ),
    ("sea", msgpack.packb({"v": 1}), "missing_field"),
    ("transition", msgpack.packb({"v": 1, "ratio": 0.5}), "wrong_phase"),  # nothing held
    ("move", msgpack.packb({"v": 1, "aperture": 0.5}), "out_of_range"),  # wider than 0.3 m
    ("reset", msgpack.packb({"v": 1, "object": {"colour": "red"}}), "unknown_field"),
    ("clear_fault", msgpack.packb({"v": 1}), "wrong_phase"),  # no fault
    ("stop", msgpack.packb({"v": 1, "now": True}), "unknown_field"),
]


def test_bad_input_is_rejected_changes_nothing_and_keeps_the_rate(daemon, gripper):
    before = gripper.state()
    with daemon.session() as session:
        stats_before = collect(session, f"seagrip/{daemon.gripper_id}/stats", 1, timeout=3.0)[0]
        for _ in range(5):  # a burst: every kind of bad input, five times over
            for verb, payload, code in BAD_REQUESTS:
                reply = gripper.request_raw(verb, payload)
                assert reply["ok"] is False, (verb, payload, reply)
                assert reply["error"]["code"] == code, (verb, payload, reply)
                assert reply["error"]["message"]
        # a glob selector cannot address a verb
        replies = list(session.get(f"seagrip/{daemon.gripper_id}/cmd/*", timeout=2.0))
        decoded = [msgpack.unpackb(r.ok.payload.to_bytes()) for r in replies if r.ok]
        assert decoded and all(r["error"]["code"] == "bad_key" for r in decoded)
        replies = list(session.get(f"seagrip/{daemon.gripper_id}/cmd/grasp/now", timeout=2.0))
        decoded = [msgpack.unpackb(r.ok.payload.to_bytes()) for r in replies if r.ok]
        assert [r["error"]["code"] for r in decoded] == ["bad_key"]
        stats_after = collect(session, f"seagrip/{daemon.gripper_id}/stats", 2, timeout=4.0)[-1]
    after = gripper.state()
    assert after["phase"] == before["phase"] == "idle"
    assert after["controller"] == "open"
    assert after["cmd"] == pytest.approx(before["cmd"], abs=1e-9)  # nothing moved
    assert stats_after["rejected"] - stats_before["rejected"] >= 5 * (len(BAD_REQUESTS) - 3)
    assert stats_after["rate_hz"] == RATE
    assert stats_after["measured_rate_hz"] > 0.9 * RATE  # (a shared 2-core machine)
    missed = stats_after["missed"] - stats_before["missed"]
    ticks = stats_after["ticks"] - stats_before["ticks"]
    assert missed < 0.05 * ticks, (missed, ticks)


def test_estop_takes_effect_on_the_next_tick(daemon, gripper, tmp_path, capsys):
    gripper.set_sea(["torque"] * 4, [0.25] * 4, lease=2.0)  # close the fingers
    gripper.wait_state(lambda s: max(abs(v) for v in s["qd"]) > 0.3, timeout=5.0)
    reply = gripper.stop()
    tick = reply["applied_seq"]
    assert reply["phase"] == "stopped"
    gripper.wait_state(lambda s: s["seq"] > tick + 60, timeout=3.0)
    states = recorded_states(daemon, tmp_path / "estop.mcap", 3.0)  # the stop well inside
    assert states[tick - 1]["phase"] == "idle"
    assert states[tick]["phase"] == "stopped"
    hold = states[tick]["cmd"]
    assert max(abs(a - b) for a, b in zip(states[tick - 1]["cmd"], hold, strict=True)) > 0.0
    later = [states[k] for k in sorted(states) if k > tick]
    assert len(later) > 50
    for s in later:
        assert s["phase"] == "stopped"
        assert s["cmd"] == hold  # frozen from the stop tick on
    # the servos stop: motor angles settle at the hold command, the fingers come to rest on the
    # springs (how fast depends on where the stop caught them), and the command never moves
    last = gripper.wait_state(lambda s: max(abs(v) for v in s["qd"]) < 0.2, timeout=3.0)
    assert last["phase"] == "stopped" and last["cmd"] == hold
    assert max(abs(m - c) for m, c in zip(last["motor"], hold, strict=True)) < 0.02
    with pytest.raises(RequestRejected) as err:
        gripper.set_sea(["torque"] * 4, [0.2] * 4)
    assert err.value.code == "wrong_phase"
    gripper.clear_fault()
    s = gripper.wait_state(lambda s: s["phase"] == "idle", timeout=2.0)
    assert s["controller"] == "open"
    assert max(abs(a - b) for a, b in zip(s["cmd"], hold, strict=True)) < 0.05  # no jump


STREAMER = textwrap.dedent("""
    import sys, time
    from seagrip.clients import Gripper
    with Gripper(sys.argv[1], connect=sys.argv[2]) as g:
        print("streaming", flush=True)
        while True:
            g.set_sea(["torque"] * 4, [0.2, 0.15, 0.2, 0.15], lease=0.3)
            time.sleep(0.05)
""")


def test_killed_streaming_client_setpoints_expire(daemon, gripper):
    proc = subprocess.Popen(
        [sys.executable, "-c", STREAMER, daemon.gripper_id, daemon.endpoint],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "streaming"
        s = gripper.wait_state(
            lambda s: s["controller"] == "sea" and s["tau"][0] > 0.1, timeout=5.0
        )
        assert s["sea_modes"] == ["torque"] * 4
        time.sleep(0.5)  # well past one lease: the stream keeps it alive
        assert gripper.state()["controller"] == "sea"
        events_before = len(gripper.events)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        killed = time.monotonic()
        s = gripper.wait_state(lambda s: s["controller"] == "open", timeout=2.0)
        assert time.monotonic() - killed < 0.3 + 0.5
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not any(
            e["kind"] == "lease_expired" for e in list(gripper.events)[events_before:]
        ):
            time.sleep(0.02)
        assert any(e["kind"] == "lease_expired" for e in list(gripper.events)[events_before:])
        s = gripper.wait_state(lambda s: max(s["tau"]) < 0.08, timeout=3.0)
        assert s["phase"] == "idle"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_info_and_liveliness(daemon, gripper):
    info = gripper.info()
    assert info["v"] == 1 and info["driver"] == "sim" and info["rate_hz"] == RATE
    assert info["joint_names"] == ["p1", "d1", "p2", "d2"]
    assert len(info["limits"]["torque_max"]) == 4
    assert all(math.isfinite(x) for x in info["limits"]["joint_upper"])
    assert set(info["verbs"]) == {
        "grasp",
        "transition",
        "release",
        "stop",
        "sea",
        "clear_fault",
        "move",
        "reset",
    }
    # a loaded host answers the query late, not never (a query can also be lost to a link the
    # shared daemon is still giving up after an earlier module froze it: ask again)
    assert wait_until(lambda: gripper.daemon_present is True, 12.0)
    assert wait_until(lambda: gripper.alive(timeout=2.0), 12.0)
