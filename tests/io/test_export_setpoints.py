"""Path exports: the setpoint table and the Crazyflie trajectory of a shaped path."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError, FileFormatError, MismatchError, OutputExistsError
from ilctool.io.export import PATH_EXPORTS, render_path_export, write_path_export
from ilctool.io.setpoints import (
    CRAZYFLIE_COLUMNS,
    CRAZYFLIE_MAX_PIECES,
    SETPOINT_COLUMNS,
    crazyflie_pieces,
    parse_setpoints,
    read_setpoints,
    setpoint_table,
    write_setpoints,
)

PERIOD = 8.0


def figure8() -> NominalPath:
    """Figure-eight at 1 m, closed form: x = 1.3 sin th, y = 0.4 sin 2 th, z = 1 + 0.1 cos th."""
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0], b[1, 1], a[0, 2] = 1.3, 0.4, 0.1
    return NominalPath(PERIOD, [0.0, 0.0, 1.0], a, b)


def offsets(order: int = 2) -> Corrections:
    rng = np.random.default_rng(7)
    return Corrections(iteration=1, order=order, omega=2 * math.pi / PERIOD,
                       inputs=("x", "y", "z"), r0=rng.normal(0, 0.02, 3),
                       r=rng.normal(0, 0.05, (order, 3)), s=rng.normal(0, 0.05, (order, 3)))


def v_hat(corr: Corrections, theta: np.ndarray) -> np.ndarray:
    k = np.arange(1, corr.order + 1)
    return (corr.r0 + np.cos(np.outer(theta, k)) @ corr.r + np.sin(np.outer(theta, k)) @ corr.s)


def periodic_derivative(y: np.ndarray, dt: float) -> np.ndarray:
    """Sixth-order central difference of a periodic sequence (rows)."""
    def s(k: int) -> np.ndarray:
        return np.roll(y, -k, axis=0) - np.roll(y, k, axis=0)
    return (45 * s(1) - 9 * s(2) + s(3)) / (60 * dt)


@pytest.mark.parametrize("rate", [100.0, 250.0])
def test_setpoints_reread_and_differentiated_match_their_columns(tmp_path: Path,
                                                                  rate: float) -> None:
    corr = offsets()
    out = write_path_export(tmp_path / "path1.csv", "setpoints", figure8(), corr, rate_hz=rate)
    assert out.read_text().splitlines()[0] == ",".join(SETPOINT_COLUMNS)
    table = read_setpoints(out)
    n = int(round(PERIOD * rate))
    assert len(table) == n and table.t[0] == 0.0
    np.testing.assert_allclose(np.diff(table.t), PERIOD / n, rtol=1e-12)
    # velocities and accelerations are the derivatives of the positions (and velocities)
    np.testing.assert_allclose(periodic_derivative(table.position, table.dt), table.velocity,
                               atol=2e-7)
    np.testing.assert_allclose(periodic_derivative(table.velocity, table.dt),
                               table.acceleration, atol=2e-6)
    # row 0 is phase 0; the table is the nominal path plus v_hat in the same phase
    nominal = read_setpoints(write_path_export(tmp_path / "nominal.csv", "setpoints", figure8(),
                                               corr, nominal_only=True, rate_hz=rate))
    np.testing.assert_allclose(nominal.position[0], [0.0, 0.0, 1.1], atol=1e-15)
    theta = 2 * math.pi * np.arange(n) / n
    np.testing.assert_allclose(table.position - nominal.position, v_hat(corr, theta),
                               atol=1e-12)


def test_setpoint_rows_are_rounded_so_the_table_closes() -> None:
    path = NominalPath(2 * math.pi, [0, 0, 1], [[1.0, 0, 0]], [[0, 1.0, 0]])
    table = setpoint_table(path, 100.0)
    assert len(table) == 628
    assert table.period_s == pytest.approx(2 * math.pi, rel=1e-12)


def test_crazyflie_pieces_stay_within_1mm_and_are_c2(tmp_path: Path) -> None:
    corr = offsets(3)
    out = write_path_export(tmp_path / "traj.csv", "crazyflie", figure8(), corr)
    lines = out.read_text().splitlines()
    assert lines[0] == ",".join(CRAZYFLIE_COLUMNS)
    assert len(lines[0].split(",")) == 33 and lines[0].startswith("Duration,x^0,x^1")
    rows = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
    assert 2 <= rows.shape[0] <= CRAZYFLIE_MAX_PIECES
    np.testing.assert_allclose(rows[:, 0].sum(), PERIOD, rtol=1e-12)
    np.testing.assert_array_equal(rows[:, 25:], 0.0)  # yaw
    shaped = figure8().shaped(corr.r0, corr.r, corr.s)
    edges = np.concatenate(([0.0], np.cumsum(rows[:, 0])))

    def piece(i: int, tau: np.ndarray, d: int) -> np.ndarray:
        # independent evaluation: numpy's polynomial module, coefficient order x^0..x^7
        out = []
        for axis in range(3):
            c = np.polynomial.polynomial.polyder(rows[i, 1 + 8 * axis: 9 + 8 * axis], d)
            out.append(np.polynomial.polynomial.polyval(tau, c))
        return np.column_stack(out)

    worst = 0.0
    for i in range(rows.shape[0]):
        tau = np.linspace(0.0, rows[i, 0], 400)
        err = piece(i, tau, 0) - shaped.evaluate(shaped.phase_at(edges[i] + tau))
        worst = max(worst, float(np.abs(err).max()))
    assert worst < 1e-3
    assert worst < 1.1e-4  # the default tolerance, 0.1 mm
    # the firmware holds float32 coefficients: still within 0.1 mm
    r32 = rows[:, 1:25].astype(np.float32).astype(np.float64)
    for i in range(rows.shape[0]):
        tau = np.linspace(0.0, rows[i, 0], 50)
        for axis in range(3):
            got = np.polynomial.polynomial.polyval(tau, r32[i, 8 * axis: 8 * axis + 8])
            want = shaped.evaluate(shaped.phase_at(edges[i] + tau))[:, axis]
            assert np.abs(got - want).max() < 1.1e-4
    # the table the same path exports: the polynomials stay within 1 mm of it too
    table = read_setpoints(write_path_export(tmp_path / "p.csv", "setpoints", figure8(), corr))
    idx = np.minimum(np.searchsorted(edges, table.t, side="right") - 1, rows.shape[0] - 1)
    poly = np.vstack([piece(int(i), np.array([t - edges[i]]), 0)
                      for t, i in zip(table.t, idx, strict=True)])
    assert np.abs(poly - table.position).max() < 1e-3
    # continuity of position, velocity, acceleration (and jerk) at every knot, across the lap
    for i in range(rows.shape[0]):
        j = (i + 1) % rows.shape[0]
        for d in range(4):
            end = piece(i, np.array([rows[i, 0]]), d)
            start = piece(j, np.array([0.0]), d)
            np.testing.assert_allclose(end, start, atol=1e-8 * 10**d)


def test_crazyflie_refuses_a_path_it_cannot_hold() -> None:
    k = 40
    a = np.zeros((k, 3))
    a[-1, 0] = 0.5
    busy = NominalPath(2.0, [0, 0, 1], a, np.zeros((k, 3)))
    with pytest.raises(CorrectionsError, match="more than 31"):
        crazyflie_pieces(busy)
    assert crazyflie_pieces(figure8(), pieces=5).shape == (5, 33)
    with pytest.raises(CorrectionsError, match="pieces"):
        crazyflie_pieces(figure8(), pieces=32)


def test_path_exports_refuse_mismatched_corrections(tmp_path: Path) -> None:
    rig = Corrections(iteration=1, order=1, omega=2 * math.pi / PERIOD,
                      inputs=("a", "mu_dot", "nu_dot", "alpha_dot"), r0=np.zeros(4),
                      r=np.zeros((1, 4)), s=np.zeros((1, 4)))
    with pytest.raises(MismatchError, match="setpoint offsets"):
        render_path_export("setpoints", figure8(), rig)
    wrong = Corrections(iteration=1, order=1, omega=1.0, inputs=("x", "y", "z"),
                        r0=np.zeros(3), r=np.zeros((1, 3)), s=np.zeros((1, 3)))
    with pytest.raises(MismatchError, match="omega"):
        write_path_export(tmp_path / "x.csv", "setpoints", figure8(), wrong)
    assert not (tmp_path / "x.csv").exists()
    with pytest.raises(CorrectionsError, match="unknown path export"):
        render_path_export("ulog", figure8())
    assert set(PATH_EXPORTS) == {"setpoints", "crazyflie"}
    write_setpoints(tmp_path / "y.csv", figure8())
    with pytest.raises(OutputExistsError):
        write_setpoints(tmp_path / "y.csv", figure8())


@pytest.mark.parametrize(("text", "match"), [
    ("", "empty"),
    ("t,x,y,z\n0,0,0,0\n", "header"),
    ("t,x,y,z,vx,vy,vz,ax,ay,az\n0,0,0,0,0,0,0,0,0,0\n", "at least 3"),
    ("t,x,y,z,vx,vy,vz,ax,ay,az\n0,0,0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0,0,0\n"
     "0.3,0,0,0,0,0,0,0,0,0\n", "uniform"),
    ("t,x,y,z,vx,vy,vz,ax,ay,az\n0,0,0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0,0,nan\n"
     "0.2,0,0,0,0,0,0,0,0,0\n", "non-finite"),
    ("t,x,y,z,vx,vy,vz,ax,ay,az\n0,0,0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0,0,x\n"
     "0.2,0,0,0,0,0,0,0,0,0\n", "not a number"),
    ("t,x,y,z,vx,vy,vz,ax,ay,az\n0,0,0,0,0,0,0,0,0\n0.1,0,0,0,0,0,0,0,0,0\n"
     "0.2,0,0,0,0,0,0,0,0,0\n", "columns"),
    ("t,x,y,z,vx,vy,vz,ax,ay,az\n1,0,0,0,0,0,0,0,0,0\n2,0,0,0,0,0,0,0,0,0\n"
     "3,0,0,0,0,0,0,0,0,0\n", "start at 0"),
])
def test_bad_tables_are_one_line_errors(text: str, match: str) -> None:
    with pytest.raises(FileFormatError, match=match) as info:
        parse_setpoints(text, "t.csv")
    assert "\n" not in str(info.value) and str(info.value).startswith("t.csv: ")


def test_hand_written_table_with_printed_times(tmp_path: Path) -> None:
    table = setpoint_table(NominalPath(2 * math.pi, [0, 0, 1], [[1.0, 0, 0]], [[0, 1.0, 0]]))
    lines = [",".join(SETPOINT_COLUMNS)] + [",".join(f"{v:.6f}" for v in row)
                                           for row in table.as_array()]
    back = parse_setpoints("\n".join(lines) + "\n", "hand.csv")
    assert back.period_s == pytest.approx(2 * math.pi, abs=1e-5)
    np.testing.assert_allclose(back.position, table.position, atol=1e-6)


def test_missing_table(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="does not exist"):
        read_setpoints(tmp_path / "none.csv")
