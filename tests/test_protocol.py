"""The wire protocol definitions and request validation (no daemon needed)."""

from __future__ import annotations

import math
import subprocess
import sys

import msgpack
import pytest

from seagrip.clients import protocol
from seagrip.clients.errors import RequestRejected, SeagripError
from seagrip.clients.protocol import Code, Verb
from seagrip.controllers.vocabulary import (
    DISTAL_ANGLE,
    RATIO,
    TORQUE,
    GraspRequest,
    Request,
    request_from_fields,
)


def rejected(verb, payload) -> str:
    with pytest.raises(RequestRejected) as err:
        protocol.parse_request(verb, payload)
    assert err.value.message
    assert isinstance(err.value, SeagripError)
    return err.value.code


def pack(**fields) -> bytes:
    return msgpack.packb({"v": 1, **fields})


def test_keys():
    assert protocol.key("gripper", protocol.Key.STATE) == "seagrip/gripper/state"
    assert protocol.cmd_key("left", Verb.GRASP) == "seagrip/left/cmd/grasp"
    for bad in ("", "a/b", "a*", "$x", "a b"):
        assert not protocol.valid_id(bad)
        with pytest.raises(RequestRejected):
            protocol.key(bad, "state")


def test_encode_decode_round_trip():
    data = protocol.encode({"q": [0.1, 0.2, 0.3, 0.4], "phase": "idle"})
    assert msgpack.unpackb(data) == {"v": 1, "q": [0.1, 0.2, 0.3, 0.4], "phase": "idle"}
    assert protocol.decode(data)["phase"] == "idle"


def test_grasp_defaults_and_values():
    assert protocol.parse_request("grasp", None) == GraspRequest()
    assert GraspRequest().to_fields() == {
        "type": "fingertip",
        "controller": "mimo",
        "ratio": 0.5,
        "torque": None,
        "distal_angle": 0.0,
    }
    fields = protocol.parse_request(
        "grasp",
        pack(type="envelop", controller="torque_ratio", ratio=0.4, torque=0.3, distal_angle=0.5),
    ).to_fields()
    assert fields == {
        "type": "envelop",
        "controller": "torque_ratio",
        "ratio": 0.4,
        "torque": 0.3,
        "distal_angle": 0.5,
    }
    assert protocol.parse_request("grasp", pack(torque=None)).torque is None
    assert protocol.parse_request("grasp", pack(ratio=1)).ratio == 1.0  # ints are numbers


@pytest.mark.parametrize(
    ("verb", "payload", "code"),
    [
        ("grasp", b"\xc1", Code.MALFORMED),
        ("grasp", b"\x91\x01", Code.MALFORMED),
        ("grasp", msgpack.packb("grasp"), Code.MALFORMED),
        ("grasp", msgpack.packb({"type": "fingertip"}), Code.BAD_VERSION),
        ("grasp", msgpack.packb({"v": "1"}), Code.BAD_VERSION),
        ("grasp", msgpack.packb({1: 2, "v": 1}), Code.MALFORMED),  # non-string map key
        ("fly", pack(), Code.UNKNOWN_VERB),
        ("fly", b"\xc1", Code.UNKNOWN_VERB),
        ("grasp", pack(speed=1.0), Code.UNKNOWN_FIELD),
        ("release", pack(now=True), Code.UNKNOWN_FIELD),
        ("grasp", pack(type=None), Code.BAD_TYPE),
        ("grasp", pack(type="pinch"), Code.OUT_OF_RANGE),
        ("grasp", pack(controller="Pid!"), Code.OUT_OF_RANGE),
        ("grasp", pack(ratio="0.5"), Code.BAD_TYPE),
        ("grasp", pack(ratio=False), Code.BAD_TYPE),
        ("grasp", pack(ratio=math.nan), Code.BAD_TYPE),
        ("grasp", pack(torque=math.inf), Code.BAD_TYPE),
        ("grasp", pack(torque=-0.1), Code.OUT_OF_RANGE),
        ("grasp", pack(distal_angle=-math.inf), Code.BAD_TYPE),
        ("grasp", pack(distal_angle=3.0), Code.OUT_OF_RANGE),
        ("transition", pack(ratio=5.0), Code.OUT_OF_RANGE),
        ("sea", pack(), Code.MISSING_FIELD),
        ("sea", pack(setpoints=0.1), Code.BAD_TYPE),
        ("sea", pack(setpoints=[0.1] * 5), Code.BAD_TYPE),
        ("sea", pack(setpoints=[0.1, None, None, None]), Code.MISSING_FIELD),
        ("sea", pack(modes=["torque"] * 4, setpoints=[0.1, 0.1, math.nan, 0.1]), Code.BAD_TYPE),
        ("sea", pack(modes=["torque"] * 4, setpoints=[0.1, 0.1, 3.0, 0.1]), Code.OUT_OF_RANGE),
        (
            "sea",
            pack(modes=[1, None, None, None], setpoints=[0.0, None, None, None]),
            Code.BAD_TYPE,
        ),
        ("sea", pack(modes=["speed"] * 4, setpoints=[0.0] * 4), Code.OUT_OF_RANGE),
        ("sea", pack(modes=["torque"] * 4, setpoints=[0.0] * 4, lease=0.0), Code.OUT_OF_RANGE),
        ("sea", pack(modes=["torque"] * 4, setpoints=[0.0] * 4, lease="1"), Code.BAD_TYPE),
    ],
)
def test_bad_requests_are_rejected_with_a_code(verb, payload, code):
    assert rejected(verb, payload) == code


