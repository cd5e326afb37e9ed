r"""What the flight side flies: setpoint tables and Crazyflie trajectories of a periodic path.

Two artefacts of a :class:`~ilctool.core.paths.nominal.NominalPath` (usually the shaped path: the
nominal path plus learned setpoint offsets, :func:`shaped_path`):

**Setpoint table** (:func:`setpoint_table`, :func:`setpoints_csv`, :func:`read_setpoints`): CSV
with the header ``t,x,y,z,vx,vy,vz,ax,ay,az`` and one row per sample of one period. ``t`` in s
from 0 at phase 0, uniform: ``n = round(T * rate)`` rows, ``t_i = i T / n`` (so the rate is
``n / T``, the requested rate up to rounding, and the table closes exactly: the row after the
last is row 0 again). Inertial frame, SI, z up; velocities and accelerations are the exact
derivatives of the path. The flight side loops it from row 0 (PX4 offboard
``trajectory_setpoint``, mavros, a Crazyflie full-state stream).

With ``frame="ned"`` the same table is written in NED for autopilots that take local NED
setpoints (PX4 offboard ``TrajectorySetpoint`` ``position``/``velocity``/``acceleration``,
ArduPilot Guided ``SET_POSITION_TARGET_LOCAL_NED`` ``x y z vx vy vz afx afy afz`` in
``MAV_FRAME_LOCAL_NED``): header :data:`NED_COLUMNS`, values converted with
:func:`~ilctool.io.frames.zup_to_ned`, ``(north, east, down) = (y, x, -z)``. The origin is the
one of ilctool's frame: the path's own coordinates (relative to the autopilot's local origin,
EKF origin or home, only if the path was given so). :func:`parse_setpoints` reads both
headers and returns z-up values.

**Crazyflie trajectory** (:func:`crazyflie_pieces`, :func:`crazyflie_csv`): the piecewise
polynomial CSV that the Crazyflie high-level commander uploads (``uploadTrajectory`` in
crazyflie-lib-python, ``uav_trajectory.py`` of Crazyswarm): header
``Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7``, one row per piece; piece ``i``
is ``x(tau) = sum_j x^j tau^j`` for local time ``tau`` in ``[0, Duration]``. The pieces cover one
period from phase 0 in equal durations; each is the degree-7 Hermite interpolant of the path's
exact position, velocity, acceleration and jerk at both of its ends, so the trajectory is
continuous in position, velocity, acceleration and jerk (C3, also across the end of the period
into the next lap), and the number of pieces is the smallest that keeps it within ``tol_m`` of
the path (checked on a grid of 64 points a piece). Yaw is 0. The firmware's trajectory memory
holds 4096 bytes of 132-byte pieces, so at most :data:`CRAZYFLIE_MAX_PIECES`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ilctool.core.paths.nominal import AXES as OFFSET_INPUTS  # setpoint offsets, m
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError, FileFormatError, MismatchError
from ilctool.io import limits
from ilctool.io.frames import zup_to_ned
from ilctool.io.inputs import check_input
from ilctool.io.numbers import MAX_PERIOD_S, MAX_VALUE
from ilctool.io.outputs import atomic_write_text

__all__ = [
    "SETPOINT_COLUMNS",
    "NED_COLUMNS",
    "TABLE_FRAMES",
    "CRAZYFLIE_COLUMNS",
    "CRAZYFLIE_MAX_PIECES",
    "MAX_TABLE_ROWS",
    "SetpointTable",
    "shaped_path",
    "setpoint_table",
    "setpoints_csv",
    "read_setpoints",
    "parse_setpoints",
    "crazyflie_pieces",
    "crazyflie_csv",
    "evaluate_crazyflie",
    "write_setpoints",
]

#: Columns of a setpoint table.
SETPOINT_COLUMNS: tuple[str, ...] = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
#: Columns of a setpoint table in NED (``frame="ned"``): m, m/s, m/s^2.
NED_COLUMNS: tuple[str, ...] = ("t", "north", "east", "down", "v_north", "v_east", "v_down",
                                "a_north", "a_east", "a_down")
#: Frames a setpoint table is written in: ilctool's z-up ENU, or NED.
TABLE_FRAMES: tuple[str, ...] = ("enu", "ned")
#: Columns of a Crazyflie piecewise-polynomial trajectory.
CRAZYFLIE_COLUMNS: tuple[str, ...] = ("Duration",) + tuple(
    f"{axis}^{j}" for axis in ("x", "y", "z", "yaw") for j in range(8))
#: Pieces that fit the Crazyflie's 4 KiB trajectory memory (132 bytes each).
CRAZYFLIE_MAX_PIECES = 31
#: Most rows a setpoint table may have (one period; about 28 h at 100 Hz).
MAX_TABLE_ROWS = 10_000_000


@dataclass(frozen=True, eq=False)
class SetpointTable:
    """One period of setpoints, uniform in time from phase 0.

    Attributes
    ----------
    t : (n,) array
        s, ``t_i = i * dt`` from 0.
    position, velocity, acceleration : (n, 3) arrays
        m, m/s, m/s^2 (inertial, z up).
    dt : float
        Sample interval, s.
    source : str
        Where it came from (file name) for messages.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    dt: float
    source: str = ""

    @property
    def period_s(self) -> float:
        """``n * dt``: the table loops after its last row."""
        return float(self.t.shape[0] * self.dt)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def as_array(self) -> np.ndarray:
        """``(n, 10)``: the columns :data:`SETPOINT_COLUMNS`."""
        return np.column_stack((self.t, self.position, self.velocity, self.acceleration))


