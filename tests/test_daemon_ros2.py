"""seagripd --ros2 seen as a ROS 2 node on rmw_zenoh_cpp would see it.

Everything here is checked against rmw_zenoh's documented layout (docs/design.md of rmw_zenoh;
the strings below are written from it), not against the daemon's own code: JointState samples
are decoded with rosbags' stock Jazzy store, and the action client encodes its requests and
decodes the replies with ``struct`` (CDR, little endian).
"""

from __future__ import annotations

import math
import re
import struct
import threading
import time
import uuid
from pathlib import Path

import pytest
import zenoh

pytest.importorskip("rosbags")

from helpers import deployed_daemon, wait_until  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from seagrip.daemon import ros2_types  # noqa: E402

JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
CANCEL_GOAL_HASH = "RIHS01_573d8b0a534451d7bc2ac8c5ffde8ac14b8593b7001175d0cd6516dcbeb8689a"
STATUS_HASH = "RIHS01_6c1684b00f177d37438febe6e709fc4e2b0d4248dca4854946f9ed8b30cda83e"
JOINT_STATES_KEY = f"0/gripper/joint_states/sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}"
DEFAULT_QOS = "::,10:,:,:,,"  # reliable, volatile, keep last 10 (rmw_zenoh's compact form)
STATUS_QOS = ":1:,1:,:,:,,"  # transient local, keep last 1
ACTION_TYPE = "control_msgs::action::dds_::GripperCommand"
ATTACHMENT = struct.Struct("<qqB16s")  # seq, source time [ns], GID length, GID

SUCCEEDED, CANCELED, ABORTED = 4, 5, 6


# --- the RIHS01 method against published hashes (independent values) --------------------------
def test_type_hashes_match_published_ros2_hashes():
    store = ros2_types.new_typestore()
    store.register(ros2_types._parse(ros2_types.service_definitions(
        "example_interfaces/srv/AddTwoInts", "int64 a\nint64 b", "int64 sum")))  # fmt: skip
    store.register(ros2_types._parse(ros2_types.action_definitions(
        "example_interfaces/action/Fibonacci",
        "int32 order\n---\nint32[] sequence\n---\nint32[] sequence\n")))  # fmt: skip
    published = {
        "example_interfaces/srv/AddTwoInts":
        "e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a",
        "example_interfaces/action/Fibonacci_SendGoal":
        "d1a57fb2a4afe8c21e34fb10db206f16ce6729b28531141472df92277c55b557",
        "example_interfaces/action/Fibonacci_GetResult":
        "1b0de0d5d29dc955d92f546706568428632771db13ec84c15ec1c1a59f424a57",
        "example_interfaces/action/Fibonacci_FeedbackMessage":
        "c1de71afd52e49a89c53d8262366884185bc0a02f78ce051c4e46b0a7fe59bb2",
        "service_msgs/msg/ServiceEventInfo":
        "41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45",
    }  # fmt: skip
    for name, digest in published.items():
        assert store.hash_rihs01(name) == f"RIHS01_{digest}", name
    assert ros2_types.type_hash("action_msgs/srv/CancelGoal") == CANCEL_GOAL_HASH
    assert ros2_types.type_hash("action_msgs/msg/GoalStatusArray") == STATUS_HASH
    assert ros2_types.type_hash("sensor_msgs/msg/JointState") == JOINT_STATE_HASH


# --- a real seagripd --ros2 -------------------------------------------------------------------
@pytest.fixture(scope="module")
def daemon():
    """One ROS 2 daemon for the module, at the default log level (INFO): its log is counted."""
    with deployed_daemon("--ros2") as d, d.session() as session:
        yield d, session


