"""``seagrip foxglove`` against a real seagripd, seen by a WebSocket client that speaks the
Foxglove protocol (subprotocol ``foxglove.sdk.v1``, written here with ``websockets``).

Every channel is decoded with the schema the server advertises, checked against the foxglove SDK's
own: the ``foxglove.SceneUpdate`` and ``foxglove.Log`` channels with the SDK's protobuf
descriptors (``foxglove.messages.*.get_schema()``, decoded by protobuf itself), the JSON channels
validated against their JSON schemas. A scene message arrives within 3 s of subscribing; in the
sim it shows the object, marked as ground truth. With ``--allow-commands`` the services reach the
daemon with an operator's credentials, and not with an observer's (the shipped ACL config).
"""

from __future__ import annotations

import asyncio
import base64
import functools
import json
import struct
import subprocess
import sys
import time

import pytest

foxglove = pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")
jsonschema = pytest.importorskip("jsonschema")
descriptor_pool = pytest.importorskip("google.protobuf.descriptor_pool")

from google.protobuf import descriptor_pb2, message_factory  # noqa: E402
from helpers import acl_config, deployed_daemon  # noqa: E402

from seagrip.clients import Gripper  # noqa: E402
from seagrip.clients.launch import DaemonProcess, free_port  # noqa: E402

MESSAGE_DATA, SERVICE_REQUEST, SERVICE_RESPONSE = 0x01, 0x02, 0x03
SEAGRIP = [sys.executable, "-m", "seagrip.clients.cli"]


@functools.cache
def protobuf_class(schema_name: str, descriptor_set: bytes):
    """The protobuf message class of ``schema_name`` from a FileDescriptorSet (built once per
    schema: the client keeps up with the stream)."""
    files = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


