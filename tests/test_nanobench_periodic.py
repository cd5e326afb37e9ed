"""Real Crazyflie flights that are not circles (NanoBench figure-eight and Lissajous 3:2):
period against an independent estimate, laps as a person counts them, coefficients against an
independent least-squares fit, the x-z figure-eight, ``--order auto`` and the command line.

The CSVs are read here with pandas directly (setpoint ``sp_ctrltarget_x/y/z`` is the
reference, Vicon ``px, py, pz`` the measurement, ``t`` unix seconds).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ilctool.cli.main import main
from ilctool.core.paths.circles import Track
from ilctool.core.paths.periodic import detect_periodic
from ilctool.errors import SegmentationError
from ilctool.workflows.fit import fit_arrays

#: ``shared`` is a sibling of the repository checkout (as in CI); a git worktree one
#: level deeper finds it one level up.
_REPO = Path(__file__).resolve().parents[1]
DATA = next((d for d in (_REPO / ".." / "shared" / "data" / "nanobench",
                         _REPO / ".." / ".." / "shared" / "data" / "nanobench") if d.is_dir()),
            _REPO / ".." / "shared" / "data" / "nanobench")
FIGURE8 = "B3_figure8_fast_rep2.csv"
LISSAJOUS = "B10_lissajous_fast_rep1.csv"

#: Complete laps a person counts on a plot of the setpoint against time (x and y over
#: 4-37 s; figure-eight: x makes 4 full sine periods from 5.4 s before the exit at 35.7 s;
#: Lissajous 3:2: 3 full laps of 3 x-periods / 2 y-periods from 5.6 s, then 0.3 of a lap).
LAPS = {FIGURE8: 4, LISSAJOUS: 3}
#: Where the path starts (the first setpoint off the hover point), s since the first row.
STARTS = {FIGURE8: 5.43, LISSAJOUS: 5.57}


def load(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    df = pd.read_csv(DATA / name)
    t = df["t"].to_numpy(dtype=float)
    ref = df[["sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z"]].to_numpy(dtype=float)
    meas = df[["px", "py", "pz"]].to_numpy(dtype=float)
    return t - t[0], ref, meas


def independent_period(t: np.ndarray, ref: np.ndarray, lo: float, hi: float,
                       t0: float = 6.0, t1: float = 35.5, order: int = 15) -> float:
    """Least squares of a Fourier series of ``order`` to the setpoint on [t0, t1] over a grid
    of periods: the period of smallest residual (a 10 ms grid on every 4th sample, then a
    0.5 ms grid on all samples around the best, then a parabola through the best three)."""
    sel = (t >= t0) & (t <= t1)

    def rss(period: float, step: int) -> float:
        tt, r = t[sel][::step], ref[sel][::step]
        k = np.arange(1, order + 1)
        arg = np.outer(2 * np.pi * tt / period, k)
        X = np.column_stack([np.ones_like(tt), np.cos(arg), np.sin(arg)])
        coef = np.linalg.solve(X.T @ X, X.T @ r)
        return float(np.sum((r - X @ coef) ** 2))

    coarse = np.arange(lo, hi, 0.01)
    best = coarse[int(np.argmin([rss(p, 4) for p in coarse]))]
    fine = np.arange(best - 0.02, best + 0.02, 5e-4)
    vals = np.array([rss(p, 1) for p in fine])
    i = int(np.clip(np.argmin(vals), 1, fine.size - 2))
    y0, y1, y2 = vals[i - 1:i + 2]
    return float(fine[i] + 5e-4 * 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2))


@pytest.mark.parametrize("name, lo, hi", [(FIGURE8, 5.0, 10.0), (LISSAJOUS, 5.0, 12.0)])
def test_period_and_laps(name: str, lo: float, hi: float) -> None:
    t, ref, _ = load(name)
    found = detect_periodic(Track(name, t, ref))
    expected = independent_period(t, ref, lo, hi)
    assert found.period_s == pytest.approx(expected, rel=2e-3)
    assert found.laps == LAPS[name]
    assert found.t0_s == pytest.approx(STARTS[name], abs=0.1)
    # the path ends with the exit at ~35.7 s
    assert found.t_end == pytest.approx(35.7, abs=0.15)


def independent_fit(t: np.ndarray, err: np.ndarray, t0: float, period: float, laps: list[int],
                    order: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-lap least squares of ``err`` against cos/sin of 2 pi (t - t0)/T, averaged; and
    the standard error of the mean over laps. Rows: a0, a1, b1, a2, b2, ..."""
    per_lap = []
    for k in laps:
        sel = (t >= t0 + k * period) & (t < t0 + (k + 1) * period)
        th = 2 * np.pi * (t[sel] - t0) / period
        cols = [np.ones_like(th)]
        for h in range(1, order + 1):
            cols += [np.cos(h * th), np.sin(h * th)]
        coef, *_ = np.linalg.lstsq(np.column_stack(cols), err[sel], rcond=None)
        per_lap.append(coef)
    arr = np.array(per_lap)
    return arr.mean(axis=0), arr.std(axis=0, ddof=1) / np.sqrt(len(laps))