def test_joint_states_key_attachment_tokens_and_cdr(daemon):
    _, session = daemon
    samples: list[zenoh.Sample] = []
    got = threading.Event()

    def on_sample(sample):
        samples.append(sample)
        if len(samples) >= 10:
            got.set()

    sub = session.declare_subscriber(JOINT_STATES_KEY, on_sample)
    assert got.wait(10), "no joint_states on the rmw_zenoh key"
    sub.undeclare()

    stock = get_typestore(Stores.ROS2_JAZZY)  # rosbags' own store, not the daemon's
    now_ns = time.time_ns()
    seqs = []
    gids = set()
    for sample in samples[:10]:
        assert str(sample.key_expr) == JOINT_STATES_KEY
        raw = sample.attachment.to_bytes()
        assert len(raw) == 33
        seq, stamp_ns, gid_len, gid = ATTACHMENT.unpack(raw)
        assert gid_len == 16 and abs(stamp_ns - now_ns) < 10e9
        seqs.append(seq)
        gids.add(gid)
        msg = stock.deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
        assert list(msg.name) == ["p1", "d1", "p2", "d2"]
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 4
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        assert abs(stamp - now_ns * 1e-9) < 10.0  # ROS time: the UNIX epoch
        assert -1.0 < msg.position[0] < 1.6  # a proximal joint angle [rad]
    assert seqs == list(range(seqs[0], seqs[0] + 10))  # one publisher, no gaps in a burst
    assert len(gids) == 1

    tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=3)]
    zid = r"[0-9a-f]{1,32}"
    node = re.compile(rf"@ros2_lv/0/({zid})/0/0/NN/%/%gripper/seagripd")
    nodes = [m for t in tokens if (m := node.fullmatch(t))]
    assert len(nodes) == 1, tokens
    prefix = f"@ros2_lv/0/{nodes[0].group(1)}/0/"
    tail = "/%/%gripper/seagripd/"

    def token(kind: str, name: str, dds: str, digest: str, qos: str) -> str:
        matches = [
            t
            for t in tokens
            if t.startswith(prefix)
            and t.endswith(f"{tail}{name}/{dds}/{digest}/{qos}")
            and f"/{kind}/" in t
        ]
        assert len(matches) == 1, (kind, name, tokens)
        return matches[0]

    token("MP", "%gripper%joint_states", "sensor_msgs::msg::dds_::JointState_", JOINT_STATE_HASH,
          DEFAULT_QOS)  # fmt: skip
    action = "%gripper%gripper_cmd%_action%"
    token("SS", action + "cancel_goal", "action_msgs::srv::dds_::CancelGoal_", CANCEL_GOAL_HASH,
          DEFAULT_QOS)  # fmt: skip
    token("MP", action + "status", "action_msgs::msg::dds_::GoalStatusArray_", STATUS_HASH,
          STATUS_QOS)  # fmt: skip
    for kind, name, suffix in (
        ("SS", "send_goal", "_SendGoal_"),
        ("SS", "get_result", "_GetResult_"),
        ("MP", "feedback", "_FeedbackMessage_"),
    ):
        digest = ros2_types.type_hash(f"control_msgs/action/GripperCommand{suffix[:-1]}")
        token(kind, action + name, ACTION_TYPE + suffix, digest, DEFAULT_QOS)


