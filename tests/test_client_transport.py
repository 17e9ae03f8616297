"""The one zenoh config builder (:func:`seagrip.clients.transport.zenoh_config`), used by the
client, the daemon and the tools: what it sets, the errors that name the argument, and a real
peer + client pair built by it talking over loopback."""

from __future__ import annotations

import json
import queue

import pytest
import zenoh

from seagrip.clients.errors import ConfigError
from seagrip.clients.launch import free_port
from seagrip.clients.transport import zenoh_config


def get(conf: zenoh.Config, key: str):
    return json.loads(conf.get_json(key))


def test_explicit_endpoints_no_multicast_scouting():
    conf = zenoh_config(mode="peer", listen="tcp/127.0.0.1:7000", shared_memory=True)
    assert get(conf, "mode") == "peer"
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7000"]
    assert get(conf, "connect/endpoints") == []
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "transport/shared_memory/enabled") is True
    client = zenoh_config(connect=["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"], user="u", password="p")
    assert get(client, "mode") == "client"
    assert get(client, "connect/endpoints") == ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"]
    assert get(client, "transport/shared_memory/enabled") is False
    assert get(client, "transport/auth/usrpwd")["user"] == "u"


def test_a_config_file_is_the_base_and_the_arguments_win(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "router", listen: { endpoints: ["tcp/127.0.0.1:9"] } }')
    conf = zenoh_config(mode="peer", config_file=path, listen=["tcp/127.0.0.1:8"])
    assert get(conf, "mode") == "peer"
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:8"]
    kept = zenoh_config(mode="peer", config_file=str(path))
    assert get(kept, "listen/endpoints") == ["tcp/127.0.0.1:9"]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mode": "broker"}, "mode"),
        ({"connect": "localhost"}, "connect"),
        ({"listen": ["tcp/127.0.0.1:1", 7447]}, "listen"),
        ({"connect": "nonsense"}, "connect"),
        ({"config_file": "/nonexistent/zenoh.json5"}, "config_file"),
    ],
)
def test_errors_name_the_argument(kwargs, field):
    with pytest.raises(ConfigError) as err:
        zenoh_config(**kwargs)
    assert err.value.field == field
    assert " at /" not in str(err.value)  # no Rust source locations


def test_a_bad_config_file_is_a_config_error(tmp_path):
    path = tmp_path / "bad.json5"
    path.write_text('{ mode: "peer", bogus')
    with pytest.raises(ConfigError) as err:
        zenoh_config(config_file=path)
    assert err.value.field == "config_file" and str(path) in str(err.value)


def test_a_peer_and_a_client_built_by_it_talk_over_loopback():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    got: queue.SimpleQueue = queue.SimpleQueue()
    with zenoh.open(zenoh_config(mode="peer", listen=endpoint)) as peer:
        peer.declare_subscriber("seagrip/test/transport", lambda s: got.put(s.payload.to_bytes()))
        with zenoh.open(zenoh_config(connect=endpoint)) as client:
            for _ in range(50):  # until the subscription has reached the client
                client.put("seagrip/test/transport", b"hello")
                try:
                    assert got.get(timeout=0.1) == b"hello"
                    break
                except queue.Empty:
                    continue
            else:
                pytest.fail("the client's put never reached the peer")
