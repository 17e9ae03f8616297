"""Nobody forges the daemon (deploy/zenoh-acl.json5): a real seagripd, real sessions on loopback.

An authenticated observer (or operator) session puts fake state and fake events, declares a fake
liveliness token and impostor queryables on ``seagrip/<id>/cmd/**`` and ``info``: another
client never receives any of it and only the daemon answers queries. Observers still watch and
query info; operators still command.
"""

from __future__ import annotations

import queue
import time

import msgpack
import zenoh
from helpers import acl_config, deployed_daemon

from seagrip.clients import Gripper
from seagrip.clients.client import client_config
from seagrip.clients.launch import DaemonProcess

FORGED_STATE = {"v": 1, "seq": -42, "t": 0.0, "phase": "forged", "controller": "forged"}
FORGED_EVENT = {"v": 1, "t": 0.0, "seq": -42, "kind": "grasp_done", "outcome": "holding"}
FORGED_REPLY = {"v": 1, "ok": True, "forged": True}


def _session(d: DaemonProcess, user: str, password: str) -> zenoh.Session:
    return zenoh.open(client_config(d.endpoint, user=user, password=password))


def _impostor(session: zenoh.Session, gid: str) -> list:
    """Queryables on the daemon's keys that answer with a forged reply."""

    def answer(query: zenoh.Query) -> None:
        query.reply(query.key_expr, msgpack.packb(FORGED_REPLY))

    return [
        session.declare_queryable(f"seagrip/{gid}/cmd/**", answer),
        session.declare_queryable(f"seagrip/{gid}/info", answer),
    ]


def _replies(session: zenoh.Session, selector: str, payload: bytes | None = None) -> list[dict]:
    return [
        msgpack.unpackb(r.ok.payload.to_bytes())
        for r in session.get(
            selector,
            payload=payload,
            timeout=2.0,
            consolidation=zenoh.ConsolidationMode.NONE,  # every reply, not one per key
        )
        if r.ok is not None
    ]


def test_nobody_but_the_daemon_publishes_or_answers(tmp_path):
    config = acl_config(tmp_path)
    obs = {"user": "observer", "password": "obs-secret"}
    op = {"user": "operator", "password": "op-secret"}
    with deployed_daemon("--zenoh-config", str(config), gripper_id="forge", **op) as d:
        gid = d.gripper_id
        got: queue.SimpleQueue = queue.SimpleQueue()
        with (
            _session(d, **op) as listener,
            _session(d, **obs) as observer,
            _session(d, **op) as rogue_operator,
        ):
            for suffix in ("state", "event", "stats"):
                listener.declare_subscriber(
                    f"seagrip/{gid}/{suffix}",
                    lambda s, k=suffix: got.put((k, msgpack.unpackb(s.payload.to_bytes()))),
                )
            impostors = _impostor(observer, gid) + _impostor(rogue_operator, gid)
            token = observer.liveliness().declare_token("seagrip/fake/alive")
            pub_state = observer.declare_publisher(f"seagrip/{gid}/state")
            time.sleep(0.3)  # declarations propagated (or refused)
            for forger in (observer, rogue_operator):
                for _ in range(20):
                    pub_state.put(msgpack.packb(FORGED_STATE))
                    forger.put(f"seagrip/{gid}/state", msgpack.packb(FORGED_STATE))
                    forger.put(f"seagrip/{gid}/event", msgpack.packb(FORGED_EVENT))
                    forger.put(f"seagrip/{gid}/stats", msgpack.packb(FORGED_STATE))
                    forger.delete(f"seagrip/{gid}/state")
                    time.sleep(0.005)

            # only the daemon answers: one reply each, never the impostors'
            stop = _replies(listener, f"seagrip/{gid}/cmd/stop", msgpack.packb({"v": 1}))
            assert stop and all("forged" not in r for r in stop), stop
            assert len(stop) == 1 and stop[0]["ok"] is True
            info = _replies(listener, f"seagrip/{gid}/info")
            assert len(info) == 1 and info[0]["driver"] == "sim", info
            alive = [
                str(r.ok.key_expr) for r in listener.liveliness().get("seagrip/*/alive") if r.ok
            ]
            assert alive == [f"seagrip/{gid}/alive"], alive
            time.sleep(0.3)

            seen = []
            while not got.empty():
                seen.append(got.get_nowait())
            kinds = {k for k, _ in seen}
            assert "state" in kinds  # the daemon's state arrives
            forged = [
                (k, m)
                for k, m in seen
                if m.get("seq") == -42
                or m.get("phase") == "forged"
                or m.get("kind") == "grasp_done"
            ]
            assert forged == []
            assert all(m.get("seq", 0) >= 0 for _, m in seen)
            for q in impostors:
                q.undeclare()
            token.undeclare()

        # observers still watch and query info (cannot command); operators command
        with Gripper(gid, connect=d.endpoint, timeout=2.0, **obs) as watcher:
            assert watcher.state(timeout=3.0)["seq"] >= 0
            assert watcher.info()["driver"] == "sim"
        with Gripper(gid, connect=d.endpoint, timeout=2.0, **op) as operator:
            operator.wait_state(lambda s: s["phase"] == "stopped", timeout=2.0)
            assert operator.clear_fault()["ok"] is True
            assert operator.set_sea(["torque"] * 4, [0.05] * 4, lease=0.2)["ok"] is True
