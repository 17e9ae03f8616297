"""``docs/foxglove-layout.json`` names only topics ``seagrip foxglove`` serves and fields their
schemas have, and its layout tree places every panel it configures."""

from __future__ import annotations

import json
import re
from pathlib import Path

from seagrip.clients.recording import SCHEMAS, topic

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"
TOPICS = {topic("gripper", kind) for kind in ("state", "event", "stats", "scene", "log")}


def _strings(node):
    if isinstance(node, dict):
        for key, value in node.items():
            yield key
            yield from _strings(value)
    elif isinstance(node, list):
        for value in node:
            yield from _strings(value)
    elif isinstance(node, str):
        yield node


def _panels(tree) -> set[str]:
    if isinstance(tree, str):
        return {tree}
    return _panels(tree["first"]) | _panels(tree["second"])


def test_the_layout_names_what_the_bridge_serves():
    layout = json.loads(LAYOUT.read_text())
    assert _panels(layout["layout"]) == set(layout["configById"])
    named = [s for s in _strings(layout["configById"]) if s.startswith("/seagrip/")]
    assert named and {re.split(r"[.\[]", s)[0] for s in named} <= TOPICS
    for path in named:
        name, _, field = path.partition(".")
        if field:
            kind = name.rsplit("/", 1)[-1]
            assert re.split(r"\[", field)[0] in SCHEMAS[kind]["properties"], path
    three_d = next(v for k, v in layout["configById"].items() if k.startswith("3D!"))
    assert three_d["followTf"] == "palm" and topic("gripper", "scene") in three_d["topics"]
    assert any(k.startswith("RosOut!") for k in layout["configById"])  # the Log panel
