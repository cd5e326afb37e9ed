"""The one builder of a :class:`~ilctool.core.types.FourierFit` from a series fit.

Every workflow that fits an error as a Fourier series (a log's laps, a trajectory's passes, a
simulated flight) makes its :class:`FourierFit` here, so the error frame, the phase
definition and the way the standard errors were computed are always recorded, and the error
statistics (``rms``, ``peak``) are always those of the samples fitted.

>>> fit = build_fit(coef, error, outputs=("x", "y", "z"), omega=omega, circles=(0, 1),
...                 frame="inertial", phase=phase, source={"file": "arrays"})  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

import numpy as np

from ilctool.core.types import FourierFit

if TYPE_CHECKING:
    from ilctool.core.fourier import SeriesFit

__all__ = ["FitExtras", "build_fit", "horizontal_peak"]


class FitExtras(TypedDict, total=False):
    """What a fit may carry beyond its coefficients, frame and phase.

    Keys
    ----
    peak_horizontal : float or None
        Largest horizontal error, m (default :func:`horizontal_peak` of the samples).
    order_choice : mapping or None
        ``order="auto"``: the order chosen and why.
    warnings : sequence of str
        What the fit found questionable.
    """

    peak_horizontal: float | None
    order_choice: Mapping[str, Any] | None
    warnings: Sequence[str]


def horizontal_peak(values: np.ndarray, outputs: Sequence[str]) -> float | None:
    r""":math:`\max \sqrt{e_1^2 + e_2^2}` over the samples of the two horizontal outputs
    (``u, v`` of the rotating frame, or ``x, y``), m; ``None`` without both."""
    for first, second in (("u", "v"), ("x", "y")):
        if first in outputs and second in outputs:
            i, j = outputs.index(first), outputs.index(second)
            return float(np.max(np.hypot(values[:, i], values[:, j])))
    return None


def build_fit(coef: SeriesFit, values: np.ndarray, *, outputs: Sequence[str],
              omega: float, circles: Sequence[int], frame: str, phase: Mapping[str, Any],
              source: Mapping[str, Any], **extras: Unpack[FitExtras]) -> FourierFit:
    """The :class:`FourierFit` of ``coef``, the series fitted to ``values``.

    Parameters
    ----------
    coef : SeriesFit
        From :func:`~ilctool.core.fourier.fit_series`; its order, standard errors and their
        method (``se_method``; the Newey-West bandwidth goes to ``source["se_lags"]``).
    values : (n, p) array
        The error samples fitted, m: ``rms`` and ``peak`` per output are theirs.
    outputs : sequence of str
        Names of the ``p`` columns.
    omega : float
        Signed fundamental rate of the phase, rad/s.
    circles : sequence of int
        The laps (circles, passes) averaged.
    frame : str
        Error frame (``rotating``, ``inertial``, ``path``).
    phase : mapping
        The phase definition (``kind`` and its parameters).
    source : mapping
        Where the data came from; completed with ``se_lags`` when there is one.
    **extras
        :class:`FitExtras`.
    """
    src = dict(source)
    if coef.se_lags is not None:
        src["se_lags"] = coef.se_lags
    names = tuple(outputs)
    peak_h = (extras["peak_horizontal"] if "peak_horizontal" in extras
              else horizontal_peak(values, names))
    return FourierFit(order=int(coef.a.shape[0]), omega=omega, outputs=names, a0=coef.a0,
                      a=coef.a, b=coef.b, a0_se=coef.a0_se, a_se=coef.a_se, b_se=coef.b_se,
                      circles=tuple(int(c) for c in circles),
                      rms=np.sqrt(np.mean(values**2, axis=0)),
                      peak=np.max(np.abs(values), axis=0), peak_horizontal=peak_h, source=src,
                      se_method=coef.se_method, frame=frame, phase=dict(phase),
                      order_choice=extras.get("order_choice"),
                      warnings=tuple(extras.get("warnings", ())))
