"""Real Crazyflie one-pass flights of Crazyswarm's figure8.csv: passes found, fit reproduced.

``tests/data/crazyswarm2``: three uSD-deck logs of one pass each (log182 and log201 at
timescale 2.0, log202 at 1.0, started relative to the hover at (0, 0, 1)). Each is read as it
is (``--preset crazyflie``); the pass is found by aligning the reference to the trajectory; the
fit's coefficients are recomputed here from the raw logged columns with numpy alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial import polynomial as npoly

from ilctool.io.readers import open_log
from ilctool.io.topics import preset
from ilctool.workflows.fit_nominal import fit_nominal_log, load_trajectory

DATA = Path(__file__).resolve().parent / "data" / "crazyswarm2"
FIGURE8 = DATA / "figure8.csv"
ORDER = 4
#: log, timescale, longest gap inside the pass (log182 drops 1.5 s of records at its start)
FLIGHTS = [("log182", 2.0, 2.0), ("log201", 2.0, 0.25), ("log202", 1.0, 0.25)]

pytestmark = pytest.mark.skipif(not (DATA / "log182").exists(), reason="crazyswarm2 data absent")


def _columns(log: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (s since the first record) and the measured and reference x, y, z columns."""
    with open_log(log) as reader:
        infos = reader.topics()
        first = min(i.start_ns for i in infos if i.start_ns is not None)  # the log's start
        meas = reader.read("stateEstimateZ")
        ref = reader.read("ctrltargetZ")
    assert np.array_equal(meas.t_ns, ref.t_ns)  # one log group: the same rows
    cols = lambda s: np.column_stack([s.column(c) for c in ("x", "y", "z")])  # noqa: E731
    return (meas.t_ns - first) * 1e-9, cols(meas), cols(ref)


def _figure8_position(tau: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """figure8.csv's ``rows`` evaluated with numpy.polynomial, piece by piece (held outside)."""
    knots = np.concatenate([[0.0], np.cumsum(rows[:, 0])])
    tau = np.clip(tau, 0.0, knots[-1])
    piece = np.clip(np.searchsorted(knots, tau, side="right") - 1, 0, len(rows) - 1)
    out = np.empty((tau.size, 3))
    for i in range(len(rows)):
        sel = piece == i
        for a in range(3):
            out[sel, a] = npoly.polyval(tau[sel] - knots[i], rows[i, 1 + 8 * a:9 + 8 * a])
    return out


def _harmonics(theta: np.ndarray, y: np.ndarray, order: int) -> np.ndarray:
    cols = [np.ones_like(theta)]
    for k in range(1, order + 1):
        cols += [np.cos(k * theta), np.sin(k * theta)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), y, rcond=None)
    return coef  # rows: a0, a1, b1, a2, b2, ...


@pytest.mark.parametrize("name, timescale, max_gap", FLIGHTS)
def test_real_pass_found_and_fit_reproduced(name: str, timescale: float, max_gap: float) -> None:
    spec = load_trajectory(FIGURE8, timescale=timescale, relative=True)
    fit = fit_nominal_log(DATA / name, spec, order=ORDER, topic_map=preset("crazyflie"),
                          max_gap_s=max_gap)
    phase = fit.phase or {}
    assert phase["kind"] == "nominal" and phase["timescale"] == timescale
    (found,) = phase["passes"]
    wall = timescale * 7.283185
    assert phase["period_s"] == pytest.approx(wall)
    assert abs(found["measured_duration_s"] / wall - 1.0) < 0.005
    assert found["rms_m"] < 0.005  # the setpoint follows the trajectory within its int16 mm
    t_start = found["t_start_s"]

    t, meas, ref = _columns(DATA / name)
    # an independent alignment: the start on a 0.1 ms grid, the offset the reference's first
    # sample minus the trajectory's start (0, 0, 0)
    rows = np.loadtxt(FIGURE8, delimiter=",", skiprows=1, usecols=range(33))  # trailing commas
    inside = (t >= 0.05) & (t <= wall - 0.05)
    offset = ref[0]

    def best(grid: np.ndarray) -> float:
        cost = [np.mean(np.sum((ref[inside] - offset - _figure8_position(
            (t[inside] - g) / timescale, rows)) ** 2, axis=1)) for g in grid]
        return float(grid[int(np.argmin(cost))])

    coarse = best(np.arange(-0.05, 0.05, 2e-3))
    assert abs(best(coarse + np.arange(-2e-3, 2e-3, 1e-4)) - t_start) < 2e-3

    # the fit from the raw columns: error measured - reference over the pass, phase of the pass
    window = (t >= t_start) & (t < t_start + wall)
    theta = 2 * np.pi * (t[window] - t_start) / wall
    coef = _harmonics(theta, meas[window] - ref[window], ORDER)
    assert fit.source["samples"] == int(np.sum(window))
    np.testing.assert_allclose(fit.a0, coef[0], atol=1e-10)
    np.testing.assert_allclose(fit.a, coef[1::2], atol=1e-10)
    np.testing.assert_allclose(fit.b, coef[2::2], atol=1e-10)
    assert np.all(fit.a_se > 0) and fit.se_method == "newey-west-prewhitened"
