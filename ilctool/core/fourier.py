r"""Least-squares fit of a truncated Fourier series in the circle's phase: design matrix, fit.

A periodic signal of phase :math:`\theta` (rad) is approximated by the series of order N

.. math::  y(\theta) = a_0 + \sum_{k=1}^{N} a_k \cos k\theta + b_k \sin k\theta ,

with ``a0`` of shape (p,) and ``a``, ``b`` of shape (N, p) (row k-1 is harmonic k). Samples need
not be uniformly spaced nor cover whole periods evenly: the coefficients are a least-squares fit,
not an FFT. The result is a :class:`~ilctool.core.series.FourierSeries` (:class:`SeriesFit`,
with its standard errors and how they were computed), which evaluates itself.

When the samples are labelled by circle (``groups``), each circle is fitted on its own and the
result is the mean over circles; the standard errors are the circle-to-circle spread,
``std(ddof=1) / sqrt(M)``, so they include every error that is not repeated from circle to circle
(noise, turbulence): method ``"circle-spread"``.

With a single circle there is no spread. The classical least-squares standard errors
``sqrt(diag(sigma^2 (X^T X)^-1))`` (``"least-squares"``) assume white residuals; the residuals of
a flight (turbulence, a lagging controller) are strongly autocorrelated, which makes them
optimistic by a factor of the square root of the correlation time in samples. Samples given in
time order can instead get the Newey-West (HAC) standard errors (``"newey-west"``),

.. math::  \operatorname{Cov}\hat c = (X^T X)^{-1} \Big(\sum_{|l| \le L}
           \big(1 - \tfrac{|l|}{L + 1}\big) \sum_t x_t e_t e_{t-l} x_{t-l}^T\Big) (X^T X)^{-1},

with Bartlett weights and the bandwidth ``L`` from the residuals themselves (:func:`hac_lags`).

On a single short record (one pass of a trajectory: a few thousand samples, a correlation time of
tens of samples) the Bartlett sum is biased low twice over: a short bandwidth truncates the
autocorrelation, a long one sees the hole the fitted harmonics leave in the residuals' spectrum
at exactly the frequencies that matter (at 730 samples of AR(1) noise with a 5-sample
correlation time, 87 % of the coefficients fall within 1.96 SE). ``"newey-west-prewhitened"``
(Andrews and Monahan, 1992) first whitens the scores ``v_t = x_t e_t`` by a VAR(1) fitted to them
(singular values capped at :data:`PREWHITEN_CAP`), takes the Bartlett sum of the whitened
scores with the rule-of-thumb bandwidth, and recolours it, ``(I - A)^{-1} S_u (I - A)^{-T}``:
93 % on the same records, and 93.5 % on white noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.series import FourierSeries
from ilctool.errors import FitError

__all__ = ["SeriesFit", "SE_METHODS", "design_matrix", "evaluate_series", "fit_series",
           "hac_lags", "mean_standard_error", "pack", "unpack"]

#: How standard errors can be computed (see the module docstring).
SE_METHODS: tuple[str, ...] = ("circle-spread", "newey-west", "newey-west-prewhitened",
                                "least-squares")
#: Largest singular value of the VAR(1) prewhitening filter (Andrews and Monahan's 0.97): keeps
#: the recolouring ``(I - A)^{-1}`` bounded when the scores are nearly a random walk.
PREWHITEN_CAP = 0.97

#: Largest condition number of the design matrix accepted before the phase coverage is called
#: too poor to separate the harmonics (a half circle at order 3 has about 100).
MAX_CONDITION = 1e3


@dataclass(frozen=True, eq=False, kw_only=True)
class SeriesFit(FourierSeries):
    """Result of :func:`fit_series`: the fitted series with its standard errors, and how it
    was fitted.

    A :class:`~ilctool.core.series.FourierSeries` (``a0`` (p,), ``a``, ``b`` (N, p) in the
    units of ``y``; the standard errors ``a0_se``, ``a_se``, ``b_se`` required, keywords like
    the diagnostics).

    Attributes
    ----------
    n_samples : int
        Samples used.
    n_groups : int
        Circles the coefficients were averaged over (1 if no groups were given).
    residual_rms : (p,) array
        RMS of ``y`` minus the fitted series, per column, units of ``y``.
    se_method : str
        How the standard errors were computed, one of :data:`SE_METHODS`.
    se_lags : int or None
        Newey-West bandwidth L in samples (``se_method`` ``"newey-west"`` or
        ``"newey-west-prewhitened"``).
    """

    a0_se: np.ndarray
    a_se: np.ndarray
    b_se: np.ndarray
    n_samples: int
    n_groups: int
    residual_rms: np.ndarray
    se_method: str = "least-squares"
    se_lags: int | None = None

    def __post_init__(self) -> None:
        if self.a0_se is None or self.a_se is None or self.b_se is None:
            raise FitError("series: a fit holds the standard errors of a0, a and b")
        super().__post_init__()
        rms = np.array(self.residual_rms, dtype=np.float64)
        if rms.shape != (self.n_outputs,):
            raise FitError(f"series: residual_rms has shape {rms.shape}, expected "
                           f"({self.n_outputs},)")
        rms.setflags(write=False)
        object.__setattr__(self, "residual_rms", rms)


#: Harmonics computed by the angle-addition recurrence between two exact evaluations of
#: cos and sin (its rounding error grows by about one ulp per step).
RECURRENCE_SPAN = 16


def design_matrix(theta: np.ndarray, order: int) -> np.ndarray:
    r"""Regressors ``[1, cos θ, sin θ, cos 2θ, sin 2θ, ..., cos Nθ, sin Nθ]``, shape (n, 2N+1).

    Harmonic k + 1 comes from harmonic k by angle addition,
    :math:`\cos (k+1)θ = \cos kθ \cos θ - \sin kθ \sin θ`,
    :math:`\sin (k+1)θ = \sin kθ \cos θ + \cos kθ \sin θ`, re-evaluated exactly every
    :data:`RECURRENCE_SPAN` harmonics: a few times faster than cos and sin of every kθ, equal
    to them within 1e-12 (the path detection's period search builds this matrix a hundred
    times for 24 harmonics)."""
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    if order < 0:
        raise FitError(f"order must be >= 0, got {order}")
    X = np.empty((th.size, 2 * order + 1))
    X[:, 0] = 1.0
    if order == 0:
        return X
    c1, s1 = np.cos(th), np.sin(th)
    c, s = c1, s1
    for k in range(1, order + 1):
        if k > 1 and (k - 1) % RECURRENCE_SPAN == 0:
            c, s = np.cos(k * th), np.sin(k * th)
        elif k > 1:
            c, s = c * c1 - s * s1, s * c1 + c * s1
        X[:, 2 * k - 1] = c
        X[:, 2 * k] = s
    return X


def pack(a0: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Stack coefficients into the (2N+1, p) layout matching :func:`design_matrix` columns."""
    a0 = np.atleast_1d(np.asarray(a0, dtype=np.float64))
    a = np.asarray(a, dtype=np.float64).reshape(-1, a0.size)
    b = np.asarray(b, dtype=np.float64).reshape(-1, a0.size)
    out = np.empty((2 * a.shape[0] + 1, a0.size))
    out[0] = a0
    out[1::2] = a
    out[2::2] = b
    return out


