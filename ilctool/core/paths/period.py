r"""The period of a reference and the path it traces: autocorrelation, Fourier least squares.

Pure numpy/scipy, no I/O; the numerical steps 2 and 4 of :mod:`ilctool.core.paths.periodic`:

- :func:`coarse_period`: the lag at which the moving reference comes back to itself (the
  normalised mean squared distance :math:`D(L)` of the reference from itself a lag later,
  by FFT), to a fraction of a grid step;
- :func:`refine_period`: the period minimising the residual of a least-squares Fourier fit of
  the on-path reference (grid, then Brent's method);
- :func:`fit_path_model`: the reference as a Fourier series in its phase
  (:class:`~ilctool.core.series.FourierSeries`: mean position ``a0`` (3,), coefficients
  ``a``, ``b`` (K, 3), m), with exact derivatives (the tangent of the path frame);
  :func:`fit_lap_model`: that series over the complete laps (:func:`lap_bounds`) alone;
- :func:`steady_interval`: the on-path interval without the ends flown along the path but not
  at its speed (an approach that speeds up along it).
"""

from __future__ import annotations

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.fourier import design_matrix
from ilctool.core.series import FourierSeries
from ilctool.errors import SegmentationError

__all__ = ["MAX_SEARCH_SAMPLES", "coarse_period", "refine_period", "fit_path_model",
           "lap_bounds", "fit_lap_model", "steady_interval"]


def _xcorr(a: np.ndarray, b: np.ndarray, nfft: int, nlag: int) -> np.ndarray:
    """``sum_t a[t] b[t + L]`` for ``L = 0 .. nlag - 1`` (FFT)."""
    fa = np.fft.rfft(a, nfft)
    fb = np.fft.rfft(b, nfft)
    return np.fft.irfft(np.conj(fa) * fb, nfft)[:nlag]


