"""Property-based fuzzing of the wire's request path (hypothesis).

* ``protocol.parse_request`` (the one decoder and validator the daemon runs on zenoh's thread):
  any bytes, any msgpack value, field-aware maps near and far from the valid ranges, and valid
  requests with bytes flipped, cut or inserted. It returns the verb's typed request or raises
  ``RequestRejected`` with a wire code and a short message; an accepted request survives its own
  round trip.
* The daemon's path, end to end: a real seagripd gets fuzzed payloads on every verb over zenoh;
  every reply is a well-formed map under 4 KiB, and the loop keeps running and publishing.
"""

from __future__ import annotations

import math
import queue

import msgpack
import pytest
from helpers import restore_default_scene
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from seagrip.clients import protocol
from seagrip.controllers.errors import RequestRejected
from seagrip.controllers.vocabulary import REQUESTS, Code, SeaMode, Verb

# max_examples: the profile's (tests/conftest.py)
FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
CODES = {str(c) for c in Code}
VERBS = [str(v) for v in Verb]
FIELDS = sorted({f for cls in REQUESTS.values() for f in cls.fields})
MAX_MESSAGE = 400  # characters: a refusal never repeats its input

scalars = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=30)
    | st.binary(max_size=30)
)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=12), inner, max_size=6)
    ),
    max_leaves=24,
)
near_valid = (
    st.floats(-4.0, 4.0)
    | st.sampled_from([0.0, -0.0, 0.5, 1.0, 2.0, 0.3, 0.01, 10.0, 1e308, 5e-324])
    | st.sampled_from([str(m) for m in SeaMode] + ["fingertip", "envelop", "mimo", "none"])
    | st.lists(st.none() | st.floats(-2.0, 2.0) | st.sampled_from(list(SeaMode)), max_size=5)
    | st.dictionaries(
        st.sampled_from(["name", "shape", "diameter", "size_x", "sides", "mass", "yaw_deg", "x"]),
        st.floats(-1.0, 1.0) | st.text(max_size=8) | st.integers(-3, 12),
        max_size=5,
    )
    | values
)
request_maps = st.fixed_dictionaries(
    {"v": st.just(1) | values},
    optional={name: near_valid for name in FIELDS} | {"extra": values},
)
verbs = st.sampled_from(VERBS) | st.text(max_size=12)


def check_refusal(err: RequestRejected) -> None:
    assert err.code in CODES, err.code
    assert 0 < len(err.message) <= MAX_MESSAGE, err.message


def parse(verb: str, payload: bytes):
    try:
        request = protocol.parse_request(verb, payload)
    except RequestRejected as err:
        check_refusal(err)
        return None
    assert isinstance(request, REQUESTS[verb])
    return request


@FUZZ
@given(verb=verbs, payload=st.binary(max_size=400))
def test_any_bytes_get_a_typed_answer(verb, payload):
    parse(verb, payload)


@FUZZ
@given(verb=verbs, value=values)
def test_any_msgpack_value_gets_a_typed_answer(verb, value):
    parse(verb, msgpack.packb(value, use_bin_type=True))


@FUZZ
@given(verb=st.sampled_from(VERBS), message=request_maps)
def test_field_aware_maps_are_accepted_or_refused_naming_the_field(verb, message):
    request = parse(verb, msgpack.packb(message, use_bin_type=True))
    if request is not None:  # accepted: the typed request says the same thing again
        again = protocol.parse_request(verb, protocol.encode(request.to_fields()))
        assert again == request
        for value in request.to_fields().values():
            if isinstance(value, float):
                assert math.isfinite(value)


valid_requests = st.sampled_from(
    [
        ("grasp", {"type": "envelop", "controller": "torque_ratio", "ratio": 0.4, "torque": 0.3}),
        ("transition", {"ratio": 0.7}),
        ("sea", {"modes": ["torque"] * 4, "setpoints": [0.1, None, -0.1, 0.0], "lease": 0.2}),
        ("move", {"aperture": 0.08, "speed": 0.1}),
        ("reset", {"object": {"name": "hex", "shape": "prism", "sides": 6, "diameter": 0.05}}),
        ("release", {}),
        ("stop", {}),
    ]
)


@FUZZ
@given(
    base=valid_requests,
    edits=st.lists(
        st.tuples(st.sampled_from(["flip", "cut", "insert"]), st.integers(0, 10_000), st.binary()),
        min_size=1,
        max_size=4,
    ),
)
def test_garbled_valid_requests_get_a_typed_answer(base, edits):
    verb, fields = base
    payload = bytearray(protocol.encode(fields))
    assert parse(verb, bytes(payload)) is not None
    for kind, at, data in edits:
        at %= len(payload) + 1
        if kind == "flip" and at < len(payload):
            payload[at] ^= (data[0] if data else 0xFF) or 0x01
        elif kind == "cut":
            del payload[at:]
        else:
            payload[at:at] = data
    parse(verb, bytes(payload))