@pytest.mark.parametrize("name", [FIGURE8, LISSAJOUS])
def test_coefficients_equal_an_independent_fit(name: str) -> None:
    t, ref, meas = load(name)
    laps = LAPS[name]
    fit = fit_arrays(t, meas, ref, path_kind="periodic", frame="inertial", order=4,
                     circles=laps, settle=0, name=name)
    assert fit.frame == "inertial" and fit.outputs == ("x", "y", "z")
    assert fit.circles == tuple(range(laps))
    phase = fit.phase
    assert phase is not None and phase["kind"] == "periodic"
    period, t0 = phase["period_s"], phase["t0_s"]
    assert fit.omega == pytest.approx(2 * np.pi / period)
    # The error on the measurement stamps is measured - setpoint (same rows here).
    coef, se = independent_fit(t, meas - ref, t0, period, list(range(laps)), 4)
    np.testing.assert_allclose(fit.a0, coef[0], atol=1e-12)
    np.testing.assert_allclose(fit.a, coef[1::2], atol=1e-12)
    np.testing.assert_allclose(fit.b, coef[2::2], atol=1e-12)
    np.testing.assert_allclose(fit.a_se, se[1::2], atol=1e-12)
    # The measured position trails the setpoint by ~0.5 s: harmonics of tens of cm.
    assert np.max(np.hypot(fit.a, fit.b)) > 0.2


def test_path_frame_on_the_figure_eight() -> None:
    """Along-track the lag shows up: the error of a vehicle trailing the setpoint by ~0.5 s
    at ~1 m/s is mostly along the track (negative: behind), cross-track much smaller."""
    t, ref, meas = load(FIGURE8)
    fit = fit_arrays(t, meas, ref, path_kind="periodic", frame="path", order=4, circles=4,
                     settle=0, name=FIGURE8)
    assert fit.outputs == ("along", "cross", "normal")
    assert fit.a0[0] < -0.3
    assert abs(fit.a0[1]) < 0.5 * abs(fit.a0[0])
    assert abs(fit.a0[2]) < 0.05


def test_figure_eight_rotated_into_the_vertical_plane() -> None:
    """The same flight rotated by 90 deg about x (a figure-eight in the x-z plane, as another
    lab's PX4 flights): the circle detector refuses it; the periodic one finds it."""
    t, ref, meas = load(FIGURE8)

    def rotate(r: np.ndarray) -> np.ndarray:  # Rx(+90 deg): y -> z, z -> -y
        return np.column_stack([r[:, 0], -r[:, 2], r[:, 1]])

    vref, vmeas = rotate(ref), rotate(meas)
    flat = detect_periodic(Track(FIGURE8, t, ref))
    vert = detect_periodic(Track(FIGURE8, t, vref))
    assert vert.period_s == pytest.approx(flat.period_s, rel=1e-6)
    assert vert.laps == 4
    with pytest.raises(SegmentationError, match="no circular reference"):
        fit_arrays(t, vmeas, vref, name="xz")
    fit = fit_arrays(t, vmeas, vref, path_kind="auto", frame="path", order=2, circles=4,
                     settle=0, name="xz")
    assert fit.phase is not None and fit.phase["kind"] == "periodic"
    flat_fit = fit_arrays(t, meas, ref, path_kind="periodic", frame="path", order=2,
                          circles=4, settle=0, name="xy")
    # Along-track is the same error; cross-track and the out-of-plane error too, up to the
    # sign of the plane normal (oriented up, or along +y for a vertical plane).
    np.testing.assert_allclose(fit.a0[0], flat_fit.a0[0], atol=1e-6)
    np.testing.assert_allclose(np.abs(fit.a0[1:]), np.abs(flat_fit.a0[1:]), atol=1e-6)
    np.testing.assert_allclose(np.abs(fit.a[:, 1:]), np.abs(flat_fit.a[:, 1:]), atol=1e-6)


