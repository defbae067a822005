"""The import graph of ``deepra/``: no cycles, and no module imports a layer above its own.

Every ``import`` and ``from ... import`` of a deepra module counts, at module level or inside
a function (a lazy import is still a dependency), read from the source with ``ast``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "deepra"

# Low to high. A module may import its own layer and the ones below it.
LAYERS: list[tuple[str, set[str]]] = [
    ("base", {"deepra", "checkpoint", "compiling", "config", "dynamics", "sets", "stats", "value"}),
    ("problem", {"problem"}),
    ("grid values and plots", {"grid", "plotting"}),
    ("neural values", {"neural"}),  # may read a grid: the truth it is scored against
    ("users of a value", {"sources", "filter", "envs", "crosscheck"}),
    ("agents", {"agents"}),
]


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in sorted(ROOT.rglob("*.py")):
        name = _module_name(path)
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods = [node.module]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            deps |= {m for m in mods if m == "deepra" or m.startswith("deepra.")}
        graph[name] = deps - {name}
    return graph


def layer_of(module: str) -> int:
    top = module.split(".")[1] if "." in module else "deepra"
    for i, (_, members) in enumerate(LAYERS):
        if top in members:
            return i
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py: add it to one")


def test_every_module_has_a_layer():
    for module in import_graph():
        layer_of(module)


def test_no_module_imports_a_layer_above_its_own():
    upward = [
        f"{m} ({LAYERS[layer_of(m)][0]}) imports {d} ({LAYERS[layer_of(d)][0]})"
        for m, deps in import_graph().items()
        for d in sorted(deps)
        if layer_of(d) > layer_of(m)
    ]
    assert not upward, "\n".join(upward)


def test_no_import_cycles():
    graph = import_graph()
    # a package's __init__ re-exporting its modules is not a cycle with them
    edges = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges.get(m, ())):
            if state.get(d) == 1:
                cycle = stack[stack.index(d) :] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)


def test_the_checker_sees_a_cycle_and_an_upward_import(tmp_path, monkeypatch):
    """The checks above can fail: a tiny package with both faults is caught."""
    pkg = tmp_path / "deepra"
    (pkg / "grid").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sets.py").write_text("def f():\n    from deepra.grid.io import g\n")
    (pkg / "grid" / "__init__.py").write_text("")
    (pkg / "grid" / "io.py").write_text("import deepra.sets\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", pkg)
    with pytest.raises(AssertionError, match=r"deepra.sets \(base\) imports deepra.grid.io"):
        test_no_module_imports_a_layer_above_its_own()
    with pytest.raises(pytest.fail.Exception, match="import cycle"):
        test_no_import_cycles()