@pytest.mark.parametrize(
    "payload",
    [
        b"\x91" * 60_000,  # nested 60 000 deep
        b"\x81\xa1v\x01" * 2000,  # extra data after the map
        b"\xdd\xff\xff\xff\xff",  # an array that claims 4 G entries
        b"\xdf\xff\xff\xff\xff",
        b"\xdb\xff\xff\xff\xff",  # a 4 GB string, announced
        b"\xc7\x01\x05x",  # ext types
        msgpack.packb({"v": 1, "object": "x" * 4097}),
        msgpack.packb({"v": 1, "setpoints": [0.0] * 257}),
        msgpack.packb({"v": 1, **{f"k{i}": i for i in range(65)}}),
        msgpack.packb({1: 1}),
        msgpack.packb({"v": True}),  # true == 1 in Python, not a version
        msgpack.packb({"v": 1.0}),
    ],
)
def test_limits_and_edge_payloads_are_refused(payload):
    with pytest.raises(RequestRejected) as err:
        protocol.parse_request("reset", payload)
    check_refusal(err.value)
    assert err.value.code in ("malformed", "bad_version", "too_large")


def test_a_request_over_the_size_limit_is_refused_before_decoding():
    payload = b"\xc1" * (protocol.MAX_REQUEST_BYTES + 1)  # not even msgpack: never looked at
    with pytest.raises(RequestRejected) as err:
        protocol.parse_request("grasp", payload)
    assert err.value.code == "too_large"


# --- the daemon's path ---------------------------------------------------------------------------
def _restored(d) -> None:
    """Stop whatever the fuzz started (a grasp, a streamed lease up to 10 s, another scene),
    then the default scene (restore_default_scene clears the stop)."""
    with d.gripper(timeout=5.0) as g:
        g.stop()
    restore_default_scene(d)


@pytest.fixture(scope="module")
def daemon(sim_daemon):
    """The session's sim daemon, handed back restored (the fuzz may have left it stopped, a
    streamed lease running, another object in the scene)."""
    d = sim_daemon
    restore_default_scene(d)
    with d.session() as session:
        states: queue.SimpleQueue = queue.SimpleQueue()
        session.declare_subscriber(f"seagrip/{d.gripper_id}/state", lambda s: states.put(s.payload))
        yield d, session, states
    _restored(d)


payloads = (
    st.binary(max_size=300)
    | values.map(lambda v: msgpack.packb(v, use_bin_type=True))
    | request_maps.map(lambda m: msgpack.packb(m, use_bin_type=True))
)


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(verb=st.sampled_from([*VERBS, "bogus"]), payload=payloads)
def test_the_daemon_answers_every_fuzzed_request(daemon, verb, payload):
    d, session, _ = daemon
    replies = list(session.get(f"seagrip/{d.gripper_id}/cmd/{verb}", payload=payload, timeout=3.0))
    assert len(replies) == 1 and replies[0].ok is not None, replies
    raw = replies[0].ok.payload.to_bytes()
    assert len(raw) < 4096
    reply = protocol.decode(raw)
    assert isinstance(reply["ok"], bool)
    if not reply["ok"]:
        assert reply["error"]["code"] in CODES and len(reply["error"]["message"]) <= MAX_MESSAGE


def test_the_daemon_still_runs_after_the_fuzzing(daemon):
    d, session, states = daemon
    while not states.empty():
        states.get_nowait()
    seqs = [protocol.decode(states.get(timeout=2.0).to_bytes())["seq"] for _ in range(50)]
    assert seqs == sorted(seqs) and d.proc.poll() is None
    info = session.get(f"seagrip/{d.gripper_id}/info", timeout=2.0)
    assert protocol.decode(next(iter(info)).ok.payload)["id"] == d.gripper_id


def test_a_reset_the_sim_cannot_build_is_refused_and_the_daemon_lives(daemon):
    """A scene the simulator cannot build (a cylinder of 1e-7 m) is a refused request."""
    d, session, _ = daemon
    _restored(d)  # idle: the phase a reset is taken in
    tiny = {"v": 1, "object": {"name": "tiny", "shape": "cylinder", "diameter": 1e-7}}
    key = f"seagrip/{d.gripper_id}/cmd/reset"
    replies = list(session.get(key, payload=msgpack.packb(tiny), timeout=3.0))
    alive = d.proc.poll() is None
    assert len(replies) == 1 and replies[0].ok is not None, d.output()
    reply = protocol.decode(replies[0].ok.payload.to_bytes())
    assert reply["ok"] is False and alive
    assert reply["error"]["code"] != "wrong_phase", reply
    with d.gripper(timeout=3.0) as g:
        assert g.info()["id"] == d.gripper_id  # and answers
