r"""Passes of an uploaded trajectory in a log: where a flight flew it, and its phase there.

A Crazyflie/Crazyswarm flight flies an uploaded piecewise polynomial trajectory
(:class:`~ilctool.core.paths.trajectory.PolynomialTrajectory`) once, at a timescale ``S``, often
relative to where it starts: one *pass*, one learning iteration. The path's period cannot be
detected from such a log (it does not repeat itself); it is the trajectory's: ``S T``.

:func:`find_passes` finds each pass by aligning the log's reference track ``r(t)`` to the
trajectory ``p`` (no period detection):

1. *Coarse* (whole samples). On a uniform grid of the reference's median interval, the mean
   squared distance of the reference from the trajectory started at every lag ``L``,

   .. math::  C(L) = \frac{1}{m} \sum_{j<m} \lVert r_{L+j} - p(j\,\Delta t) - o(L) \rVert^2,

   is three sliding sums and one cross-correlation (FFT). ``o(L)`` is the trajectory's own
   offset, or with ``relative`` the least-squares offset ``mean_j (r_{L+j} - p_j)`` (the
   vehicle's start position minus the trajectory's start). Passes are the deepest minima below
   the tolerance, at least one pass apart.
2. *Fine.* Around each minimum the start ``t_s`` and the timescale ``S'`` are refined by least
   squares (Gauss-Newton) at the reference's own samples, ``r_i - p((t_i - t_s) / S') - o``
   (a logging dropout is not bridged by interpolation): the pass's
   measured duration ``S' T`` checks the timescale given (a flight at another timescale is
   refused, not fitted).

The phase of a pass is the trajectory's own time, :math:`\theta = 2\pi (t - t_s) / (S T)`
(``S`` the timescale given): harmonic ``k`` of a fit is harmonic ``k`` of the trajectory, in
every flight of it.

Pure numerics, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.errors import TrajectoryError

__all__ = ["Pass", "PHASE_KIND", "PHASE_DEFINITION", "find_passes", "TIMESCALE_RTOL",
           "MAX_GRID"]

#: The ``kind`` of a fit's phase record for a pass of a trajectory.
PHASE_KIND = "nominal"
#: How a pass's phase is defined (t in s since the log's start).
PHASE_DEFINITION = "theta = 2 pi (t - t_start) / (timescale * duration_s)"
#: Largest relative difference between a pass's measured timescale and the one given.
TIMESCALE_RTOL = 0.01
#: Largest number of grid samples the coarse alignment uses (the grid is coarsened beyond).
MAX_GRID = 2_000_000


@dataclass(frozen=True)
class Pass:
    """One pass of a trajectory found in a log.

    Attributes
    ----------
    t_start : float
        Start of the pass (trajectory time 0), s in the reference's clock.
    timescale : float
        ``S``, the timescale given: the phase runs over ``S T``.
    measured_timescale : float
        ``S'``, the timescale the alignment measured.
    duration_s : float
        ``S T``, the pass's nominal duration, s.
    measured_duration_s : float
        ``S' T``, s.
    offset_m : tuple of float
        x, y, z offset of the trajectory in this pass, m (``relative``: fitted; else the
        trajectory's own).
    rms_m : float
        RMS distance of the reference from the aligned trajectory over the pass, m.
    samples : int
        Reference samples inside the pass.
    """

    t_start: float
    timescale: float
    measured_timescale: float
    duration_s: float
    measured_duration_s: float
    offset_m: tuple[float, float, float]
    rms_m: float
    samples: int

    @property
    def t_end(self) -> float:
        """End of the pass in the phase, ``t_start + S T``, s."""
        return self.t_start + self.duration_s

    @property
    def omega(self) -> float:
        """Phase rate ``2 pi / (S T)``, rad/s."""
        return 2.0 * math.pi / self.duration_s

    def phase(self, t_s: np.ndarray) -> np.ndarray:
        r""":math:`\theta = 2\pi (t - t_s) / (S T)`, rad (0 at the start, 2 pi at the end)."""
        return (np.asarray(t_s, dtype=np.float64) - self.t_start) * self.omega

    def describe(self) -> dict[str, object]:
        """Plain values (a fit file's ``phase.passes`` entry)."""
        return {"t_start_s": self.t_start, "t_end_s": self.t_end,
                "measured_timescale": self.measured_timescale,
                "measured_duration_s": self.measured_duration_s,
                "offset_m": list(self.offset_m), "rms_m": self.rms_m, "samples": self.samples}


def _extent(p: np.ndarray) -> float:
    return float(np.max(np.ptp(p, axis=0)))


def _sliding_sum(x: np.ndarray, m: int) -> np.ndarray:
    """Sums of ``m`` consecutive rows of ``x`` (n, k) -> (n - m + 1, k)."""
    c = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])
    return np.asarray(c[m:] - c[:-m])


