r"""A truncated Fourier series in a phase: the one type of fits, path shapes and nominal paths.

A periodic signal of p components as a function of its phase :math:`\theta` (rad) is held as
the series of order N

.. math::  y(\theta) = a_0 + \sum_{k=1}^{N} a_k \cos k\theta + b_k \sin k\theta
           = \operatorname{Re} \sum_{k=0}^{N} c_k e^{j k \theta},
           \qquad c_0 = a_0, \quad c_k = a_k - j b_k ,

with ``a0`` of shape (p,) and ``a``, ``b`` of shape (N, p), row k-1 holding harmonic k, all in
the units of y (metres for positions and position errors). :class:`FourierSeries` carries the
operations on it once: evaluation with exact derivatives, a shift of the phase origin, the
coefficient vector of the learning laws and its norms. The error fit of an iteration
(:class:`ilctool.core.types.FourierFit`), the result of a least-squares fit
(:func:`ilctool.core.fourier.fit_series`), the reference path's shape
(:mod:`ilctool.core.paths.period`) and a nominal path (:mod:`ilctool.core.paths.nominal`) are
or hold one.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.errors import FitError

__all__ = ["FourierSeries"]

#: Elements of the (samples x harmonics) matrix of :math:`e^{jk\theta}` built at once by
#: :meth:`FourierSeries.evaluate` (32 MB of complex128): long records and high orders are
#: evaluated block by block.
EVALUATE_BLOCK = 2_000_000


def _coefficients(value: Any, name: str, shape: tuple[int, ...] | None, *,
                  allow_inf: bool = False) -> np.ndarray:
    """``value`` as a read-only float64 array of ``shape`` (None: any 1-D shape), finite, or
    +inf where allowed."""
    if (isinstance(value, np.ndarray) and value.dtype == np.float64 and value.flags.owndata
            and not value.flags.writeable):
        arr = value  # frozen already (a fit's, a path's own arrays): shared, not copied
    else:
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise FitError(f"series: {name} is not a numeric array ({exc})") from None
    if shape is None:
        if arr.ndim != 1:
            raise FitError(f"series: {name} must be a (p,) array, got shape {arr.shape}")
        shape = arr.shape
    if arr.size == 0 and arr.ndim == 1 and len(shape) == 2 and shape[0] == 0:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise FitError(f"series: {name} has shape {arr.shape}, expected {shape}")
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if np.any(bad):
        raise FitError(f"series: {name} contains {'NaN' if allow_inf else 'NaN or infinite'} "
                       "values")
    if allow_inf and np.any(arr < 0):
        raise FitError(f"series: {name} holds negative standard errors")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class FourierSeries:
    r"""A truncated Fourier series of p components in a phase (see the module docstring).

    Attributes
    ----------
    a0 : (p,) array
        Mean, units of y.
    a, b : (N, p) arrays
        Cosine and sine coefficients, units of y; row k-1 is harmonic k.
    a0_se, a_se, b_se : arrays of the same shapes, or None
        Standard errors of the coefficients (all three or none; ``inf`` where a fit could not
        tell).

    Raises
    ------
    FitError
        Wrongly shaped or non-finite coefficients, standard errors given for some
        coefficients only, NaN or negative standard errors.

    Examples
    --------
    >>> import numpy as np
    >>> from ilctool.core.series import FourierSeries
    >>> y = FourierSeries(a0=[1.0], a=[[0.0], [2.0]], b=[[3.0], [0.0]])  # 1 + 3 sin t + 2 cos 2t
    >>> y.order, y.n_outputs
    (2, 1)
    >>> np.round(y.evaluate([0.0, np.pi / 2]), 12).tolist()
    [[3.0], [2.0]]
    >>> np.round(y.evaluate([0.0], derivative=1), 12).tolist()  # 3 cos t - 4 sin 2t
    [[3.0]]
    """

    a0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    a0_se: np.ndarray | None = None
    a_se: np.ndarray | None = None
    b_se: np.ndarray | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        a0 = _coefficients(self.a0, "a0", None)
        p = a0.shape[0]
        a_shape = np.shape(self.a)
        order = 0 if np.size(self.a) == 0 else (a_shape[0] if len(a_shape) == 2 else -1)
        if order < 0:
            raise FitError(f"series: a must be an (N, {p}) array, got shape {a_shape}")
        set_(self, "a0", a0)
        set_(self, "a", _coefficients(self.a, "a", (order, p)))
        set_(self, "b", _coefficients(self.b, "b", (order, p)))
        given = [v is not None for v in (self.a0_se, self.a_se, self.b_se)]
        if any(given) and not all(given):
            raise FitError("series: give the standard errors of a0, a and b together or none")
        if all(given):
            set_(self, "a0_se", _coefficients(self.a0_se, "a0_se", (p,), allow_inf=True))
            set_(self, "a_se", _coefficients(self.a_se, "a_se", (order, p), allow_inf=True))
            set_(self, "b_se", _coefficients(self.b_se, "b_se", (order, p), allow_inf=True))

    # -----------------------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """N, the highest harmonic."""
        return int(self.a.shape[0])

    @property
    def n_outputs(self) -> int:
        """p, the number of components."""
        return int(self.a0.shape[0])

    def complex_coefficients(self) -> np.ndarray:
        r"""``c_k`` of :math:`y(\theta) = \operatorname{Re} \sum_{k=0}^N c_k e^{jk\theta}`.

        Returns
        -------
        (N + 1, p) complex array
            Row 0 is ``a0``, row k is ``a_k - j b_k``; units of y.

        Examples
        --------
        >>> from ilctool.core.series import FourierSeries
        >>> FourierSeries([0.5], [[0.3]], [[0.4]]).complex_coefficients()[:, 0].tolist()
        [(0.5+0j), (0.3-0.4j)]
        """
        out = np.empty((self.order + 1, self.n_outputs), dtype=np.complex128)
        out[0] = self.a0
        out[1:] = self.a - 1j * self.b
        return out

    def evaluate(self, theta: Any, derivative: int = 0, *, phase_rate: float = 1.0
                 ) -> np.ndarray:
        r"""The ``derivative``-th derivative of the series at phases ``theta``.

        With the phase advancing at :math:`\dot\theta = \omega` (``phase_rate``), the time
        derivatives are exact:

        .. math::  \frac{d^m y}{dt^m} = \operatorname{Re} \sum_{k=1}^{N} (j k \omega)^m
                   (a_k - j b_k) e^{j k \theta} \quad (m \ge 1),

        and ``phase_rate = 1`` gives the phase derivatives :math:`d^m y / d\theta^m`.

        Parameters
        ----------
        theta : array_like
            Phases, rad, any shape.
        derivative : int
            m >= 0 (0: the series itself).
        phase_rate : float
            :math:`\omega`, rad per unit of the variable differentiated by (rad/s for time
            derivatives); 1 for derivatives in the phase.

        Returns
        -------
        array, shape ``np.shape(theta) + (p,)``
            Units of y per unit of that variable to the m-th power (m/s^m for a path in
            metres with ``phase_rate`` in rad/s; m/rad^m with ``phase_rate = 1``).

        Raises
        ------
        FitError
            A negative or non-integer ``derivative``, a non-finite ``phase_rate``.

        Examples
        --------
        >>> import numpy as np
        >>> from ilctool.core.series import FourierSeries
        >>> circle = FourierSeries([0.0, 0.0], [[2.0, 0.0]], [[0.0, 2.0]])  # radius 2 m
        >>> np.round(circle.evaluate(np.pi / 2), 12).tolist()
        [0.0, 2.0]
        >>> np.round(circle.evaluate(0.0, 2, phase_rate=3.0), 12).tolist()  # -R w^2, m/s^2
        [-18.0, 0.0]
        """
        if (isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer))
                or derivative < 0):
            raise FitError(f"series: derivative must be a non-negative integer, got "
                           f"{derivative!r}")
        rate = float(phase_rate)
        if not math.isfinite(rate):
            raise FitError(f"series: phase_rate must be finite, got {phase_rate!r}")
        m = int(derivative)
        th_in = np.asarray(theta, dtype=np.float64)
        th = th_in.reshape(-1)
        out = np.zeros((th.shape[0], self.n_outputs)) + (self.a0 if m == 0 else 0.0)
        if self.order > 0:
            k = np.arange(1, self.order + 1, dtype=np.float64)
            c = (self.a - 1j * self.b) * ((1j * k * rate) ** m)[:, None]
            block = max(1, EVALUATE_BLOCK // self.order)
            for i in range(0, th.shape[0], block):
                e = np.exp(1j * np.outer(th[i:i + block], k))
                out[i:i + block] += (e @ c).real
        return out.reshape(th_in.shape + (self.n_outputs,))

    def shifted(self, phi: float) -> FourierSeries:
        r"""The same signal in the phase :math:`\theta' = \theta + \varphi` (rad).

        That is :math:`y'(\theta') = y(\theta' - \varphi)`: harmonic k turns by
        :math:`-k\varphi`,

        .. math::  a'_k = a_k \cos k\varphi - b_k \sin k\varphi, \qquad
                   b'_k = a_k \sin k\varphi + b_k \cos k\varphi .

        The result carries no standard errors: the turn mixes ``a_k`` and ``b_k``, whose
        covariance the series does not hold.

        Examples
        --------
        >>> import numpy as np
        >>> from ilctool.core.series import FourierSeries
        >>> y = FourierSeries([0.0], [[1.0]], [[0.0]])  # cos theta
        >>> z = y.shifted(np.pi / 2)                    # cos(theta' - pi/2) = sin theta'
        >>> np.round(z.a, 12).tolist(), np.round(z.b, 12).tolist()
        ([[0.0]], [[1.0]])
        """
        k = np.arange(1, self.order + 1, dtype=np.float64)[:, None]
        c, s = np.cos(k * phi), np.sin(k * phi)
        # cos k(t - phi) = cos kt cos kphi + sin kt sin kphi,
        # sin k(t - phi) = sin kt cos kphi - cos kt sin kphi.
        return FourierSeries(self.a0, self.a * c - self.b * s, self.a * s + self.b * c)

    def __add__(self, other: FourierSeries) -> FourierSeries:
        """The sum of two series of the same p; the order is the larger of the two.

        The sum carries no standard errors.

        Examples
        --------
        >>> from ilctool.core.series import FourierSeries
        >>> s = FourierSeries([1.0], [[1.0]], [[0.0]]) + FourierSeries([0.5], [[0.0], [2.0]],
        ...                                                            [[1.0], [0.0]])
        >>> s.a0.tolist(), s.a.tolist(), s.b.tolist()
        ([1.5], [[1.0], [2.0]], [[1.0], [0.0]])
        """
        if not isinstance(other, FourierSeries):
            return NotImplemented
        if other.n_outputs != self.n_outputs:
            raise FitError(f"series: cannot add {other.n_outputs} components to "
                           f"{self.n_outputs}")
        n = max(self.order, other.order)
        a = np.zeros((n, self.n_outputs))
        b = np.zeros((n, self.n_outputs))
        a[:self.order] += self.a
        b[:self.order] += self.b
        a[:other.order] += other.a
        b[:other.order] += other.b
        return FourierSeries(self.a0 + other.a0, a, b)

    # -----------------------------------------------------------------------------------------
    def harmonic(self, k: int) -> np.ndarray:
        """The coefficients of harmonic ``k``: ``a0`` (p,) for k = 0, else ``[a_k; b_k]`` (2p,).

        Raises
        ------
        FitError
            ``k`` outside ``0..N``.

        Examples
        --------
        >>> from ilctool.core.series import FourierSeries
        >>> FourierSeries([0.1, 0.2], [[1.0, 2.0]], [[3.0, 4.0]]).harmonic(1).tolist()
        [1.0, 2.0, 3.0, 4.0]
        """
        if k == 0:
            return np.array(self.a0)
        if not 1 <= k <= self.order:
            raise FitError(f"series: harmonic {k} outside 0..{self.order}")
        return np.concatenate([self.a[k - 1], self.b[k - 1]])

    def vector(self) -> np.ndarray:
        """All coefficients stacked harmonic by harmonic: ``[a_0; a_1; b_1; ...; a_N; b_N]``.

        Returns
        -------
        (p (2N + 1),) array
            Units of y; harmonic ``k``'s block is :meth:`harmonic` ``(k)``.

        Examples
        --------
        >>> from ilctool.core.series import FourierSeries
        >>> FourierSeries([0.1], [[0.3]], [[0.4]]).vector().tolist()
        [0.1, 0.3, 0.4]
        """
        return np.concatenate([self.harmonic(k) for k in range(self.order + 1)])

    def norm(self) -> float:
        """Euclidean norm of every coefficient (:meth:`vector`), units of y.

        Over a lap, ``norm()^2`` weighs ``a0`` twice as much as the mean square of y does
        (Parseval: ``mean y^2 = |a0|^2 + sum (|a_k|^2 + |b_k|^2) / 2``).

        Examples
        --------
        >>> from ilctool.core.series import FourierSeries
        >>> FourierSeries([0.0], [[0.3]], [[0.4]]).norm()
        0.5
        """
        return float(np.linalg.norm(self.vector()))

    def coefficient_norms(self) -> dict[str, Any]:
        """The paper's Fig. 4 quantities over all components, units of y.

        Returns
        -------
        dict
            ``a0``: ``||a_0||``; ``a``, ``b``: lists of ``||a_k||`` and ``||b_k||``, k = 1..N.

        Examples
        --------
        >>> from ilctool.core.series import FourierSeries
        >>> FourierSeries([0.0, 0.0], [[0.3, 0.4]], [[0.0, 0.0]]).coefficient_norms()
        {'a0': 0.0, 'a': [0.5], 'b': [0.0]}
        """
        return {
            "a0": float(np.linalg.norm(self.a0)),
            "a": [float(np.linalg.norm(row)) for row in self.a],
            "b": [float(np.linalg.norm(row)) for row in self.b],
        }

    # -----------------------------------------------------------------------------------------
    def derivative(self, theta: Any, n: int = 0) -> np.ndarray:
        """Deprecated: :meth:`evaluate` ``(theta, n)`` (the name of the former ``PathModel``)."""
        warnings.warn("FourierSeries.derivative(theta, n) is evaluate(theta, n); derivative "
                      "goes in the next release", DeprecationWarning, stacklevel=2)
        return self.evaluate(np.asarray(theta, dtype=np.float64).reshape(-1), n)

    def position(self, theta: Any) -> np.ndarray:
        """Deprecated: :meth:`evaluate` ``(theta)`` (the name of the former ``PathModel``)."""
        warnings.warn("FourierSeries.position(theta) is evaluate(theta); position goes in the "
                      "next release", DeprecationWarning, stacklevel=2)
        return self.evaluate(np.asarray(theta, dtype=np.float64).reshape(-1))

