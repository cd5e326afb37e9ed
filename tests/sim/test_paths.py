"""Nominal paths: closed forms, derivatives against finite differences, tables, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.errors import SimulationError
from ilctool.sim.paths import (
    CirclePath,
    Figure8Path,
    LissajousPath,
    TablePath,
    make_path,
)

TH = np.linspace(0.0, 2 * np.pi, 37)

PATHS = [
    CirclePath(0.7, (0.1, -0.2, 1.0)),
    CirclePath(0.3, (0.0, 0.0, 1.5), direction=-1),
    Figure8Path(1.3),
    Figure8Path(1.0, (0.0, 0.5, 1.5), plane="xz"),
    LissajousPath(0.6, 0.4, 3, 2, np.pi / 2),
]


def test_closed_forms() -> None:
    th = TH
    c = CirclePath(0.7, (0.1, -0.2, 1.0)).position(th)
    np.testing.assert_allclose(c, np.column_stack([0.1 + 0.7 * np.cos(th),
                                                   -0.2 + 0.7 * np.sin(th),
                                                   np.full_like(th, 1.0)]), atol=1e-15)
    cw = CirclePath(0.3, direction=-1).position(th)
    np.testing.assert_allclose(cw[:, 1], -0.3 * np.sin(th), atol=1e-15)
    f = Figure8Path(1.3).position(th)
    np.testing.assert_allclose(f[:, :2], np.column_stack([1.3 * np.sin(th),
                                                          0.65 * np.sin(2 * th)]), atol=1e-15)
    v = Figure8Path(1.0, (0.0, 0.5, 1.5), plane="xz").position(th)
    np.testing.assert_allclose(v, np.column_stack([np.sin(th), np.full_like(th, 0.5),
                                                   1.5 + 0.5 * np.sin(2 * th)]), atol=1e-15)
    li = LissajousPath(0.6, 0.4, 3, 2, np.pi / 2).position(th)
    np.testing.assert_allclose(li[:, :2], np.column_stack([0.6 * np.cos(3 * th),
                                                           0.4 * np.sin(2 * th)]), atol=1e-14)


@pytest.mark.parametrize("path", PATHS, ids=lambda p: type(p).__name__)
def test_derivatives_match_finite_differences(path: object) -> None:
    h = 1e-5
    for n in (1, 2, 3):
        lo = path.derivative(TH - h, n - 1)  # type: ignore[attr-defined]
        hi = path.derivative(TH + h, n - 1)  # type: ignore[attr-defined]
        np.testing.assert_allclose(path.derivative(TH, n),  # type: ignore[attr-defined]
                                   (hi - lo) / (2 * h), atol=1e-6 * 4**n)


def test_state_scales_with_the_phase_rate() -> None:
    path = CirclePath(0.3)
    T = 1.515
    p, v, a = path.state(TH, T)
    w = 2 * np.pi / T
    np.testing.assert_allclose(np.linalg.norm(v[:, :2], axis=1), w * 0.3, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a[:, :2], axis=1), w * w * 0.3, rtol=1e-12)
    np.testing.assert_allclose(a[:, :2], -w * w * (p[:, :2]), atol=1e-12)
    with pytest.raises(SimulationError, match="period"):
        path.state(TH, 0.0)


def test_length_and_period_for_speed() -> None:
    assert CirclePath(0.5).length() == pytest.approx(np.pi, rel=1e-9)
    # NanoBench's circle: R 1 m at 1 m/s is 6.28 s a lap.
    assert CirclePath(1.0).period_for_speed(1.0) == pytest.approx(2 * np.pi, rel=1e-9)


def test_table_spline_reproduces_a_smooth_path(tmp_path: Path) -> None:
    truth = Figure8Path(1.0, plane="xz")
    T, n = 4.0, 400
    t = T * np.arange(n) / n
    xyz = truth.position(2 * np.pi * t / T)
    csv = tmp_path / "path.csv"
    np.savetxt(csv, np.column_stack([t, xyz]), delimiter=",", header="t,x,y,z", comments="")
    table = make_path(str(csv))
    assert isinstance(table, TablePath)
    assert table.period_s == pytest.approx(T, rel=1e-12)
    th = np.linspace(0, 4 * np.pi, 101)
    np.testing.assert_allclose(table.position(th), truth.position(th), atol=1e-6)
    np.testing.assert_allclose(table.derivative(th, 1), truth.derivative(th, 1), atol=1e-4)
    np.testing.assert_allclose(table.derivative(th, 2), truth.derivative(th, 2), atol=5e-3)
    # A closed table (last row repeats the first) has period t[-1].
    closed = TablePath(np.append(t, T), np.vstack([xyz, xyz[:1]]))
    assert closed.period_s == pytest.approx(T)
    np.testing.assert_allclose(closed.position(th), table.position(th), atol=1e-12)


@pytest.mark.parametrize("text, match", [
    ("a,b\n1,2\n", "columns t,x,y,z"),
    ("t,x,y,z\n0,1,2\n", "line 2"),
    ("t,x,y,z\n0,0,0,0\n1,1,1,1\n", "at least 4 rows"),
    ("t,x,y,z\n0,0,0,0\n1,1,1,1\n1,2,2,2\n3,0,1,0\n", "strictly increasing"),
    ("t,x,y,z\n0,0,0,0\n1,nan,1,1\n2,2,2,2\n3,0,1,0\n", "NaN"),
])
def test_bad_tables(tmp_path: Path, text: str, match: str) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    with pytest.raises(SimulationError, match=match):
        TablePath.from_csv(csv)


def test_bad_parameters() -> None:
    with pytest.raises(SimulationError, match="unknown path"):
        make_path("spiral")
    with pytest.raises(SimulationError, match="plane"):
        Figure8Path(1.0, plane="yz")
    with pytest.raises(SimulationError, match="positive integer"):
        LissajousPath(a=1.5)
    with pytest.raises(SimulationError, match="radius"):
        CirclePath(-1.0)
    with pytest.raises(SimulationError, match="cannot read"):
        TablePath.from_csv("/nonexistent/path.csv")