# --- an action client against the same layout -------------------------------------------------
class ActionClient:
    """A GripperCommand action client speaking rmw_zenoh's layout with hand-made CDR."""

    def __init__(self, session: zenoh.Session):
        self.session = session
        self.gid = uuid.uuid4().bytes
        self.seq = 0
        base = "0/gripper/gripper_cmd/_action/"
        digest = ros2_types.type_hash
        self.keys = {
            "send_goal": f"{base}send_goal/{ACTION_TYPE}_SendGoal_/"
            + digest("control_msgs/action/GripperCommand_SendGoal"),
            "get_result": f"{base}get_result/{ACTION_TYPE}_GetResult_/"
            + digest("control_msgs/action/GripperCommand_GetResult"),
            "cancel_goal": f"{base}cancel_goal/action_msgs::srv::dds_::CancelGoal_/"
            + CANCEL_GOAL_HASH,
        }
        self.feedback: list[tuple[bytes, float, float, bool, bool]] = []
        self.statuses: list[list[tuple[bytes, int]]] = []
        fb_key = f"{base}feedback/{ACTION_TYPE}_FeedbackMessage_/" + digest(
            "control_msgs/action/GripperCommand_FeedbackMessage"
        )
        self._subs = [
            session.declare_subscriber(fb_key, self._on_feedback),
            session.declare_subscriber(
                f"{base}status/action_msgs::msg::dds_::GoalStatusArray_/{STATUS_HASH}",
                self._on_status,
            ),
        ]

    def call(
        self, service: str, body: bytes, timeout: float, header: bytes = b"\x00\x01\x00\x00"
    ) -> bytes:
        """``body`` under the CDR ``header`` (little endian by default) to ``service``."""
        self.seq += 1
        attachment = ATTACHMENT.pack(self.seq, time.time_ns(), 16, self.gid)
        replies = self.session.get(
            self.keys[service],
            payload=header + body,
            attachment=attachment,
            target=zenoh.QueryTarget.ALL_COMPLETE,
            timeout=timeout,
        )
        for reply in replies:
            assert reply.ok is not None, reply.err
            seq, _, gid_len, gid = ATTACHMENT.unpack(reply.ok.attachment.to_bytes())
            assert (seq, gid_len, gid) == (self.seq, 16, self.gid)  # correlated to the request
            data = reply.ok.payload.to_bytes()
            assert data[:4] == b"\x00\x01\x00\x00"  # CDR little endian
            return data[4:]
        raise AssertionError(f"no reply from {service}")

    def send_goal(self, goal_id: bytes, position: float, max_effort: float) -> bool:
        # SendGoal_Request: UUID (uint8[16]) then GripperCommand (float64 position, max_effort)
        body = self.call("send_goal", goal_id + struct.pack("<dd", position, max_effort), 5.0)
        accepted = body[0]
        sec, nanosec = struct.unpack_from("<iI", body, 4)  # Time aligned to 4
        assert sec > 1_600_000_000
        return bool(accepted)

    def get_result(self, goal_id: bytes, timeout: float = 20.0):
        body = self.call("get_result", goal_id, timeout)
        status = struct.unpack_from("<b", body, 0)[0]
        position, effort = struct.unpack_from("<dd", body, 8)  # float64 aligned to 8
        stalled, reached = body[24], body[25]
        return status, position, effort, bool(stalled), bool(reached)

    def cancel(self, goal_id: bytes) -> tuple[int, list[bytes]]:
        body = self.call("cancel_goal", goal_id + struct.pack("<iI", 0, 0), 5.0)
        code = struct.unpack_from("<b", body, 0)[0]
        (count,) = struct.unpack_from("<I", body, 4)
        ids = [body[8 + 24 * i : 8 + 24 * i + 16] for i in range(count)]
        return code, ids

    def _on_feedback(self, sample) -> None:
        data = sample.payload.to_bytes()[4:]
        position, effort = struct.unpack_from("<dd", data, 16)
        self.feedback.append((data[:16], position, effort, bool(data[32]), bool(data[33])))

    def _on_status(self, sample) -> None:
        data = sample.payload.to_bytes()[4:]
        (count,) = struct.unpack_from("<I", data, 0)
        out, offset = [], 4
        for _ in range(count):  # GoalStatus: UUID, Time (aligned 4), int8 status
            goal_id = data[offset : offset + 16]
            offset = (offset + 16 + 3) // 4 * 4 + 8
            out.append((goal_id, data[offset]))
            offset += 1
        self.statuses.append(out)

    def status_of(self, goal_id: bytes) -> int | None:
        for statuses in reversed(self.statuses):
            for gid, status in statuses:
                if gid == goal_id:
                    return status
        return None

    def wait_status(self, goal_id: bytes, status: int, timeout: float = 3.0) -> bool:
        deadline = time.monotonic() + timeout
        while self.status_of(goal_id) != status:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def test_gripper_command_action_grasp_release_and_cancel(daemon):
    d, session = daemon
    client = ActionClient(session)
    try:
        grasp = uuid.uuid4().bytes
        assert client.send_goal(grasp, 0.0, 0.6)  # close: a grasp with 0.6 N*m
        status, gap, effort, stalled, reached = client.get_result(grasp)
        assert status == SUCCEEDED
        assert stalled and not reached  # holds the big cylinder, short of a closed hand
        assert 0.05 < gap < 0.15 and effort > 0.3
        assert any(f[0] == grasp for f in client.feedback)
        assert client.wait_status(grasp, SUCCEEDED)
        with d.gripper() as g:
            assert g.state()["phase"] == "hold"

        refused = uuid.uuid4().bytes
        assert not client.send_goal(refused, 0.0, 0.5)  # a second grasp while holding

        release = uuid.uuid4().bytes
        assert client.send_goal(release, 0.25, 0.0)  # open
        status, gap, _, stalled, _ = client.get_result(release)
        assert status == SUCCEEDED and gap > 0.2 and not stalled, d.output()

        cancelled = uuid.uuid4().bytes
        assert client.send_goal(cancelled, 0.0, 0.5)
        with d.gripper() as g:  # closing
            g.wait_state(lambda s: s.phase == "approach", timeout=5.0)
        code, ids = client.cancel(cancelled)
        assert code == 0 and ids == [cancelled]
        status, gap, _, _, _ = client.get_result(cancelled)
        assert status == CANCELED and gap > 0.2  # cancel opened the hand
        with d.gripper() as g:
            assert g.state()["phase"] == "idle"
        assert client.cancel(cancelled)[0] == 3  # already terminal
    finally:
        client.close()


