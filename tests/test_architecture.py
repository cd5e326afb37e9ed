"""The shape of the package: no import cycle, short modules, the numerical core free of I/O.

The import graph is read from the source with :mod:`ast` (nothing is imported): every
``import`` and ``from ... import`` of an ``ilctool`` module, at module level or inside a
function, is an edge. Imports under ``if TYPE_CHECKING:`` never run, so they are no edge of the
runtime graph; the layer check counts them all the same (a type-only dependency on the I/O
layer is still one).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ilctool"
#: Longest module (lines) without a ``long module:`` line in its docstring saying why.
MAX_LINES = 700
#: Layers the numerical core must not import.
NOT_FROM_CORE = ("ilctool.io", "ilctool.cli", "ilctool.workflows", "ilctool.sim", "ilctool.rig")
#: Edges of a cycle being removed on another branch (importer, imported); none left.
KNOWN_CYCLE_EDGES: frozenset[tuple[str, str]] = frozenset()
#: Long modules of other branches' files, to be split there (or to say why, "long module:").
KNOWN_LONG: frozenset[str] = frozenset()  # none left (core/periodic.py split: period.py)


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


MODULES: dict[str, Path] = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, *, runtime: bool) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import node; with ``runtime``, not those under ``if TYPE_CHECKING:``."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        if runtime and isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> set[str]:
    """The ilctool modules an import node loads (a name that is a module counts as one)."""
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        base = node.module or ""
        if node.level:
            pkg = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
            for _ in range(node.level - 1):
                pkg = pkg.rpartition(".")[0]
            base = f"{pkg}.{base}" if base else pkg
        names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base
                 for alias in node.names]
    out = set()
    for name in names:
        while name and name not in MODULES:   # `import ilctool.x.y as z`, an attribute
            name = name.rpartition(".")[0]
        if name.startswith("ilctool") and name != module:
            out.add(name)
    return out


def import_graph(*, runtime: bool = True) -> dict[str, set[str]]:
    """Module -> the ilctool modules it imports."""
    graph = {}
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        graph[module] = set().union(*(_targets(module, n) for n in _imports(tree,
                                                                            runtime=runtime)))
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return components


def test_graph_sees_function_level_imports():
    graph = import_graph()
    # ilctool.cli.fit_cmd imports its workflow inside its command function only
    assert "ilctool.workflows.log_commands" in graph["ilctool.cli.fit_cmd"]
    assert "ilctool.core.learning.regularized" in graph["ilctool.core.learning.pinv"]


def test_cycle_finder_finds_a_planted_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycles(graph) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    graph = import_graph()
    for importer, imported in KNOWN_CYCLE_EDGES:
        graph.get(importer, set()).discard(imported)
    cycles = find_cycles(graph)
    assert not cycles, "import cycles among: " + "; ".join(" <-> ".join(c) for c in cycles)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_is_short_or_says_why(module):
    path = MODULES[module]
    text = path.read_text(encoding="utf-8")
    lines = text.count("\n") + (not text.endswith("\n"))
    if lines <= MAX_LINES or module in KNOWN_LONG:
        return
    doc = ast.get_docstring(ast.parse(text)) or ""
    assert any("long module:" in line for line in doc.splitlines()), (
        f"{path.relative_to(PACKAGE.parent)} has {lines} lines (> {MAX_LINES}) and its "
        "docstring has no 'long module:' line saying why")


def test_core_imports_no_io_cli_workflows_or_sim():
    graph = import_graph(runtime=False)
    bad = sorted((m, t) for m, targets in graph.items() if m.startswith("ilctool.core")
                 for t in targets if t.startswith(NOT_FROM_CORE))
    assert not bad, f"ilctool.core imports from outer layers: {bad}"
