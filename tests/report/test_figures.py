"""The report figure read back from its axes; the table; the real-rig loop (a folder of fits and
logs); refusals before any output."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ilctool.core.types import FourierFit  # noqa: E402
from ilctool.io.files import write_fit  # noqa: E402
from ilctool.report.figures import plot_convergence, plot_paths  # noqa: E402
from ilctool.report.history import (  # noqa: E402
    IterationRow,
    RunHistory,
    fit_log_path,
    format_table,
    load_run,
    settings_text,
)

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"


def _fit(i: int, order: int = 1) -> FourierFit:
    scale = 0.5**i
    return FourierFit(order=order, omega=4.1, outputs=("u", "v", "w"),
                      a0=scale * np.array([0.3, 0.4, 0.0]),
                      a=scale * np.tile([0.1, 0.0, 0.2], (order, 1)),
                      b=scale * np.tile([0.0, 0.05, 0.0], (order, 1)),
                      a0_se=np.zeros(3), a_se=np.zeros((order, 3)), b_se=np.zeros((order, 3)),
                      circles=(2, 3, 4), rms=np.full(3, 0.1 * scale),
                      peak=np.array([0.5, 0.5, 0.42]) * scale, peak_horizontal=0.64 * scale,
                      source={"iteration": i})


def _run(tmp_path: Path, iterations: int = 3) -> RunHistory:
    rows = tuple(IterationRow(iteration=i, fit_path=tmp_path / f"fit{i}.json", fit=_fit(i))
                 for i in range(iterations + 1))
    floor = IterationRow(iteration=iterations, fit_path=tmp_path / "floor.json", fit=_fit(6))
    doc = {"settings": {"method": "cvxpy", "gamma": 0.3, "order": 1, "scenario": "paper",
                        "method_options": {"bounds": {"a": 2.0, "mu_dot": 0.5}}}}
    return RunHistory(directory=tmp_path, rows=rows, noise_floor=floor, document=doc)


def test_convergence_axes(tmp_path):
    run = _run(tmp_path, iterations=3)
    fig, ax = plt.subplots()
    try:
        plot_convergence(ax, run)
        fig.canvas.draw()
        assert ax.get_yscale() == "log"
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        series = [r"$\|a_0\|$", r"$\|a_{1}\|$", r"$\|b_{1}\|$", "peak horizontal error",
                  "peak height error"]
        # every series has its noise floor, each in its series' colour with a dash of its own
        assert labels == series + [f"noise floor of {s}" for s in series]
        # every drawn line is in the legend
        assert len(ax.get_lines()) == len(labels)
        lines = {li.get_label(): li for li in ax.get_lines()}
        for s in series:
            assert lines[f"noise floor of {s}"].get_color() == lines[s].get_color()
        dashes = [lines[f"noise floor of {s}"].get_linestyle() for s in series]
        assert len({str(lines[f"noise floor of {s}"]._dash_pattern) for s in series}) == 5, dashes
        # the legend is outside the data
        fig.canvas.draw()
        box = ax.get_legend().get_window_extent()
        assert box.x0 >= ax.get_window_extent().x1
        # the height error is drawn: its line holds the fits' peak w
        height = next(li for li in ax.get_lines() if li.get_label() == "peak height error")
        np.testing.assert_allclose(height.get_ydata(), [0.42 * 0.5**i for i in range(4)])
        floor = lines[r"noise floor of $\|a_0\|$"]
        np.testing.assert_allclose(floor.get_ydata(), 0.5 * 0.5**6)
        lo, hi = ax.get_xlim()
        ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
        assert ticks and all(float(t).is_integer() for t in ticks)
        title = ax.get_title()
        assert "method cvxpy" in title and "gamma 0.3" in title
        assert "bounds a=2, mu_dot=0.5" in title
    finally:
        plt.close(fig)


def test_convergence_zero_channel_not_drawn_at_zero(tmp_path):
    """A coefficient norm that is exactly zero (b1 of a fit without sine error) has no place on
    a log axis: it is left out (NaN), not drawn at a made-up floor."""
    fit = _fit(0)
    zero = FourierFit(**{**fit.__dict__, "b": np.zeros((1, 3))})
    run = RunHistory(directory=tmp_path, noise_floor=None, document=None,
                     rows=(IterationRow(0, tmp_path / "f.json", zero),
                           IterationRow(1, tmp_path / "g.json", _fit(1))))
    fig, ax = plt.subplots()
    try:
        plot_convergence(ax, run)
        b1 = next(li for li in ax.get_lines() if li.get_label() == r"$\|b_{1}\|$")
        assert np.isnan(b1.get_ydata()[0]) and b1.get_ydata()[1] > 0
        assert "settings not recorded" in ax.get_title()
    finally:
        plt.close(fig)


def test_floor_row_aligned(tmp_path):
    table = format_table(_run(tmp_path)).splitlines()
    assert table[-1].startswith("floor ")
    # each column ends in the same place on every line
    ends = [[i + len(w) for i, w in _words(line)] for line in table[1:]]
    assert all(e == ends[0] for e in ends)
    assert [i + len(w) for i, w in _words(table[0])][:6] == ends[0]


def _words(line: str) -> list[tuple[int, str]]:
    """Columns: runs of text separated by two or more spaces ("peak xy" is one)."""
    return [(m.start(), m.group()) for m in re.finditer(r"\S+(?: \S+)*", line)]


def test_settings_from_corrections_beside_fits(tmp_path):
    from ilctool.core.types import Corrections
    from ilctool.io.files import write_corrections

    write_fit(tmp_path / "fit0.json", _fit(0))
    write_corrections(tmp_path / "corr1.json",
                      Corrections(iteration=1, order=1, omega=4.1, inputs=("a", "mu_dot"),
                                  r0=np.zeros(2), r=np.zeros((1, 2)), s=np.zeros((1, 2)),
                                  gamma=0.5, method="pinv"))
    assert settings_text(load_run(tmp_path)).startswith("method pinv, gamma 0.5, bounds none")


def _ilctool(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ilctool", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module")
def rig_dir(tmp_path_factory) -> Path:
    """The real-rig loop's folder: two logs and the fits of them (made in the parent folder)."""
    top = tmp_path_factory.mktemp("rig")
    rig = top / "rig"
    rig.mkdir()
    shutil.copy(SAMPLES / "paper_before_learning.mcap", rig / "flight0.mcap")
    shutil.copy(SAMPLES / "noise_only_4c.mcap", rig / "flight1.mcap")
    for i in (0, 1):
        res = _ilctool("fit", f"rig/flight{i}.mcap", "-o", f"rig/fit{i}.json", "--settle", "1",
                       cwd=top)
        assert res.returncode == 0, res.stderr
    return rig


