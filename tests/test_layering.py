"""The architecture's arrows and the absence of import cycles, read from every source file.

An edge ``a -> b`` is any way module ``a`` reaches module ``b``: an ``import`` anywhere in the
file (inside functions too, relative ones resolved), or a string that names ``b``
(``"seagrip.x.y"`` or an entry point ``"seagrip.x.y:attr"``: what ``importlib``, a command
table, a driver registry or ``python -m`` load).

Arrows: clients.protocol -> controllers (vocabulary only); drivers -> controllers;
sim -> controllers, drivers; daemon -> controllers, drivers, clients.protocol/transport/recording.
Nothing imports the daemon; drivers import neither sim, clients nor the daemon; sim imports
neither clients nor the daemon. The module graph has no cycle.
"""

from __future__ import annotations

import ast
import re
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("controllers", "drivers", "sim", "daemon", "clients")
STDLIB = set(sys.stdlib_module_names)
MODULE_STRING = re.compile(r"(seagrip(?:\.\w+)+)(?::\w+)?")

# Named edges that are not imports: the launcher starts seagripd as a separate process.
PROCESS_STARTS = {("seagrip.clients.launch", "seagrip.daemon.main")}
# The one command table of ``seagrip``: commands whose code lives in sim/ and drivers/, named
# as strings and imported only when such a command runs.
COMMAND_TABLE = "seagrip.clients.cli"


def module_of(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["seagrip", *parts])


def resolve(dotted: str, root: Path = ROOT) -> str | None:
    """The longest prefix of ``dotted`` that is a seagrip module or package (None: not ours)."""
    parts = dotted.split(".")
    if parts[0] != "seagrip":
        return None
    while len(parts) >= 2:
        path = root.joinpath(*parts[1:])
        if path.with_suffix(".py").is_file() or (path / "__init__.py").is_file():
            return ".".join(parts)
        parts.pop()
    return None


def edges(path: Path, root: Path = ROOT) -> dict[str, str]:
    """{module reached: "import" | "named"} for the source file ``path``; third-party and stdlib
    modules are keyed by their top-level name."""
    package = module_of(path, root).split(".")
    if path.name != "__init__.py":
        package.pop()
    out: dict[str, str] = {}

    def add(name: str, kind: str) -> None:
        target = resolve(name, root) if name.startswith("seagrip.") else name.split(".")[0]
        if target and target != module_of(path, root):
            out.setdefault(target, kind)

    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, "import")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            for alias in node.names:  # ``from pkg import module`` reaches the module
                sub = f"{name}.{alias.name}"
                add(sub if resolve(sub, root) == sub else name, "import")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            found = MODULE_STRING.fullmatch(node.value.strip())
            if found:
                add(found.group(1), "named")
    return out


@cache
def graph(root: Path = ROOT) -> dict[str, dict[str, str]]:
    """Every module of the five packages -> its edges."""
    return {
        module_of(path, root): edges(path, root)
        for folder in PACKAGES
        for path in sorted((root / folder).rglob("*.py"))
    }


@cache
def edges_of_the_test_files() -> dict[Path, dict[str, str]]:
    """Every file of tests/ -> its edges (read once for the tests below that look at them)."""
    return {path: edges(path) for path in sorted((ROOT / "tests").glob("*.py"))}


