r"""A closed loop's setpoint -> position response from ordinary flights of a periodic path.

A position-controlled vehicle (Crazyflie, PX4, the bundled quad) flying a periodic setpoint
``r(t)`` of period ``T`` settles into a periodic position ``p(t)``. Per inertial axis
``i = x, y, z`` and harmonic ``k`` of the phase ``theta = 2 pi (t - t0) / T``, write a signal as
``y(theta) = a_0 + sum_k a_k cos k theta + b_k sin k theta`` and its complex harmonic
``Y_k = a_k - j b_k``. For a linear, decoupled closed loop

.. math::  P_{i,k} = G_i(j k w) \, R_{i,k}, \qquad w = 2\pi / T,

so every harmonic the reference itself contains (``|R_{i,k}|`` well above zero) measures
``G_i`` at ``k w`` without an extra flight: :func:`response_points` estimates it lap by lap
(mean over laps and its standard error). Pooled over logs and speeds, the points are fitted by
a second-order loop with a delay per axis (:func:`fit_response`, :class:`SecondOrderDelay`)
and, from three measured frequencies on, a lead zero

.. math::  G(s) = \frac{(1 + b s)\, w_n^2}{s^2 + 2 \zeta w_n s + w_n^2} e^{-s \tau},

so that every harmonic a learning update needs has a value. The zero is what a stack that
feeds the setpoint's velocity forward (Crazyflie's high-level commander) shows: ``|G| > 1``
with little phase at low frequency. On the NanoBench circles (0.5, 0.75, 1.0 rad/s) the
three-parameter form leaves residuals of 1.4 standard errors and predicts the 0.75 rad/s
radial error 50 % too large; with the zero (``b`` 0.45 s) 0.5 standard errors. With setpoint offsets
``v_hat(theta) = r_0 + sum r_k cos + s_k sin`` (inputs ``x, y, z``, m) the error
``e = p - nominal`` changes by ``G_i`` times the offset, which in the layout of
:class:`~ilctool.core.types.HarmonicModel` (``[s_k; r_k] -> [a_k; b_k]``) is
:func:`offset_jacobians`. :func:`predicted_error` is the steady error ``(G - 1) R`` of a path
before it is flown; :func:`static_offset` the constant error ``d`` no setpoint causes (a
multirotor's hover bias, a motion-capture origin: NanoBench z +3 cm at every speed, x and y
within 1 cm),
so that ``p = G r + d``. Over a complete lap of a circle ``d`` averages out of the along-track
and radial error (it is a first harmonic in the path frame) but not out of their RMS, nor out
of the vertical error.

Pure numerics (numpy; scipy's ``least_squares`` in :func:`fit_response`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.core.fourier import design_matrix
from ilctool.core.paths.nominal import AXES  # a setpoint-offset model's axes: the nominal path's
from ilctool.core.types import complex_to_harmonic
from ilctool.errors import ModelError

__all__ = ["ResponsePoint", "SecondOrderDelay", "DEFAULT_MIN_AMPLITUDE_REL",
           "DEFAULT_MIN_AMPLITUDE_M", "lap_harmonics", "response_points", "pool_points",
           "fit_response", "offset_jacobians", "predicted_error", "MAX_HARMONICS",
           "LEAD_MIN_FREQUENCIES", "lap_means", "static_offset"]

#: A harmonic of the reference is used when its amplitude exceeds this fraction of the largest
#: harmonic amplitude of the reference (any axis) ...
DEFAULT_MIN_AMPLITUDE_REL = 0.05
#: ... and this many metres.
DEFAULT_MIN_AMPLITUDE_M = 0.01
#: Most harmonics a response may be evaluated at (bounds what a file can make us allocate).
MAX_HARMONICS = 1000


@dataclass(frozen=True)
class ResponsePoint:
    r"""One measured value of ``G_axis(j omega)``.

    Attributes
    ----------
    axis : int
        0, 1, 2 for x, y, z.
    k : int
        Harmonic of the path it came from.
    omega : float
        ``k w``, rad/s (> 0).
    value : complex
        ``G(j omega)`` (mean over laps).
    se : float
        Standard error of ``value`` (modulus of the complex spread / sqrt(laps)); ``nan`` from a
        single lap.
    amplitude_m : float
        ``|R_k|`` of the reference on that axis, m.
    laps : int
        Laps averaged.
    source : str
        The log it came from.
    """

    axis: int
    k: int
    omega: float
    value: complex
    se: float
    amplitude_m: float
    laps: int
    source: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (complex as re/im, axis by name)."""
        return {"axis": AXES[self.axis], "k": self.k, "omega": self.omega,
                "re": self.value.real, "im": self.value.imag,
                "se": None if not math.isfinite(self.se) else self.se,
                "amplitude_m": self.amplitude_m, "laps": self.laps, "source": self.source}