def shaped_path(nominal: NominalPath, corrections: Corrections | None) -> NominalPath:
    """The nominal path plus the setpoint offsets of ``corrections`` (``None``: unchanged).

    Raises
    ------
    MismatchError
        The corrections are not setpoint offsets ``x, y, z``, or their ``omega`` is not the
        path's ``2 pi / T``.
    """
    if corrections is None:
        return nominal
    if tuple(corrections.inputs) != OFFSET_INPUTS:
        raise MismatchError(f"corrections have inputs {', '.join(corrections.inputs)}; a path "
                            f"export needs setpoint offsets {', '.join(OFFSET_INPUTS)}")
    if not math.isclose(abs(corrections.omega), nominal.omega, rel_tol=1e-9):
        raise MismatchError(f"corrections omega {corrections.omega:.12g} rad/s does not match "
                            f"the path's 2 pi / T = {nominal.omega:.12g} rad/s")
    return nominal.shaped(corrections.r0, corrections.r, corrections.s)


def _rows(period_s: float, rate_hz: float) -> int:
    if isinstance(rate_hz, bool) or not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise CorrectionsError(f"setpoint rate must be a positive number of Hz, got {rate_hz!r}")
    n = int(round(period_s * rate_hz))
    if n < 3:
        raise CorrectionsError(f"a period of {period_s:g} s at {rate_hz:g} Hz gives {n} rows; "
                               "need at least 3")
    if n > MAX_TABLE_ROWS:
        raise CorrectionsError(f"a period of {period_s:g} s at {rate_hz:g} Hz gives {n} rows, "
                               f"more than {MAX_TABLE_ROWS}")
    limits.check(f"a period of {period_s:g} s at {rate_hz:g} Hz: rows", n,
                 limits.current().export_rows, "export_rows", nbytes=False)
    return n


def setpoint_table(path: NominalPath, rate_hz: float = 100.0) -> SetpointTable:
    """Sample one period of ``path`` (see the module docstring for the timing rule)."""
    n = _rows(path.period_s, float(rate_hz))
    dt = path.period_s / n
    t = np.arange(n) * dt
    theta = 2.0 * math.pi * np.arange(n) / n
    return SetpointTable(t, path.evaluate(theta, 0), path.evaluate(theta, 1),
                         path.evaluate(theta, 2), dt)


def setpoints_csv(path: NominalPath, rate_hz: float = 100.0, frame: str = "enu") -> str:
    """The setpoint table of ``path`` as CSV text (full float precision), in ``frame``
    (``"enu"``: ilctool's z-up frame, header :data:`SETPOINT_COLUMNS`; ``"ned"``: header
    :data:`NED_COLUMNS`, see the module docstring)."""
    if frame not in TABLE_FRAMES:
        raise CorrectionsError(f"setpoint table frame must be one of {', '.join(TABLE_FRAMES)}, "
                               f"got {frame!r}")
    table = setpoint_table(path, rate_hz).as_array()
    if frame == "ned":
        for j in (1, 4, 7):
            table[:, j : j + 3] = zup_to_ned(table[:, j : j + 3])
    lines = [",".join(SETPOINT_COLUMNS if frame == "enu" else NED_COLUMNS)]
    lines += [",".join(repr(float(v)) for v in row) for row in table]
    return "\n".join(lines) + "\n"


