"""``ilctool update`` and ``ilctool learn`` parse, call one workflow and print; the learning
modules take their options as dataclasses (no function over 10 parameters)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.test_architecture import import_graph

PACKAGE = Path(__file__).resolve().parents[2] / "ilctool"
#: What a command module may import of ilctool.
ALLOWED = ("ilctool.cli", "ilctool.workflows", "ilctool.report", "ilctool.errors",
           "ilctool._version", "ilctool.threads")
#: The learning modules and their commands.
LEARNING = ["workflows/learner.py", "workflows/update.py", "workflows/update_command.py",
            "workflows/monitored.py", "workflows/setpoint_learning.py",
            "workflows/setpoint_model.py", "workflows/learn.py", "workflows/learn_quad.py",
            "workflows/law_study.py", "core/learning/pinv.py", "core/learning/supervised.py",
            "core/learning/kalman.py", "core/learning/monitor.py", "io/corrections_history.py",
            "cli/update_cmd.py", "cli/learn_cmd.py"]
MAX_PARAMETERS = 10


@pytest.mark.parametrize("module", ["ilctool.cli.update_cmd", "ilctool.cli.learn_cmd"])
def test_command_imports_only_the_command_layers(module: str) -> None:
    graph = import_graph()
    bad = sorted(t for t in graph[module] if not t.startswith(ALLOWED))
    assert not bad, f"{module} imports {bad}"


def _is_click_command(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any("command" in ast.unparse(d) or "group" in ast.unparse(d)
               for d in fn.decorator_list)


def _over(tree: ast.AST) -> list[str]:
    """Functions (not click commands) with more than :data:`MAX_PARAMETERS` parameters, self
    and cls not counted."""
    over = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) or _is_click_command(node):
            continue
        a = node.args
        names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
        names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
        n = len([x for x in names if x not in ("self", "cls")])
        if n > MAX_PARAMETERS:
            over.append(f"{node.name} ({n})")
    return over


@pytest.mark.parametrize("rel", LEARNING)
def test_no_function_over_ten_parameters(rel: str) -> None:
    over = _over(ast.parse((PACKAGE / rel).read_text(encoding="utf-8")))
    assert not over, f"{rel}: {', '.join(over)}"


def test_the_counter_sees_a_long_signature_but_not_a_command_or_self() -> None:
    src = ("def f(a, b, c, d, e, f, g, h, i, j, *, k): pass\n"
           "class C:\n    def m(self, a, b, c, d, e, f, g, h, i, j): pass\n"
           "@click.command()\ndef cmd(a, b, c, d, e, f, g, h, i, j, k): pass\n"
           "def g(a, b, c, d, e, f, g, h, i, *args, **kw): pass\n")
    assert _over(ast.parse(src)) == ["f (11)", "g (11)"]
