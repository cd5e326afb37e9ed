"""The path figure of a periodic fit: panels, what they draw (read from the axes), and the
``ilctool report`` of a directory holding a quad figure-eight log in the x-z plane and its fit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.io.files import write_fit
from ilctool.report.path_figure import PANEL_TITLES, path_figure, read_path_data
from ilctool.sim.paths import Figure8Path
from ilctool.sim.quad.schedule import PathSource
from ilctool.workflows.fit import fit_log
from ilctool.workflows.quad import fly_quad, quad_config


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("run")
    path = Figure8Path(0.5, plane="xz")
    fly_quad(quad_config(PathSource(path, path.period_for_speed(0.8)), laps=4.5,
                         scenario="noise-only", seed=3), d / "flight.mcap")
    fit = fit_log(d / "flight.mcap", path_kind="periodic", frame="inertial", order=2,
                  circles="all", settle=1)
    write_fit(d / "fit.json", fit)
    return d


def test_panels_show_the_path_laps_harmonics_and_the_period(run_dir: Path) -> None:
    import matplotlib.pyplot as plt

    from ilctool.io.files import read_fit

    fit = read_fit(run_dir / "fit.json")
    data = read_path_data(fit, run_dir / "flight.mcap")
    fig = path_figure(fit, data)
    try:
        axes = {ax.get_title(): ax for ax in fig.axes}
        assert set(axes) == set(PANEL_TITLES.values())  # x-z too: the loop is vertical
        # x-z: the reference drawn is the log's, over the fitted laps
        ref_line = axes["path x-z"].get_lines()[0]
        np.testing.assert_allclose(ref_line.get_ydata(), data.reference[:, 2])
        assert float(np.ptp(ref_line.get_ydata())) > 0.4
        starts = axes["path x-z"].get_lines()[2]
        assert len(starts.get_xdata()) == len(fit.circles) - 1
        # harmonics: one bar per output and k = 0..N, height sqrt(a_k^2 + b_k^2)
        bars = axes["error per harmonic"].patches
        assert len(bars) == 3 * (fit.order + 1)
        heights = np.array([b.get_height() for b in bars]).reshape(3, fit.order + 1)
        np.testing.assert_allclose(heights[:, 1:], np.hypot(fit.a, fit.b).T)
        # period: the fitted series of z against the measured z error at the same phases
        lines = {ln.get_label(): ln for ln in axes["error over a period"].get_lines()}
        fitted, measured = lines["z fitted"], lines["z measured"]
        th = np.asarray(measured.get_xdata())
        assert th.min() >= 0.0 and th.max() < 2 * np.pi
        series = np.interp(th, fitted.get_xdata(), fitted.get_ydata())
        resid = np.asarray(measured.get_ydata()) - series
        assert np.sqrt(np.mean(resid**2)) < 0.3 * np.sqrt(np.mean(series**2))
    finally:
        plt.close(fig)


def test_report_writes_the_path_figure(run_dir: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    out = run_dir / "report.png"
    with pytest.raises(SystemExit) as exc:
        main(["report", str(run_dir), "-o", str(out)])
    text = capsys.readouterr().out
    assert exc.value.code in (0, None)
    assert (run_dir / "report_path.png").stat().st_size > 10_000
    assert "report_path.png (path, laps" in text
