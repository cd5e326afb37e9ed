r"""The circle a reference flies: robust detection of the on-circle interval and its geometry.

Pure numpy, no I/O. :func:`estimate_circle` finds where a reference is on a horizontal circle
and the circle's centre, radius, height and signed rate, in a way that survives real setpoints:

1. *Circle* on at most :data:`DETECT_POINTS` evenly strided samples (a 1-hour 200 Hz log needs no
   more to place a circle): an algebraic (Kasa, :func:`fit_circle`) least-squares fit, iterated
   as least trimmed squares on the half of the samples closest to it, so that take-off, approach,
   landing or run-off segments (up to half the samples) do not bias it.
2. *Tolerance* from the data's own scale with a millimetre floor: a sample is on the circle when
   its radial distance is at most
   :math:`\min(\max(16\,\mathrm{rms}_{\text{trimmed}},\ f),\ \max(f,\ 0.02 R))` with the floor
   :math:`f = \min(1\,\mathrm{mm} + 10^{-3} R,\ 0.05 R)`,
   and its height is near the circle's. A generated setpoint is nearly perfect (rms of
   micrometres), so the floor, not the rms, decides: repeated samples and sub-millimetre chord
   sags of a resampled setpoint stay on the circle.
3. *Interval*: off-circle stretches of at most ``max_sag_s`` between on-circle samples are
   bridged (a logging dropout's chord, one bad sample); the longest run is the on-circle
   interval, trimmed of samples standing still at either end. Everything before and after it
   (take-off, approach, landing, run-off) is excluded and reported.
4. *Geometry and rate* refitted on the on-circle samples of the interval (bridged samples left
   out; at most :data:`FIT_POINTS`, evenly strided); the rate is the least-squares slope of
   the unwrapped phase,

   .. math::  \theta = \operatorname{unwrap}\,\operatorname{atan2}(y_{ref} - c_y, x_{ref} - c_x),
              \qquad \theta \approx \theta_0 + \Omega\,t .

A reference that is not a circle (a hover, a line, a figure-eight, a Lissajous curve; near a
circle for less than a round while it travels farther than a round's length off it) raises a
one-line :class:`~ilctool.errors.SegmentationError` starting "no circular reference".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ilctool.errors import LogFormatError, SegmentationError

__all__ = ["Track", "Circle", "DETECT_POINTS", "FIT_POINTS", "MAX_SAG_S", "check_stamps",
           "check_finite", "check_gaps", "fit_circle", "circle_phase", "drop_duplicate_samples",
           "estimate_circle", "tolerance_floor", "LTS_ITERATIONS"]

#: Most reference samples the circle estimate (least trimmed squares) looks at.
DETECT_POINTS = 2048
#: Most on-circle samples of the final circle fit (evenly strided beyond).
FIT_POINTS = 65536
#: Longest off-circle excursion bridged inside the on-circle interval by default, s.
MAX_SAG_S = 0.25
#: Most refits of the least-trimmed-squares circle (each stops early once the circle stops
#: moving). A log that is a quarter far off its circle converges slowly from the fit of all
#: samples: NanoBench B2_circle_medium_rep3 (its setpoint runs 8 m along a line for its last
#: 10 s) needs 22.
LTS_ITERATIONS = 100


@dataclass(frozen=True, eq=False)
class Track:
    """One signal ready for segmentation.

    Attributes
    ----------
    name : str
        What to call it in messages (``"reference topic /vehicle/reference"``).
    t_s : (n,) float array
        Sample times, s (any common origin).
    values : (n, k) float array
        Samples, e.g. ``x, y, z`` in metres (z up) or the iteration number.
    """

    name: str
    t_s: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64).reshape(-1)
        v = np.asarray(self.values, dtype=np.float64)
        if v.ndim == 1:
            v = v[:, None]
        if v.ndim != 2 or v.shape[0] != t.shape[0]:
            raise LogFormatError(
                f"{self.name}: {t.shape[0]} stamps but values of shape {np.shape(self.values)}"
            )
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class Circle:
    """A horizontal circle estimated from the reference.

    Attributes
    ----------
    cx, cy : float
        Centre, m.
    z0 : float
        Height (median reference z on the circle), m.
    radius : float
        R > 0, m.
    omega : float
        Signed rate Omega, rad/s (positive = counter-clockwise seen from above).
    t_start, t_end : float
        Time span of the reference samples on the circle, s.
    theta_start : float
        Unwrapped phase at ``t_start``, rad (``atan2`` of the first sample, in (-pi, pi]).
    n_samples : int
        Reference samples on the circle.
    radial_rms : float
        RMS distance of those samples from the circle, m.
    tolerance_m : float
        Largest radial distance from the circle of a sample counted as on it, m.
    sags : int
        Short excursions off the circle (at most ``max_sag_s``) bridged inside the on-circle
        interval: chord sags of a resampled setpoint, single bad samples.
    repeated : int
        Samples inside the interval that repeat the previous one (a setpoint held while the
        clock advances).
    t_first, t_last : float
        First and last usable reference sample, s: ``t_first .. t_start`` and
        ``t_end .. t_last`` are excluded (take-off, approach, landing, run-off).
    """

    cx: float
    cy: float
    z0: float
    radius: float
    omega: float
    t_start: float
    t_end: float
    theta_start: float
    n_samples: int
    radial_rms: float
    tolerance_m: float = 0.0
    sags: int = 0
    repeated: int = 0
    t_first: float = float("nan")
    t_last: float = float("nan")

    @property
    def period_s(self) -> float:
        """Duration of one round, s."""
        return 2 * np.pi / abs(self.omega)


# ------------------------------------------------------------------------------------------
# sample checks (re-exported by ilctool.core.paths.segmentation)
# ------------------------------------------------------------------------------------------
def check_stamps(track: Track) -> None:
    """Require finite, strictly increasing stamps.

    Raises
    ------
    LogFormatError
        Non-finite, duplicated or backwards stamps (the message gives the first one and how
        many there are).
    """
    t = track.t_s
    if t.size == 0:
        raise LogFormatError(f"{track.name}: no samples")
    if not np.all(np.isfinite(t)):
        raise LogFormatError(f"{track.name}: non-finite stamps")
    d = np.diff(t)
    dup = np.flatnonzero(d == 0)
    back = np.flatnonzero(d < 0)
    if back.size:
        i = int(back[0])
        raise LogFormatError(
            f"{track.name}: {back.size} backwards stamp(s), first at t={t[i + 1]:.6f} s "
            f"after t={t[i]:.6f} s"
        )
    if dup.size:
        raise LogFormatError(
            f"{track.name}: {dup.size} duplicated stamp(s), first at t={t[int(dup[0])]:.6f} s"
        )


def check_finite(track: Track, t0: float, t1: float, columns: Sequence[int] | None = None) -> None:
    """Require finite values for the samples with ``t0 <= t <= t1``.

    Raises
    ------
    LogFormatError
        NaN or infinite values (count and first time).
    """
    sel = (track.t_s >= t0) & (track.t_s <= t1)
    vals = track.values[sel] if columns is None else track.values[sel][:, list(columns)]
    bad = ~np.all(np.isfinite(vals), axis=1)
    if bad.any():
        first = float(track.t_s[sel][bad][0])
        raise LogFormatError(
            f"{track.name}: {int(bad.sum())} sample(s) with NaN or infinite values in the "
            f"window {t0:.3f}..{t1:.3f} s, first at t={first:.3f} s"
        )


def check_gaps(track: Track, t0: float, t1: float, max_gap_s: float) -> None:
    """Require samples no further apart than ``max_gap_s`` over ``[t0, t1]``.

    The distances from ``t0`` to the first sample and from the last sample to ``t1`` count as
    gaps too (a signal that starts late does not cover the window).

    Raises
    ------
    LogFormatError
        The longest gap, where it is and the limit.
    """
    t = track.t_s
    inside = t[(t >= t0) & (t <= t1)]
    pts = np.concatenate([[t0], inside, [t1]])
    gaps = np.diff(pts)
    i = int(np.argmax(gaps))
    if gaps[i] > max_gap_s:
        raise LogFormatError(
            f"{track.name}: gap of {gaps[i]:.3f} s at t={pts[i]:.3f} s in the window "
            f"{t0:.3f}..{t1:.3f} s (limit --max-gap {max_gap_s:g} s)"
        )


# ------------------------------------------------------------------------------------------
# circle geometry
# ------------------------------------------------------------------------------------------
def fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    r"""Algebraic (Kasa) least-squares circle through points ``(x, y)``.

    Solves :math:`x^2 + y^2 = 2 c_x x + 2 c_y y + c` in the least-squares sense (on coordinates
    centred at their mean, for conditioning) and returns :math:`(c_x, c_y, R)` with
    :math:`R = \sqrt{c + c_x^2 + c_y^2}`. Exact for points on a circle; for noisy points on a
    full circle the bias is of the order of the noise variance over R.

    Raises
    ------
    SegmentationError
        Fewer than 3 points, points on a line or at one spot (no circle).
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if x.size < 3:
        raise SegmentationError(f"no circular reference: {x.size} point(s) cannot define a circle")
    mx, my = float(x.mean()), float(y.mean())
    xc, yc = x - mx, y - my
    scale = float(np.sqrt(np.mean(xc**2 + yc**2)))
    if not np.isfinite(scale) or scale < 1e-9:
        raise SegmentationError("no circular reference: the reference does not move horizontally")
    xs, ys = xc / scale, yc / scale
    A = np.column_stack([2 * xs, 2 * ys, np.ones_like(xs)])
    rhs = xs**2 + ys**2
    sol, _, rank, sv = np.linalg.lstsq(A, rhs, rcond=None)
    if rank < 3 or sv[-1] < 1e-9 * sv[0]:
        raise SegmentationError("no circular reference: the reference moves on a line")
    cxs, cys, c = sol
    r2 = c + cxs**2 + cys**2
    if not r2 > 0:
        raise SegmentationError("no circular reference: circle fit failed")
    return mx + scale * float(cxs), my + scale * float(cys), scale * float(np.sqrt(r2))


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """``(i0, i1)`` of the longest run of True in ``mask`` (half-open), ``(0, 0)`` if none."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    if edges.size == 0:
        return 0, 0
    starts, ends = edges[0::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def circle_phase(t_s: np.ndarray, xy: np.ndarray, cx: float, cy: float) -> np.ndarray:
    """Unwrapped phase ``unwrap(atan2(y - cy, x - cx))`` of points ``xy`` (n, 2), rad."""
    xy = np.asarray(xy, dtype=np.float64)
    return _phase(xy[:, 0], xy[:, 1], cx, cy)


def _phase(x: np.ndarray, y: np.ndarray, cx: float, cy: float) -> np.ndarray:
    """:func:`circle_phase` of coordinate arrays ``x``, ``y``."""
    phi = np.arctan2(y - cy, x - cx)
    if phi.size < 2:
        return np.asarray(phi)
    # np.unwrap's rule (steps beyond pi are folded by whole turns), in fewer passes: the
    # correction is a whole number of turns per step, accumulated exactly in integers.
    turns = np.rint(np.diff(phi) * (1.0 / (2 * np.pi)))
    if not turns.any():
        return np.asarray(phi)
    out = phi.copy()
    out[1:] -= (2 * np.pi) * np.cumsum(turns)
    return np.asarray(out)


def drop_duplicate_samples(track: Track) -> Track:
    """``track`` without the rows that repeat the previous row exactly (same stamp, same values).

    A logger that writes a sample twice adds no information; the same stamp with other values
    stays (and is refused by the stamp checks). Returns ``track`` itself when nothing repeats.
    """
    t, v = track.t_s, track.values
    if t.size < 2:
        return track
    at = np.flatnonzero(t[1:] == t[:-1])
    if at.size == 0:
        return track
    a, b = v[at], v[at + 1]
    same = np.all((a == b) | (np.isnan(a) & np.isnan(b)), axis=1)
    if not same.any():
        return track
    keep = np.ones(t.size, dtype=bool)
    keep[at[same] + 1] = False
    return Track(track.name, t[keep], v[keep])


def tolerance_floor(radius: float) -> float:
    """Smallest radial tolerance of :func:`estimate_circle`: 1 mm + 0.1 % of R, <= 5 % of R, m."""
    return min(1e-3 + 1e-3 * radius, 0.05 * radius)


def _bridge(on: np.ndarray, t: np.ndarray, max_sag_s: float) -> tuple[np.ndarray, int]:
    """``on`` with off-runs between on-samples lasting at most ``max_sag_s`` set, and their count.

    A run's duration is the time from the last on-sample before it to the first after it.
    """
    m = np.concatenate([[True], on, [True]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    starts, ends = edges[0::2], edges[1::2]  # off-runs [start, end) in sample indices
    inner = (starts > 0) & (ends < on.size)
    starts, ends = starts[inner], ends[inner]
    short = (t[ends] - t[starts - 1]) <= max_sag_s
    out = on.copy()
    for a, b in zip(starts[short], ends[short], strict=True):
        out[a:b] = True
    return out, int(np.count_nonzero(short))


def _check_radius(radius: float, min_radius_m: float) -> None:
    """SegmentationError (a reason; the caller names the track) for a radius below the least."""
    if radius < min_radius_m:
        raise SegmentationError(
            f"circle radius {radius:.3g} m is below {min_radius_m:g} m (hover?)")


def estimate_circle(
    reference: Track,
    *,
    min_radius_m: float = 0.05,
    max_radial_rms: float = 0.05,
    max_sag_s: float = MAX_SAG_S,
) -> Circle:
    """Estimate where and on which circle a reference flies (steps in the module docstring).

    Parameters
    ----------
    reference : Track
        Reference positions ``x, y, z`` (m); rows with NaN are ignored here.
    min_radius_m : float
        Smallest radius accepted, m.
    max_radial_rms : float
        Largest RMS distance of the on-circle samples from the circle, relative to R.
    max_sag_s : float
        Longest off-circle excursion bridged inside the on-circle interval, s.

    Returns
    -------
    Circle

    Raises
    ------
    SegmentationError
        "no circular reference: ..." when the reference hovers, moves on a line, is not round
        (a figure-eight, a Lissajous curve), or its phase does not advance steadily.
    """
    name = reference.name
    finite = np.all(np.isfinite(reference.values[:, :3]), axis=1) & np.isfinite(reference.t_s)
    if finite.all():
        t, xyz = reference.t_s, reference.values[:, :3]
    else:
        t, xyz = reference.t_s[finite], reference.values[finite][:, :3]
    n = t.size
    if n < 10:
        raise SegmentationError(f"no circular reference: {name} has {n} usable sample(s)")
    # contiguous columns: a log's values are rows of many fields, strided passes are slow
    x, y, z = (np.ascontiguousarray(xyz[:, j]) for j in range(3))
    stride = max(1, -(-n // DETECT_POINTS))
    xd = xyz[::stride]
    nd = xd.shape[0]
    try:
        # Least trimmed squares: refit on the half of the samples closest to the circle, so
        # that a take-off, a hover or a transfer flight (up to half the samples) is ignored.
        keep = np.ones(nd, dtype=bool)
        last = (np.inf, np.inf, np.inf)
        for _ in range(LTS_ITERATIONS):
            cx, cy, radius = fit_circle(xd[keep, 0], xd[keep, 1])
            zc = float(np.median(xd[keep, 2]))
            dr = np.abs(np.hypot(xd[:, 0] - cx, xd[:, 1] - cy) - radius)
            dz = np.abs(xd[:, 2] - zc)
            moved = max(abs(cx - last[0]), abs(cy - last[1]), abs(radius - last[2]))
            if moved <= 1e-12 * radius:  # converged (ties among equal distances may reshuffle)
                break
            last = (cx, cy, radius)
            new = np.zeros(nd, dtype=bool)
            new[np.argsort(np.hypot(dr, dz), kind="stable")[: max(10, nd // 2)]] = True
            if np.array_equal(new, keep):
                break
            keep = new
        _check_radius(radius, min_radius_m)  # a hover: before its tolerance means anything
        # at most 2 % of R: a trimmed half that holds a take-off or a run-off (a short flight)
        # has a large rms, and a tolerance of tens of centimetres would take those legs for
        # part of the circle
        tol_r = min(max(16.0 * float(np.sqrt(np.mean(dr[keep] ** 2))), tolerance_floor(radius)),
                    max(tolerance_floor(radius), 0.02 * radius))
        tol_z = max(16.0 * float(np.sqrt(np.mean(dz[keep] ** 2))), 0.01 + 0.02 * radius)
        # Every sample, at full resolution (cheap: no sorting).
        on = ((np.abs(np.hypot(x - cx, y - cy) - radius) <= tol_r)
              & (np.abs(z - zc) <= tol_z))
        bridged, _ = _bridge(on, t, max_sag_s)
        i0, i1 = _longest_run(bridged)
        # Trim samples at either end of the run where the reference stands still on the
        # circle (the end of a take-off onto it, a stop): they would bias the rate.
        step = np.abs(np.diff(x[i0:i1])) + np.abs(np.diff(y[i0:i1]))
        if step.size:
            moving = np.flatnonzero(step > 0.1 * float(np.median(step[step > 0]))
                                    if np.any(step > 0) else step > 0)
            if moving.size:
                i0, i1 = i0 + int(moving[0]), i0 + int(moving[-1]) + 2
        if i1 - i0 < 10:
            raise SegmentationError("no stretch of samples lies on a circle")
        good = on[i0:i1]
        fit_at = np.flatnonzero(good)
        fit_at = fit_at[:: max(1, -(-fit_at.size // FIT_POINTS))] + i0
        cx, cy, radius = fit_circle(x[fit_at], y[fit_at])
    except SegmentationError as err:
        reason = str(err).removeprefix("no circular reference: ")
        raise SegmentationError(f"no circular reference: {name}: {reason}") from None
    sags = int(np.count_nonzero(np.diff(np.concatenate([[1], good.astype(np.int8)])) < 0))
    rho = np.hypot(x[fit_at] - cx, y[fit_at] - cy)
    radial_rms = float(np.sqrt(np.mean((rho - radius) ** 2)))
    z0 = float(np.median(z[fit_at]))
    try:
        _check_radius(radius, min_radius_m)
    except SegmentationError as err:
        raise SegmentationError(f"no circular reference: {name}: {err}") from None
    if radial_rms > max_radial_rms * radius:
        raise SegmentationError(
            f"no circular reference: {name} is not on a circle (its best circle, R "
            f"{radius:.3g} m about ({cx:.3g}, {cy:.3g}), leaves a radial rms of "
            f"{radial_rms:.3g} m, limit {max_radial_rms * radius:.3g} m): a figure-eight, "
            "Lissajous or other path is not a circle"
        )
    tt = t[i0:i1]
    theta = _phase(x[i0:i1], y[i0:i1], cx, cy)
    span = float(tt[-1] - tt[0])
    if span <= 0:
        raise SegmentationError(f"no circular reference: {name} spans no time")
    tm = tt - tt.mean()
    omega = float(np.dot(tm, theta - theta.mean()) / np.dot(tm, tm))
    dth = np.diff(theta)
    moved = dth != 0
    steady = float(np.mean(np.sign(dth[moved]) == np.sign(omega))) if moved.any() else 0.0
    turned = abs(float(theta[-1] - theta[0]))
    if turned < 2 * np.pi:
        # Less than a round on the circle while the reference travels farther than a round's
        # length off it: an arc of another path (a figure-eight's lobe), not a short flight.
        # Approach and landing legs are a few metres at most.
        off = np.ones(n, dtype=bool)
        off[i0:i1] = False
        steps = np.hypot(np.diff(x), np.diff(y))
        travelled_off = float(np.sum(steps[off[1:] & off[:-1]]))
        if travelled_off > 2 * np.pi * radius:
            raise SegmentationError(
                f"no circular reference: {name} is near a circle (R {radius:.3g} m) for only "
                f"{turned / (2 * np.pi):.2f} round(s) ({tt[0]:.3f}..{tt[-1]:.3f} s) and travels "
                f"{travelled_off:.3g} m off it: a figure-eight, Lissajous or other path is not "
                "a circle"
            )
    if not np.isfinite(omega) or turned < np.pi / 2 or steady < 0.9:
        raise SegmentationError(
            f"no circular reference: {name}: its phase about the fitted centre "
            f"({cx:.3g}, {cy:.3g}) does not advance (turned {np.degrees(turned):.0f} deg "
            f"in {span:.3g} s)"
        )
    repeated = int(np.count_nonzero((np.diff(x[i0:i1]) == 0) & (np.diff(y[i0:i1]) == 0)
                                    & (np.diff(z[i0:i1]) == 0)))
    return Circle(cx=cx, cy=cy, z0=z0, radius=radius, omega=omega, t_start=float(tt[0]),
                  t_end=float(tt[-1]), theta_start=float(theta[0]), n_samples=int(i1 - i0),
                  radial_rms=radial_rms, tolerance_m=tol_r, sags=sags, repeated=repeated,
                  t_first=float(t[0]), t_last=float(t[-1]))