def lap_harmonics(theta: np.ndarray, values: np.ndarray, laps: np.ndarray, order: int
                  ) -> np.ndarray:
    r"""Complex harmonics ``Y_k = a_k - j b_k`` of each lap, by least squares.

    Parameters
    ----------
    theta : (n,) array
        Phase of each sample, rad.
    values : (n, 3) array
        Samples, m.
    laps : (n,) int array
        Lap of each sample; laps with fewer than ``2 order + 2`` samples are dropped.
    order : int
        Harmonics ``k = 1..order``.

    Returns
    -------
    (L, order, 3) complex array
        Per kept lap (ascending label), per harmonic, per axis.
    """
    coef = _lap_coefficients(theta, values, laps, order)  # columns 1, cos, sin, cos 2, ...
    return np.asarray(coef[:, 1::2, :] - 1j * coef[:, 2::2, :])


def _lap_coefficients(theta: np.ndarray, values: np.ndarray, laps: np.ndarray, order: int
                      ) -> np.ndarray:
    """Least-squares series coefficients of each lap with at least ``2 order + 2`` samples,
    (L, 2 order + 1, 3), in :func:`ilctool.core.fourier.design_matrix`'s column order."""
    th = np.asarray(theta, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    lab = np.asarray(laps)
    out = []
    for lap in np.unique(lab):
        sel = lab == lap
        if int(np.sum(sel)) < 2 * order + 2:
            continue
        coef, *_ = np.linalg.lstsq(design_matrix(th[sel], order), y[sel], rcond=None)
        out.append(coef)
    return np.asarray(out).reshape(-1, 2 * order + 1, 3)


def lap_means(theta: np.ndarray, values: np.ndarray, laps: np.ndarray, order: int
              ) -> np.ndarray:
    r"""Mean ``a_0`` of each lap (the constant of the same least-squares series as
    :func:`lap_harmonics`, same laps kept), (L, 3), m."""
    return _lap_coefficients(theta, values, laps, order)[:, 0, :]


def static_offset(reference_means: np.ndarray, measured_means: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    r"""The constant error ``d = mean(p_bar - r_bar)`` over laps, and its standard error.

    Parameters
    ----------
    reference_means, measured_means : (L, 3) arrays
        Lap means (:func:`lap_means`) of the reference and of the position, the same laps
        (several logs stacked), m.

    Returns
    -------
    d, se : (3,) arrays
        m; ``se = std / sqrt(L)`` over laps (``nan`` from one lap).

    Raises
    ------
    ModelError
        Shapes differ or no lap.
    """
    R = np.asarray(reference_means, dtype=np.float64)
    P = np.asarray(measured_means, dtype=np.float64)
    if R.shape != P.shape or R.ndim != 2 or R.shape[0] == 0 or R.shape[1] != 3:
        raise ModelError(f"reference identification: lap means of shapes {R.shape} and "
                         f"{P.shape} (need the same laps, >= 1, x y z)")
    diff = P - R
    n = diff.shape[0]
    se = (np.std(diff, axis=0, ddof=1) / math.sqrt(n) if n > 1
          else np.full(3, float("nan")))
    return diff.mean(axis=0), se


def response_points(reference: np.ndarray, measured: np.ndarray, omega: float, *,
                    source: str = "", min_amplitude_rel: float = DEFAULT_MIN_AMPLITUDE_REL,
                    min_amplitude_m: float = DEFAULT_MIN_AMPLITUDE_M) -> list[ResponsePoint]:
    r"""``G_i(j k w) = P_{i,k} / R_{i,k}`` at the harmonics the reference contains.

    Parameters
    ----------
    reference, measured : (L, N, 3) complex arrays
        Lap harmonics (:func:`lap_harmonics`) of the reference and of the measured position,
        the same laps.
    omega : float
        ``w = 2 pi / T``, rad/s (> 0).

    Returns
    -------
    list of ResponsePoint
        Per axis and used harmonic: the mean over laps of ``P / R`` and its standard error.
    """
    R = np.asarray(reference, dtype=complex)
    P = np.asarray(measured, dtype=complex)
    if R.shape != P.shape or R.ndim != 3 or R.shape[0] == 0:
        raise ModelError(f"reference identification: lap harmonics of shapes {R.shape} and "
                         f"{P.shape} (need the same laps, >= 1)")
    amp = np.abs(R.mean(axis=0))
    floor = max(min_amplitude_rel * float(np.max(amp, initial=0.0)), min_amplitude_m)
    laps = R.shape[0]
    points = []
    for k in range(R.shape[1]):
        for axis in range(3):
            if amp[k, axis] < floor:
                continue
            g = P[:, k, axis] / R[:, k, axis]
            mean = complex(np.mean(g))
            se = (float(np.sqrt(np.sum(np.abs(g - mean) ** 2) / (laps - 1) / laps))
                  if laps > 1 else float("nan"))
            points.append(ResponsePoint(axis, k + 1, (k + 1) * abs(omega), mean, se,
                                        float(amp[k, axis]), laps, source))
    return points


def pool_points(points: Sequence[ResponsePoint], omega_rtol: float = 0.01
                ) -> list[ResponsePoint]:
    r"""Merge points of one axis at the same frequency (within ``omega_rtol``) from several
    logs: inverse-variance mean (plain mean when a standard error is missing).

    The standard error of the mean is ``1 / sqrt(sum w)`` scaled by the Birge ratio
    ``sqrt(chi^2 / (n - 1))`` when that exceeds 1: logs flown on other days scatter more
    than their own laps say (NanoBench: ``|G|`` at 1 rad/s 1.03 on one day, 1.07 on another),
    and a standard error from two or three laps can be small by chance.
    """
    out: list[ResponsePoint] = []
    for axis in range(3):
        pts = sorted((p for p in points if p.axis == axis), key=lambda p: p.omega)
        groups: list[list[ResponsePoint]] = []
        for p in pts:
            if groups and abs(p.omega - groups[-1][0].omega) <= omega_rtol * p.omega:
                groups[-1].append(p)
            else:
                groups.append([p])
        for g in groups:
            if len(g) == 1:
                out.append(g[0])
                continue
            ses = np.array([p.se for p in g])
            vals = np.array([p.value for p in g])
            if np.all(np.isfinite(ses)) and np.all(ses > 0):
                w = 1.0 / ses**2
                mean = complex(np.sum(w * vals) / np.sum(w))
                chi2 = float(np.sum(w * np.abs(vals - mean) ** 2))
                birge = math.sqrt(max(chi2 / (len(g) - 1), 1.0))
                se = birge * float(1.0 / math.sqrt(float(np.sum(w))))
            else:
                # a log of one lap has no standard error: the scatter of the logs' values
                mean = complex(np.mean(vals))
                se = float(np.sqrt(np.sum(np.abs(vals - mean) ** 2) / (len(g) - 1) / len(g)))
            out.append(ResponsePoint(axis, g[0].k, float(np.mean([p.omega for p in g])), mean,
                                     se, float(np.mean([p.amplitude_m for p in g])),
                                     sum(p.laps for p in g),
                                     ",".join(sorted({p.source for p in g}))))
    return out


@dataclass(frozen=True)
class SecondOrderDelay:
    r"""``G(s) = (1 + b s) w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) exp(-s tau)``, unit static
    gain.

    Attributes
    ----------
    wn : float
        Natural frequency, rad/s (> 0).
    zeta : float
        Damping ratio (> 0).
    delay_s : float
        ``tau``, s (>= 0).
    fixed : tuple of str
        Parameters held at their prior (too few measured frequencies to fit them):
        ``"prior"`` (one frequency: the priors choose), ``"lead"`` (fewer than three: ``b``
        held at 0).
    rms : float
        RMS of the weighted complex residuals of the fit (1 = at the standard errors).
    points : int
        Measured frequencies fitted.
    lead_s : float
        ``b``, s (>= 0; 0: no zero).
    """

    wn: float
    zeta: float
    delay_s: float
    fixed: tuple[str, ...] = ()
    rms: float = 0.0
    points: int = 0
    lead_s: float = 0.0

    def response(self, omega: np.ndarray | float) -> np.ndarray:
        """``G(j omega)`` (complex, shape of ``omega``; ``G(-j w) = conj G(j w)``)."""
        s = 1j * np.asarray(omega, dtype=np.float64)
        return np.asarray((1.0 + self.lead_s * s) * self.wn**2
                          / (s * s + 2 * self.zeta * self.wn * s + self.wn**2)
                          * np.exp(-s * self.delay_s))

    def as_dict(self) -> dict[str, Any]:
        return {"form": "second-order-delay", "wn": self.wn, "zeta": self.zeta,
                "delay_s": self.delay_s, "lead_s": self.lead_s, "fixed": list(self.fixed),
                "rms": self.rms, "points": self.points}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SecondOrderDelay:
        """Inverse of :meth:`as_dict`.

        Raises
        ------
        ModelError
            Missing, non-numeric or out-of-range parameters.
        """
        try:
            if data.get("form", "second-order-delay") != "second-order-delay":
                raise ModelError(f"model: unknown response form {data.get('form')!r}")
            wn, zeta, tau = float(data["wn"]), float(data["zeta"]), float(data["delay_s"])
            lead = float(data.get("lead_s", 0.0))
        except (KeyError, TypeError, ValueError, AttributeError):
            raise ModelError("model: a reference fit needs numbers wn, zeta, delay_s") from None
        if not (math.isfinite(wn) and wn > 0 and math.isfinite(zeta) and zeta > 0
                and math.isfinite(tau) and 0 <= tau < 60 and math.isfinite(lead)
                and 0 <= lead < 60):
            raise ModelError(f"model: reference fit out of range (wn {wn}, zeta {zeta}, "
                             f"delay {tau} s, lead {lead} s)")
        return cls(wn, zeta, tau, tuple(str(f) for f in data.get("fixed", ())),
                   float(data.get("rms", 0.0)), int(data.get("points", 0)), lead)


#: Prior of the damping ratio (decides what too few measured frequencies leave open).
PRIOR_ZETA = 0.7
#: Weight of the priors against residuals scaled by their standard errors.
PRIOR_WEIGHT = 0.1
#: Distinct measured frequencies from which the lead zero ``b`` is fitted (below: ``b = 0``).
LEAD_MIN_FREQUENCIES = 3


def fit_response(points: Sequence[ResponsePoint]) -> SecondOrderDelay:
    r"""Weighted least-squares fit of :class:`SecondOrderDelay` to measured points.

    Residuals ``(G_model(j w_i) - G_i) / se_i`` (real and imaginary parts; ``se`` floored at
    1 % of ``|G_i|`` and replaced by it when missing). With a single frequency (two real
    numbers for three parameters) weak priors (:data:`PRIOR_ZETA`, little delay) choose among
    the models that fit it; ``fixed`` then says ``("prior",)``. The lead zero is fitted from
    :data:`LEAD_MIN_FREQUENCIES` distinct frequencies on (six real numbers for four
    parameters); below, ``b = 0`` and ``fixed`` holds ``"lead"``.

    Raises
    ------
    ModelError
        No points.
    """
    from scipy.optimize import least_squares

    pts = list(points)
    if not pts:
        raise ModelError("reference identification: no harmonic of the reference to fit")
    w = np.array([p.omega for p in pts])
    g = np.array([p.value for p in pts])
    se = np.array([p.se if math.isfinite(p.se) else 0.0 for p in pts])
    se = np.maximum(se, 0.01 * np.maximum(np.abs(g), 1e-3))
    w_lo = float(np.min(w))
    distinct = len(np.unique(np.round(w, 6)))
    with_lead = distinct >= LEAD_MIN_FREQUENCIES

    def unpack(x: np.ndarray) -> tuple[float, float, float, float]:
        return (float(np.exp(x[0])), float(np.exp(x[2])), float(x[1]),
                float(x[3]) if with_lead else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        wn, zeta, tau, lead = unpack(x)
        r = (SecondOrderDelay(wn, zeta, tau, lead_s=lead).response(w) - g) / se
        # weak priors (zeta near PRIOR_ZETA, little delay) only decide what the data leave
        # open (one frequency: two numbers for three parameters)
        prior = PRIOR_WEIGHT * np.array([x[2] - math.log(PRIOR_ZETA), tau * w_lo])
        return np.concatenate([r.real, r.imag, prior])

    phase = -float(np.angle(g[np.argmin(w)]))
    lo = np.array([math.log(1e-3), 0.0, math.log(0.02)] + ([0.0] if with_lead else []))
    hi = np.array([math.log(1e4), 30.0, math.log(20.0)] + ([30.0] if with_lead else []))
    best = None
    for wn0 in (2.0 * w_lo, 5.0 * w_lo, 15.0 * w_lo):
        for zeta0 in (0.3, PRIOR_ZETA):
            for lead0 in ((0.0, 1.0 / wn0) if with_lead else (0.0,)):
                tau0 = max(phase / w_lo - 2 * zeta0 / wn0 + lead0, 0.0)
                x0 = np.array([math.log(wn0), tau0, math.log(zeta0)]
                              + ([lead0] if with_lead else []))
                sol = least_squares(residual, np.clip(x0, lo + 1e-9, hi - 1e-9),
                                    bounds=(lo, hi), method="trf")
                if best is None or sol.cost < best.cost:
                    best = sol
    assert best is not None
    wn, zeta, tau, lead = unpack(best.x)
    rms = float(np.sqrt(np.mean(best.fun[:-2] ** 2)))
    fixed = (("prior",) if distinct < 2 else ()) + (() if with_lead else ("lead",))
    return SecondOrderDelay(wn, zeta, tau, fixed, rms, len(pts), lead)


def offset_jacobians(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Harmonic matrices of decoupled per-axis responses for setpoint offsets.

    Offsets ``r_k cos + s_k sin`` on axis i change the error by
    ``Re(G_i (r - j s) e^{j k theta})``: ``a = Re(G) r + Im(G) s``, ``b = Re(G) s - Im(G) r``.

    Parameters
    ----------
    G : (N + 1, 3) complex array
        ``G_i(j k w)`` for k = 0..N (row 0 the static gain, real).

    Returns
    -------
    J0 : (3, 3) array
    J : (N, 6, 6) array
        ``[s_k; r_k] -> [a_k; b_k]`` (:class:`~ilctool.core.types.HarmonicModel` layout).
    """
    g = np.asarray(G, dtype=complex)
    J0 = np.diag(g[0].real)
    J = np.array([complex_to_harmonic(np.diag(g[k])) for k in range(1, g.shape[0])]
                 ).reshape(g.shape[0] - 1, 6, 6)
    return J0, J


def predicted_error(a: np.ndarray, b: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Steady error ``(G - 1) R`` of a path with harmonics ``a, b`` (N, 3), m.

    Parameters
    ----------
    a, b : (N, 3) arrays
        Cosine and sine coefficients of the setpoint path, m.
    G : (N, 3) complex array
        ``G_i(j k w)``, k = 1..N.

    Returns
    -------
    (N, 3), (N, 3) arrays
        Cosine and sine coefficients of position minus setpoint (the mean error is 0).
    """
    c = (np.asarray(a, dtype=np.float64) - 1j * np.asarray(b, dtype=np.float64)) * (
        np.asarray(G, dtype=complex) - 1.0)
    return c.real, -c.imag
