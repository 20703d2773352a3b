"""The package's import graph: layers that only point down, no circle between subpackages (issue 12).

Layers, lowest first (docs/architecture.md):

0. ``config``, ``resources``, ``errors``: typed YAML loading, package data, the VsdrakeError family;
1. pure math and the cell's description, no pydrake: ``camera``, ``kinematics``, ``vision``, ``maps``,
   ``control``, ``search``, ``analysis``, ``models``;
2. ``systems``: the LeafSystems;
3. ``diagrams``: the builders (each with its parameter dataclass), the simulation;
4. ``scenarios``: definitions, metrics, plots;
5. ``sweeps``, ``cli``, ``api`` and the lazy top-level API (``vsdrake.run``).

A module may import its own layer or a lower one; subpackages of one layer must not import each other in
a circle; layers 0-1 never import pydrake; and imports of vsdrake modules sit at the top of a module (a
function-local import hides the graph), except the lazy top-level API (PEP 562 ``__getattr__``).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vsdrake"

LAYERS = (
    ("config", "bounds", "resources", "errors", "plain", "progress", "jit"),
    ("camera", "kinematics", "vision", "maps", "control", "search", "analysis", "models"),
    ("systems",),
    ("diagrams",),
    ("scenarios",),
    ("sweeps", "cli", "api", "__main__", "__init__"),
)
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}
NO_PYDRAKE = set(LAYERS[0] + LAYERS[1])
#: Modules whose function-local vsdrake imports are the point (lazy API).
LAZY = {"vsdrake/__init__.py"}


def _unit(module: str) -> str:
    """The layer unit of a dotted vsdrake module name: its subpackage, or the top-level module."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports():
    """[(file, line, importing unit, imported module, at top level?)] for every vsdrake / pydrake import."""
    rows = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).as_posix()
        if "/_data/" in rel:
            continue
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        unit = _unit(".".join(parts))
        tree = ast.parse(path.read_text(), filename=rel)
        top = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                if name.split(".")[0] in ("vsdrake", "pydrake"):
                    rows.append((rel, node.lineno, unit, name, id(node) in top))
    return rows


IMPORTS = _imports()


def test_every_subpackage_has_a_layer():
    units = {
        _unit(".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts))
        for p in PACKAGE.rglob("*.py")
        if "_data" not in p.parts
    }
    assert units <= set(RANK), f"give these a layer in tests/test_layers.py: {sorted(units - set(RANK))}"


def test_imports_only_point_down():
    up = [
        f"{f}:{line}: {unit} (layer {RANK[unit]}) imports {name} (layer {RANK[_unit(name)]})"
        for f, line, unit, name, _ in IMPORTS
        if name.startswith("vsdrake") and RANK[_unit(name)] > RANK[unit]
    ]
    assert not up, "imports that climb a layer:\n" + "\n".join(up)


def test_no_circle_between_subpackages():
    graph = defaultdict(set)
    for _f, _line, unit, name, _ in IMPORTS:
        if name.startswith("vsdrake") and _unit(name) != unit:
            graph[unit].add(_unit(name))
    # a circle is a strongly connected component with more than one unit (Tarjan's algorithm)
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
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
                circles.append(sorted(comp))

    for v in list(graph):
        if v not in index:
            visit(v)
    assert not circles, f"subpackages importing each other in a circle: {circles}"


def test_the_math_layers_do_not_import_pydrake():
    bad = [
        f"{f}:{line}: {name}" for f, line, unit, name, _ in IMPORTS if name.startswith("pydrake") and unit in NO_PYDRAKE
    ]
    assert not bad, "pydrake in the pure layers:\n" + "\n".join(bad)


def test_vsdrake_imports_are_at_the_top_of_each_module():
    hidden = [
        f"{f}:{line}: {name}"
        for f, line, _unit_, name, top in IMPORTS
        if name.startswith("vsdrake") and not top and f not in LAZY
    ]
    assert not hidden, f"{len(hidden)} function-local vsdrake imports:\n" + "\n".join(hidden)


@pytest.mark.parametrize(
    "case, expected", [("vsdrake.maps.mimo", "maps"), ("vsdrake", "__init__"), ("vsdrake.cli", "cli")]
)
def test_unit_of_a_module(case, expected):
    assert _unit(case) == expected


def test_no_module_imports_another_modules_private_names():
    private = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if "_data" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vsdrake"):
                for a in node.names:
                    if a.name.startswith("_"):
                        private.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {node.module}.{a.name}")
    assert not private, "imports of private names:\n" + "\n".join(private)