def unpack(coef: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack`: (2N+1, p) -> (a0 (p,), a (N, p), b (N, p))."""
    coef = np.asarray(coef)
    return coef[0].copy(), coef[1::2].copy(), coef[2::2].copy()


def evaluate_series(theta: np.ndarray, a0: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The series ``(a0, a, b)`` at phases ``theta`` (rad), shape (n, p):
    :meth:`FourierSeries.evaluate <ilctool.core.series.FourierSeries.evaluate>`."""
    a0 = np.atleast_1d(np.asarray(a0, dtype=np.float64))
    a = np.asarray(a, dtype=np.float64).reshape(-1, a0.size)
    b = np.asarray(b, dtype=np.float64).reshape(-1, a0.size)
    return FourierSeries(a0, a, b).evaluate(np.asarray(theta, dtype=np.float64).reshape(-1))


def _lstsq(X: np.ndarray, Y: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    n, q = X.shape
    if n < q:
        raise FitError(f"{what}: {n} samples cannot determine {q} coefficients")
    # Column scaling is uniform (cos/sin are bounded by 1), so the plain condition number is a
    # fair measure of how well the phase coverage separates the harmonics.
    cond = np.linalg.cond(X)
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise FitError(
            f"{what}: phase coverage too poor to separate {q // 2} harmonic(s) "
            f"(design condition number {cond:.3g})"
        )
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    return coef, X @ coef


def hac_lags(residuals: np.ndarray) -> int:
    r"""Newey-West bandwidth L for time-ordered residuals (n, p), in samples.

    Three times the longest lag (over the columns) at which the residual autocorrelation first
    falls below :math:`1/e` (for AR(1) noise of correlation time :math:`\tau` samples this is
    about :math:`3\tau`), at least the rule of thumb :math:`\lfloor 4 (n/100)^{2/9} \rfloor`
    and at most ``n // 4``.
    """
    E = np.asarray(residuals, dtype=np.float64)
    if E.ndim == 1:
        E = E[:, None]
    n = E.shape[0]
    cap = max(n // 4, 1)
    rule = int(np.floor(4 * (n / 100.0) ** (2.0 / 9.0)))
    E = E - E.mean(axis=0)
    size = 1 << int(np.ceil(np.log2(2 * n)))
    spec = np.fft.rfft(E, n=size, axis=0)
    acov = np.fft.irfft(spec * np.conj(spec), n=size, axis=0)[: cap + 1]
    longest = 0
    for j in range(E.shape[1]):
        if acov[0, j] <= 0:
            continue
        below = np.flatnonzero(acov[:, j] / acov[0, j] < np.exp(-1.0))
        longest = max(longest, int(below[0]) if below.size else cap)
    return int(min(cap, max(rule, 3 * longest, 1)))


def mean_standard_error(residuals: np.ndarray) -> np.ndarray:
    """Newey-West standard error of the mean of each column of time-ordered residuals (n, p),
    m: the noise of a lap's mean error, independent of how the means of other laps differ.

    The bandwidth is :func:`hac_lags` of the (demeaned) residuals.
    """
    E = np.asarray(residuals, dtype=np.float64)
    if E.ndim == 1:
        E = E[:, None]
    n = E.shape[0]
    if n < 2:
        return np.full(E.shape[1], np.inf)
    E = E - E.mean(axis=0)
    lags = hac_lags(E)
    meat = np.array([_bartlett_meat(E[:, j:j + 1], lags)[0, 0] for j in range(E.shape[1])])
    return np.asarray(np.sqrt(np.maximum(meat, 0.0)) / n)


def _newey_west(X: np.ndarray, E: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West standard errors (q, p) of least-squares coefficients (module docstring)."""
    bread = np.linalg.inv(X.T @ X)
    n, q = X.shape
    out = np.empty((q, E.shape[1]))
    for j in range(E.shape[1]):
        S = X * E[:, j:j + 1]
        meat = S.T @ S
        for lag in range(1, min(lags, n - 1) + 1):
            G = S[lag:].T @ S[:-lag]
            meat += (1.0 - lag / (lags + 1.0)) * (G + G.T)
        out[:, j] = np.sqrt(np.maximum(np.diag(bread @ meat @ bread), 0.0))
    return out


def _bartlett_meat(S: np.ndarray, lags: int) -> np.ndarray:
    meat = S.T @ S
    for lag in range(1, min(lags, S.shape[0] - 1) + 1):
        G = S[lag:].T @ S[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (G + G.T)
    return np.asarray(meat)


def _prewhitened_newey_west(X: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, int]:
    """VAR(1)-prewhitened Newey-West standard errors (q, p) and the bandwidth used (module
    docstring)."""
    bread = np.linalg.inv(X.T @ X)
    n, q = X.shape
    lags = max(int(np.floor(4 * ((n - 1) / 100.0) ** (2.0 / 9.0))), 1)
    out = np.empty((q, E.shape[1]))
    for j in range(E.shape[1]):
        V = X * E[:, j:j + 1]
        At, *_ = np.linalg.lstsq(V[:-1], V[1:], rcond=None)
        u, sv, vt = np.linalg.svd(At.T)
        A = (u * np.minimum(sv, PREWHITEN_CAP)) @ vt
        U = V[1:] - V[:-1] @ A.T
        recolour = np.linalg.inv(np.eye(q) - A)
        meat = recolour @ _bartlett_meat(U, lags) @ recolour.T
        out[:, j] = np.sqrt(np.maximum(np.diag(bread @ meat @ bread), 0.0))
    return out, lags


def fit_series(
    theta: np.ndarray,
    y: np.ndarray,
    order: int,
    groups: np.ndarray | None = None,
    *,
    single_se: str = "least-squares",
) -> SeriesFit:
    r"""Least-squares fit of a Fourier series of order ``order`` to samples ``(theta_i, y_i)``.

    Parameters
    ----------
    theta : (n,) array
        Phase of each sample, rad (unwrapped or not: only cos/sin of it are used).
    y : (n,) or (n, p) array
        Samples; p signals fitted at once.
    order : int
        N >= 0.
    groups : (n,) int array, optional
        Circle label of each sample. With two or more distinct labels, each circle is fitted
        separately, the coefficients are the mean over circles and the standard errors the
        standard error of that mean (spread between circles). Otherwise the fit is pooled and the
        standard errors are the classical least-squares ones.
    single_se : {"least-squares", "newey-west", "newey-west-prewhitened"}
        Standard errors of a single circle (one group): white residuals, Newey-West, or
        VAR(1)-prewhitened Newey-West (samples in time order; module docstring).

    Returns
    -------
    SeriesFit
        The fitted :class:`~ilctool.core.series.FourierSeries` with its standard errors and
        diagnostics.

    Raises
    ------
    FitError
        Mismatched lengths, non-finite samples, fewer samples than coefficients, or phase
        coverage too poor to separate the harmonics (in any circle).
    """
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    Y = np.asarray(y, dtype=np.float64)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2 or Y.shape[0] != th.size:
        raise FitError(f"theta has {th.size} samples but y has shape {np.shape(y)}")
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(Y))):
        raise FitError("samples contain NaN or infinite values")
    if isinstance(order, bool) or int(order) != order or order < 0:
        raise FitError(f"order must be a non-negative integer, got {order!r}")
    order = int(order)
    if single_se not in ("least-squares", "newey-west", "newey-west-prewhitened"):
        raise FitError(f"single_se must be least-squares, newey-west or newey-west-prewhitened, "
                       f"got {single_se!r}")
    X = design_matrix(th, order)
    n, q = X.shape
    p = Y.shape[1]

    labels = None if groups is None else np.asarray(groups).reshape(-1)
    if labels is not None and labels.size != n:
        raise FitError(f"groups has {labels.size} labels for {n} samples")
    uniq = np.unique(labels) if labels is not None else np.array([0])

    if uniq.size >= 2:
        per_circle = np.empty((uniq.size, q, p))
        fitted = np.empty_like(Y)
        for i, g in enumerate(uniq):
            sel = labels == g
            per_circle[i], fitted[sel] = _lstsq(X[sel], Y[sel], f"circle {g}")
        coef = per_circle.mean(axis=0)
        se = per_circle.std(axis=0, ddof=1) / np.sqrt(uniq.size)
        n_groups = int(uniq.size)
        method, lags = "circle-spread", None
    else:
        coef, fitted = _lstsq(X, Y, "fit")
        dof = n - q
        method, lags = single_se, None
        if dof > 0 and single_se == "newey-west":
            lags = hac_lags(Y - fitted)
            se = _newey_west(X, Y - fitted, lags) * np.sqrt(n / dof)
        elif dof > 1 and single_se == "newey-west-prewhitened":
            se, lags = _prewhitened_newey_west(X, Y - fitted)
            se = se * np.sqrt(n / dof)
        elif dof > 0:
            sigma2 = np.sum((Y - fitted) ** 2, axis=0) / dof
            cov_diag = np.diag(np.linalg.inv(X.T @ X))
            se = np.sqrt(cov_diag[:, None] * sigma2[None, :])
        else:
            se = np.full((q, p), np.inf)
        n_groups = 1

    residual_rms = np.sqrt(np.mean((Y - fitted) ** 2, axis=0))
    a0, a, b = unpack(coef)
    a0_se, a_se, b_se = unpack(se)
    return SeriesFit(a0=a0, a=a, b=b, a0_se=a0_se, a_se=a_se, b_se=b_se,
                     n_samples=int(n), n_groups=n_groups, residual_rms=residual_rms,
                     se_method=method, se_lags=lags)


__getattr__ = deprecated_names(__name__, globals(), {"SeriesCoefficients": "SeriesFit"})