def coarse_period(grid_t: np.ndarray, r: np.ndarray, w: np.ndarray, *,
                  min_period_s: float, max_period_s: float, name: str,
                  tolerance_m: float) -> float:
    r"""The period of ``r`` from its normalised distance to itself a lag later (module step 2).

    Parameters
    ----------
    grid_t : (n,) array
        Uniform stamps, s.
    r : (n, 3) array
        Positions, m.
    w : (n,) bool array
        Samples to use (moving, valid).
    min_period_s, max_period_s : float
        Lags searched, s.
    name : str
        For messages.
    tolerance_m : float
        How close the best return must come (rms, m) to call the path periodic at all.

    Returns
    -------
    float
        ``T0``, s, to a fraction of a grid step.

    Raises
    ------
    SegmentationError
        The reference does not come back to itself within the lags searched.
    """
    n = grid_t.size
    dt = float(grid_t[1] - grid_t[0])
    wf = w.astype(np.float64)
    nw = float(wf.sum())
    if nw < 20:
        raise SegmentationError(f"no periodic reference: {name} does not move")
    mean = (r * wf[:, None]).sum(axis=0) / nw
    rc = (r - mean) * wf[:, None]
    var = float((rc**2).sum() / nw)
    if not var > 0:
        raise SegmentationError(f"no periodic reference: {name} does not move")
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    nlag = n
    sww = _xcorr(wf, wf, nfft, nlag)
    r2 = (rc**2).sum(axis=1)
    srr = _xcorr(r2, wf, nfft, nlag) + _xcorr(wf, r2, nfft, nlag)
    sx = sum(_xcorr(rc[:, c], rc[:, c], nfft, nlag) for c in range(3))
    lags = np.arange(nlag)
    ok = sww >= max(0.2 * nw, 10.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        dn = np.where(ok, (srr - 2 * sx) / np.maximum(sww, 1.0) / (2 * var), np.inf)
    lo = max(int(np.ceil(min_period_s / dt)), 2)
    hi = min(int(np.floor(max_period_s / dt)), nlag - 2)
    # Leave the main lobe: the first lag where the path is far from itself.
    above = np.flatnonzero((dn[:hi] > 0.5) & (lags[:hi] >= 1) & np.isfinite(dn[:hi]))
    if above.size == 0:
        raise SegmentationError(
            f"no periodic reference: {name} never moves away from where it was within "
            f"{hi * dt:.3g} s (a period needs at least two laps of data)")
    lo = max(lo, int(above[0]))
    if lo >= hi:
        raise SegmentationError(f"no periodic reference: {name} holds less than two laps")
    seg = dn[lo:hi + 1]
    best = float(np.min(seg))
    rms_best = float(np.sqrt(max(best, 0.0) * 2 * var))
    if not np.isfinite(best) or rms_best > 10 * tolerance_m and best > 0.1:
        i = int(np.argmin(seg)) + lo if np.isfinite(best) else lo
        raise SegmentationError(
            f"no periodic reference: {name} does not repeat itself (closest return "
            f"{rms_best:.3g} m rms after {i * dt:.3g} s)")
    # First local minimum within 0.05 of the deepest (protects against picking 2T).
    cand = np.flatnonzero((seg[1:-1] <= seg[:-2]) & (seg[1:-1] <= seg[2:])
                          & (seg[1:-1] <= best + 0.05)) + 1
    i = int(cand[0]) + lo if cand.size else int(np.argmin(seg)) + lo
    # Parabola through three lags.
    y0, y1, y2 = dn[i - 1], dn[i], dn[i + 1]
    den = y0 - 2 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if np.isfinite(den) and den > 0 else 0.0
    return float((i + float(np.clip(frac, -0.5, 0.5))) * dt)


def fit_path_model(t: np.ndarray, xyz: np.ndarray, t0: float, period: float,
                   order: int) -> tuple[FourierSeries, float]:
    """Least-squares path model of order ``order`` in the phase ``2 pi (t - t0)/T`` (t in s,
    xyz (n, 3) in m) and its residual sum of squares, m^2."""
    X = design_matrix(2 * np.pi * (t - t0) / period, order)
    try:  # normal equations: the design over a lap or more is well conditioned, and 5x faster
        coef = np.linalg.solve(X.T @ X, X.T @ xyz)
    except np.linalg.LinAlgError:
        coef, *_ = np.linalg.lstsq(X, xyz, rcond=None)
    rss = float(np.sum((xyz - X @ coef) ** 2))
    return FourierSeries(coef[0], coef[1::2], coef[2::2]), rss


#: Most samples :func:`refine_period` searches on (longer logs are searched on every k-th).
MAX_SEARCH_SAMPLES = 20000


def refine_period(t: np.ndarray, xyz: np.ndarray, period0: float, order: int,
                  rel_range: float = 0.02, points: int = 21) -> float:
    r"""The period minimising the residual of a Fourier fit of order ``order`` (module step 4).

    Parameters
    ----------
    t : (n,) array
        On-path stamps, s.
    xyz : (n, 3) array
        On-path positions, m.
    period0 : float
        Starting estimate, s.
    order : int
        Harmonics of the fitted series.
    rel_range : float
        Search ``period0 * (1 +- rel_range)``.
    points : int
        Grid of periods over that range searched before Brent's method refines the best.

    Returns
    -------
    float
        T, s.
    """
    from scipy.optimize import minimize_scalar

    t0 = float(t[0])
    # A long log is searched on every k-th sample: the residual's minimum over the period
    # hardly moves (many laps of a smooth path), and a search costs ~40 fits.
    stride = max(1, -(-t.size // MAX_SEARCH_SAMPLES))
    t, xyz = t[::stride], xyz[::stride]
    yy = float(np.sum(xyz**2))

    def rss(period: float) -> float:
        # Normal equations (the design is well conditioned over more than a lap).
        X = design_matrix(2 * np.pi * (t - t0) / period, order)
        xty = X.T @ xyz
        coef = np.linalg.solve(X.T @ X, xty)
        return yy - float(np.sum(coef * xty))

    grid = period0 * (1 + np.linspace(-rel_range, rel_range, points))
    vals = np.array([rss(p) for p in grid])
    i = int(np.clip(np.argmin(vals), 1, grid.size - 2))
    res = minimize_scalar(rss, bounds=(float(grid[i - 1]), float(grid[i + 1])),
                          method="bounded", options={"xatol": 1e-9 * period0})
    return float(res.x)


def lap_bounds(t_start: float, t_end: float, period: float, t0: float) -> np.ndarray:
    """Bounds of the complete laps of phase origin ``t0`` inside ``[t_start, t_end]`` (s): lap
    starts ``t0 + k T`` and the end of the last, or an empty array."""
    eps = 1e-9 * period
    k0 = int(np.ceil((t_start - t0) / period - eps / period))
    first = t0 + k0 * period
    n = int(np.floor((t_end - first + eps) / period))
    return first + period * np.arange(max(n, 0) + 1) if n > 0 else np.empty(0)


def fit_lap_model(t: np.ndarray, xyz: np.ndarray, t_start: float, t_end: float, period: float,
                  order: int, dt: float) -> tuple[FourierSeries, float, np.ndarray]:
    """The path model fitted to the reference over the complete laps of ``[t_start, t_end]``
    (phase ``2 pi (t - t_start)/T``), its residual sum of squares (m^2) and the samples used
    (bool mask); every sample of the interval when it holds no complete lap."""
    bounds = lap_bounds(t_start, t_end + 0.5 * dt, period, t_start)
    if bounds.size >= 2:
        lap = (t >= bounds[0] - 1e-9) & (t < bounds[-1] - 1e-9)
    else:
        lap = (t >= t_start - 1e-9) & (t <= t_end + 1e-9)
    model, rss = fit_path_model(t[lap], xyz[lap], t_start, period, order)
    return model, rss, lap


def _leading_run(mask: np.ndarray, limit: int) -> int:
    """Length of the run of True that starts ``mask``, at most ``limit``."""
    head = np.asarray(mask[:max(limit, 0)], dtype=bool)
    return int(head.size if head.all() else np.argmin(head))


def steady_interval(t: np.ndarray, xyz: np.ndarray, t_start: float, t_end: float,
                    period: float, order: int, tol_abs: float,
                    dt: float) -> tuple[float, float, float]:
    r"""``(t_start, t_end, period)`` without the ends of the on-path interval that are flown
    along the path but not at its speed.

    An approach that speeds up along the path (the bundled quad's) lies on the closed curve
    but behind its phase, by up to the loose phase tolerance of the on-curve pass; fitted as
    if it were a lap it bends the path model (harmonics of several cm) and the period. Here
    the model is fitted to the complete laps, and within half a period of either end of the
    interval the run of samples that starts (ends) it and whose distance from the model at
    their phase, as a running median over :math:`\min(0.5\,\mathrm{s}, T/8)` (a real
    setpoint's timing wanders from sample to sample; an approach's lag does not), exceeds
    five times the median distance over the laps (at least ``tol_abs``: what stands out of
    the reference's own scatter) is left out (three times), and the period refined on what is
    left.

    Parameters
    ----------
    t, xyz : (n,), (n, 3) arrays
        Reference stamps (s, increasing) and positions (m).
    t_start, t_end : float
        On-path interval, s (at least 1.5 periods).
    period : float
        T, s.
    order : int
        Harmonics of the path model.
    tol_abs : float
        Floor of the threshold, m.
    dt : float
        Median sample interval, s.
    """
    from scipy.ndimage import median_filter

    first, last = t_start, t_end
    on = (t >= first - 1e-9) & (t <= last + 1e-9)
    inside = np.flatnonzero(on)
    width = max(int(round(min(0.5, period / 8) / max(dt, 1e-12))), 1) | 1
    for _ in range(3):
        model, _, lap = fit_lap_model(t, xyz, t_start, t_end, period, order, dt)
        res = np.linalg.norm(xyz[inside] - model.evaluate(2 * np.pi * (t[inside] - t_start)
                                                          / period), axis=1)
        thr = max(5.0 * float(np.median(res[lap[inside]])), tol_abs)
        off = median_filter(res, size=width, mode="nearest") > thr
        # only the stretch that starts (ends) the interval: a glitch inside stays a lap's
        half = int(np.searchsorted(t[inside], first + 0.5 * period))
        back = inside.size - int(np.searchsorted(t[inside], last - 0.5 * period))
        i0 = _leading_run(off, half)
        i1 = inside.size - 1 - _leading_run(off[::-1], back)
        if i1 <= i0 or t[inside[i1]] - t[inside[i0]] < 1.5 * period:
            break  # not a lap and a half left: keep the interval as the on-curve pass found it
        new_start, new_end = float(t[inside[i0]]), float(t[inside[i1]])
        if new_start == t_start and new_end == t_end:
            break
        t_start, t_end = new_start, new_end
    if (t_start, t_end) != (first, last):
        # the period of what is left (the approach's lag biased it)
        steady = (t >= t_start - 1e-9) & (t <= t_end + 1e-9)
        period = refine_period(t[steady], xyz[steady], period, order, 0.002, 5)
    return t_start, t_end, period


__getattr__ = deprecated_names(__name__, globals(), {
    "PathModel": ("ilctool.core.series:FourierSeries",
                  "is ilctool.core.series.FourierSeries (evaluate replaces derivative and "
                  "position)")})