def cycles(modules: dict[str, dict[str, str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in modules:
        if start in index:
            continue
        work = [(start, iter(modules[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next((c for c in children if c in modules), None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(modules[child])))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def layer(module: str) -> str:
    return module.split(".")[1] if module.startswith("seagrip.") else module


def arrows(src: str, forbidden: tuple[str, ...]) -> list[str]:
    """``src``'s modules' edges into ``forbidden`` (package or module prefixes)."""
    return sorted(
        f"{module} -> {target} ({kind})"
        for module, reached in graph().items()
        if layer(module) == src
        for target, kind in reached.items()
        if any(target == f or target.startswith(f + ".") for f in forbidden)
        and (module, target) not in PROCESS_STARTS
    )


def test_the_source_tree_is_where_the_test_looks():
    modules = graph()
    for folder in PACKAGES:
        assert any(layer(m) == folder for m in modules), folder
    assert "seagrip.drivers.mujoco.driver" in modules
    for pair in PROCESS_STARTS:  # no stale exception
        assert pair[1] in modules[pair[0]], pair


def test_the_module_graph_has_no_cycle():
    assert cycles(graph()) == []


def test_controllers_are_the_domain_and_import_nothing_outside_it():
    outside = ("seagrip.drivers", "seagrip.sim", "seagrip.daemon", "seagrip.clients")
    io = ("zenoh", "msgpack", "mujoco", "serial", "can")
    assert arrows("controllers", outside + io) == []


def test_drivers_import_neither_sim_clients_nor_the_daemon():
    assert arrows("drivers", ("seagrip.sim", "seagrip.clients", "seagrip.daemon")) == []


def test_sim_imports_neither_clients_nor_the_daemon():
    assert arrows("sim", ("seagrip.clients", "seagrip.daemon")) == []


@pytest.mark.parametrize("folder", ["controllers", "drivers", "sim", "clients"])
def test_nothing_imports_the_daemon(folder):
    assert arrows(folder, ("seagrip.daemon",)) == []


def test_the_daemon_takes_from_clients_only_the_protocol_transport_and_recording_format():
    allowed = {"seagrip.clients.protocol", "seagrip.clients.transport", "seagrip.clients.recording"}
    found = [
        line for line in arrows("daemon", ("seagrip.clients",)) if line.split()[2] not in allowed
    ]
    assert found == []


def test_the_client_uses_only_the_vocabulary_of_the_domain():
    domain = {"seagrip.controllers", "seagrip.controllers.vocabulary", "seagrip.controllers.errors"}

    def allowed(module: str, target: str, kind: str) -> bool:
        if target.startswith("seagrip.controllers"):
            return target in domain
        if target.startswith(("seagrip.drivers", "seagrip.sim")):
            return module == COMMAND_TABLE and kind == "named"
        if target.startswith("seagrip.daemon"):
            return (module, target) in PROCESS_STARTS
        return target not in ("numpy", "mujoco", "serial", "can")

    found = [
        f"{module} -> {target} ({kind})"
        for module, reached in graph().items()
        if layer(module) == "clients"
        for target, kind in reached.items()
        if not allowed(module, target, kind)
    ]
    assert found == []


def test_the_wire_protocol_takes_only_the_vocabulary():
    reached = graph()["seagrip.clients.protocol"]
    assert {t for t in reached if t.startswith("seagrip.")} <= {
        "seagrip.controllers.vocabulary",
        "seagrip.controllers.errors",
    }


@pytest.mark.parametrize("module", ["vocabulary", "errors"])
def test_the_vocabulary_and_the_error_tree_are_stdlib_only(module):
    reached = graph()[f"seagrip.controllers.{module}"]
    assert {t for t in reached if t not in STDLIB} - {"seagrip.controllers.errors"} == set()


def test_benchmarks_do_not_import_the_daemon():
    found = [
        f"{path.name} -> {target}"
        for path in sorted((ROOT / "benchmarks").glob("*.py"))
        for target in edges(path)
        if target.startswith("seagrip.daemon")
    ]
    assert found == []


def test_tests_import_the_daemon_only_in_its_own_unit_tests():
    found = [
        f"{path.name} -> {target}"
        for path, reached in edges_of_the_test_files().items()
        if not path.name.startswith("test_daemon_")
        for target, kind in reached.items()
        if target.startswith("seagrip.daemon") and kind == "import"
    ]
    assert found == []


def test_the_reader_sees_lazy_relative_and_named_modules(tmp_path):
    """The reader itself, on a small tree: a function-level import, a relative one, a module
    named in a string and an entry point are all edges, and a cycle through them is found."""
    for folder in PACKAGES:
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "sim" / "a.py").write_text("def f():\n    from . import b\n")
    (tmp_path / "sim" / "b.py").write_text("from .c import thing\n")
    (tmp_path / "sim" / "c.py").write_text('TABLE = {"x": "seagrip.drivers.d:make"}\n')
    (tmp_path / "drivers" / "d.py").write_text('import importlib\nM = "seagrip.sim.a"\n')
    modules = graph.__wrapped__(tmp_path)
    assert modules["seagrip.sim.a"] == {"seagrip.sim.b": "import"}
    assert modules["seagrip.sim.b"] == {"seagrip.sim.c": "import"}
    assert modules["seagrip.sim.c"] == {"seagrip.drivers.d": "named"}
    assert modules["seagrip.drivers.d"] == {"importlib": "import", "seagrip.sim.a": "named"}
    assert cycles(modules) == [
        ["seagrip.drivers.d", "seagrip.sim.a", "seagrip.sim.b", "seagrip.sim.c"]
    ]


def test_a_reset_with_an_object_table_loads_nothing_of_the_bench():
    """At run time too: the sim driver, reset to a custom object, never imports seagrip.sim."""
    import subprocess

    probe = (
        "import sys\n"
        "from seagrip.controllers.vocabulary import ResetRequest\n"
        "from seagrip.drivers.registry import make_driver\n"
        "d = make_driver('sim', {'object': {'name': 'hex', 'shape': 'prism', 'sides': 6,"
        " 'diameter': 0.05}})\n"
        "with d:\n"
        "    d.reset_scene(ResetRequest(object={'name': 'b', 'shape': 'box', 'size_x': 0.04,"
        " 'size_y': 0.05}), keep_hand=False)\n"
        "    assert d.scene.obj.name == 'b'\n"
        "print(sorted(m for m in sys.modules if m.startswith('seagrip.sim')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "[]", out.stderr


def test_test_modules_do_not_import_each_other():
    """What tests share lives in tests/helpers.py (and conftest.py's fixtures)."""
    found = [
        f"{path.name} -> {name}"
        for path, reached in edges_of_the_test_files().items()
        for name in reached
        if name.startswith("test_")
    ]
    assert found == []