def test_sea_fields_normalised():
    request = protocol.parse_request(
        "sea",
        pack(
            modes=["torque", None, "pulley_position", "motor_position"],
            setpoints=[0.2, None, 0.1, None],
            lease=0.25,
        ),
    )
    assert request.modes == ("torque", None, "pulley_position", "motor_position")
    assert request.setpoints == (0.2, None, 0.1, None)
    assert request.lease == 0.25


def test_every_verb_has_a_validator_and_empty_verbs_take_no_fields():
    for verb in Verb:
        if verb in (Verb.RELEASE, Verb.STOP, Verb.CLEAR_FAULT):
            assert protocol.parse_request(verb, b"").to_fields() == {}
            assert protocol.parse_request(verb, pack()).to_fields() == {}


def test_replies():
    assert protocol.ok_reply(request=3) == {"ok": True, "request": 3}
    err = protocol.error_reply(Code.WRONG_PHASE, "not now")
    assert err == {"ok": False, "error": {"code": "wrong_phase", "message": "not now"}}


@pytest.mark.parametrize(
    ("spec", "inside", "outside"),
    [(RATIO, [0.01, 2.0], [0.0, 2.01]), (TORQUE, [0.05, 1.0], [0.0, 1.01]),
     (DISTAL_ANGLE, [0.0, math.pi / 2], [-0.01, 1.58])],
)  # fmt: skip
def test_wire_and_domain_accept_the_same_ranges(spec, inside, outside):
    """One validator per field: the wire parser and the typed request agree at the edges,
    with the same message, and the message shows the range ``info`` and the docs show."""
    for value in inside:
        wire = protocol.parse_request("grasp", pack(**{spec.name: value}))
        assert getattr(wire, spec.name) == value
        assert getattr(GraspRequest(**{spec.name: value}), spec.name) == value
    for value in outside:
        with pytest.raises(RequestRejected) as wire:
            protocol.parse_request("grasp", pack(**{spec.name: value}))
        with pytest.raises(RequestRejected) as domain:
            GraspRequest(**{spec.name: value})
        assert wire.value.code == domain.value.code == Code.OUT_OF_RANGE
        assert wire.value.message == domain.value.message
        assert spec.interval in wire.value.message


def test_a_boolean_is_not_a_version_and_refusals_never_echo_huge_inputs():
    assert rejected("grasp", msgpack.packb({"v": True})) == Code.BAD_VERSION
    huge = "x" * 1_000_000
    for payload in (pack(type=huge), pack(**{huge: 1}), pack(controller=huge)):
        with pytest.raises(RequestRejected) as err:
            protocol.parse_request("grasp", payload)
        assert len(err.value.message) < 200, len(err.value.message)
    with pytest.raises(RequestRejected) as err:
        protocol.parse_request("reset", pack(object={huge: 1}))
    assert len(err.value.message) < 200


def test_the_docs_show_the_ranges_the_validators_apply():
    from pathlib import Path

    from seagrip.controllers.vocabulary import REQUEST_FIELDS, SETPOINTS

    doc = (Path(__file__).resolve().parents[1] / "docs" / "protocol.md").read_text()
    for spec in [*REQUEST_FIELDS.values(), *SETPOINTS.values()]:
        assert spec.interval in doc, spec


def test_every_verb_builds_its_typed_request():
    for verb in Verb:
        fields = {Verb.SEA: {"setpoints": [None] * 4}, Verb.MOVE: {"aperture": 0.05}}.get(verb, {})
        request = request_from_fields(verb, fields)
        assert isinstance(request, Request) and request.verb is verb


def test_protocol_module_imports_only_stdlib_and_msgpack():
    code = (
        "import sys; base = set(sys.modules); import seagrip.clients.protocol; "
        "new = {m.split('.')[0] for m in set(sys.modules) - base}; "
        "print(sorted(new - set(sys.stdlib_module_names) - {'msgpack', 'seagrip', "
        "'cython_runtime'} - {m for m in new if m.startswith('_cython')}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
