"""The client runs on zenoh, msgpack and the stdlib vocabulary of the domain: no numpy, daemon,
drivers, sim or mujoco (checked twice: by the modules it loads, and with numpy unimportable)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

BLOCK_NUMPY = """
import sys
class _Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("numpy", "mujoco"):
            raise ImportError(f"{name} is blocked in this test")
        return None
sys.meta_path.insert(0, _Blocked())
"""

CHECK = """
import json, sys
baseline = set(sys.modules)
import seagrip.clients.errors
errors_pulls = [m for m in ("zenoh", "msgpack", "numpy") if m in sys.modules]
from seagrip.clients import Gripper
import seagrip.clients.client_cli
from seagrip.clients.client import client_config
from seagrip.clients.errors import RequestRejected
from seagrip.controllers.vocabulary import GraspRequest
client_config("tcp/127.0.0.1:7447")  # builds a zenoh config too
try:
    GraspRequest(ratio=9.0)  # the domain's validators run without numpy
except RequestRejected as exc:
    rejected = exc.code
new = set(sys.modules) - baseline
tops = {m.split(".")[0] for m in new}
third_party = sorted(t for t in tops - set(sys.stdlib_module_names) - {"cython_runtime"}
                     if not t.startswith("_cython"))
seagrip_modules = sorted(m for m in new if m.startswith("seagrip."))
print(json.dumps({"third_party": third_party, "seagrip": seagrip_modules,
                  "gripper": Gripper.__module__, "rejected": rejected,
                  "errors_pulls": errors_pulls}))
"""

DOMAIN_MODULES = {
    "seagrip.controllers",
    "seagrip.controllers.vocabulary",
    "seagrip.controllers.errors",
}


def _run(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def imported() -> dict:
    """What a fresh interpreter loads for the client (one run for the tests that read it)."""
    return _run(CHECK)


def test_client_imports_only_zenoh_msgpack_and_the_vocabulary(imported):
    result = imported
    assert set(result["third_party"]) <= {"seagrip", "zenoh", "msgpack"}, result["third_party"]
    assert {"zenoh", "msgpack"} <= set(result["third_party"])
    for module in result["seagrip"]:
        assert module.startswith("seagrip.clients") or module in DOMAIN_MODULES, module
    assert result["gripper"] == "seagrip.clients.client"
    assert result["rejected"] == "out_of_range"


def test_client_works_with_numpy_blocked():
    result = _run(BLOCK_NUMPY + CHECK)
    assert "numpy" not in result["third_party"]
    assert result["rejected"] == "out_of_range"


def test_errors_module_does_not_pull_in_zenoh(imported):
    """Imported first in that fresh interpreter, the errors module loads none of them."""
    assert imported["errors_pulls"] == []