def parse_setpoints(text: str, source: str = "setpoints") -> SetpointTable:
    """Parse setpoint-table CSV text (see :func:`read_setpoints`)."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise FileFormatError(f"{source}: empty setpoint table")
    header = tuple(c.strip() for c in lines[0].split(","))
    if header not in (SETPOINT_COLUMNS, NED_COLUMNS):
        raise FileFormatError(f"{source}: header must be {','.join(SETPOINT_COLUMNS)} (or, in "
                              f"NED, {','.join(NED_COLUMNS)}), got {lines[0][:200]}")
    body = lines[1:]
    if len(body) < 3:
        raise FileFormatError(f"{source}: a setpoint table needs at least 3 rows, got "
                              f"{len(body)}")
    if len(body) > MAX_TABLE_ROWS:
        raise FileFormatError(f"{source}: more than {MAX_TABLE_ROWS} rows")
    data = np.empty((len(body), len(SETPOINT_COLUMNS)))
    for i, line in enumerate(body):
        cells = line.split(",")
        if len(cells) != len(SETPOINT_COLUMNS):
            raise FileFormatError(f"{source}: row {i + 1} has {len(cells)} columns, expected "
                                  f"{len(SETPOINT_COLUMNS)}")
        try:
            data[i] = [float(c) for c in cells]
        except ValueError:
            raise FileFormatError(f"{source}: row {i + 1} holds a cell that is not a "
                                  "number") from None
    if not np.all(np.isfinite(data)):
        raise FileFormatError(f"{source}: non-finite value in the setpoint table")
    peak = float(np.max(np.abs(data[:, 1:])))
    if peak > MAX_VALUE:
        raise FileFormatError(f"{source}: a position, velocity or acceleration of {peak:.4g}, "
                              f"beyond the +-{MAX_VALUE:.0e} ilctool accepts")
    t = data[:, 0]
    if float(t[-1]) > MAX_PERIOD_S:
        raise FileFormatError(f"{source}: t reaches {float(t[-1]):.6g} s; a period is at most "
                              f"{MAX_PERIOD_S:.0e} s")
    dt = (t[-1] - t[0]) / (len(t) - 1)
    if abs(t[0]) > 1e-9 or not dt > 0.0:
        raise FileFormatError(f"{source}: t must start at 0 and increase")
    # uniform up to the rounding of a printed time (1 us) or 0.01 % of a sample interval
    if np.max(np.abs(np.diff(t) - dt)) > 1e-6 + 1e-4 * dt:
        raise FileFormatError(f"{source}: t is not uniform (row 0 = phase 0, one period, "
                              "uniform samples)")
    if header == NED_COLUMNS:
        from ilctool.io.frames import ned_to_zup

        for j in (1, 4, 7):
            data[:, j : j + 3] = ned_to_zup(data[:, j : j + 3])
    return SetpointTable(np.arange(len(t)) * dt, data[:, 1:4].copy(), data[:, 4:7].copy(),
                         data[:, 7:10].copy(), float(dt), source)


def read_setpoints(file: str | os.PathLike[str]) -> SetpointTable:
    """Read a setpoint table written by :func:`setpoints_csv` (or by hand, same layout).

    Raises
    ------
    FileFormatError
        Unreadable file, wrong header, non-numeric or non-finite cells, fewer than 3 rows,
        times that do not start at 0 or are not uniform.
    """
    p = check_input(file, what="setpoint table", directory_ok=False)
    try:
        size = p.stat().st_size
        from ilctool.io import limits

        limits.check(f"{p}: setpoint table", size, limits.current().table_text_bytes,
                     "table_text_bytes")
        if size > MAX_TABLE_ROWS * 400:
            raise FileFormatError(f"{p}: too large for a setpoint table ({size} bytes)")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileFormatError(f"{p}: does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{p}: cannot be read ({exc})") from None
    return parse_setpoints(text, str(p))


# ---------------------------------------------------------------------------------------------
# Crazyflie piecewise polynomials
# ---------------------------------------------------------------------------------------------


def _hermite7(h: float, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Coefficients (8, k) of degree-7 polynomials on ``[0, h]`` matching value and the first
    three derivatives at both ends; ``start``, ``end`` are ``(4, k)`` (derivative order, axis)."""
    c = np.empty((8, start.shape[1]))
    c[0], c[1], c[2], c[3] = start[0], start[1], start[2] / 2.0, start[3] / 6.0
    powers = np.arange(8)
    m = np.zeros((4, 4))
    rhs = np.empty((4, start.shape[1]))
    for d in range(4):
        # d-th derivative of tau^j at tau = h: j!/(j-d)! h^(j-d)
        fall = np.array([math.perm(j, d) if j >= d else 0 for j in powers], dtype=np.float64)
        row = fall * np.array([h ** (j - d) if j >= d else 0.0 for j in powers])
        m[d] = row[4:]
        rhs[d] = end[d] - row[:4] @ c[:4]
    c[4:] = np.linalg.solve(m, rhs)
    return c


