"""The convergence notebook executes end to end on a small, fast learning run."""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "convergence.ipynb"


def test_convergence_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("ILCTOOL_RUN_DIR", str(tmp_path / "run"))
    monkeypatch.setenv("ILCTOOL_NB_ITERATIONS", "2")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel renders inline PNGs
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "relative prediction error per iteration" in text
    assert sum(1 for o in outputs if "image/png" in o.get("data", {})) >= 3
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    # the notebook honoured ILCTOOL_NB_ITERATIONS: iterations 0, 1, 2 were flown
    assert [e["iteration"] for e in history["iterations"]] == [0, 1, 2]
