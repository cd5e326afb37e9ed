r"""Periodic references: on-path interval, period, complete laps and phase of any closed path.

Pure numpy/scipy, no I/O. The input is the reference alone (a
:class:`~ilctool.core.paths.segmentation.Track` of positions ``x, y, z`` in metres, z up, stamps in
s); the result is a frozen :class:`PeriodicPath`. Circles keep the paper's angle phase
(:mod:`ilctool.core.paths.segmentation`); this module serves every other closed path (figure-eights,
Lissajous curves, loops in a vertical plane) and circles too when asked.

The steps
---------
1. *Grid.* The reference is interpolated onto a uniform grid (its median sample interval) and
   the samples where it stays within half the on-path tolerance of where it was or will be
   :attr:`PeriodicOptions.still_s` / 2 away (hover before take-off, after landing) are set
   aside.
2. *Coarse period* (:func:`~ilctool.core.paths.period.coarse_period`): the mean squared distance of
   the moving reference from itself a lag :math:`L` later,

   .. math::  D(L) = \frac{\sum_t w_t w_{t+L}\,\lVert r(t+L) - r(t)\rVert^2}{\sum_t w_t w_{t+L}},

   (``w`` the moving mask; all sums by FFT) normalised by twice the variance of the path. Its
   first deep minimum after the main lobe (within ``0.05`` of the deepest) is the period ``T0``,
   refined to a fraction of a sample by a parabola through three lags. The median of
   :math:`r(t + T_0) - r(t)` is the drift per lap (refused above
   :attr:`PeriodicOptions.drift_rel` of the extent; "does not repeat itself" when the
   displacements scatter in no steady direction).
3. *On-path interval, first pass.* A sample is near the path when the reference one period
   later (or earlier) is within :attr:`PeriodicOptions.match_rel` of the path's extent of it
   (loose: a logged setpoint's timing wanders); the longest run of such samples (holes shorter
   than :attr:`PeriodicOptions.hole_s` closed) is a first interval. Take-off, approach and
   landing do not repeat, so they fall outside.
4. *Period* (:func:`~ilctool.core.paths.period.refine_period`): the least-squares fit of a Fourier
   series of order :attr:`PeriodicOptions.model_order` in :math:`2\pi (t - t_{start})/T` to
   the on-path reference has a residual that is smallest at the true period; it is minimised
   over ``T`` (a grid of +-2 % of ``T0``, then Brent's method), again without the samples far
   from the fitted model (an exit's first samples).
5. *On-path interval, second pass.* The samples within :attr:`PeriodicOptions.tol_rel` of the
   extent of the closed curve the model traces (distance to the curve as a point set, so
   timing wander does not matter) and loosely near it at their own phase; steps 4 and 5 run
   three times.
   *Steady ends* (:func:`~ilctool.core.paths.period.steady_interval`): an approach (or run-off)
   flown along the path but not at its speed lies on the curve behind its phase; the run of
   samples that starts (ends) the interval and stands out of the reference's own scatter
   about the model at its phase (a running median above five times the median over the laps)
   is left out, the period refined on what is left. The interval is then extended over the
   samples on the model at their phase, and the **path model is fitted to the complete laps
   only** (the shape every user of it sees: the phase alignment to a nominal path, the path
   frame, the lap table).
6. *Laps and phase.* :math:`\theta(t) = 2\pi (t - t_0)/T` with :math:`t_0 = t_{start}` the start
   of the first complete lap; lap ``k`` spans :math:`t_0 + kT \le t < t_0 + (k+1)T`; only laps
   that end by ``t_end`` (plus half a sample) count. :func:`align_phase` moves :math:`t_0` so
   that the phase matches a nominal path's own phase (the path a corrections file describes).

The ends of the interval are found to about the on-path tolerance over the speed (tens of ms
on NanoBench); the period to well under 0.1 % (0.02 % on the NanoBench figure-eight against a
Fourier-grid estimate).

A reference that does not come back to itself is refused with a one-line
:class:`~ilctool.errors.SegmentationError` that says why: it drifts (``"drifts 0.31 m per lap
in z"``: a climbing helix), it does not repeat at all (a random walk), it stands still, or it
holds less than one complete lap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ilctool.core.paths.circles import Circle, Track
from ilctool.core.paths.nominal import AXES
from ilctool.core.paths.period import (
    coarse_period,
    fit_lap_model,
    fit_path_model,
    lap_bounds,
    refine_period,
    steady_interval,
)
from ilctool.core.paths.segmentation import CircleTable
from ilctool.core.series import FourierSeries
from ilctool.errors import LogFormatError, SegmentationError

__all__ = [
    "PeriodicOptions",
    "PeriodicPath",
    "detect_periodic",
    "periodic_from_circle",
    "start_later",
    "align_phase",
    "lap_table",
]


#: Most grid points the detection allocates (a 2 h log at 200 Hz has 1.4 M).
MAX_GRID = 4_000_000


@dataclass(frozen=True)
class PeriodicOptions:
    """Settings of :func:`detect_periodic`.

    Attributes
    ----------
    tol_rel : float
        A sample is on the path when the reference one period away is within
        ``tol_rel * extent`` of it (extent: the largest 2-98 % range of an axis of the moving
        reference, m). Default 0.02 (2 cm on a 1 m path).
    tol_abs_m : float
        Floor of that tolerance, m.
    min_period_s, max_period_s : float
        Periods considered, s (``max_period_s`` also limited by half the moving span).
    model_order : int
        Harmonics of the path model fitted to the reference (also limited to a quarter of the
        samples per lap).
    still_s : float
        A reference that stays within the on-path tolerance of where it is over a window of
        this length (s) is hovering, not on the path.
    hole_s : float
        Holes in the on-path mask shorter than this (s) are closed (setpoint logging dropouts).
    min_laps : int
        Fewest complete laps accepted.
    """

    tol_rel: float = 0.02
    match_rel: float = 0.15
    drift_rel: float = 0.05
    tol_abs_m: float = 1e-3
    min_period_s: float = 0.2
    max_period_s: float = 600.0
    model_order: int = 24
    still_s: float = 0.5
    hole_s: float = 0.25
    min_laps: int = 1

    def __post_init__(self) -> None:
        for name in ("tol_rel", "match_rel", "drift_rel", "tol_abs_m", "min_period_s",
                     "max_period_s", "still_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (np.isfinite(value) and value > 0):
                raise SegmentationError(f"{name} must be a positive number, got {value!r}")
        if not self.max_period_s > self.min_period_s:
            raise SegmentationError("max_period_s must exceed min_period_s")
        if not (np.isfinite(self.hole_s) and self.hole_s >= 0):
            raise SegmentationError(f"hole_s must be >= 0, got {self.hole_s!r}")
        for name, lo in (("model_order", 1), ("min_laps", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < lo:
                raise SegmentationError(f"{name} must be an integer >= {lo}, got {value!r}")


@dataclass(frozen=True, eq=False)
class PeriodicPath:
    r"""What :func:`detect_periodic` found.

    Attributes
    ----------
    name : str
        The reference's name (for messages).
    period_s : float
        T, s.
    t0_s : float
        Phase origin: start of the first complete lap, s (:math:`\theta(t_0) = 0`).
    t_start, t_end : float
        On-path interval, s.
    bounds : (M + 1,) array
        Start times of the complete laps and the end of the last, s.
    model : FourierSeries
        The reference as a Fourier series in the phase.
    residual_rms : float
        RMS distance of the on-path reference from ``model``, m.
    drift_m : (3,) array
        Median displacement of the reference over one period, m (x, y, z).
    extent_m : float
        Size of the path (largest 2-98 % range of an axis), m.
    tolerance_m : float
        The on-path tolerance used, m.
    coarse_period_s : float
        The autocorrelation estimate ``T0``, s.
    sample_interval_s : float
        Median interval of the reference samples, s: a lap that ends less than half of it
        after the last on-path sample is complete.
    alignment_rms : float or None
        After :func:`align_phase`: RMS distance between the model and the nominal path, m.
    """

    name: str
    period_s: float
    t0_s: float
    t_start: float
    t_end: float
    bounds: np.ndarray
    model: FourierSeries
    residual_rms: float
    drift_m: np.ndarray
    extent_m: float
    tolerance_m: float
    coarse_period_s: float
    sample_interval_s: float = 0.0
    alignment_rms: float | None = None

    @property
    def laps(self) -> int:
        """Number of complete laps."""
        return max(int(self.bounds.shape[0]) - 1, 0)

    @property
    def omega(self) -> float:
        """Phase rate :math:`2\\pi / T`, rad/s (positive)."""
        return 2 * np.pi / self.period_s

    def phase(self, t_s: np.ndarray) -> np.ndarray:
        r""":math:`\theta = 2\pi (t - t_0) / T`, rad (not wrapped)."""
        return 2 * np.pi * (np.asarray(t_s, dtype=np.float64) - self.t0_s) / self.period_s

    def lap_of(self, t_s: np.ndarray) -> np.ndarray:
        """Index of the complete lap each time falls in (-1 before, ``laps`` after), int."""
        idx = np.searchsorted(self.bounds, np.asarray(t_s, dtype=np.float64), side="right") - 1
        return np.minimum(idx, self.laps).astype(np.int64)

    def span(self, k: int) -> tuple[float, float]:
        """``(start, end)`` of lap ``k``, s."""
        return float(self.bounds[k]), float(self.bounds[k + 1])

    def describe(self) -> dict[str, object]:
        """The phase definition as plain values (for a fit file's ``phase`` record)."""
        return {"kind": "periodic", "period_s": self.period_s, "t0_s": self.t0_s,
                "laps": self.laps, "t_start_s": self.t_start, "t_end_s": self.t_end,
                "residual_rms_m": self.residual_rms, "aligned": self.alignment_rms is not None,
                **({} if self.alignment_rms is None
                   else {"alignment_rms_m": self.alignment_rms})}


# ------------------------------------------------------------------------------------------
# grid and masks
# ------------------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends (half-open) of the runs of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return edges[0::2], edges[1::2]


def _close_holes(mask: np.ndarray, max_len: int) -> np.ndarray:
    """``mask`` with runs of False shorter than ``max_len`` between two True runs set True."""
    out = np.asarray(mask, dtype=bool).copy()
    if max_len <= 0:
        return out
    starts, ends = _runs(~out)
    for s, e in zip(starts, ends, strict=True):
        if s > 0 and e < out.size and e - s < max_len:
            out[s:e] = True
    return out


def _longest(mask: np.ndarray) -> tuple[int, int]:
    starts, ends = _runs(mask)
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


@dataclass(frozen=True, eq=False)
class _Grid:
    t: np.ndarray          # (n,) uniform stamps, s
    r: np.ndarray          # (n, 3) positions, m
    valid: np.ndarray      # (n,) bool: near a real sample
    moving: np.ndarray     # (n,) bool: valid and not standing still
    dt: float


def _grid(reference: Track, opts: PeriodicOptions) -> tuple[_Grid, np.ndarray, np.ndarray]:
    t = reference.t_s
    xyz = reference.values[:, :3] if reference.values.shape[1] >= 3 else None
    if xyz is None:
        raise SegmentationError(f"no periodic reference: {reference.name} has no x, y, z")
    ok = np.isfinite(t) & np.all(np.isfinite(xyz), axis=1)
    t, xyz = t[ok], xyz[ok]
    if t.size < 20:
        raise SegmentationError(
            f"no periodic reference: {reference.name} has {t.size} usable sample(s)")
    if np.any(np.diff(t) <= 0):
        raise LogFormatError(f"{reference.name}: stamps are not strictly increasing")
    span = float(t[-1] - t[0])
    dt = float(np.median(np.diff(t)))
    dt = max(dt, span / (MAX_GRID - 1))
    n = int(np.floor(span / dt)) + 1
    tg = t[0] + dt * np.arange(n)
    rg = np.column_stack([np.interp(tg, t, xyz[:, c]) for c in range(3)])
    # A grid point is valid when a real sample lies within max(hole, 2 dt) of it.
    j = np.clip(np.searchsorted(t, tg), 1, t.size - 1)
    near = np.minimum(np.abs(t[j] - tg), np.abs(tg - t[j - 1]))
    valid = near <= max(opts.hole_s, 2.0 * dt)
    # Still: within the on-path tolerance of where it was or will be still_s/2 away (a
    # window, so that noise on a hover does not look like motion, and a turning point of
    # the path, where the speed is zero for an instant, is at most a short hole).
    h = max(int(round(0.5 * opts.still_s / dt)), 1)
    still_tol = max(0.5 * opts.tol_rel * _extent(rg[valid]) if valid.any() else 0.0,
                    opts.tol_abs_m)
    idx = np.arange(n)
    ahead, behind = np.minimum(idx + h, n - 1), np.maximum(idx - h, 0)
    long_still = ((np.linalg.norm(rg[ahead] - rg, axis=1) <= still_tol)
                  | (np.linalg.norm(rg[behind] - rg, axis=1) <= still_tol))
    moving = valid & ~long_still
    return _Grid(tg, rg, valid, moving, dt), t, xyz


def _extent(r: np.ndarray) -> float:
    lo, hi = np.percentile(r, [2, 98], axis=0)
    return float(np.max(hi - lo))


# ------------------------------------------------------------------------------------------
# detection
# ------------------------------------------------------------------------------------------
def _mismatch(g: _Grid, period: float) -> np.ndarray:
    """``min(|r(t+T) - r(t)|, |r(t) - r(t-T)|)`` on the grid, m (inf where no partner)."""
    t, r = g.t, g.r
    out = np.full(t.size, np.inf)
    for sign in (1.0, -1.0):
        ts = t + sign * period
        inside = (ts >= t[0]) & (ts <= t[-1])
        other = np.column_stack([np.interp(ts, t, r[:, c]) for c in range(3)])
        j = np.clip(np.round((ts - t[0]) / g.dt).astype(np.int64), 0, t.size - 1)
        ok = inside & g.moving & g.moving[j]
        d = np.linalg.norm(other - r, axis=1)
        out = np.where(ok, np.minimum(out, d), out)
    return out


def _drift(g: _Grid, period: float) -> tuple[np.ndarray, float]:
    """Median of ``d = r(t + T) - r(t)`` over moving pairs (3,), m, and the median distance of
    ``d`` from it, m (small for a steady drift, large for a wandering reference)."""
    ts = g.t + period
    j = np.clip(np.round((ts - g.t[0]) / g.dt).astype(np.int64), 0, g.t.size - 1)
    ok = (ts <= g.t[-1]) & g.moving & g.moving[j]
    if not ok.any():
        return np.zeros(3), 0.0
    other = np.column_stack([np.interp(ts[ok], g.t, g.r[:, c]) for c in range(3)])
    d = other - g.r[ok]
    med = np.asarray(np.median(d, axis=0))
    return med, float(np.median(np.linalg.norm(d - med, axis=1)))


def _on_path(g: _Grid, period: float, tol: float, hole_s: float) -> tuple[float, float]:
    """The longest run of moving samples that match themselves a period away within ``tol``."""
    matched = _mismatch(g, period) <= tol
    matched = _close_holes(matched, int(round(hole_s / g.dt)))
    i0, i1 = _longest(matched)
    if i1 - i0 < 2:
        return float(g.t[0]), float(g.t[0])
    return float(g.t[i0]), float(g.t[i1 - 1])


def _on_curve(g: _Grid, model: FourierSeries, t0: float, period: float, tol: float,
              tol_phase: float, hole_s: float) -> tuple[float, float]:
    """The longest run of moving samples within ``tol`` of the closed curve ``model`` (m) and
    within ``tol_phase`` of its point at their own phase ``2 pi (t - t0)/T``.

    The first distance is to the curve as a set of points, not to its point at the sample's
    phase, so a reference whose timing wanders (a logged setpoint's latency) still lies on
    it; the second, loose, keeps out an approach or exit that crosses the curve.
    """
    from scipy.spatial import cKDTree

    m = max(4000, 64 * model.order)
    curve = model.evaluate(2 * np.pi * np.arange(m) / m)
    dist, _ = cKDTree(curve).query(g.r)
    at_phase = np.linalg.norm(g.r - model.evaluate(2 * np.pi * (g.t - t0) / period), axis=1)
    near = (dist <= tol) & (at_phase <= tol_phase) & g.moving
    near = _close_holes(near, int(round(hole_s / g.dt)))
    i0, i1 = _longest(near)
    if i1 - i0 < 2:
        return float(g.t[0]), float(g.t[0])
    return float(g.t[i0]), float(g.t[i1 - 1])


def _model_order(n_on: int, period: float, span: float, cap: int) -> int:
    """Harmonics of the path model: at most ``cap`` and a quarter of the samples per lap."""
    per_lap = n_on * period / max(span, 1e-12)
    return int(max(1, min(cap, per_lap // 4)))


def detect_periodic(reference: Track, options: PeriodicOptions | None = None) -> PeriodicPath:
    """On-path interval, period, complete laps and phase of a periodic reference.

    Parameters
    ----------
    reference : Track
        Reference positions ``x, y, z`` (m, z up), stamps in s; NaN rows are ignored.
    options : PeriodicOptions

    Returns
    -------
    PeriodicPath

    Raises
    ------
    SegmentationError
        One line, starting ``"no periodic reference: <name> ..."``: it drifts (how much per
        lap, along which axis), does not repeat itself, does not move, or holds fewer than
        ``min_laps`` complete laps.
    LogFormatError
        Stamps not strictly increasing.
    """
    opts = options or PeriodicOptions()
    name = reference.name
    g, t_raw, xyz_raw = _grid(reference, opts)
    if not g.moving.any():
        raise SegmentationError(f"no periodic reference: {name} does not move")
    extent = _extent(g.r[g.moving])
    if not extent > 0:
        raise SegmentationError(f"no periodic reference: {name} does not move")
    tol = max(opts.tol_rel * extent, opts.tol_abs_m)
    tol_match = max(opts.match_rel * extent, opts.tol_abs_m)
    tol_drift = max(opts.drift_rel * extent, opts.tol_abs_m)
    mt = g.t[g.moving]
    moving_span = float(mt[-1] - mt[0])
    max_period = min(opts.max_period_s, moving_span)
    period0 = coarse_period(g.t, g.r, g.moving, min_period_s=opts.min_period_s,
                            max_period_s=max_period, name=name, tolerance_m=tol_match)
    drift, spread = _drift(g, period0)
    if np.max(np.abs(drift)) > tol_drift and spread > 0.3 * np.linalg.norm(drift):
        raise SegmentationError(
            f"no periodic reference: {name} does not repeat itself (one best-guess period "
            f"{period0:.4g} s later it is typically {spread:.3g} m from where it was, "
            f"in no steady direction)")
    if np.max(np.abs(drift)) > tol_drift:
        parts = [f"{abs(drift[c]):.3g} m per lap in {AXES[c]}" for c in range(3)
                 if abs(drift[c]) > tol_drift]
        raise SegmentationError(
            f"no periodic reference: {name} drifts {' and '.join(parts)} "
            f"(period {period0:.4g} s; tolerance {tol_drift:.3g} m)")
    # First pass: where the reference matches itself a period away (loosely).
    t_start, t_end = _on_path(g, period0, tol_match, opts.hole_s)
    if t_end - t_start < 1.5 * period0:
        m = _mismatch(g, period0)
        typical = float(np.median(m[np.isfinite(m)])) if np.isfinite(m).any() else np.inf
        raise SegmentationError(
            f"no periodic reference: {name} does not repeat itself within {tol_match:.3g} m "
            f"for more than {max(t_end - t_start, 0):.3g} s (period {period0:.4g} s; "
            f"typical return error {typical:.3g} m)")
    period = period0
    model: FourierSeries | None = None
    for _ in range(3):
        on = (t_raw >= t_start) & (t_raw <= t_end)
        order = _model_order(int(np.count_nonzero(on)), period, t_end - t_start, opts.model_order)
        period = refine_period(t_raw[on], xyz_raw[on], period, order,
                               *((0.02, 21) if model is None else (0.002, 5)))
        model, _ = fit_path_model(t_raw[on], xyz_raw[on], t_start, period, order)
        # Leave out what is far from the path model at its phase (the first samples of an
        # exit), relative to the typical residual, and fit again.
        res = np.linalg.norm(xyz_raw - model.evaluate(2 * np.pi * (t_raw - t_start) / period),
                             axis=1)
        keep = on & (res <= max(5.0 * float(np.median(res[on])), opts.tol_abs_m))
        period = refine_period(t_raw[keep], xyz_raw[keep], period, order, 0.002, 5)
        model, _ = fit_path_model(t_raw[keep], xyz_raw[keep], t_start, period, order)
        # Second pass: on the curve the reference traces (timing wander does not matter).
        t_start, t_end = _on_curve(g, model, t_start, period, tol, tol_match, opts.hole_s)
        if t_end - t_start < 1.5 * period:
            raise SegmentationError(
                f"no periodic reference: {name} stays within {tol:.3g} m of the closed path "
                f"it traces for only {max(t_end - t_start, 0):.3g} s (period {period:.4g} s)")
    # Snap the interval to the raw samples inside it.
    on = (t_raw >= t_start - 1e-9) & (t_raw <= t_end + 1e-9)
    t_start, t_end = float(t_raw[on][0]), float(t_raw[on][-1])
    order = _model_order(int(np.count_nonzero(on)), period, t_end - t_start, opts.model_order)
    dt_raw = float(np.median(np.diff(t_raw)))
    # Leave out the ends flown along the path but not at its speed (an approach that speeds
    # up along it lies on the curve, off its phase), then fit the model on the laps alone.
    t_start, t_end, period = steady_interval(t_raw, xyz_raw, t_start, t_end, period, order,
                                              opts.tol_abs_m, dt_raw)
    model, _, lap = fit_lap_model(t_raw, xyz_raw, t_start, t_end, period, order, dt_raw)
    # Extend the interval outwards over samples that lie on the model at their own phase:
    # the still test keeps ~tol/speed out at either end, but a hover on the path's first
    # point is not on the path a moment earlier (nor the exit a moment after its end).
    res = np.linalg.norm(xyz_raw - model.evaluate(2 * np.pi * (t_raw - t_start) / period),
                         axis=1)
    thr = min(max(5.0 * float(np.median(res[lap])), opts.tol_abs_m), tol)
    idx = np.flatnonzero((t_raw >= t_start - 1e-9) & (t_raw <= t_end + 1e-9))
    i0, i1 = int(idx[0]), int(idx[-1])
    while i0 > 0 and res[i0 - 1] <= thr and t_start - t_raw[i0 - 1] <= 0.1 * period:
        i0 -= 1
    while i1 < t_raw.size - 1 and res[i1 + 1] <= thr and t_raw[i1 + 1] - t_end <= 0.1 * period:
        i1 += 1
    t_start, t_end = float(t_raw[i0]), float(t_raw[i1])
    bounds = lap_bounds(t_start, t_end + 0.5 * dt_raw, period, t_start)
    if bounds.size - 1 < opts.min_laps:
        raise SegmentationError(
            f"no periodic reference: {name} holds {max(bounds.size - 1, 0)} complete lap(s) "
            f"of {period:.4g} s on the path ({t_start:.3f}..{t_end:.3f} s); "
            f"need {opts.min_laps}")
    # The path model of the complete laps only, in their phase (what every user of it sees:
    # the phase alignment to a nominal path, the path frame, the lap table).
    model, rss, lap = fit_lap_model(t_raw, xyz_raw, t_start, t_end, period, order, dt_raw)
    return PeriodicPath(
        name=name, period_s=period, t0_s=t_start, t_start=t_start, t_end=t_end,
        bounds=bounds, model=model, residual_rms=float(np.sqrt(rss / max(lap.sum(), 1))),
        drift_m=_drift(g, period)[0], extent_m=extent, tolerance_m=tol, coarse_period_s=period0,
        sample_interval_s=dt_raw)


def periodic_from_circle(reference: Track, circle: Circle, order: int = 24) -> PeriodicPath:
    r"""A circle found by :func:`~ilctool.core.paths.circles.estimate_circle` as a periodic path.

    :func:`detect_periodic` needs the reference to repeat itself over 1.5 periods; a circle is
    recognised from its geometry alone, so a flight with between one and 1.5 rounds on the
    circle (NanoBench's 15 s slow circle: 1.19 rounds) still has its complete lap. The
    period is the circle's ``2 pi / |Omega|`` (its phase fitted linearly in time), the phase
    origin the start of the on-circle interval, laps ``t_start + k T``; the path model is the
    Fourier series of order ``order`` (at most a quarter of the samples per lap) fitted to the
    reference over the complete laps.

    Parameters
    ----------
    reference : Track
        Reference positions ``x, y, z`` (m), stamps in s.
    circle : Circle
        Its circle.

    Raises
    ------
    SegmentationError
        Not one complete round on the circle.
    """
    period = float(circle.period_s)
    t = reference.t_s
    xyz = reference.values[:, :3]
    on = ((t >= circle.t_start) & (t <= circle.t_end) & np.all(np.isfinite(xyz), axis=1)
          & np.isfinite(t))
    t_on, xyz_on = t[on], xyz[on]
    dt = float(np.median(np.diff(t_on))) if t_on.size > 1 else 0.0
    bounds = lap_bounds(circle.t_start, circle.t_end + 0.5 * dt, period, circle.t_start)
    if bounds.size < 2 or t_on.size < 10:
        raise SegmentationError(
            f"no periodic reference: {reference.name} holds no complete round of its "
            f"{period:.4g} s circle ({circle.t_start:.3f}..{circle.t_end:.3f} s)")
    n = _model_order(int(t_on.size), period, circle.t_end - circle.t_start, order)
    model, rss, lap = fit_lap_model(t_on, xyz_on, circle.t_start, circle.t_end, period, n, dt)
    return PeriodicPath(
        name=reference.name, period_s=period, t0_s=circle.t_start, t_start=circle.t_start,
        t_end=circle.t_end, bounds=bounds, model=model,
        residual_rms=float(np.sqrt(rss / max(int(lap.sum()), 1))), drift_m=np.zeros(3),
        extent_m=_extent(xyz_on), tolerance_m=float(circle.tolerance_m),
        coarse_period_s=period, sample_interval_s=dt)


def start_later(path: PeriodicPath, seconds: float) -> PeriodicPath:
    r"""The same path with its laps (and phase origin) starting ``seconds`` later.

    A vehicle that enters its path from a hover (NanoBench: a 1 m step from the circle's
    centre onto it) needs a second or two to settle; the first lap that starts after that has
    no entry transient. ``t0 -> t0 + seconds``, laps ``t0 + k T`` that end by ``t_end``, the
    model shifted to the new phase; ``t_start``, ``t_end`` and the period are unchanged.

    Raises
    ------
    SegmentationError
        ``seconds`` negative or not finite.
    """
    if not (np.isfinite(seconds) and seconds >= 0):
        raise SegmentationError(f"settle time must be a number >= 0 s, got {seconds!r}")
    if seconds == 0:
        return path
    from dataclasses import replace

    t0 = path.t0_s + float(seconds)
    bounds = lap_bounds(t0, path.t_end + 0.5 * path.sample_interval_s, path.period_s, t0)
    return replace(path, t0_s=t0, bounds=bounds,
                   model=path.model.shifted(-2 * np.pi * float(seconds) / path.period_s))


# ------------------------------------------------------------------------------------------
# alignment to a nominal path, and the lap table for circle selection
# ------------------------------------------------------------------------------------------
def align_phase(path: PeriodicPath, nominal: Callable[[np.ndarray], np.ndarray], *,
                samples: int = 720, max_rms_rel: float = 0.25) -> PeriodicPath:
    r"""Move the phase origin so that the phase is the nominal path's own phase.

    Finds the shift :math:`\varphi` minimising
    :math:`\int_0^{2\pi} \lVert r(\theta) - n(\theta + \varphi) \rVert^2 d\theta` (a grid of
    ``samples`` shifts, then Brent's method), so that the new phase
    :math:`\theta' = \theta + \varphi` has :math:`r \approx n(\theta')`. The new origin is
    :math:`t_0' = t_0 - \varphi T / 2\pi`, moved to the first lap start inside the on-path
    interval; the complete laps are recounted.

    Parameters
    ----------
    path : PeriodicPath
    nominal : callable
        ``nominal(theta) -> (m, 3)`` positions of the nominal path at its phases ``theta``, m.
    samples : int
        Phases sampled over a period.
    max_rms_rel : float
        Largest RMS distance after alignment, relative to the path's extent.

    Raises
    ------
    SegmentationError
        The reference does not follow the nominal path (RMS distance after the best shift
        above ``max_rms_rel * extent``), or no complete lap remains.
    """
    from scipy.optimize import minimize_scalar

    th = 2 * np.pi * np.arange(samples) / samples
    ref = path.model.evaluate(th)
    nom = np.asarray(nominal(th), dtype=np.float64)
    if nom.shape != (samples, 3) or not np.all(np.isfinite(nom)):
        raise SegmentationError("nominal path: positions must be finite (m, 3)")

    def cost(phi: float) -> float:
        return float(np.mean(np.sum((ref - np.asarray(nominal(th + phi))) ** 2, axis=1)))

    # Coarse: circular cross-correlation of the samples (shift by whole samples).
    F = np.fft.rfft(ref, axis=0)
    G = np.fft.rfft(nom, axis=0)
    cross = np.fft.irfft(np.sum(np.conj(F) * G, axis=1), samples)
    e = np.sum(ref**2) + np.sum(nom**2) - 2 * cross
    i = int(np.argmin(e))
    step = 2 * np.pi / samples
    res = minimize_scalar(cost, bounds=(i * step - step, i * step + step), method="bounded",
                          options={"xatol": 1e-10})
    phi = float(res.x) % (2 * np.pi)
    rms = float(np.sqrt(cost(phi)))
    if rms > max_rms_rel * path.extent_m:
        raise SegmentationError(
            f"{path.name}: the reference does not follow the nominal path ({rms:.3g} m rms "
            f"apart at the best phase shift)")
    t0 = path.t0_s - phi * path.period_s / (2 * np.pi)
    bounds = lap_bounds(path.t_start, path.t_end + 0.5 * path.sample_interval_s, path.period_s,
                        t0)
    if bounds.size < 2:
        raise SegmentationError(
            f"{path.name}: no complete lap in the phase of the nominal path "
            f"({path.t_start:.3f}..{path.t_end:.3f} s, period {path.period_s:.4g} s)")
    t0 = float(bounds[0])
    # Phase origin moved from path.t0_s to t0: theta' = theta - 2 pi (t0 - t0_old)/T.
    shift = -2 * np.pi * (t0 - path.t0_s) / path.period_s
    return PeriodicPath(
        name=path.name, period_s=path.period_s, t0_s=t0, t_start=path.t_start,
        t_end=path.t_end, bounds=bounds, model=path.model.shifted(shift),
        residual_rms=path.residual_rms, drift_m=path.drift_m, extent_m=path.extent_m,
        tolerance_m=path.tolerance_m, coarse_period_s=path.coarse_period_s,
        sample_interval_s=path.sample_interval_s, alignment_rms=rms)


def lap_table(path: PeriodicPath, reference: Track) -> CircleTable:
    """The complete laps in the layout of :class:`~ilctool.core.paths.segmentation.CircleTable`.

    So that :func:`~ilctool.core.paths.segmentation.iteration_segments` and
    :func:`~ilctool.core.paths.segmentation.select_circles` choose laps exactly as they choose
    circles. ``theta_ref`` is the periodic phase; ``rho_ref`` is the distance from the path's
    mean position and ``z_ref`` the height (informative only).
    """
    t = reference.t_s
    xyz = reference.values[:, :3]
    on = (t >= path.t_start) & (t <= path.t_end) & np.all(np.isfinite(xyz), axis=1)
    tt, r = t[on], xyz[on]
    rho = np.hypot(r[:, 0] - path.model.a0[0], r[:, 1] - path.model.a0[1])
    return CircleTable(t_ref=tt, theta_ref=path.phase(tt), rho_ref=rho, z_ref=r[:, 2],
                       bounds=np.asarray(path.bounds, dtype=np.float64))
