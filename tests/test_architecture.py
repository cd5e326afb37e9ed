"""The shape of the package: no import cycle, the numerical core free of I/O, commands that
only parse, call the workflows and print, and options that travel as objects.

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

PACKAGE = Path(__file__).resolve().parents[1] / "ilctool"
#: Layers the numerical core must not import.
NOT_FROM_CORE = ("ilctool.io", "ilctool.cli", "ilctool.workflows", "ilctool.sim", "ilctool.rig")
#: What a command module may import of ilctool: it parses options, calls the workflows (and
#: the report, which draws their objects) and prints.
CLI_MAY_IMPORT = ("ilctool.cli", "ilctool.workflows", "ilctool.report", "ilctool.errors",
                  "ilctool._version", "ilctool.threads")
#: Most parameters of a function (``self`` and ``cls`` not counted) but a click command's,
#: whose parameters are its options: more travel as a frozen options dataclass.
MAX_PARAMETERS = 10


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
    cycles = find_cycles(import_graph())
    assert not cycles, "import cycles among: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_core_imports_no_io_cli_workflows_or_sim():
    graph = import_graph(runtime=False)
    bad = sorted((m, t) for m, targets in graph.items() if m.startswith("ilctool.core")
                 for t in targets if t.startswith(NOT_FROM_CORE))
    assert not bad, f"ilctool.core imports from outer layers: {bad}"


def test_commands_import_only_the_command_layers():
    """Every import of a cli module (module level, in a function, for types only) is of the
    command line, the workflows, the report, the errors, the version or threads."""
    graph = import_graph(runtime=False)
    bad = sorted((m, t) for m, targets in graph.items() if m.startswith("ilctool.cli")
                 for t in targets if not t.startswith(CLI_MAY_IMPORT))
    assert not bad, f"commands importing below the workflows: {bad}"


def _is_click_command(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any(ast.unparse(d).split("(")[0].endswith(("command", "group"))
               for d in node.decorator_list)


def long_signatures(tree: ast.AST) -> list[tuple[str, int]]:
    """``(function, parameter count)`` of the functions in ``tree``, click commands aside, with
    more than :data:`MAX_PARAMETERS` parameters (``self``, ``cls`` not counted)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not _is_click_command(
                node):
            a = node.args
            names = [p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
            names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
            n = len([name for name in names if name not in ("self", "cls")])
            if n > MAX_PARAMETERS:
                found.append((node.name, n))
    return found


def test_signature_check_counts_every_kind_of_parameter_but_self_and_commands():
    src = ("def f(a, b, c, d, e, f, g, h, i, j, *, k): pass\n"
           "class C:\n    def m(self, a, b, c, d, e, f, g, h, i, j): pass\n"
           "@click.command()\ndef cmd(a, b, c, d, e, f, g, h, i, j, k): pass\n"
           "@group.command('x')\ndef sub(a, b, c, d, e, f, g, h, i, j, k): pass\n"
           "def g(a, /, b, c, d, e, f, g, h, i, *args, **kw): pass\n"
           "def h(a, b, c, d, e, f, g, h, i, j): pass\n")
    assert long_signatures(ast.parse(src)) == [("f", 11), ("g", 11)]


def test_no_function_takes_more_than_ten_parameters():
    over = [f"{path.relative_to(PACKAGE.parent)}: {name} ({n})"
            for path in MODULES.values()
            for name, n in long_signatures(ast.parse(path.read_text(encoding="utf-8")))]
    assert not over, "options travel as frozen dataclasses; too many parameters: " + \
        ", ".join(over)