# --- bad input: refused like on the wire ------------------------------------------------------
LE, BE = b"\x00\x01\x00\x00", b"\x00\x00\x00\x00"


def idle(d, timeout: float = 15.0) -> None:
    with d.gripper() as g:
        g.wait_state(lambda s: s.phase == "idle", timeout=timeout)


def test_goals_with_nan_inf_or_a_mixed_byte_order_are_refused_and_the_hand_stays_idle(daemon):
    d, session = daemon
    client = ActionClient(session)
    try:
        idle(d)
        for position, effort in (
            (math.nan, 0.5), (-math.inf, 0.5), (math.inf, 0.5), (0.0, math.nan), (2.0, 0.5),
        ):  # fmt: skip
            assert not client.send_goal(uuid.uuid4().bytes, position, effort), position
        # an open (0.25 m) written little endian under a big-endian header reads as 2.6e-319
        body = uuid.uuid4().bytes + struct.pack("<dd", 0.25, 0.0)
        assert client.call("send_goal", body, 5.0, header=BE)[0] == 0
        with d.gripper() as g:
            state = g.state()
            assert state.phase == "idle" and state.controller == "open", state
            time.sleep(0.3)
            assert g.state().phase == "idle"
        # the same open written big endian under its big-endian header: honoured
        big = uuid.uuid4().bytes
        assert client.call("send_goal", big + struct.pack(">dd", 0.25, 0.0), 5.0, header=BE)[0]
        assert client.get_result(big)[0] == SUCCEEDED
    finally:
        client.close()


def test_a_release_while_the_hand_opens_succeeds(daemon):
    d, session = daemon
    client = ActionClient(session)
    try:
        idle(d)
        grasp = uuid.uuid4().bytes
        assert client.send_goal(grasp, 0.0, 0.6)
        assert client.get_result(grasp)[0] == SUCCEEDED
        first, second = uuid.uuid4().bytes, uuid.uuid4().bytes
        assert client.send_goal(first, 0.25, 0.0)
        assert client.send_goal(second, 0.25, 0.0)  # the hand is opening
        assert client.get_result(second)[0] == SUCCEEDED
        assert client.get_result(first)[0] in (SUCCEEDED, ABORTED)  # the newer goal preempts
    finally:
        client.close()


SUMMARY = re.compile(r"refused (\d+) more requests")


def summarised(log: str) -> int:
    """Refusals counted in the summary lines of the rate-limited refusal log."""
    return sum(int(n) for n in SUMMARY.findall(log))


