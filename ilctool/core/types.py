"""Frozen value types that flow through the numerical core.

The types mirror the file kinds ilctool writes: a closed-loop model (``ClosedLoopModel``, or
``HarmonicModel`` when only its harmonic response is known), the Fourier fit of one iteration's
error (``FourierFit``), the corrections the flight system loads (``Corrections``) and the state
of the noise-aware law they carry (``FilterState``). Arrays are converted to read-only float64
arrays on construction and every shape is checked, naming the culprit.

long module: one type per mathematical object of the method, each with its checks and its
conversions (state space, frequency response, the real harmonic layout of ``J_k``); split, the
checks shared by all five would be a module of their own that every type imports.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ilctool.core.series import FourierSeries
from ilctool.errors import CorrectionsError, FitError, ModelError

__all__ = ["ClosedLoopModel", "HarmonicModel", "FourierFit", "Corrections", "FilterState",
           "OMEGA_RTOL", "frozen_array", "complex_to_harmonic", "harmonic_to_complex"]

#: Largest relative difference between two circle rates (of fits, models, corrections)
#: accepted as the same motion.
OMEGA_RTOL = 0.02


def frozen_array(value: Any, name: str, *, ndim: int, owner: str) -> np.ndarray:
    """Return ``value`` as a read-only float64 array of ``ndim`` dimensions.

    Raises
    ------
    ValueError
        (as the owner's error type) if the value is not numeric, has the wrong number of
        dimensions, or holds NaN or infinity.
    """
    err = {"model": ModelError, "corrections": CorrectionsError}.get(owner, FitError)
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise err(f"{owner}: {name} is not a numeric array ({exc})") from None
    if ndim == 2 and arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 0)
    if arr.ndim != ndim:
        raise err(f"{owner}: {name} must have {ndim} dimension(s), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise err(f"{owner}: {name} contains NaN or infinite values")
    arr.setflags(write=False)
    return arr


def _names(value: Sequence[str], what: str, owner: str, err: type[Exception]) -> tuple[str, ...]:
    names = tuple(str(v) for v in value)
    if len(set(names)) != len(names):
        raise err(f"{owner}: duplicate {what} names in {list(names)}")
    return names


def _freeze_mapping(value: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(value or {}))


def _empty_as(value: Any, shape: tuple[int, ...]) -> Any:
    """``value``, or zeros of ``shape`` when it is an empty list (a file's order-0 ``[]``)."""
    if (isinstance(value, (list, tuple)) and len(value) == 0) or (
            isinstance(value, np.ndarray) and value.size == 0):
        return np.zeros(shape)
    return value


def _omega(value: Any, owner: str, err: type[Exception]) -> float:
    """The signed fundamental frequency, rad/s: a finite, non-zero number."""
    try:
        omega = float(value)
    except (TypeError, ValueError):
        raise err(f"{owner}: omega must be a number, got {value!r}") from None
    if not np.isfinite(omega) or omega == 0.0:
        raise err(f"{owner}: omega must be finite and non-zero, got {omega}")
    return omega


def _order(value: Any, owner: str, err: type[Exception]) -> int:
    """A Fourier order N: a non-negative integer (bool refused)."""
    try:
        ok = not isinstance(value, bool) and int(value) == value and value >= 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise err(f"{owner}: order must be a non-negative integer, got {value!r}")
    return int(value)


def _expect_shape(arr: np.ndarray, shape: tuple[int, ...], name: str, owner: str,
                  err: type[Exception]) -> None:
    if arr.shape != shape:
        raise err(f"{owner}: {name} has shape {arr.shape}, expected {shape}")


def complex_to_harmonic(G: np.ndarray) -> np.ndarray:
    """Real (2p x 2m) ``J_k`` equivalent to a complex response ``G(jkw)`` (p x m).

    From ``a - j b = G (r - j s)`` with ``G = Gr + j Gi``: ``a = Gr r + Gi s`` and
    ``b = Gr s - Gi r``, i.e. ``[a; b] = [[Gi, Gr], [Gr, -Gi]] [s; r]`` (the layout of
    :attr:`HarmonicModel.J`).
    """
    G = np.asarray(G, dtype=np.complex128)
    Gr, Gi = G.real, G.imag
    return np.block([[Gi, Gr], [Gr, -Gi]])


def harmonic_to_complex(J: np.ndarray) -> np.ndarray:
    """Inverse of :func:`complex_to_harmonic`: complex ``G`` (p x m) from ``J_k`` (2p x 2m).

    Only exact for ``J`` of the structured form; a general real J keeps its structured part.
    """
    J = np.asarray(J, dtype=np.float64)
    p, m = J.shape[0] // 2, J.shape[1] // 2
    Gi = 0.5 * (J[:p, :m] - J[p:, m:])
    Gr = 0.5 * (J[:p, m:] + J[p:, :m])
    return np.asarray(Gr + 1j * Gi)


def _labels(given: Sequence[str] | None, sys: Any, attr: str, prefix: str,
            count: int) -> tuple[str, ...]:
    """Names given, else the system's own labels (python-control's ``input_labels`` ...),
    else ``prefix0, prefix1, ...``."""
    if given is not None:
        return tuple(given)
    labels = getattr(sys, attr, None)
    if labels is not None and len(labels) == count:
        return tuple(str(n) for n in labels)
    return tuple(f"{prefix}{i}" for i in range(count))


@dataclass(frozen=True, eq=False)
class ClosedLoopModel:
    r"""A linear time-invariant closed loop in the rotating frame.

    .. math::  \dot{\tilde x} = A_{cl} \tilde x + B \hat v, \qquad y = C \tilde x

    with ``A_cl = A + B K`` (paper Eq. 16, feedback ``v~ = K x~``). Any LTI closed loop works,
    not only the 13-state rig.

    Attributes
    ----------
    A_cl : (n, n) array
        Closed-loop dynamics matrix, 1/s.
    B : (n, m) array
        Input matrix of the correction channels.
    C : (p, n) array
        Output matrix; outputs are the errors the learning reduces (m for positions).
    omega : float
        Fundamental frequency of the periodic motion, rad/s, signed (equals the circle rate).
    states, inputs, outputs : tuple of str
        Names, in the order of the matrix rows/columns.
    A, K : arrays or None
        Optional open-loop matrix (n, n) and feedback gain (m, n) with ``A_cl = A + B K``.
    parameters, provenance : mapping
        What the model was built from, and where it came from (free-form, JSON-serialisable).
    """

    A_cl: np.ndarray
    B: np.ndarray
    C: np.ndarray
    omega: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    A: np.ndarray | None = None
    K: np.ndarray | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        o = "model"
        set_ = object.__setattr__
        A_cl = frozen_array(self.A_cl, "A_cl", ndim=2, owner=o)
        B = frozen_array(self.B, "B", ndim=2, owner=o)
        C = frozen_array(self.C, "C", ndim=2, owner=o)
        n = A_cl.shape[0]
        if n == 0:
            raise ModelError("model: A_cl is empty")
        _expect_shape(A_cl, (n, n), "A_cl", o, ModelError)
        if B.shape[0] != n:
            raise ModelError(f"model: B has {B.shape[0]} rows but A_cl has {n} states")
        if C.shape[1] != n:
            raise ModelError(f"model: C has {C.shape[1]} columns but A_cl has {n} states")
        m, p = B.shape[1], C.shape[0]
        if m == 0 or p == 0:
            raise ModelError(f"model: need at least one input and one output (m={m}, p={p})")
        omega = _omega(self.omega, o, ModelError)
        states = _names(self.states, "state", o, ModelError)
        inputs = _names(self.inputs, "input", o, ModelError)
        outputs = _names(self.outputs, "output", o, ModelError)
        for names, count, what in ((states, n, "states"), (inputs, m, "inputs"),
                                   (outputs, p, "outputs")):
            if len(names) != count:
                raise ModelError(f"model: {len(names)} {what} names for {count} {what}")
        set_(self, "A_cl", A_cl)
        set_(self, "B", B)
        set_(self, "C", C)
        set_(self, "omega", omega)
        set_(self, "states", states)
        set_(self, "inputs", inputs)
        set_(self, "outputs", outputs)
        if (self.A is None) != (self.K is None):
            raise ModelError("model: give both A and K, or neither")
        if self.A is not None:
            A = frozen_array(self.A, "A", ndim=2, owner=o)
            K = frozen_array(self.K, "K", ndim=2, owner=o)
            _expect_shape(A, (n, n), "A", o, ModelError)
            _expect_shape(K, (m, n), "K", o, ModelError)
            if not np.allclose(A + B @ K, A_cl, rtol=1e-9, atol=1e-9 * max(1.0, abs(A_cl).max())):
                raise ModelError("model: A_cl differs from A + B K")
            set_(self, "A", A)
            set_(self, "K", K)
        set_(self, "parameters", _freeze_mapping(self.parameters))
        set_(self, "provenance", _freeze_mapping(self.provenance))

    @classmethod
    def from_ss(cls, sys: Any, omega: float, *, inputs: Sequence[str] | None = None,
                outputs: Sequence[str] | None = None, states: Sequence[str] | None = None
                ) -> ClosedLoopModel:
        r"""The closed loop of a state-space system, e.g. a ``control.StateSpace``.

        Parameters
        ----------
        sys : object with ``A``, ``B``, ``C``, ``D``
            A stable continuous-time closed loop :math:`\dot x = A x + B \hat v`,
            :math:`y = C x + D \hat v`; ``D`` must be zero (the error of a periodic steady
            state is the state's). A python-control ``StateSpace`` (its ``input_labels``,
            ``output_labels``, ``state_labels`` name the channels) or any such object.
        omega : float
            Fundamental frequency of the periodic motion, rad/s, signed.
        inputs, outputs, states : sequence of str, optional
            Names (default: the system's labels, else ``u0``, ``y0``, ``x0``, ...).

        Returns
        -------
        ClosedLoopModel
            ``A_cl = A``; :meth:`harmonic` ``(k)`` is the system's response at ``j k omega``.

        Raises
        ------
        TypeError
            ``sys`` has no ``A``, ``B``, ``C`` matrices.
        ModelError
            Non-zero ``D``, a discrete-time system, inconsistent shapes or names.

        Examples
        --------
        >>> import control
        >>> from ilctool.core.types import ClosedLoopModel
        >>> sys = control.ss([[-2.0]], [[2.0]], [[1.0]], [[0.0]], inputs="r", outputs="e")
        >>> model = ClosedLoopModel.from_ss(sys, omega=2.0)
        >>> model.inputs, model.outputs
        (('r',), ('e',))
        >>> complex(model.harmonic(1)[0, 0])
        (0.5-0.5j)
        """
        try:
            A, B, C = (np.asarray(getattr(sys, n), dtype=float) for n in ("A", "B", "C"))
        except AttributeError:
            raise TypeError(f"sys must be a state-space system with A, B, C, got "
                            f"{type(sys).__name__}") from None
        D = getattr(sys, "D", None)
        if D is not None and np.any(np.asarray(D, dtype=float) != 0):
            raise ModelError("model: sys has a non-zero D; the closed loop's outputs are its "
                             "states' (y = C x)")
        dt = getattr(sys, "dt", 0)
        if dt not in (0, None):
            raise ModelError(f"model: sys is discrete-time (dt = {dt}); give the continuous "
                             "closed loop")
        if A.ndim != 2 or B.ndim != 2 or C.ndim != 2:
            raise ModelError("model: A, B and C must be matrices")
        return cls(A_cl=A, B=B, C=C, omega=omega,
                   states=_labels(states, sys, "state_labels", "x", A.shape[0]),
                   inputs=_labels(inputs, sys, "input_labels", "u", B.shape[1]),
                   outputs=_labels(outputs, sys, "output_labels", "y", C.shape[0]))

    def to_ss(self) -> Any:
        """The closed loop as a ``control.StateSpace`` (D = 0), its channels labelled.

        Examples
        --------
        >>> import ilctool
        >>> sys = ilctool.rig_model().to_ss()
        >>> sys.ninputs, sys.noutputs, sys.nstates
        (4, 3, 13)
        """
        import control

        return control.ss(np.array(self.A_cl), np.array(self.B), np.array(self.C),
                          np.zeros((self.n_outputs, self.n_inputs)), states=list(self.states),
                          inputs=list(self.inputs), outputs=list(self.outputs))

    def harmonic(self, k: int) -> np.ndarray:
        r"""The complex response at harmonic ``k``: :math:`G(j k \omega) = C (j k \omega I -
        A_{cl})^{-1} B` (p x m; k = 0: the steady gain :math:`-C A_{cl}^{-1} B`).

        The learning law's real ``J_k`` (2p x 2m) is :func:`complex_to_harmonic` of it
        (:func:`ilctool.core.harmonic.harmonic_matrix`).

        Raises
        ------
        ValueError
            ``k`` is not a non-negative integer.
        ModelError
            ``j k omega`` is an eigenvalue of ``A_cl``.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
            raise ValueError(f"k must be a non-negative integer, got {k!r}")
        M = 1j * int(k) * self.omega * np.eye(self.n_states) - self.A_cl
        try:
            X = np.linalg.solve(M, self.B.astype(complex))
        except np.linalg.LinAlgError:
            raise ModelError(f"model: j {k} omega is an eigenvalue of A_cl") from None
        return np.asarray(self.C @ X)

    @property
    def n_states(self) -> int:
        return int(self.A_cl.shape[0])

    @property
    def n_inputs(self) -> int:
        return int(self.B.shape[1])

    @property
    def n_outputs(self) -> int:
        return int(self.C.shape[0])


@dataclass(frozen=True, eq=False)
class FourierFit:
    r"""Truncated Fourier series of one iteration's repeated error, in the circle's phase.

    .. math::  y(\theta) = a_0 + \sum_{k=1}^{N} a_k \cos k\theta + b_k \sin k\theta

    Attributes
    ----------
    order : int
        N, the number of harmonics.
    omega : float
        Fundamental frequency, rad/s, signed.
    outputs : tuple of str
        Names of the p fitted error signals (e.g. ``u, v, w``; metres).
    a0 : (p,) array
    a, b : (N, p) arrays
        Cosine and sine coefficients; row k-1 is harmonic k.
    a0_se, a_se, b_se : arrays of the same shapes
        Standard errors (from the spread between circles, or from the residuals of one circle).
    circles : tuple of int
        Indices of the complete circles averaged.
    rms, peak : (p,) arrays
        RMS and peak absolute error per output over the measured circles.
    peak_horizontal : float or None
        Peak horizontal position error ``max sqrt(u~^2 + v~^2)``, m, when u and v are outputs.
    source : mapping
        Where the data came from (file, sha256, topics, time window).
    frame : str or None
        Error frame: ``rotating`` (circle: u, v, w), ``inertial`` (x, y, z) or ``path``
        (along, cross, normal); ``None`` in files written before frames existed (rotating).
    phase : mapping or None
        The phase definition: ``kind`` ``circle`` (angle about the centre), ``periodic``
        (``period_s``, ``t0_s``: theta = 2 pi (t - t0)/T, t in s since the log start) or
        ``nominal`` (passes of an uploaded trajectory: theta = 2 pi (t - t_start)/(S T) per
        pass; the trajectory's file and sha256, ``timescale`` S, ``passes``).
    order_choice : mapping or None
        With ``--order auto``: the order picked per output and why.
    se_method : str or None
        How the standard errors were computed (:data:`ilctool.core.fourier.SE_METHODS`:
        ``"circle-spread"``, ``"newey-west"``, ``"newey-west-prewhitened"``,
        ``"least-squares"``); ``None``: not recorded.
    warnings : tuple of str
        What the fit found questionable (error drifting lap to lap, a reference that does not
        close), one line each; empty when nothing is.
    """

    order: int
    omega: float
    outputs: tuple[str, ...]
    a0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    a0_se: np.ndarray
    a_se: np.ndarray
    b_se: np.ndarray
    circles: tuple[int, ...] = ()
    rms: np.ndarray | None = None
    peak: np.ndarray | None = None
    peak_horizontal: float | None = None
    source: Mapping[str, Any] = field(default_factory=dict)
    frame: str | None = None
    phase: Mapping[str, Any] | None = None
    order_choice: Mapping[str, Any] | None = None
    se_method: str | None = None
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        o = "fit"
        set_ = object.__setattr__
        N = _order(self.order, o, FitError)
        outputs = _names(self.outputs, "output", o, FitError)
        p = len(outputs)
        if p == 0:
            raise FitError("fit: no outputs")
        omega = _omega(self.omega, o, FitError)
        set_(self, "order", N)
        set_(self, "omega", omega)
        set_(self, "outputs", outputs)
        for name, ndim, shape in (("a0", 1, (p,)), ("a", 2, (N, p)), ("b", 2, (N, p)),
                                  ("a0_se", 1, (p,)), ("a_se", 2, (N, p)), ("b_se", 2, (N, p))):
            value = getattr(self, name)
            if ndim == 2 and N == 0 and np.size(value) == 0:
                value = np.zeros((0, p))
            arr = frozen_array(value, name, ndim=ndim, owner=o)
            _expect_shape(arr, shape, name, o, FitError)
            set_(self, name, arr)
        for name in ("rms", "peak"):
            value = getattr(self, name)
            if value is not None:
                arr = frozen_array(value, name, ndim=1, owner=o)
                _expect_shape(arr, (p,), name, o, FitError)
                set_(self, name, arr)
        if self.peak_horizontal is not None:
            ph = frozen_array(self.peak_horizontal, "peak_horizontal", ndim=0, owner=o)
            set_(self, "peak_horizontal", float(ph))
        set_(self, "circles", tuple(int(c) for c in self.circles))
        set_(self, "source", _freeze_mapping(self.source))
        if self.frame is not None and not isinstance(self.frame, str):
            raise FitError(f"fit: frame must be a name, got {self.frame!r}")
        for name in ("phase", "order_choice"):
            value = getattr(self, name)
            if value is not None:
                set_(self, name, _freeze_mapping(value))
        if self.se_method is not None and not isinstance(self.se_method, str):
            raise FitError(f"fit: se_method must be a string, got {self.se_method!r}")

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def series(self) -> FourierSeries:
        """The error as a :class:`~ilctool.core.series.FourierSeries` in the phase, sharing
        the coefficients and standard errors: what evaluates it, and the home of
        :meth:`vector`, :meth:`norm` and :meth:`coefficient_norms`."""
        return FourierSeries(self.a0, self.a, self.b, self.a0_se, self.a_se, self.b_se)

    def harmonic_error(self, k: int) -> np.ndarray:
        """Error vector of harmonic ``k``: ``a0`` for k = 0, else ``[a_k; b_k]`` (2p,), m
        (:meth:`FourierSeries.harmonic <ilctool.core.series.FourierSeries.harmonic>`)."""
        if not 0 <= k <= self.order:
            raise FitError(f"fit: harmonic {k} outside 0..{self.order}")
        return self.series.harmonic(k)

    def evaluate(self, theta: Any, derivative: int = 0, *, phase_rate: float = 1.0
                 ) -> np.ndarray:
        """The error series at phases ``theta`` (rad), ``np.shape(theta) + (p,)``, m
        (:meth:`FourierSeries.evaluate <ilctool.core.series.FourierSeries.evaluate>`)."""
        return self.series.evaluate(theta, derivative, phase_rate=phase_rate)

    def vector(self) -> np.ndarray:
        """All coefficients stacked harmonic by harmonic: ``[a_0; a_1; b_1; ...; a_N; b_N]``.

        Returns
        -------
        (p (2N + 1),) array
            Metres; harmonic ``k``'s block is :meth:`harmonic_error` ``(k)``
            (:meth:`FourierSeries.vector <ilctool.core.series.FourierSeries.vector>`).

        Examples
        --------
        >>> from ilctool.core.types import FourierFit
        >>> fit = FourierFit(order=1, omega=1.0, outputs=("x",), a0=[0.1], a=[[0.3]], b=[[0.4]],
        ...                  a0_se=[0.0], a_se=[[0.0]], b_se=[[0.0]])
        >>> fit.vector().tolist()
        [0.1, 0.3, 0.4]
        """
        return self.series.vector()

    def norm(self) -> float:
        """Euclidean norm of every coefficient (:meth:`vector`), m: the ``|e|`` of a learning run.

        Examples
        --------
        >>> from ilctool.core.types import FourierFit
        >>> FourierFit(order=1, omega=1.0, outputs=("x",), a0=[0.0], a=[[0.3]], b=[[0.4]],
        ...            a0_se=[0.0], a_se=[[0.0]], b_se=[[0.0]]).norm()
        0.5
        """
        return self.series.norm()

    def coefficient_norms(self) -> dict[str, Any]:
        """The paper's Fig. 4 quantities over all outputs, m
        (:meth:`FourierSeries.coefficient_norms
        <ilctool.core.series.FourierSeries.coefficient_norms>`).

        Returns
        -------
        dict
            ``a0``: ``||a_0||``; ``a``, ``b``: lists of ``||a_k||`` and ``||b_k||``, k = 1..N.
        """
        return self.series.coefficient_norms()


@dataclass(frozen=True, eq=False)
class Corrections:
    r"""Periodic feed-forward correction added to the feedback input, ``v = K x~ + v_hat``.

    .. math::  \hat v(\theta) = r_0 + \sum_{k=1}^{N} r_k \cos k\theta + s_k \sin k\theta

    Attributes
    ----------
    iteration : int
        Learning iteration this correction is for (0 = no learning yet).
    order : int
        N.
    omega : float
        rad/s, signed.
    inputs : tuple of str
        Names of the m correction channels (rig: ``a, mu_dot, nu_dot, alpha_dot``).
    r0 : (m,) array
    r, s : (N, m) arrays
        Cosine and sine coefficients; row k-1 is harmonic k. Units of each input channel.
    gamma : float
        Learning rate used for the update, 0 < gamma <= 1.
    method : str
        Update law that produced it (``pinv``, ``cvxpy``, ``zero``).
    predicted : mapping
        Expected next error coefficients: ``outputs``, ``a0`` (p), ``a``, ``b`` (N x p).
    constraints : mapping
        What the update law enforced and which constraints were active.
    provenance : mapping
        sha256 of the fit, model and previous corrections used.
    filter : FilterState or None
        Covariance of ``predicted`` per harmonic and the step scale
        (:mod:`ilctool.core.learning.kalman`); None in files written before the noise-aware laws.
    monitor : mapping
        What :mod:`ilctool.core.learning.monitor` concluded about the flight this update learned
        from.
    nominal : mapping
        Setpoint offsets (inputs ``x, y, z``, m) only: the nominal path they shape, as
        :meth:`ilctool.core.paths.nominal.NominalPath.as_dict` (period, phase definition, series);
        empty otherwise.
    frame : str or None
        Setpoint offsets only: the frame of the inputs (``inertial``).
    warnings : tuple of str
        What the update found questionable (its model, its order, the flight), one line each.
    """

    iteration: int
    order: int
    omega: float
    inputs: tuple[str, ...]
    r0: np.ndarray
    r: np.ndarray
    s: np.ndarray
    gamma: float = 0.0
    method: str = "zero"
    predicted: Mapping[str, Any] = field(default_factory=dict)
    constraints: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    filter: FilterState | None = None
    monitor: Mapping[str, Any] = field(default_factory=dict)
    nominal: Mapping[str, Any] = field(default_factory=dict)
    frame: str | None = None
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        o = "corrections"
        set_ = object.__setattr__
        inputs = _names(self.inputs, "input", o, CorrectionsError)
        m = len(inputs)
        if m == 0:
            raise CorrectionsError("corrections: no inputs")
        N = _order(self.order, o, CorrectionsError)
        omega = _omega(self.omega, o, CorrectionsError)
        try:
            gamma = float(self.gamma)
        except (TypeError, ValueError):
            gamma = float("nan")
        if not (0.0 <= gamma <= 1.0):
            raise CorrectionsError(f"corrections: gamma must lie in [0, 1], got {gamma}")
        set_(self, "inputs", inputs)
        set_(self, "order", N)
        set_(self, "omega", omega)
        set_(self, "gamma", gamma)
        try:
            iteration = int(self.iteration)
        except (TypeError, ValueError):
            iteration = None
        if iteration is None or isinstance(self.iteration, bool) or iteration != self.iteration:
            raise CorrectionsError(
                f"corrections: iteration must be an integer, got {self.iteration!r}")
        set_(self, "iteration", iteration)
        for name, ndim, shape in (("r0", 1, (m,)), ("r", 2, (N, m)), ("s", 2, (N, m))):
            value = getattr(self, name)
            if ndim == 2 and N == 0 and np.size(value) == 0:
                value = np.zeros((0, m))
            arr = frozen_array(value, name, ndim=ndim, owner=o)
            _expect_shape(arr, shape, name, o, CorrectionsError)
            set_(self, name, arr)
        set_(self, "method", str(self.method))
        set_(self, "predicted", _freeze_mapping(self.predicted))
        set_(self, "constraints", _freeze_mapping(self.constraints))
        set_(self, "provenance", _freeze_mapping(self.provenance))
        set_(self, "monitor", _freeze_mapping(self.monitor))
        set_(self, "nominal", _freeze_mapping(self.nominal))
        if self.frame is not None:
            set_(self, "frame", str(self.frame))
        if self.filter is not None and len(self.filter.covariance) != N + 1:
            raise CorrectionsError(f"corrections: filter has {len(self.filter.covariance)} "
                                   f"covariances, expected {N + 1} (order {N})")

    @classmethod
    def zero(cls, order: int, omega: float, inputs: Sequence[str]) -> Corrections:
        """The correction of iteration 0: all coefficients zero."""
        m = len(inputs)
        return cls(iteration=0, order=order, omega=omega, inputs=tuple(inputs),
                   r0=np.zeros(m), r=np.zeros((order, m)), s=np.zeros((order, m)))

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    def harmonic_vector(self, k: int) -> np.ndarray:
        """Coefficient vector of harmonic ``k``: ``r0`` for k = 0, else ``[s_k; r_k]`` (2m,).

        The ``[s; r]`` ordering is the paper's (Eq. 24).
        """
        if k == 0:
            return np.array(self.r0)
        if not 1 <= k <= self.order:
            raise CorrectionsError(f"corrections: harmonic {k} outside 0..{self.order}")
        return np.concatenate([self.s[k - 1], self.r[k - 1]])

    def evaluate(self, theta: np.ndarray | float) -> np.ndarray:
        """``v_hat(theta)`` for phases ``theta`` (rad): shape ``theta.shape + (m,)``
        (:meth:`FourierSeries.evaluate <ilctool.core.series.FourierSeries.evaluate>` of
        ``r0``, ``r``, ``s``)."""
        return FourierSeries(self.r0, self.r, self.s).evaluate(theta)


@dataclass(frozen=True, eq=False)
class HarmonicModel:
    """A closed loop known only through its harmonic response (e.g. identified from flights).

    Attributes
    ----------
    omega : float
        rad/s, signed.
    inputs, outputs : tuple of str
        m correction channels and p outputs.
    J0 : (p, m) array
        Steady response to ``r0``.
    J : (N, 2p, 2m) array
        ``J[k-1]`` maps ``[s_k; r_k]`` to ``[a_k; b_k]`` (paper Eq. 24 layout).
    J0_se, J_se : arrays of the same shapes, optional
        Standard errors of the entries.
    method : str
        How it was obtained (``correction-experiments``, ``state-space-id``, ``broyden`` ...).
    warnings : tuple of str
        What the identification found questionable (a fit that does not explain its data),
        one line each.
    """

    omega: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    J0: np.ndarray
    J: np.ndarray
    J0_se: np.ndarray | None = None
    J_se: np.ndarray | None = None
    method: str = ""
    parameters: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        o = "model"
        set_ = object.__setattr__
        inputs = _names(self.inputs, "input", o, ModelError)
        outputs = _names(self.outputs, "output", o, ModelError)
        m, p = len(inputs), len(outputs)
        if m == 0 or p == 0:
            raise ModelError("model: need at least one input and one output")
        omega = _omega(self.omega, o, ModelError)
        J0 = frozen_array(self.J0, "J0", ndim=2, owner=o)
        _expect_shape(J0, (p, m), "J0", o, ModelError)
        J = frozen_array(_empty_as(self.J, (0, 2 * p, 2 * m)), "J", ndim=3, owner=o)
        if J.shape[1:] != (2 * p, 2 * m):
            raise ModelError(f"model: J has shape {J.shape}, expected (N, {2 * p}, {2 * m})")
        set_(self, "omega", omega)
        set_(self, "inputs", inputs)
        set_(self, "outputs", outputs)
        set_(self, "J0", J0)
        set_(self, "J", J)
        if self.J0_se is not None:
            se = frozen_array(self.J0_se, "J0_se", ndim=2, owner=o)
            _expect_shape(se, J0.shape, "J0_se", o, ModelError)
            set_(self, "J0_se", se)
        if self.J_se is not None:
            se = frozen_array(_empty_as(self.J_se, J.shape), "J_se", ndim=3, owner=o)
            _expect_shape(se, J.shape, "J_se", o, ModelError)
            set_(self, "J_se", se)
        set_(self, "method", str(self.method))
        set_(self, "parameters", _freeze_mapping(self.parameters))
        set_(self, "provenance", _freeze_mapping(self.provenance))

    @classmethod
    def from_frequency_response(cls, response: Any, omega: float, order: int, *,
                                inputs: Sequence[str], outputs: Sequence[str],
                                method: str = "frequency-response") -> HarmonicModel:
        r"""The harmonic form of a closed loop known by its frequency response.

        Parameters
        ----------
        response : callable or sequence
            ``response(s)`` -> the (p, m) complex :math:`G(s)`, called at :math:`s = j k
            \omega` for k = 0..order (a python-control system is such a callable); or the
            sequence :math:`G(0), G(j\omega), ..., G(jN\omega)`.
        omega : float
            Fundamental frequency, rad/s, signed.
        order : int
            N, the harmonics the model carries.
        inputs, outputs : sequence of str
            The m correction channels and p outputs.
        method : str
            Recorded as :attr:`method`.

        Returns
        -------
        HarmonicModel
            ``J0 = G(0)`` (real), ``J[k-1] = complex_to_harmonic(G(j k omega))``.

        Raises
        ------
        ValueError
            ``order`` is not a non-negative integer.
        ModelError
            A response of another shape than (p, m), or a complex ``G(0)``.

        Examples
        --------
        >>> import numpy as np
        >>> from ilctool.core.types import HarmonicModel
        >>> model = HarmonicModel.from_frequency_response(
        ...     lambda s: np.array([[2.0 / (s + 2.0)]]), omega=2.0, order=1,
        ...     inputs=["r"], outputs=["e"])
        >>> model.J[0].tolist()
        [[-0.5, 0.5], [0.5, 0.5]]
        """
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
            raise ValueError(f"order must be a non-negative integer, got {order!r}")
        w = _omega(omega, "model", ModelError)
        p, m = len(outputs), len(inputs)
        if callable(response):
            values = [response(1j * k * w) for k in range(int(order) + 1)]
        else:
            values = list(response)
            if len(values) != order + 1:
                raise ModelError(f"model: {len(values)} responses for harmonics 0..{order}")
        G: list[np.ndarray] = []
        for k, value in enumerate(values):
            g = np.asarray(value, dtype=np.complex128)
            g = g.reshape(1, 1) if g.ndim == 0 else g
            if g.shape != (p, m):
                raise ModelError(f"model: the response at harmonic {k} has shape {g.shape}, "
                                 f"expected ({p}, {m})")
            G.append(g)
        if np.any(np.abs(G[0].imag) > 1e-9 * max(1.0, float(np.abs(G[0]).max()))):
            raise ModelError("model: the steady response G(0) must be real")
        J = np.array([complex_to_harmonic(g) for g in G[1:]]).reshape(int(order), 2 * p, 2 * m)
        return cls(omega=w, inputs=tuple(inputs), outputs=tuple(outputs), J0=G[0].real, J=J,
                   method=method)

    @property
    def order(self) -> int:
        return int(self.J.shape[0])

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    def jacobians(self, order: int) -> list[np.ndarray]:
        """``[J_0, ..., J_order]``; ModelError if the model has fewer harmonics."""
        if order > self.order:
            raise ModelError(f"model: harmonic form has order {self.order}, the fit needs "
                             f"{order}")
        return [np.array(self.J0)] + [np.array(self.J[k]) for k in range(order)]


@dataclass(frozen=True, eq=False)
class FilterState:
    """State of the noise-aware law carried by a corrections file
    (:mod:`ilctool.core.learning.kalman`).

    Attributes
    ----------
    covariance : tuple of arrays
        Per harmonic k = 0..N, the covariance of the ``predicted`` error of the corrections
        (p x p for k = 0, else 2p x 2p), m^2.
    process_noise : float
        q, standard deviation of the drift of each error coefficient per iteration, m.
    step_scale : float
        Factor on the step of the next update, in (0, 1]; a rollback halves it.
    parameters : tuple of arrays or None
        Per harmonic, the estimated correction :math:`\\theta_k` of the model's ``J_k``
        (coefficients of :func:`ilctool.core.learning.kalman.jacobian_basis`); None: not learned.
    joint_covariance : tuple of arrays or None
        Per harmonic, the covariance of the predicted error and :math:`\\theta_k` together
        ((n + n_theta) square; its leading n x n block is ``covariance``); with ``parameters``.
    """

    covariance: tuple[np.ndarray, ...]
    process_noise: float = 0.0
    step_scale: float = 1.0
    parameters: tuple[np.ndarray, ...] | None = None
    joint_covariance: tuple[np.ndarray, ...] | None = None

    def __post_init__(self) -> None:
        o = "corrections"
        covs = []
        for k, P in enumerate(self.covariance):
            arr = frozen_array(P, f"filter covariance {k}", ndim=2, owner=o)
            if arr.shape[0] != arr.shape[1] or np.any(np.diag(arr) < 0):
                raise CorrectionsError(f"corrections: filter covariance {k} must be square with "
                                       f"a non-negative diagonal, got shape {arr.shape}")
            covs.append(arr)
        object.__setattr__(self, "covariance", tuple(covs))
        if (self.parameters is None) != (self.joint_covariance is None):
            raise CorrectionsError(f"{o}: filter parameters and joint_covariance go together")
        if self.parameters is not None and self.joint_covariance is not None:
            if not (len(self.parameters) == len(self.joint_covariance) == len(covs)):
                raise CorrectionsError(f"{o}: filter parameters, joint_covariance and "
                                       "covariance differ in number of harmonics")
            thetas, joints = [], []
            for k, (th, PJ) in enumerate(zip(self.parameters, self.joint_covariance,
                                             strict=True)):
                t = frozen_array(th, f"filter parameters {k}", ndim=1, owner=o)
                J = frozen_array(PJ, f"filter joint_covariance {k}", ndim=2, owner=o)
                size = covs[k].shape[0] + t.size
                if J.shape != (size, size) or np.any(np.diag(J) < 0):
                    raise CorrectionsError(f"{o}: filter joint_covariance {k} must be "
                                           f"{size} x {size} with a non-negative diagonal, "
                                           f"got shape {J.shape}")
                thetas.append(t)
                joints.append(J)
            object.__setattr__(self, "parameters", tuple(thetas))
            object.__setattr__(self, "joint_covariance", tuple(joints))
        for name, lo in (("process_noise", 0.0), ("step_scale", 0.0)):
            try:
                v = float(getattr(self, name))
            except (TypeError, ValueError):
                v = float("nan")
            if not (np.isfinite(v) and v >= lo) or (name == "step_scale" and not 0 < v <= 1):
                raise CorrectionsError(f"corrections: filter {name} out of range: "
                                       f"{getattr(self, name)!r}")
            object.__setattr__(self, name, v)
