"""Report on any directory of fit files: table numbers, figure written, bad directories."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ilctool.core.types import FourierFit
from ilctool.errors import FileFormatError
from ilctool.io.files import write_fit
from ilctool.report.history import format_table, load_run


def _fit(i: int) -> FourierFit:
    scale = 0.7**i
    return FourierFit(order=1, omega=4.1, outputs=("u", "v", "w"),
                      a0=scale * np.array([0.3, 0.4, 0.0]),
                      a=scale * np.array([[0.1, 0.0, 0.2]]), b=scale * np.array([[0.0, 0.0, 0.0]]),
                      a0_se=np.zeros(3), a_se=np.zeros((1, 3)), b_se=np.zeros((1, 3)),
                      circles=(2, 3, 4), rms=np.full(3, 0.1 * scale),
                      peak=np.array([0.5, 0.5, 0.42]) * scale, peak_horizontal=0.64 * scale,
                      source={"iteration": i})


@pytest.fixture
def fit_dir(tmp_path):
    for i in range(4):
        write_fit(tmp_path / f"f{3 - i}.json", _fit(i))  # names deliberately not in order
    (tmp_path / "notes.json").write_text("{}")
    return tmp_path


def test_norms_closed_form():
    n = _fit(0).coefficient_norms()
    assert n["a0"] == pytest.approx(0.5) and n["a"] == [pytest.approx(np.sqrt(0.05))]


def test_load_run_orders_by_iteration_and_table(fit_dir):
    run = load_run(fit_dir)
    assert [r.iteration for r in run.rows] == [0, 1, 2, 3]
    table = format_table(run)
    lines = table.splitlines()
    assert len(lines) == 5 and "|a1|" in lines[0]
    assert lines[1].split()[1] == "0.5000" and lines[2].split()[1] == "0.3500"


def test_report_cli_writes_png(fit_dir):
    out = fit_dir / "r.png"
    res = subprocess.run([sys.executable, "-m", "ilctool", "report", str(fit_dir), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    res = subprocess.run([sys.executable, "-m", "ilctool", "report", str(fit_dir), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 1 and "already exists" in res.stderr


def test_report_pdf(fit_dir):
    from ilctool.report.figures import render_report

    run = load_run(fit_dir)
    path = render_report(run, fit_dir / "r.pdf", format_table(run))
    assert path.read_bytes()[:5] == b"%PDF-"
    with pytest.raises(FileFormatError, match="must be .png, .pdf or .svg"):
        render_report(run, fit_dir / "r.jpg", format_table(run))
    assert not (fit_dir / "r.jpg").exists()


def test_empty_or_missing_directory(tmp_path):
    with pytest.raises(FileFormatError, match="no history.json and no fit files"):
        load_run(tmp_path)
    with pytest.raises(FileFormatError, match="not a directory"):
        load_run(tmp_path / "nope")
