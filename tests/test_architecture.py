"""The layering of DESIGN.md, checked: parties free of MuJoCo, no import cycles."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "handoverkit"

PARTY_SIDE = (
    "handoverkit.controllers",
    "handoverkit.control",
    "handoverkit.estimation",
    "handoverkit.motion",
    "handoverkit.mechanics",
    "handoverkit.human",
    "handoverkit.hands",
    "handoverkit.objects",
    "handoverkit.party",
    "handoverkit.perception",
    "handoverkit.hardware",
)
"""What a party (a controller, the simulated person) may use, and the real-robot backends
that run one (``hardware``): none of it needs the simulator."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, name: str) -> set[str]:
    """Every handoverkit module ``path`` imports, lazy imports included (not TYPE_CHECKING)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("handoverkit"))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            if base.startswith("handoverkit"):
                found.add(base)
                found.update(f"{base}.{a.name}" for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in SRC.rglob("*.py")}
    return {
        name: {m for m in _imports(path, name) if m in files and m != name}
        for name, path in files.items()
    }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def _package_of(module: str) -> str:
    """``handoverkit.sim.world`` -> ``handoverkit.sim``; a top-level module is its own node."""
    parts = module.split(".")
    return ".".join(parts[:2])


def test_no_import_cycles_between_modules():
    assert _cycles(_graph()) == []


def test_no_import_cycles_between_packages():
    packages: dict[str, set[str]] = {}
    for module, deps in _graph().items():
        node = _package_of(module)
        packages.setdefault(node, set()).update(
            _package_of(d) for d in deps if _package_of(d) != node
        )
    packages.pop("handoverkit", None)  # the package's __init__ re-exports (imports nothing back)
    for deps in packages.values():
        deps.discard("handoverkit")
    assert _cycles(packages) == []


def test_the_walker_finds_a_cycle_when_there_is_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("module", PARTY_SIDE)
def test_party_side_never_imports_the_simulator(module):
    """Nothing a party uses may need MuJoCo or ``sim/``: the same step runs on a real robot."""
    deps: set[str] = set()
    graph = _graph()
    todo = [m for m in graph if m == module or m.startswith(module + ".")]
    assert todo, module
    while todo:
        m = todo.pop()
        if m in deps:
            continue
        deps.add(m)
        todo.extend(graph.get(m, ()))
    assert not any(d.startswith("handoverkit.sim") for d in deps), sorted(
        d for d in deps if d.startswith("handoverkit.sim")
    )


def test_importing_the_party_side_does_not_load_mujoco():
    code = (
        "import sys\n"
        f"import {', '.join(PARTY_SIDE)}\n"
        "import handoverkit.controllers.threshold, handoverkit.human.behaviour\n"
        "bad = sorted(m for m in sys.modules if m == 'mujoco' or m.startswith('handoverkit.sim'))\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