def test_fit_log_path_found_relative_to_dir(rig_dir, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # not the folder the fits were made from
    run = load_run(rig_dir)
    assert [r.log_path for r in run.rows] == [rig_dir / "flight0.mcap", rig_dir / "flight1.mcap"]
    assert fit_log_path(tmp_path, run.rows[0].fit) is None


def test_report_on_folder_of_fits_draws_paths(rig_dir, tmp_path):
    run = load_run(rig_dir)
    fig, ax = plt.subplots()
    try:
        assert plot_paths(ax, run)
        # both sample logs record iteration 0: two flights of iteration 0, one colour, one entry
        assert [r.iteration for r in run.rows] == [0, 0]
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels == ["nominal", "iteration 0"]
        lines = ax.get_lines()
        assert len(lines) == 3 and lines[1].get_color() == lines[2].get_color()
        x = lines[1].get_xdata()
        assert len(x) > 500 and np.ptp(x) > 0.4  # a circle of R = 0.3 m, flown off centre
    finally:
        plt.close(fig)
    res = _ilctool("report", str(rig_dir), "-o", str(tmp_path / "r.png"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_report_refuses_existing_figure_before_printing(rig_dir, tmp_path):
    out = tmp_path / "report.png"
    out.write_bytes(b"x")
    res = _ilctool("report", str(rig_dir), "-o", str(out), cwd=tmp_path)
    assert res.returncode == 1 and res.stdout == ""
    assert res.stderr.strip() == f"error: {out}: already exists (use --force to overwrite)"
    assert out.read_bytes() == b"x"
    res = _ilctool("report", str(rig_dir), "-o", str(tmp_path / "r.jpg"), cwd=tmp_path)
    assert res.returncode == 1 and res.stdout == "" and ".png, .pdf or .svg" in res.stderr


def test_correction_panels_units_and_numerically_zero_channel(tmp_path):
    from ilctool.core.types import Corrections
    from ilctool.io.files import write_corrections
    from ilctool.report.figures import plot_corrections

    inputs = ("a", "mu_dot", "nu_dot", "alpha_dot")
    rows = [IterationRow(0, tmp_path / "f0.json", _fit(0))]
    for i in (1, 2):
        corr = Corrections(iteration=i, order=1, omega=4.1, inputs=inputs,
                           r0=np.array([0.5 * i, 0.0, 0.0, 1e-16]),
                           r=np.array([[0.2 * i, 0.1, 0.0, -2e-15]]),
                           s=np.array([[0.0, 0.0, 0.3, 3e-16]]), gamma=0.3, method="pinv")
        write_corrections(tmp_path / f"c{i}.json", corr)
        rows.append(IterationRow(i, tmp_path / f"f{i}.json", _fit(i),
                                 corrections_path=tmp_path / f"c{i}.json"))
    run = RunHistory(directory=tmp_path, rows=tuple(rows), noise_floor=None, document=None)
    fig, axes = plt.subplots(1, 4)
    try:
        assert plot_corrections(axes, run) == ["alpha_dot"]
        assert [ax.get_ylabel() for ax in axes] == ["a [m/s^2]", "mu_dot [rad/s]",
                                                    "nu_dot [rad/s]", "alpha_dot [rad/s]"]
        assert "no correction" in axes[3].get_title()
        assert axes[0].get_title() == "Correction a flown over one lap"
        assert all(np.all(li.get_ydata() == 0) for li in axes[3].get_lines())
        # a's panel: r0 + r1 cos(theta) of iteration 2 at theta = 0
        a2 = axes[0].get_lines()[1]
        assert a2.get_ydata()[0] == pytest.approx(1.0 + 0.4)
        assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["iteration 1",
                                                                             "iteration 2"]
    finally:
        plt.close(fig)
