"""The architecture's arrows, read from the imports of every source file (lazy ones included).

clients.protocol -> controllers (vocabulary only); drivers -> controllers; sim -> controllers,
drivers; daemon -> controllers, drivers, clients. Nothing imports the daemon.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("controllers", "drivers", "sim", "daemon", "clients")
STDLIB = set(sys.stdlib_module_names)


def imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    package = ["seagrip", *path.relative_to(ROOT).parent.parts]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.add(name)
            # ``from pkg import module``: the module is imported too
            out.update(f"{name}.{a.name}" for a in node.names if _is_module(f"{name}.{a.name}"))
    return out


def _is_module(dotted: str) -> bool:
    parts = dotted.split(".")
    if parts[0] != "seagrip" or len(parts) < 3:
        return False
    path = ROOT.joinpath(*parts[1:])
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def sources(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def offending(folder: str, forbidden: tuple[str, ...]) -> list[str]:
    found = []
    for path in sources(folder):
        for name in imports(path):
            if any(name == f or name.startswith(f + ".") for f in forbidden):
                found.append(f"{path.relative_to(ROOT)} imports {name}")
    return sorted(set(found))


def test_the_source_tree_is_where_the_test_looks():
    for folder in PACKAGES:
        assert sources(folder), folder


def test_controllers_are_the_domain_and_import_nothing_outside_it():
    forbidden = (
        "seagrip.drivers",
        "seagrip.sim",
        "seagrip.daemon",
        "seagrip.clients",
        "zenoh",
        "msgpack",
        "mujoco",
        "serial",
        "can",
    )
    assert offending("controllers", forbidden) == []


@pytest.mark.parametrize("folder", ["drivers", "sim"])
def test_drivers_and_sim_import_neither_clients_nor_the_daemon(folder):
    assert offending(folder, ("seagrip.clients", "seagrip.daemon")) == []


@pytest.mark.parametrize("folder", ["controllers", "drivers", "sim", "clients", "benchmarks"])
def test_nothing_imports_the_daemon(folder):
    assert offending(folder, ("seagrip.daemon",)) == []


def test_tests_import_the_daemon_only_in_its_own_unit_tests():
    found = [
        line
        for line in offending("tests", ("seagrip.daemon",))
        if not Path(line.split()[0]).name.startswith("test_daemon_")
    ]
    assert found == []


def test_the_client_uses_only_the_vocabulary_of_the_domain():
    domain = {"seagrip.controllers", "seagrip.controllers.vocabulary", "seagrip.controllers.errors"}

    def allowed(name: str) -> bool:
        if name.startswith("seagrip.controllers"):
            return name in domain
        if name.startswith(("seagrip.drivers", "seagrip.sim", "seagrip.daemon")):
            return False
        return name.split(".")[0] not in ("numpy", "mujoco", "serial", "can")

    found = [
        f"{path.name}: {name}"
        for path in sources("clients")
        for name in imports(path)
        if not allowed(name)
    ]
    assert found == []


@pytest.mark.parametrize("module", ["vocabulary.py", "errors.py"])
def test_the_vocabulary_and_the_error_tree_are_stdlib_only(module):
    names = imports(ROOT / "controllers" / module)
    outside = {n for n in names if n.split(".")[0] not in STDLIB} - {"seagrip.controllers.errors"}
    assert outside == set()


def test_the_import_reader_sees_lazy_and_relative_imports(tmp_path):
    """The reader itself: a function-level import and a relative one are both found."""
    probe = ROOT / "controllers" / "sequencer.py"
    names = imports(probe)
    assert "seagrip.controllers.vocabulary" in names
    assert "seagrip.controllers.mimo" in names