def _coarse_cost(rg: np.ndarray, p: np.ndarray, offset: np.ndarray | None) -> np.ndarray:
    """``C(L)`` for every full lag (module docstring), (n - m + 1,), m^2."""
    from scipy.signal import fftconvolve

    m = p.shape[0]
    if offset is not None:
        p = p + offset
    cross = sum(fftconvolve(rg[:, c], p[::-1, c], mode="valid") for c in range(3))
    cost = (_sliding_sum(np.sum(rg**2, axis=1)[:, None], m)[:, 0] - 2.0 * cross
            + float(np.sum(p**2)))
    if offset is None:  # least-squares offset: subtract m ||mean(r - p)||^2
        mean = (_sliding_sum(rg, m) - p.sum(axis=0)) / m
        cost = cost - m * np.sum(mean**2, axis=1)
    return np.asarray(np.maximum(np.asarray(cost) / m, 0.0))


def _fine(t: np.ndarray, r: np.ndarray, traj: PolynomialTrajectory, t0: float,
          relative: bool) -> tuple[float, float, np.ndarray, float]:
    """Refine start and timescale; returns ``(t_start, timescale, offset, rms)``.

    Gauss-Newton on ``e_i = r_i - p((t_i - t_s) / S') - o`` at the reference's own samples
    inside the coarse pass (no interpolation across a dropout), ``o`` fitted with ``relative``;
    the trajectory holds its ends (derivative 0 there), so the cost is smooth in ``t_s``.
    """
    S, T = traj.timescale, traj.duration
    inside = (t >= t0) & (t <= t0 + S * T)
    ts_, rs = t[inside], r[inside]
    shape = traj.with_offset(np.zeros(3)).with_timescale(1.0)
    n = ts_.size
    fixed = None if relative else np.asarray(traj.offset)

    def residual(start: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
        tau = (ts_ - start) / scale
        d = rs - shape.position(tau)
        o = d.mean(axis=0) if fixed is None else fixed
        return d - o, tau

    start, scale = t0, S
    e, tau = residual(start, scale)
    cost = float(np.mean(np.sum(e**2, axis=1)))
    for _ in range(50):
        v = shape.velocity(tau)  # dp/dtau (0 where the trajectory holds its ends)
        J = np.empty((n, 3, 2 + (3 if fixed is None else 0)))
        J[:, :, 0] = v / scale  # de/dt_s
        J[:, :, 1] = v * (tau / scale)[:, None]  # de/dS'
        if fixed is None:
            J[:, :, 2:] = -np.eye(3)
        step, *_ = np.linalg.lstsq(J.reshape(3 * n, -1), -e.reshape(-1), rcond=None)
        for _ in range(30):  # halve a step that does not lower the cost
            cand_start, cand_scale = start + float(step[0]), scale + float(step[1])
            if cand_scale > 0.0:
                e_new, tau_new = residual(cand_start, cand_scale)
                new = float(np.mean(np.sum(e_new**2, axis=1)))
                if new <= cost:
                    break
            step = step / 2.0
        else:
            break
        start, scale, e, tau, cost = cand_start, cand_scale, e_new, tau_new, new
        if abs(step[0]) < 1e-7 and abs(step[1]) < 1e-9 * S:
            break
    offset = (rs - shape.position(tau)).mean(axis=0) if fixed is None else fixed
    return start, scale, offset, math.sqrt(max(cost, 0.0))


def find_passes(
    t_s: np.ndarray,
    reference: np.ndarray,
    trajectory: PolynomialTrajectory,
    *,
    relative: bool = False,
    max_passes: int | None = None,
    tolerance_m: float | None = None,
    timescale_rtol: float = TIMESCALE_RTOL,
    name: str = "reference",
) -> tuple[Pass, ...]:
    """Find the passes of ``trajectory`` (at its timescale) in a reference track.

    Parameters
    ----------
    t_s : (n,) array
        Reference stamps, s, strictly increasing (non-finite rows of ``reference`` are left out).
    reference : (n, 3) array
        Reference positions x, y, z, m.
    trajectory : PolynomialTrajectory
        The trajectory flown, with the timescale given (and, unless ``relative``, its offset).
    relative : bool
        The trajectory was started relative to the vehicle's position: fit the offset per pass.
    max_passes : int, optional
        Keep at most this many (the best-matching; returned in time order).
    tolerance_m : float, optional
        Largest RMS distance of the reference from the trajectory for a pass, m (default 10 %
        of the trajectory's extent, at least 2 cm).
    timescale_rtol : float
        Largest relative difference between the measured and the given timescale.
    name : str
        What to call the reference in messages.

    Returns
    -------
    tuple of Pass
        In time order; at least one.

    Raises
    ------
    TrajectoryError
        Shapes, too short a log for one pass, no pass within the tolerance (the message gives
        the best match), a pass flown at another timescale.
    """
    t = np.asarray(t_s, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if t.ndim != 1 or r.ndim != 2 or r.shape != (t.size, 3):
        raise TrajectoryError(f"{name}: need stamps (n,) and positions (n, 3), got {t.shape} "
                              f"and {r.shape}")
    ok = np.isfinite(t) & np.all(np.isfinite(r), axis=1)
    t, r = t[ok], r[ok]
    if t.size < 3 or np.any(np.diff(t) <= 0.0):
        raise TrajectoryError(f"{name}: needs at least 3 samples with increasing stamps")
    S, T = trajectory.timescale, trajectory.duration
    wall = S * T
    span = float(t[-1] - t[0])
    if span < wall * (1.0 - timescale_rtol):
        raise TrajectoryError(f"{name}: {span:.3f} s of reference is shorter than one pass of "
                              f"the trajectory ({T:.4g} s x timescale {S:g} = {wall:.4g} s)")
    dt = float(np.median(np.diff(t)))
    dt = max(dt, span / MAX_GRID, wall / 20_000)  # bounded grid; 20,000 points a pass is plenty
    m = int(round(wall / dt)) + 1
    dt = wall / (m - 1)
    tg = t[0] + dt * np.arange(int(math.floor(span / dt)) + 1)
    if tg.size < m:  # the span is within the rtol of one pass: pad with the last sample
        tg = t[0] + dt * np.arange(m)
    rg = np.column_stack([np.interp(tg, t, r[:, c]) for c in range(3)])
    tau = dt * np.arange(m) / S  # trajectory time of the template samples
    p = trajectory.with_offset(np.zeros(3)).position(S * tau)
    extent = _extent(p)
    tol = tolerance_m if tolerance_m is not None else max(0.1 * extent, 0.02)
    cost = _coarse_cost(rg, p, None if relative else np.asarray(trajectory.offset))
    rms = np.sqrt(cost)
    order = np.argsort(rms, kind="stable")
    taken = np.zeros(rms.size, dtype=bool)
    starts: list[int] = []
    for lag in order:
        if rms[lag] > tol or (max_passes is not None and len(starts) >= max_passes):
            break
        if taken[lag]:
            continue
        starts.append(int(lag))
        taken[max(0, lag - m + 1):lag + m] = True  # passes do not overlap
    if not starts:
        best = int(order[0])
        raise TrajectoryError(
            f"{name}: no pass of the trajectory ({T:.4g} s at timescale {S:g}"
            f"{', relative' if relative else ''}) within {tol:.3g} m rms; the best match, at "
            f"{tg[best]:.2f} s, is {rms[best]:.3g} m rms away (check --timescale, --relative "
            f"and the trajectory file)")
    passes = []
    for lag in sorted(starts):
        t_start, scale, offset, fine_rms = _fine(t, r, trajectory, float(tg[lag]), relative)
        if abs(scale / S - 1.0) > timescale_rtol:
            raise TrajectoryError(
                f"{name}: the pass at {t_start:.2f} s is flown at timescale {scale:.4g}, not "
                f"{S:g} ({scale * T:.3f} s for the trajectory's {T:.4g} s; check --timescale)")
        inside = int(np.sum((t >= t_start) & (t < t_start + wall)))
        passes.append(Pass(t_start=t_start, timescale=S, measured_timescale=scale,
                           duration_s=wall, measured_duration_s=scale * T,
                           offset_m=(float(offset[0]), float(offset[1]), float(offset[2])),
                           rms_m=fine_rms, samples=inside))
    return tuple(passes)
