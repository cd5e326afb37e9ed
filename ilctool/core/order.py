r"""``--order auto``: the Fourier order N chosen from the data.

Pure numpy/scipy, no I/O. The error over M laps is fitted at a cap order (the smaller of the
user's cap and an eighth of the fewest samples in a lap, so that each of the 2N+1 coefficients
rests on at least four samples per lap), lap by lap as :func:`ilctool.core.fourier.fit_series`
does. Harmonic k of output j is *significant* when

.. math::  z_{jk}^2 = \frac{a_{jk}^2 + b_{jk}^2}{(\sigma_{a,jk}^2 + \sigma_{b,jk}^2)/2}
           > 2\,F^{-1}_{2,\,2(M-1)}(1 - \alpha / (N_{cap}\,p)),

the F quantile of two coefficients whose (pooled) standard error comes from the spread of M
laps (2(M - 1) degrees of freedom); :math:`\alpha` is the family-wise false-alarm rate,
split over the harmonics and outputs tested (Bonferroni, :math:`N_{cap}\,p` tests), so a
fit in which a harmonic that is not there is picked has probability below :math:`\alpha`.
With one lap the standard errors are the classical least-squares ones and the quantile is
:math:`\chi^2_2`. The order of output j is its highest significant harmonic (harmonics below
it are kept even when small: the series is contiguous); the fit's N is the largest over the
outputs.

This answers the paper's open question of how to choose N: a circle's error mostly needs
k <= 2, a figure-eight's several harmonics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.core.fourier import fit_series
from ilctool.errors import FitError

__all__ = ["OrderChoice", "choose_order", "DEFAULT_CAP", "DEFAULT_ALPHA"]

#: Default highest order considered.
DEFAULT_CAP = 10
#: Default family-wise false-alarm rate.
DEFAULT_ALPHA = 0.01
#: Samples per lap per coefficient pair required at the cap (cap <= samples per lap / 8).
SAMPLES_PER_HARMONIC = 8


@dataclass(frozen=True, eq=False)
class OrderChoice:
    """The order chosen and why.

    Attributes
    ----------
    order : int
        N for the fit (the largest of ``per_output``).
    per_output : tuple of int
        Highest significant harmonic of each output (0: none).
    outputs : tuple of str
    cap : int
        Highest order tested.
    laps : int
        Laps (groups) the standard errors come from.
    alpha : float
        Family-wise false-alarm rate.
    threshold : float
        The :math:`z^2` a harmonic had to exceed.
    z2 : (cap, p) array
        :math:`z_{jk}^2` of each harmonic (row k-1) and output.
    reasons : tuple of str
        One line per output saying what was picked and why.
    """

    order: int
    per_output: tuple[int, ...]
    outputs: tuple[str, ...]
    cap: int
    laps: int
    alpha: float
    threshold: float
    z2: np.ndarray
    reasons: tuple[str, ...]

    @property
    def reason(self) -> str:
        """All reasons in one line."""
        return (f"order {self.order}: highest harmonic with z^2 > {self.threshold:.3g} "
                f"(alpha {self.alpha:g}, {self.laps} lap(s), cap {self.cap}); "
                + "; ".join(self.reasons))

    def describe(self) -> dict[str, Any]:
        """Plain values for a fit file's ``order_choice`` record."""
        return {"mode": "auto", "order": self.order, "cap": self.cap, "laps": self.laps,
                "alpha": self.alpha, "threshold_z2": self.threshold,
                "per_output": dict(zip(self.outputs, self.per_output, strict=True)),
                "z2": [[float(v) for v in row] for row in self.z2],
                "reason": self.reason}


def _threshold(alpha: float, tests: int, laps: int) -> float:
    from scipy import stats

    q = 1.0 - alpha / max(tests, 1)
    if laps >= 2:
        return float(2.0 * stats.f.ppf(q, 2, 2 * (laps - 1)))
    return float(stats.chi2.ppf(q, 2))


def choose_order(
    theta: np.ndarray,
    values: np.ndarray,
    groups: np.ndarray | None,
    outputs: Sequence[str],
    *,
    cap: int = DEFAULT_CAP,
    alpha: float = DEFAULT_ALPHA,
) -> OrderChoice:
    """Choose the Fourier order of each output from the significance of its harmonics.

    Parameters
    ----------
    theta : (n,) array
        Phase of each sample, rad.
    values : (n, p) array
        The errors (m).
    groups : (n,) int array or None
        Lap of each sample (standard errors from the spread across laps).
    outputs : sequence of str
        Names of the p columns (for the reasons).
    cap : int
        Highest order tested (lowered to the samples per lap / 8).
    alpha : float
        Family-wise false-alarm rate in (0, 1).

    Returns
    -------
    OrderChoice

    Raises
    ------
    FitError
        Bad cap or alpha, or too few samples per lap to test even one harmonic.
    """
    if isinstance(cap, bool) or int(cap) != cap or cap < 1:
        raise FitError(f"order cap must be a positive integer, got {cap!r}")
    if not (0.0 < alpha < 1.0):
        raise FitError(f"alpha must be in (0, 1), got {alpha!r}")
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    Y = np.asarray(values, dtype=np.float64)
    Y = Y[:, None] if Y.ndim == 1 else Y
    names = tuple(outputs)
    if len(names) != Y.shape[1]:
        raise FitError(f"{len(names)} output names for {Y.shape[1]} columns")
    labels = np.zeros(th.size, dtype=np.int64) if groups is None else np.asarray(groups)
    uniq, counts = np.unique(labels, return_counts=True)
    laps = int(uniq.size)
    fewest = int(counts.min()) if counts.size else 0
    limit = min(int(cap), fewest // SAMPLES_PER_HARMONIC)
    if limit < 1:
        raise FitError(f"--order auto: {fewest} samples in the shortest lap are too few to "
                       f"test one harmonic (need {SAMPLES_PER_HARMONIC})")
    while True:
        try:
            coef = fit_series(th, Y, limit, groups=labels if laps >= 2 else None)
            break
        except FitError:
            if limit == 1:
                raise
            limit -= 1  # phase coverage too poor for this many harmonics
    power = coef.a**2 + coef.b**2
    se2 = 0.5 * (coef.a_se**2 + coef.b_se**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        z2 = np.where(se2 > 0, power / se2, np.where(power == 0, 0.0, np.inf))
    thr = _threshold(alpha, limit * Y.shape[1], laps)
    per_output = []
    reasons = []
    for j, name in enumerate(names):
        sig = np.flatnonzero(z2[:, j] > thr) + 1
        n_j = int(sig.max()) if sig.size else 0
        per_output.append(n_j)
        above = ",".join(str(k) for k in sig) or "none"
        nxt = (f"; k={n_j + 1} z^2 {z2[n_j, j]:.3g}" if n_j < limit else "")
        top = f"k={n_j} z^2 {z2[n_j - 1, j]:.3g}" if n_j else "no harmonic above it"
        reasons.append(f"{name}: N={n_j} (significant: {above}; {top}{nxt})")
    return OrderChoice(order=max(per_output), per_output=tuple(per_output), outputs=names,
                       cap=limit, laps=laps, alpha=float(alpha), threshold=thr, z2=z2,
                       reasons=tuple(reasons))
