"""Real Crazyflie flights (NanoBench, ../shared/data/nanobench/) through the shipped table map.

The laps were counted by eye from a plot of the setpoint (x, y against time): circle_fast_rep3
enters the circle at 5.57 s and leaves it at 35.56 s, 4 complete laps of 6.28 s; circle_slow_rep2
the same 30 s at 12.57 s a lap, 2 complete laps. Here they are recomputed from the raw CSV with
numpy alone, and the fitted ``a0`` is checked against the plain mean of the rotating-frame error
over the window ilctool reports.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ilctool.cli.main import main
from ilctool.errors import SegmentationError
from ilctool.io.topics import preset
from ilctool.workflows.fit import describe_log, fit_log

ROOT = Path(__file__).resolve().parents[1]
# The shared directory is a sibling of the checkout (as in CI); a worktree sits one deeper.
_CANDIDATES = [ROOT / ".." / "shared" / "data" / "nanobench",
               ROOT / ".." / ".." / "shared" / "data" / "nanobench"]
DATA = next((p for p in _CANDIDATES if p.is_dir()), _CANDIDATES[0])
SP = ["sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z"]
#: flight -> (complete laps counted from the plot, seconds a lap)
CIRCLES = {"B2_circle_fast_rep3": (4, 2 * np.pi / 1.0), "B2_circle_slow_rep2": (2, 4 * np.pi)}
OTHER = ["B3_figure8_fast_rep2", "B10_lissajous_fast_rep1"]


def run(argv, capsys):
    """``ilctool ARGV`` in process: (exit code, stdout, stderr)."""
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.fixture(scope="module")
def data() -> Path:
    if not DATA.is_dir():
        pytest.fail(f"NanoBench data missing: {DATA} (see the repository README)")
    return DATA


def _independent_laps(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Times (s since the first row) of the lap boundaries and the row mask of the circle.

    The flight's circle is R 1 m at z 1 m about the origin (its metadata); the setpoint is on it
    where its distance from the origin is within 5 mm of 1 m and z within 5 mm of 1 m.
    """
    t = df["t"].to_numpy() - df["t"].iloc[0]
    x, y, z = (df[c].to_numpy() for c in SP)
    on = (np.abs(np.hypot(x, y) - 1.0) < 5e-3) & (np.abs(z - 1.0) < 5e-3)
    rows = np.flatnonzero(on)
    # the longest run of consecutive on-circle rows
    breaks = np.flatnonzero(np.diff(rows) > 1)
    runs = np.split(rows, breaks + 1)
    run = max(runs, key=len)
    phase = np.unwrap(np.arctan2(y[run], x[run]))
    progress = phase - phase[0]  # counter-clockwise flights
    laps = int(np.floor(progress[-1] / (2 * np.pi)))
    tr = t[run]
    bounds = [tr[0]] + [tr[np.argmax(progress >= 2 * np.pi * k)] for k in range(1, laps + 1)]
    return np.asarray(bounds), run


