"""The convergence notebook runs the way the README says (``jupyter nbconvert --to notebook
--execute notebooks/convergence.ipynb``), from the repository root and from ``notebooks/``,
and leaves nothing in the repository."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

REPO = Path(__file__).resolve().parent.parent
NOTEBOOK = REPO / "notebooks" / "convergence.ipynb"


def readme_command() -> list[str]:
    """The README's notebook command (the ``jupyter nbconvert`` line of a bash block)."""
    from tests.test_readme import bash_lines

    lines = [ln for ln in bash_lines((REPO / "README.md").read_text(encoding="utf-8"))
             if ln.startswith("jupyter nbconvert")]
    assert len(lines) == 1, "the README shows one notebook command"
    args = shlex.split(lines[0].split(" #", 1)[0])
    assert args[-1] == "notebooks/convergence.ipynb"
    return args


def _jupyter(args: list[str], cwd: Path, env: dict[str, str], out_dir: Path) -> None:
    # the `jupyter` of this interpreter; the executed copy goes to out_dir, not the repository
    exe = shutil.which("jupyter", path=str(Path(sys.executable).parent))
    cmd = ([exe] if exe else [sys.executable, "-m", "jupyter"]) + args[1:]
    res = subprocess.run([*cmd, "--output-dir", str(out_dir)], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def _outputs(out_dir: Path) -> tuple[str, int]:
    """Text and number of images of the executed notebook written to ``out_dir``."""
    (path,) = out_dir.glob("convergence*.ipynb")
    nb = nbformat.read(str(path), as_version=4)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    return text, sum(1 for o in outputs if "image/png" in o.get("data", {}))


def _untracked() -> list[str]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        return []
    res = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all", "--",
                          "notebooks"], cwd=REPO, capture_output=True, text=True, timeout=60)
    return [ln for ln in res.stdout.splitlines() if ln.startswith("??")]


@pytest.fixture(scope="module")
def env(tmp_path_factory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("nbtmp")
    env = {k: v for k, v in os.environ.items() if k not in ("ILCTOOL_RUN_DIR", "MPLBACKEND")}
    env.update({"TMPDIR": str(tmp), "ILCTOOL_NB_ITERATIONS": "2"})
    return env


def test_from_repository_root_makes_its_run_in_the_temp_dir(env, tmp_path):
    """From the root of a checkout with no ``run1`` (the README's main job, run first in the
    same checkout, leaves one in the real repository: a copy of the layout has none)."""
    before = _untracked()
    repo = tmp_path / "checkout"
    (repo / "notebooks").mkdir(parents=True)
    shutil.copy(NOTEBOOK, repo / "notebooks")
    _jupyter(readme_command(), repo, env, tmp_path)
    text, images = _outputs(tmp_path)
    run_dir = Path(env["TMPDIR"]) / "ilctool-notebook-run"
    assert f"learning run: {run_dir.resolve()}" in text
    assert "relative prediction error per iteration" in text
    assert "numerically zero channels: alpha_dot" in text
    assert images >= 3
    history = json.loads((run_dir / "history.json").read_text())
    assert [e["iteration"] for e in history["iterations"]] == [0, 1, 2]  # ILCTOOL_NB_ITERATIONS
    assert _untracked() == before  # nothing left in the repository


def test_from_notebooks_dir_finds_run1_above(env, tmp_path):
    """Inside ``notebooks/`` (as nbconvert runs it), the README's ``run1`` one level up."""
    run_dir = Path(env["TMPDIR"]) / "ilctool-notebook-run"
    if not (run_dir / "history.json").exists():
        pytest.skip("needs the run of the previous test")
    repo = tmp_path / "clone"
    (repo / "notebooks").mkdir(parents=True)
    shutil.copy(NOTEBOOK, repo / "notebooks")
    shutil.copytree(run_dir, repo / "run1")
    args = [a if a != "notebooks/convergence.ipynb" else "convergence.ipynb"
            for a in readme_command()]
    _jupyter(args, repo / "notebooks", env, tmp_path / "out")
    text, _ = _outputs(tmp_path / "out")
    assert f"learning run: {(repo / 'run1').resolve()}" in text
    assert "running" not in text.splitlines()[0]  # found, not flown again
