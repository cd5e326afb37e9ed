"""``ilctool export`` and ``ilctool transfer`` stay thin: they parse options, call one workflow
and print, importing nothing of ilctool below the workflows."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "ilctool"
ALLOWED = ("ilctool.cli", "ilctool.workflows", "ilctool.report", "ilctool.errors",
           "ilctool._version", "ilctool.threads")


@pytest.mark.parametrize("module", ["export_cmd.py", "transfer_cmd.py"])
def test_command_imports_only_the_layers_above_the_workflows(module: str) -> None:
    tree = ast.parse((ROOT / "cli" / module).read_text(encoding="utf-8"))
    imported = [node.module for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.module]
    imported += [alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                 for alias in node.names]
    ours = [name for name in imported if name == "ilctool" or name.startswith("ilctool.")]
    assert ours, "the command calls a workflow"
    assert all(name.startswith(ALLOWED) for name in ours), ours
    workflows = {name for name in ours if name.startswith("ilctool.workflows")}
    assert len(workflows) == 1, workflows  # one workflow module per command