@pytest.mark.parametrize("flight", list(CIRCLES))
def test_circle_flights_fit_with_all_their_laps(data, flight):
    laps, period = CIRCLES[flight]
    path = data / f"{flight}.csv"
    df = pd.read_csv(path)
    bounds, _ = _independent_laps(df)
    assert bounds.size - 1 == laps  # the count from the plot, recomputed

    desc = describe_log(path, preset("nanobench"))
    assert desc.complete_circles == laps
    assert desc.circle is not None and desc.circle.radius == pytest.approx(1.0, abs=1e-3)
    assert desc.circle.period_s == pytest.approx(period, rel=2e-3)
    assert desc.circle.omega > 0
    # take-off/approach before the path and landing after it are excluded
    assert desc.circle.t_start == pytest.approx(5.57, abs=0.02)
    assert desc.circle.t_end < 36.0 and desc.circle.t_last > 42.0
    np.testing.assert_allclose([a for a, _ in desc.laps] + [desc.laps[-1][1]], bounds,
                               atol=0.015)

    fit = fit_log(path, topic_map=preset("nanobench"), circles="all", settle=0)
    assert fit.circles == tuple(range(laps))
    assert fit.se_method == "circle-spread"
    t0, t1 = fit.source["window_s"]
    assert t0 == pytest.approx(bounds[0], abs=0.015) and t1 == pytest.approx(bounds[-1], abs=0.015)

    # independent: the plain mean of the rotating-frame error over the reported window
    t = df["t"].to_numpy() - df["t"].iloc[0]
    rows = (t >= t0 - 1e-6) & (t < t1 - 1e-6)  # [t0, t1), to the float rounding of epoch s
    sx, sy, sz = (df[c].to_numpy()[rows] for c in SP)
    ex = df["px"].to_numpy()[rows] - sx
    ey = df["py"].to_numpy()[rows] - sy
    th = np.arctan2(sy, sx)
    u = np.cos(th) * ex + np.sin(th) * ey
    v = -np.sin(th) * ex + np.cos(th) * ey
    w = df["pz"].to_numpy()[rows] - sz
    mean = np.array([u.mean(), v.mean(), w.mean()])
    assert fit.source["samples"] == int(rows.sum())
    # (a per-circle least-squares a0 averaged over circles is the plain mean up to the leakage
    # of the first harmonic through uneven sampling: measured 0.1 mm)
    np.testing.assert_allclose(fit.a0, mean, atol=3e-4)
    # the lag of a real vehicle: about half a metre behind the setpoint at 1 m/s
    assert abs(fit.a0[1]) > 0.1


@pytest.mark.parametrize("flight", list(CIRCLES))
def test_default_settle_and_circles_say_what_the_flight_has(data, flight):
    laps, _ = CIRCLES[flight]
    with pytest.raises(SegmentationError, match=f"the flight has {laps} complete circle\\(s\\): "
                                                "use .*--circles"):
        fit_log(data / f"{flight}.csv", topic_map=preset("nanobench"), circles=laps + 1)


@pytest.mark.parametrize("flight", OTHER)
def test_figure_eight_and_lissajous_are_refused_in_one_line(data, flight, tmp_path, capsys):
    """--path circle insists on the paper's circle (the default, auto, fits them as periodic
    paths)."""
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", data / f"{flight}.csv", "--preset", "nanobench", "--path", "circle",
                        "-o", out], capsys)
    assert code == 1 and not out.exists()
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {flight}.csv: no circular reference")
    assert lines[0].endswith("a figure-eight, Lissajous or other path is not a circle")


def test_cli_end_to_end_with_a_copied_map(data, tmp_path, capsys):
    mapfile = tmp_path / "nanobench.toml"
    mapfile.write_text((ROOT / "ilctool" / "io" / "maps" / "nanobench.toml").read_text())
    out = tmp_path / "fit.json"
    code, stdout, err = run(["fit", data / "B2_circle_fast_rep3.csv", "--topics", mapfile,
                             "--settle", "1", "--circles", "all", "-o", out], capsys)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["circles"] == {"count": 3, "indices": [1, 2, 3]}
    assert doc["se_method"] == "circle-spread"
    assert "circle-to-circle spread over 3 circles" in stdout
    one = tmp_path / "one.json"
    code, stdout, err = run(["fit", data / "B2_circle_slow_rep2.csv", "--preset", "nanobench",
                             "--settle", "1", "--circles", "1", "-o", one], capsys)
    assert code == 0, err
    doc = json.loads(one.read_text())
    assert doc["se_method"] == "newey-west" and doc["source"]["se_lags"] > 1
    assert "Newey-West" in stdout
    code, stdout, _ = run(["inspect", data / "B2_circle_slow_rep2.csv", "--preset", "nanobench"],
                          capsys)
    assert code == 0
    assert "2 complete circles" in stdout and "excluded:  0.000..5.570 s" in stdout
