"""Trajectory CSV reading and writing, and bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.errors import FileFormatError, OutputExistsError
from ilctool.io.trajectory_csv import (
    COLUMNS,
    parse_trajectory_csv,
    read_trajectory_csv,
    trajectory_csv,
    write_trajectory_csv,
)


def _trajectory() -> PolynomialTrajectory:
    rng = np.random.default_rng(0)
    return PolynomialTrajectory(rng.uniform(0.5, 1.0, 5), rng.normal(size=(5, 4, 8)))


def test_round_trip_is_exact(tmp_path: Path) -> None:
    traj = _trajectory()
    path = write_trajectory_csv(tmp_path / "t.csv", traj)
    back = read_trajectory_csv(path)
    np.testing.assert_array_equal(back.durations, traj.durations)
    np.testing.assert_array_equal(back.coefficients, traj.coefficients)
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)
    with pytest.raises(OutputExistsError):
        write_trajectory_csv(path, traj)


def test_column_layout_is_duration_then_x_y_z_yaw() -> None:
    row = [2.0] + list(range(32))
    traj = parse_trajectory_csv("\n".join([",".join(COLUMNS), ",".join(map(str, row))]))
    assert traj.durations[0] == 2.0
    np.testing.assert_array_equal(traj.coefficients[0, 1], np.arange(8, 16))  # y^0..y^7
    np.testing.assert_array_equal(traj.coefficients[0, 3], np.arange(24, 32))  # yaw
    # no header, spaces and a trailing comma, a comment line
    text = "# figure\n" + ", ".join(map(str, row)) + ",\n"
    again = parse_trajectory_csv(text)
    np.testing.assert_array_equal(again.coefficients, traj.coefficients)


def test_lower_orders_are_padded_on_writing() -> None:
    traj = PolynomialTrajectory([1.0], np.ones((1, 4, 3)))
    back = parse_trajectory_csv(trajectory_csv(traj))
    assert back.order == 7
    np.testing.assert_allclose(back.position(np.array([0.5])), traj.position(np.array([0.5])))


@pytest.mark.parametrize("text, match", [
    ("", "no trajectory pieces"),
    ("Duration,x^0\n1,2\n", "header"),
    (",".join(COLUMNS) + "\n", "no trajectory pieces"),
    (",".join(COLUMNS) + "\n1,2,3\n", "line 2 has 3 columns"),
    (",".join(COLUMNS) + "\n" + ",".join(["1"] * 32 + ["x"]) + "\n", "not a number"),
    (",".join(COLUMNS) + "\n" + ",".join(["1"] * 32 + ["nan"]) + "\n", "non-finite"),
    (",".join(COLUMNS) + "\n" + ",".join(["0"] + ["1"] * 32) + "\n", "Duration must be positive"),
    (",".join(COLUMNS) + "\n" + ",".join(["1"] * 500) + "\n", "more than 33 columns"),
])
def test_bad_files_are_one_line_errors(text: str, match: str) -> None:
    with pytest.raises(FileFormatError, match=match) as info:
        parse_trajectory_csv(text, "f.csv")
    assert "\n" not in str(info.value) and str(info.value).startswith("f.csv")


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="does not exist"):
        read_trajectory_csv(tmp_path / "nope.csv")
    with pytest.raises(FileFormatError, match="directory"):
        read_trajectory_csv(tmp_path)
