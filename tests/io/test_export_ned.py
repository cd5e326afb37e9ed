"""Setpoint tables in NED (``ilctool export --frame ned``) for PX4 offboard
``TrajectorySetpoint`` and ArduPilot Guided ``SET_POSITION_TARGET_LOCAL_NED``: the conversion
against its closed form, a known point and the round trip ENU -> NED -> ENU."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError
from ilctool.io import files
from ilctool.io.export import render_path_export, write_path_export
from ilctool.io.frames import NED_TO_ZUP, ned_to_zup, zup_to_ned
from ilctool.io.setpoints import NED_COLUMNS, SETPOINT_COLUMNS, read_setpoints, setpoint_table

PERIOD = 8.0


def figure8() -> NominalPath:
    """x = 1.3 sin th (east), y = 0.4 sin 2 th (north), z = 1 + 0.1 cos th (up)."""
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0], b[1, 1], a[0, 2] = 1.3, 0.4, 0.1
    return NominalPath(PERIOD, [0.0, 0.0, 1.0], a, b)


def test_known_point_and_round_trip():
    assert zup_to_ned([[1.0, 2.0, 3.0]]).tolist() == [[2.0, 1.0, -3.0]]  # (N, E, D) = (y, x, -z)
    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3))
    np.testing.assert_array_equal(ned_to_zup(zup_to_ned(v)), v)
    np.testing.assert_array_equal(zup_to_ned(ned_to_zup(v)), v)
    np.testing.assert_array_equal(zup_to_ned(v), v @ np.linalg.inv(NED_TO_ZUP).T)


def test_ned_table_matches_the_closed_form():
    text = render_path_export("setpoints", figure8(), nominal_only=True, rate_hz=50.0,
                              frame="ned")
    lines = text.splitlines()
    assert lines[0] == ",".join(NED_COLUMNS)
    rows = np.array([[float(c) for c in ln.split(",")] for ln in lines[1:]])
    assert rows.shape == (400, 10)  # 8 s at 50 Hz
    t = rows[:, 0]
    w = 2 * math.pi / PERIOD
    th = w * t
    north, east, down = 0.4 * np.sin(2 * th), 1.3 * np.sin(th), -(1.0 + 0.1 * np.cos(th))
    v_n, v_e, v_d = 0.8 * w * np.cos(2 * th), 1.3 * w * np.cos(th), 0.1 * w * np.sin(th)
    a_n, a_e, a_d = -1.6 * w**2 * np.sin(2 * th), -1.3 * w**2 * np.sin(th), 0.1 * w**2 * np.cos(th)
    expect = np.column_stack([north, east, down, v_n, v_e, v_d, a_n, a_e, a_d])
    np.testing.assert_allclose(rows[:, 1:], expect, atol=1e-12)


def test_ned_table_reads_back_as_the_enu_table(tmp_path: Path):
    corr = Corrections(iteration=1, order=1, omega=2 * math.pi / PERIOD, inputs=("x", "y", "z"),
                       r0=np.array([0.01, -0.02, 0.03]), r=np.array([[0.02, 0.0, -0.01]]),
                       s=np.array([[0.0, 0.03, 0.0]]))
    enu = write_path_export(tmp_path / "enu.csv", "setpoints", figure8(), corr, rate_hz=40.0)
    ned = write_path_export(tmp_path / "ned.csv", "setpoints", figure8(), corr, rate_hz=40.0,
                            frame="ned")
    assert enu.read_text().splitlines()[0] == ",".join(SETPOINT_COLUMNS)
    a, b = read_setpoints(enu), read_setpoints(ned)
    np.testing.assert_array_equal(a.t, b.t)
    for name in ("position", "velocity", "acceleration"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-15)


def test_frame_ned_is_for_setpoint_tables_only():
    with pytest.raises(CorrectionsError, match="--frame ned applies to --format setpoints, "
                                               "not crazyflie"):
        render_path_export("crazyflie", figure8(), frame="ned")
    with pytest.raises(CorrectionsError, match="frame must be one of enu, ned"):
        render_path_export("setpoints", figure8(), frame="nwu")


def test_export_command_frame_ned(capsys, tmp_path: Path):
    corr = Corrections(iteration=1, order=2, omega=2 * math.pi / PERIOD, inputs=("x", "y", "z"),
                       r0=np.zeros(3), r=np.zeros((2, 3)), s=np.zeros((2, 3)))
    corr = replace(corr, nominal=figure8().as_dict())
    files.write_corrections(tmp_path / "corr.json", corr)
    out = tmp_path / "ned.csv"
    with pytest.raises(SystemExit) as info:
        main(["export", str(tmp_path / "corr.json"), "--format", "setpoints", "--frame", "ned",
              "--rate", "25", "-o", str(out)])
    assert info.value.code == 0, capsys.readouterr().err
    assert "(setpoints, NED)" in capsys.readouterr().out
    table = read_setpoints(out)
    ref = setpoint_table(figure8(), 25.0)
    np.testing.assert_allclose(table.position, ref.position, atol=1e-15)
    assert out.read_text().splitlines()[0] == ",".join(NED_COLUMNS)
    with pytest.raises(SystemExit) as info:
        main(["export", str(tmp_path / "corr.json"), "--format", "ros2-params", "--frame",
              "ned", "-o", str(tmp_path / "p.yaml")])
    assert info.value.code == 1
    assert "--frame ned applies to --format setpoints" in capsys.readouterr().err
    assert not (tmp_path / "p.yaml").exists()
