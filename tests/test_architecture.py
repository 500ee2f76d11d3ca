"""The import graph follows the documented layer order (docs/architecture.md), with no cycles.

Every ``import`` and ``from ... import`` of the package is read from the source (an ast walk,
imports inside functions included: a lazy import is still a dependency). ``if TYPE_CHECKING:``
blocks are annotations only and are skipped.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "synth"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("synth.errors", "synth.status", "synth.version"),
    ("synth.model",),
    ("synth.problem",),
    ("synth.formulations",),
    ("synth.analysis",),
    ("synth.synthesis",),
    ("synth.report",),
    ("synth.studies",),
    ("synth.testing", "synth.bench"),
    ("synth.cli",),
    ("synth",),
)
"""Layers from the bottom up (docs/architecture.md); a module may import only from its own
layer and the layers below it. ``synth`` itself (the package's __init__, the public API)
sits on top."""


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _layer(module: str) -> int:
    best = None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and (
                    best is None or len(p) > best[1]):
                best = (i, len(p))
    if best is None:
        raise AssertionError(f"module {module} is in no layer of LAYERS")
    return best[0]


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and (
        (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING")
        or (isinstance(node.test, ast.Attribute) and node.test.attr == "TYPE_CHECKING"))


def _imports(path: Path, module: str) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                continue
            if isinstance(child, ast.Import):
                out.update(a.name for a in child.names if a.name.startswith("synth"))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - child.level + 1]
                    name = ".".join([*base, child.module] if child.module else base)
                else:
                    name = child.module or ""
                if name.startswith("synth"):
                    out.add(name)
                    for a in child.names:  # "from synth.model import loop" imports a module
                        sub = f"{name}.{a.name}"
                        if (ROOT.parent / Path(*sub.split("."))).with_suffix(".py").exists():
                            out.add(sub)
            visit(child)

    visit(tree)
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the synth modules it imports."""
    graph = {}
    for path in sorted(ROOT.rglob("*.py")):
        mod = _module_name(path)
        graph[mod] = {m for m in _imports(path, mod) if m != mod}
    return graph


def _resolve(name: str, graph: dict[str, set[str]]) -> str:
    while name not in graph and "." in name:
        name = name.rpartition(".")[0]
    return name


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Imports that run against the layer order."""
    bad = []
    for mod, deps in graph.items():
        for dep in deps:
            dep = _resolve(dep, graph)
            if _layer(dep) > _layer(mod):
                bad.append(f"{mod} -> {dep}")
    return sorted(bad)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    edges = {m: {_resolve(d, graph) for d in deps} - {m} for m, deps in graph.items()}
    # the package __init__ files re-export their modules: an edge into a package from its
    # own modules is how Python loads them, not a design dependency
    for m in edges:
        edges[m] = {d for d in edges[m] if not m.startswith(d + ".")}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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

    for v in sorted(edges):
        if v not in index:
            strong(v)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_every_module_is_in_a_layer(graph):
    for mod in graph:
        _layer(mod)


def test_no_import_runs_against_the_layer_order(graph):
    assert upward_imports(graph) == []


def test_no_import_cycles(graph):
    assert cycles(graph) == []


def test_the_checker_sees_a_violation():
    fake = {"synth.model.x": {"synth.analysis.y"}, "synth.analysis.y": {"synth.model.x"}}
    assert upward_imports(fake) == ["synth.model.x -> synth.analysis.y"]
    assert cycles(fake) == [["synth.analysis.y", "synth.model.x"]]
