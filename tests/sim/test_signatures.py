"""No function of the simulators and the rig's model takes more than 10 parameters."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "ilctool"
MAX_PARAMETERS = 10


def _parameters(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> list[str]:
    a = node.args
    names = [p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    names += [p.arg for p in (a.vararg, a.kwarg) if p is not None]
    return [n for n in names if n not in ("self", "cls")]


def long_signatures(root: Path, base: Path = PACKAGE) -> list[tuple[str, str, int]]:
    """``(path relative to base, function, parameter count)`` of the functions under ``root``
    with more than ``MAX_PARAMETERS`` parameters (``self`` and ``cls`` not counted)."""
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                n = len(_parameters(node))
                if n > MAX_PARAMETERS:
                    found.append((path.relative_to(base).as_posix(),
                                  getattr(node, "name", "<lambda>"), n))
    return found


def test_no_simulator_or_rig_function_over_ten_parameters():
    found = [f for sub in ("sim", "rig") for f in long_signatures(PACKAGE / sub)]
    assert not found, f"functions over {MAX_PARAMETERS} parameters: {found}"


def test_the_check_counts_every_kind_of_parameter(tmp_path):
    (tmp_path / "m.py").write_text(
        "class C:\n"
        "    def ok(self, a, b, c, d, e, f, g, h, i, j): pass\n"
        "def bad(a, /, b, c, d, e, f, g, h, i, *args, k, **kw): pass\n"
        "def inner():\n"
        "    def nested(a, b, c, d, e, f, g, h, i, j, k): pass\n")
    assert long_signatures(tmp_path, tmp_path) == [("m.py", "bad", 12), ("m.py", "nested", 11)]