class FoxgloveClient:
    """The client side of the Foxglove WebSocket protocol, just enough for these tests."""

    def __init__(self, ws):
        self.ws = ws
        self.channels: dict[str, dict] = {}
        self.services: dict[str, dict] = {}
        self.subscribed: dict[int, dict] = {}

    @classmethod
    async def connect(cls, url: str) -> FoxgloveClient:
        for _ in range(150):  # the bridge starts its server once it found the daemon
            try:
                ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"])
                break
            except OSError:
                await asyncio.sleep(0.1)
        else:
            raise AssertionError(f"nothing listens on {url}")
        assert ws.subprotocol == "foxglove.sdk.v1"
        return cls(ws)

    async def advertised(self, topics: set[str], services: set[str] = frozenset()) -> None:
        while not (topics <= set(self.channels) and services <= set(self.services)):
            message = json.loads(await asyncio.wait_for(self.ws.recv(), 10))
            if message["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in message["channels"]})
            elif message["op"] == "advertiseServices":
                self.services.update({s["name"]: s for s in message["services"]})

    async def subscribe(self, topics: list[str]) -> None:
        subs = [{"id": i, "channelId": self.channels[t]["id"]} for i, t in enumerate(topics)]
        self.subscribed = {s["id"]: self.channels[t] for s, t in zip(subs, topics, strict=True)}
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def messages(self, timeout: float = 10.0):
        """(channel, log time [ns], payload) of each message, until ``timeout`` [s]."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            frame = await asyncio.wait_for(self.ws.recv(), end - time.monotonic())
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub, log_ns = struct.unpack_from("<IQ", frame, 1)
                yield self.subscribed[sub], log_ns, frame[13:]

    async def call(self, name: str, request: dict, call_id: int) -> tuple[bool, dict | str]:
        """Call service ``name``: (True, the reply) or (False, the failure message)."""
        service = self.services[name]
        encoding = b"json"
        head = struct.pack("<BIII", SERVICE_REQUEST, service["id"], call_id, len(encoding))
        await self.ws.send(head + encoding + json.dumps(request).encode())
        while True:
            frame = await asyncio.wait_for(self.ws.recv(), 15)
            if isinstance(frame, bytes) and frame[0] == SERVICE_RESPONSE:
                _, got, n = struct.unpack_from("<III", frame, 1)
                if got == call_id:
                    return True, json.loads(frame[13 + n :])
            elif isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "serviceCallFailure" and message["callId"] == call_id:
                    return False, message["message"]


@functools.cache
def json_validator(schema: str):
    """A validator of the JSON schema ``schema`` (checked to be one, once)."""
    loaded = json.loads(schema)
    validator = jsonschema.validators.validator_for(loaded)
    validator.check_schema(loaded)
    return validator(loaded)


def decode(channel: dict, payload: bytes):
    """A message decoded with the schema its channel advertises."""
    if channel["encoding"] == "json":
        message = json.loads(payload)
        json_validator(channel["schema"]).validate(message)
        return message
    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
    advertised = base64.b64decode(channel["schema"])
    sdk = getattr(foxglove.messages, channel["schemaName"].split(".")[-1]).get_schema()
    assert (sdk.name, sdk.encoding, bytes(sdk.data)) == (
        channel["schemaName"],
        "protobuf",
        advertised,
    )
    return protobuf_class(channel["schemaName"], advertised).FromString(payload)


def start_bridge(d: DaemonProcess, port: int, *extra: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [*SEAGRIP, "foxglove", "--connect", d.endpoint, "--id", d.gripper_id,
         "--port", str(port), "--seconds", "60", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kwargs,
    )  # fmt: skip


def stop_bridge(bridge: subprocess.Popen) -> str:
    bridge.terminate()
    out, _ = bridge.communicate(timeout=10)
    assert bridge.returncode == 0, out
    return out


def test_every_channel_decodes_and_the_scene_shows_the_hand_and_the_object(daemon):
    d = daemon
    port = free_port()
    bridge = start_bridge(d, port)
    try:
        seen = asyncio.run(_watch_every_channel(f"ws://127.0.0.1:{port}", d))
    finally:
        out = stop_bridge(bridge)
    assert "foxglove: stopped, ws://127.0.0.1:" in out and "scene" in out
    kinds = {name.rsplit("/", 1)[-1]: message for name, message in seen.items()}
    assert set(kinds) == {"state", "event", "stats", "scene", "log"}
    state = kinds["state"]
    assert {"aperture", "grip_force", "grasped", "q", "tau", "fingertips"} <= set(state)
    scene = kinds["scene"]
    hand = next(e for e in scene.entities if e.id == "hand")
    assert hand.frame_id == "palm" and len(hand.cubes) == 5 and len(hand.cylinders) == 6
    obj = next(e for e in scene.entities if e.id == "object")
    assert {kv.key: kv.value for kv in obj.metadata}["ground_truth"] == "true"
    assert len(obj.cylinders) == 1 and obj.cylinders[0].size.x == pytest.approx(0.067, abs=0.01)
    assert "(sim ground truth)" in obj.texts[0].text
    log = kinds["log"]
    assert log.name == f"seagrip/{d.gripper_id}" and log.message and log.level in (1, 2, 3, 4)


async def _watch_every_channel(url: str, d: DaemonProcess) -> dict:
    client = await FoxgloveClient.connect(url)
    async with client.ws:
        prefix = f"/seagrip/{d.gripper_id}"
        topics = [f"{prefix}/{kind}" for kind in ("state", "event", "stats", "scene", "log")]
        await client.advertised(set(topics))
        state_schema = json.loads(client.channels[f"{prefix}/state"]["schema"])
        assert {"aperture", "grip_force", "grasped", "q", "tau"} <= set(state_schema["properties"])
        assert json.loads(client.channels[f"{prefix}/stats"]["schema"])["properties"]
        subscribed = time.monotonic()
        await client.subscribe(topics)
        seen: dict[str, object] = {}
        poke: asyncio.Task | None = None  # an event: e-stop and clear it (beside the stream)
        async for channel, log_ns, payload in client.messages(timeout=20.0):
            assert log_ns > 1_600_000_000 * 10**9
            message = decode(channel, payload)
            if channel["topic"].endswith("/scene") and "scene" not in str(list(seen)):
                assert time.monotonic() - subscribed < 3.0  # a scene within 3 s of subscribing
                if not any(e.id == "object" for e in message.entities):
                    continue  # the first object pose is on its way
            seen.setdefault(channel["topic"], message)
            if poke is None and len(seen) >= 2:
                poke = asyncio.create_task(asyncio.to_thread(_stop_and_clear, d))
            if len(seen) == len(topics):
                await poke
                return seen
    raise AssertionError(f"only {sorted(seen)} within 20 s")


def _stop_and_clear(d: DaemonProcess) -> None:
    with d.gripper() as g:
        g.stop()
        g.clear_fault()


def test_the_state_goes_out_at_50_hz_by_default(daemon):
    port = free_port()
    bridge = start_bridge(daemon, port)
    try:
        count = asyncio.run(_count_states(f"ws://127.0.0.1:{port}", daemon.gripper_id))
    finally:
        stop_bridge(bridge)
    assert 40 <= count <= 120, count  # 2 s at 50 Hz (100), not the daemon's 500 Hz (1000)


async def _count_states(url: str, gripper_id: str) -> int:
    client = await FoxgloveClient.connect(url)
    async with client.ws:
        await client.advertised({f"/seagrip/{gripper_id}/state"})
        await client.subscribe([f"/seagrip/{gripper_id}/state"])
        start, count = None, 0
        async for _, _, _ in client.messages(timeout=10.0):
            now = time.monotonic()
            start = start or now
            if now - start >= 2.0:
                return count
            count += 1
    return count


def test_commands_are_services_with_operator_credentials_only(tmp_path):
    config = acl_config(tmp_path)
    (tmp_path / "op").write_text("op-secret\n")
    (tmp_path / "obs").write_text("obs-secret\n")
    with deployed_daemon(
        "--zenoh-config", str(config), gripper_id="fox", user="operator", password="op-secret"
    ) as d:
        port, watch_port = free_port(), free_port()
        operator = start_bridge(
            d, port, "--allow-commands", "--user", "operator", "--password-file",
            str(tmp_path / "op"), "--timeout", "1",
        )  # fmt: skip
        observer = start_bridge(
            d, watch_port, "--allow-commands", "--user", "observer", "--password-file",
            str(tmp_path / "obs"), "--timeout", "1",
        )  # fmt: skip
        try:
            ok, denied = asyncio.run(
                _call_services(f"ws://127.0.0.1:{port}", f"ws://127.0.0.1:{watch_port}", d)
            )
        finally:
            stop_bridge(operator)
            stop_bridge(observer)
    assert ok["stop"][0] and ok["stop"][1]["phase"] == "stopped"
    assert ok["clear_fault"][0] and ok["clear_fault"][1]["phase"] == "idle"
    assert ok["bad grasp"] == (False, ok["bad grasp"][1]) and "ratio" in ok["bad grasp"][1]
    assert denied[0] is False and "stop" in denied[1]


async def _call_services(url: str, observer_url: str, d: DaemonProcess):
    names = {f"/seagrip/fox/{verb}" for verb in ("grasp", "release", "stop", "clear_fault")}
    client = await FoxgloveClient.connect(url)
    results = {}
    async with client.ws:
        await client.advertised({"/seagrip/fox/state"}, names)
        assert json.loads(client.services["/seagrip/fox/grasp"]["request"]["schema"])
        results["stop"] = await client.call("/seagrip/fox/stop", {}, 1)
        with Gripper("fox", connect=d.endpoint, user="operator", password="op-secret") as g:
            g.wait_phase("stopped", timeout=2.0)
        results["clear_fault"] = await client.call("/seagrip/fox/clear_fault", {}, 2)
        results["bad grasp"] = await client.call("/seagrip/fox/grasp", {"ratio": 7}, 3)
    watcher = await FoxgloveClient.connect(observer_url)
    async with watcher.ws:
        await watcher.advertised({"/seagrip/fox/state"}, names)
        denied = await watcher.call("/seagrip/fox/stop", {}, 4)
    return results, denied
