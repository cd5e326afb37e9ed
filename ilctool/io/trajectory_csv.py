r"""Piecewise polynomial trajectory CSV: read and write :class:`PolynomialTrajectory`.

The layout Crazyswarm (``figure8.csv``, ``uav_trajectory.py``) and the Crazyflie high-level
commander use: one row per piece, 33 columns
``Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7``; ``Duration`` in s, coefficients
of ``(tau - tau_i)^j`` in m (rad for yaw) per s^j. The header row is optional on reading (a first
row of numbers is a piece); column names are compared without case and spaces. Lines that are
empty or start with ``#`` are skipped; a trailing comma on a row is allowed.

Reading is bounded: the file size, the number of rows (:data:`MAX_ROWS`) and of cells per row
are checked before anything is parsed; every value must be finite and every duration positive.
Errors are one line naming the file and the row.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from ilctool.core.paths.trajectory import AXES, ORDER, PolynomialTrajectory
from ilctool.errors import FileFormatError, TrajectoryError
from ilctool.io.outputs import atomic_write_text

__all__ = [
    "COLUMNS",
    "MAX_ROWS",
    "MAX_BYTES",
    "parse_trajectory_csv",
    "read_trajectory_csv",
    "trajectory_csv",
    "write_trajectory_csv",
    "file_sha256",
]

#: Column names of the CSV, in order.
COLUMNS: tuple[str, ...] = ("Duration",) + tuple(f"{a}^{j}" for a in AXES for j in range(ORDER + 1))
#: Most pieces a trajectory file may hold.
MAX_ROWS = 100_000
#: Largest trajectory file read, bytes (a row of 33 full-precision numbers is under 1 KiB).
MAX_BYTES = MAX_ROWS * 1024


def _is_header(cells: list[str]) -> bool:
    try:
        float(cells[0])
    except ValueError:
        return True
    return False


def parse_trajectory_csv(text: str, source: str = "trajectory") -> PolynomialTrajectory:
    """Parse trajectory CSV text (module docstring); timescale 1, offset 0.

    Raises
    ------
    FileFormatError
        No pieces, too many rows, a wrong header or column count, a cell that is not a finite
        number, a non-positive duration.
    """
    lines = text.splitlines()
    if len(lines) > MAX_ROWS + 1 + 1000:  # header and some comment lines
        raise FileFormatError(f"{source}: more than {MAX_ROWS} rows")
    rows: list[list[float]] = []
    n_col = len(COLUMNS)
    header_seen = False
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.count(",") > n_col + 1:
            raise FileFormatError(f"{source}: line {number} has more than {n_col} columns")
        cells = [c.strip() for c in line.split(",")]
        if cells and cells[-1] == "":
            cells.pop()
        if not rows and not header_seen and _is_header(cells):
            names = tuple(c.replace(" ", "").lower() for c in cells)
            if names != tuple(c.lower() for c in COLUMNS):
                raise FileFormatError(f"{source}: header must be {','.join(COLUMNS[:3])},...,"
                                      f"yaw^7 ({n_col} columns), got {line[:120]}")
            header_seen = True
            continue
        if len(cells) != n_col:
            raise FileFormatError(f"{source}: line {number} has {len(cells)} columns, expected "
                                  f"{n_col} (Duration, then x, y, z, yaw coefficients 0..7)")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise FileFormatError(f"{source}: line {number} holds a cell that is not a "
                                  "number") from None
        if not all(np.isfinite(values)):
            raise FileFormatError(f"{source}: line {number} holds a non-finite value")
        if not values[0] > 0.0:
            raise FileFormatError(f"{source}: line {number}: Duration must be positive, got "
                                  f"{cells[0]}")
        rows.append(values)
    if not rows:
        raise FileFormatError(f"{source}: no trajectory pieces")
    data = np.array(rows)
    coefficients = data[:, 1:].reshape(len(rows), len(AXES), ORDER + 1)
    try:
        return PolynomialTrajectory(data[:, 0], coefficients)
    except TrajectoryError as exc:  # bounds already checked; kept for a one-line message
        raise FileFormatError(f"{source}: {exc}") from None


def read_trajectory_csv(file: str | os.PathLike[str]) -> PolynomialTrajectory:
    """Read a piecewise polynomial trajectory CSV (see :func:`parse_trajectory_csv`)."""
    p = Path(file)
    try:
        size = p.stat().st_size
        if size > MAX_BYTES:
            raise FileFormatError(f"{p}: too large for a trajectory ({size} bytes, at most "
                                  f"{MAX_BYTES})")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileFormatError(f"{p}: does not exist") from None
    except IsADirectoryError:
        raise FileFormatError(f"{p}: is a directory, not a trajectory CSV") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{p}: cannot be read ({exc})") from None
    return parse_trajectory_csv(text, str(p))


def file_sha256(file: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes: what a fit records to name the trajectory it used."""
    h = hashlib.sha256()
    with open(file, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def trajectory_csv(trajectory: PolynomialTrajectory) -> str:
    """The CSV text of ``trajectory`` (header :data:`COLUMNS`, full float precision).

    The pieces are written as they are in trajectory time; the timescale and the offset are not
    part of the format (the flight side passes them when it starts the trajectory). Orders below
    7 are padded with zero coefficients.

    Raises
    ------
    TrajectoryError
        An order above 7 (the format holds 8 coefficients per axis).
    """
    if trajectory.order > ORDER:
        raise TrajectoryError(f"trajectory: order {trajectory.order} does not fit the CSV "
                              f"format (at most {ORDER})")
    coef = np.zeros((trajectory.n_pieces, len(AXES), ORDER + 1))
    coef[:, :, :trajectory.order + 1] = trajectory.coefficients
    data = np.column_stack([trajectory.durations, coef.reshape(trajectory.n_pieces, -1)])
    lines = [",".join(COLUMNS)]
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    return "\n".join(lines) + "\n"


def write_trajectory_csv(target: str | os.PathLike[str], trajectory: PolynomialTrajectory, *,
                         force: bool = False) -> Path:
    """Write ``trajectory`` as CSV atomically (refusing to overwrite unless ``force``)."""
    return atomic_write_text(target, trajectory_csv(trajectory), force=force)
