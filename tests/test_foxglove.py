"""``seagrip foxglove``: a WebSocket client speaking the Foxglove protocol (subprotocol
``foxglove.sdk.v1``, written here with ``websockets``) subscribes to the live state."""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import sys

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from seagrip.clients.launch import DaemonProcess, free_port  # noqa: E402

MESSAGE_DATA = 0x01  # binary opcode: uint32 subscription id, uint64 log time [ns], payload


async def _first_state(url: str) -> tuple[dict, dict]:
    for _ in range(100):  # the bridge starts its server once it found the daemon
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"])
            break
        except OSError:
            await asyncio.sleep(0.1)
    else:
        raise AssertionError(f"nothing listens on {url}")
    async with ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        channels: dict[str, dict] = {}
        server_info = None
        while "/seagrip/gripper/state" not in channels:
            message = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if message["op"] == "serverInfo":
                server_info = message
            elif message["op"] == "advertise":
                channels.update({c["topic"]: c for c in message["channels"]})
        state_channel = channels["/seagrip/gripper/state"]
        subscription = {"id": 7, "channelId": state_channel["id"]}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [subscription]}))
        while True:
            frame = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
                assert sub_id == 7 and log_ns > 1_600_000_000 * 10**9
                return json.loads(frame[13:]), {"server": server_info, "channel": state_channel}


def test_foxglove_bridge_serves_the_state(tmp_path):
    with DaemonProcess("--log-level", "WARNING") as d:
        port = free_port()
        bridge = subprocess.Popen(
            [sys.executable, "-m", "seagrip.clients.cli", "foxglove", "--connect", d.endpoint,
             "--port", str(port), "--seconds", "30"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        )  # fmt: skip
        try:
            state, meta = asyncio.run(_first_state(f"ws://127.0.0.1:{port}"))
        finally:
            bridge.terminate()
            out, _ = bridge.communicate(timeout=10)
    assert bridge.returncode == 0, out
    assert {"seq", "q", "tau", "phase"} <= set(state) and len(state["q"]) == 4
    assert meta["channel"]["encoding"] == "json"
    assert meta["channel"]["schemaEncoding"] == "jsonschema"