def _pieces(path: NominalPath, m: int) -> np.ndarray:
    h = path.period_s / m
    theta = 2.0 * math.pi * np.arange(m + 1) / m
    derivs = np.stack([path.evaluate(theta, d) for d in range(4)])  # (4, m+1, 3)
    rows = np.zeros((m, len(CRAZYFLIE_COLUMNS)))
    rows[:, 0] = h
    for i in range(m):
        c = _hermite7(h, derivs[:, i, :], derivs[:, i + 1, :])  # (8, 3)
        rows[i, 1:25] = c.T.reshape(-1)
    return rows


def evaluate_crazyflie(rows: np.ndarray, t_s: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Evaluate Crazyflie pieces ``rows`` (``(m, 33)``) at times ``t_s`` from the start.

    Times beyond the total duration wrap around (the trajectory is flown lap after lap).
    Returns ``(n, 3)``: x, y, z (or their ``derivative``-th time derivative).
    """
    rows = np.asarray(rows, dtype=np.float64)
    dur = rows[:, 0]
    edges = np.concatenate(([0.0], np.cumsum(dur)))
    t = np.mod(np.asarray(t_s, dtype=np.float64), edges[-1])
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, rows.shape[0] - 1)
    tau = t - edges[idx]
    coef = rows[idx, 1:25].reshape(-1, 3, 8)  # (n, axis, power)
    out = np.zeros((t.shape[0], 3))
    for j in range(7, derivative - 1, -1):
        factor = math.perm(j, derivative)
        out = out * tau[:, None] + factor * coef[:, :, j]
    return out


def crazyflie_pieces(path: NominalPath, *, tol_m: float = 1e-4,
                     pieces: int | None = None) -> np.ndarray:
    """Piecewise degree-7 polynomials of one period of ``path`` (module docstring).

    Parameters
    ----------
    path : NominalPath
    tol_m : float
        Largest position error allowed against the path, m (checked on 64 points a piece).
    pieces : int, optional
        Use exactly this many pieces instead of the fewest that meet ``tol_m``.

    Returns
    -------
    (m, 33) array
        Rows in the column order :data:`CRAZYFLIE_COLUMNS`.

    Raises
    ------
    CorrectionsError
        No number of pieces up to :data:`CRAZYFLIE_MAX_PIECES` meets ``tol_m`` (the path is too
        fast or too detailed for one upload), or ``pieces`` is out of range.
    """
    if pieces is not None:
        if isinstance(pieces, bool) or int(pieces) != pieces or not (
                1 <= pieces <= CRAZYFLIE_MAX_PIECES):
            raise CorrectionsError(f"crazyflie pieces must be an integer in "
                                   f"[1, {CRAZYFLIE_MAX_PIECES}], got {pieces!r}")
        return _pieces(path, int(pieces))
    if not (math.isfinite(tol_m) and tol_m > 0.0):
        raise CorrectionsError(f"crazyflie tolerance must be positive, got {tol_m!r}")
    worst = float("inf")
    for m in range(2, CRAZYFLIE_MAX_PIECES + 1):
        rows = _pieces(path, m)
        grid = np.arange(64 * m) * (path.period_s / (64 * m))
        worst = float(np.max(np.abs(evaluate_crazyflie(rows, grid)
                                    - path.evaluate(path.phase_at(grid)))))
        if worst <= tol_m:
            return rows
    raise CorrectionsError(f"the path needs more than {CRAZYFLIE_MAX_PIECES} polynomial pieces "
                           f"to stay within {tol_m * 1e3:g} mm (error {worst * 1e3:.3g} mm with "
                           f"{CRAZYFLIE_MAX_PIECES}); the Crazyflie cannot hold it in one upload")


def crazyflie_csv(path: NominalPath, *, tol_m: float = 1e-4, pieces: int | None = None) -> str:
    """The Crazyflie trajectory of ``path`` as CSV text (header :data:`CRAZYFLIE_COLUMNS`)."""
    rows = crazyflie_pieces(path, tol_m=tol_m, pieces=pieces)
    lines = [",".join(CRAZYFLIE_COLUMNS)]
    lines += [",".join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_setpoints(target: str | os.PathLike[str], path: NominalPath, *,
                    rate_hz: float = 100.0, force: bool = False, frame: str = "enu") -> Path:
    """Write the setpoint table of ``path`` atomically (refusing to overwrite unless forced)."""
    return atomic_write_text(target, setpoints_csv(path, rate_hz, frame), force=force)