def test_order_auto_on_the_figure_eight() -> None:
    t, ref, meas = load(FIGURE8)
    fit = fit_arrays(t, meas, ref, path_kind="periodic", frame="inertial", order="auto",
                     circles=4, settle=0, name=FIGURE8)
    choice = fit.order_choice
    assert choice is not None and choice["mode"] == "auto"
    assert fit.order == choice["order"] == max(choice["per_output"].values())
    # x and y carry the figure-eight's harmonics 1 and 2 (lag of a path with harmonics 1, 2)
    assert choice["per_output"]["x"] >= 1 and choice["per_output"]["y"] >= 2
    assert "significant" in choice["reason"]


def wide_csv(name: str, path: Path) -> None:
    """The flight as a wide-layout table the CSV reader reads (t_s, <topic>.<field>)."""
    t, ref, meas = load(name)
    pd.DataFrame({"t_s": t,
                  "/vehicle/pose.x": meas[:, 0], "/vehicle/pose.y": meas[:, 1],
                  "/vehicle/pose.z": meas[:, 2],
                  "/vehicle/reference.x": ref[:, 0], "/vehicle/reference.y": ref[:, 1],
                  "/vehicle/reference.z": ref[:, 2]}).to_csv(path, index=False)


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    return int(exc.value.code or 0), out, err


def test_cli_fits_the_figure_eight(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "figure8.csv"
    wide_csv(FIGURE8, log)
    out = tmp_path / "fit.json"
    code, text, err = run(["fit", str(log), "--path", "periodic", "--frame", "inertial",
                           "--order", "auto", "--circles", "3", "--settle", "1",
                           "-o", str(out)], capsys)
    assert code == 0, err
    assert "periodic path T=7.38" in text and "frame inertial" in text
    assert "order: order " in text
    doc = json.loads(out.read_text())
    assert doc["frame"] == "inertial" and doc["outputs"] == ["x", "y", "z"]
    assert doc["phase"]["kind"] == "periodic" and doc["phase"]["laps"] == 4
    assert doc["circles"]["indices"] == [1, 2, 3]
    assert doc["order_choice"]["order"] == doc["order"]
    # The paper's circle path (--path circle) refuses it, in one line, without writing a file.
    out2 = tmp_path / "fit2.json"
    code, text, err = run(["fit", str(log), "--path", "circle", "-o", str(out2)], capsys)
    assert code == 1
    assert err.startswith("error: figure8.csv: no circular reference")
    assert len(err.strip().splitlines()) == 1
    assert not out2.exists()
    # Asking for the rotating frame of a periodic path is one line too.
    code, text, err = run(["fit", str(log), "--path", "periodic", "--frame", "rotating",
                           "-o", str(out2)], capsys)
    assert code == 1 and "rotating frame is the circle's" in err
    assert len(err.strip().splitlines()) == 1
    assert not out2.exists()


def test_cli_on_the_real_csv_with_the_nanobench_map(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """``ilctool fit B3_figure8_fast_rep2.csv --preset nanobench --path periodic --frame
    inertial``: the fit equals the one of the arrays read here (same samples, same laps)."""
    from ilctool.io.files import read_fit

    out = tmp_path / "fit.json"
    code, text, err = run(["fit", str(DATA / FIGURE8), "--preset", "nanobench", "--path",
                           "periodic", "--frame", "inertial", "--order", "3", "--circles",
                           "all", "--settle", "0", "--settle-time", "0", "-o", str(out)], capsys)
    assert code == 0, err
    assert "4 complete laps" in text
    fit = read_fit(out)
    assert fit.frame == "inertial" and fit.circles == (0, 1, 2, 3)
    t, ref, meas = load(FIGURE8)
    mine = fit_arrays(t, meas, ref, path_kind="periodic", frame="inertial", order=3,
                      circles=4, settle=0, name=FIGURE8)
    assert fit.phase is not None and mine.phase is not None
    # Equal up to the period search's tolerance (1e-9 T): the stamps are epoch seconds
    # (1.8e9 s), and the reader's conversion to its time base and this test's t - t[0] round
    # differently in the last bits, so the search may stop elsewhere within its tolerance.
    assert fit.phase["period_s"] == pytest.approx(mine.phase["period_s"], rel=1e-8)
    np.testing.assert_allclose(fit.a, mine.a, atol=1e-6)
    np.testing.assert_allclose(fit.b, mine.b, atol=1e-6)
    np.testing.assert_allclose(fit.a0, mine.a0, atol=1e-9)