def test_malformed_requests_are_answered_with_a_short_log_and_big_ones_refused(daemon):
    d, session = daemon
    client = ActionClient(session)

    def rss() -> int:  # [KiB]
        status = Path(f"/proc/{d.proc.pid}/status").read_text()
        return int(next(x for x in status.splitlines() if x.startswith("VmRSS")).split()[1])

    try:
        idle(d)
        before = len(d.output(1_000_000).splitlines())
        garbage = [b"", b"\x07", b"\xff" * 7, b"\x00" * 3, b"\x01" * 40, b"\x00\x01" + b"\xff" * 60]
        for k in range(300):
            header = LE if k % 2 else b"\x00\x07\x00\x00"
            reply = client.call("send_goal", garbage[k % len(garbage)], 5.0, header=header)
            assert reply[0] == 0  # answered: not accepted
        status = struct.unpack_from("<b", client.call("get_result", b"\x01", 5.0), 0)[0]
        assert status == 0  # STATUS_UNKNOWN
        assert struct.unpack_from("<b", client.call("cancel_goal", b"", 5.0), 0)[0] == 1
        # the last summary line: every refusal the daemon counted (its stats, published after
        # the last reply) is in the log
        answered = time.monotonic()
        with d.gripper() as g:
            assert wait_until(lambda: g.stats(timeout=3.0)["t"] > answered, 5.0)
            counted = g.stats()["log_summarised"]
        assert wait_until(lambda: summarised(d.output(1_000_000)) >= counted, 5.0), counted
        # the lines these requests caused (a loaded host adds slow_loop lines of its own)
        added = d.output(1_000_000).splitlines()[before:]
        lines = [x for x in added if "refused" in x or "ros2" in x.lower()]
        assert 0 < len(lines) <= 60, "\n".join(added)
        assert "Traceback" not in d.output(1_000_000)
        start = rss()
        huge = b"\x00" * (16 * 2**20)
        for _ in range(10):
            assert client.call("send_goal", huge, 10.0)[0] == 0
        # refused before it is copied: what remains is zenoh's own receive buffers, which
        # level off as they do for wire requests (docs/reliability.md), not 160 MiB
        assert (rss() - start) / 1024 < 64, (start, rss())
        # logged on a line of its own, or counted in the next per-second summary of refusals
        assert wait_until(
            lambda: re.search(r"ros2 send_goal:? too_large", d.output(1_000_000)), 3.0
        ), d.output(1_000_000)[-2000:]
        with d.gripper() as g:
            assert g.state().phase == "idle"
    finally:
        client.close()


# --- fuzz: the decoder the ros2 thread runs on every request ----------------------------------
hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from seagrip.controllers.errors import RequestRejected  # noqa: E402
from seagrip.daemon import ros2_input  # noqa: E402

REQUESTS = (
    "control_msgs/action/GripperCommand_SendGoal_Request",
    "control_msgs/action/GripperCommand_GetResult_Request",
    "action_msgs/srv/CancelGoal_Request",
)


@settings(max_examples=300, deadline=None)
@given(
    name=st.sampled_from(REQUESTS),
    header=st.sampled_from([LE, BE, b"\x00\x07\x00\x00", b""]),
    body=st.binary(max_size=96),
)
def test_fuzz_cdr_requests_decode_or_are_refused(name, header, body):
    try:
        message = ros2_input.decode(header + body, name)
    except RequestRejected as exc:
        assert exc.code == "malformed" and exc.message
        return
    if name.endswith("SendGoal_Request"):
        try:
            position = ros2_input.goal_position(message.goal.command.position)
        except RequestRejected as exc:
            assert exc.code in ("bad_type", "out_of_range")
            return
        assert math.isfinite(position) and abs(position) <= ros2_input.POSITION.high


@settings(max_examples=200, deadline=None)
@given(position=st.floats(allow_nan=True, allow_infinity=True), little=st.booleans())
def test_fuzz_goal_positions_round_trip_in_either_byte_order(position, little):
    store = ros2_types.typestore()
    name = REQUESTS[0]
    T = store.types
    import numpy as np

    goal = T[name](
        goal_id=T["unique_identifier_msgs/msg/UUID"](uuid=np.zeros(16, dtype=np.uint8)),
        goal=T["control_msgs/action/GripperCommand_Goal"](
            command=T["control_msgs/msg/GripperCommand"](position=position, max_effort=0.0)
        ),
    )
    data = bytes(store.serialize_cdr(goal, name, little_endian=little))
    decoded = ros2_input.decode(data, name).goal.command.position
    assert decoded == position or (math.isnan(decoded) and math.isnan(position))
    ok = math.isfinite(position) and abs(position) <= 0.5 and not (0 < abs(position) < 1e-300)
    try:
        assert ros2_input.goal_position(decoded) == position and ok
    except RequestRejected:
        assert not ok
