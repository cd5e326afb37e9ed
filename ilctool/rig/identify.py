r"""Least-squares identification of the rotating-frame closed loop from logged states and inputs.

The flight system logs its estimated rotating-frame state :math:`x_t` and, per control period
``T``, the input it held over ``[t, t + T)``. Over one or more flights (segments) with enough
excitation this module fits the discrete-time model

.. math::

    x_{t+1} = A_d x_t + B_d u_t + c + \sum_{k=1}^{N_d} (P_k \cos k\theta_t + Q_k \sin k\theta_t)
              + \varepsilon_t ,

by ordinary least squares (one regression per state, all states sharing the regressors). The
affine term ``c`` absorbs the nominal operating point (logged states are absolute) and constant
disturbances; the periodic terms absorb the repeatable disturbances of the circle (they are
periodic in its phase ``theta``), so that they do not bias ``A_d, B_d``.

Two input choices:

* ``closed-loop`` (default): ``u`` is the learned correction ``v_hat`` and ``A_d`` is the closed
  loop directly; ``(A_cl, B)`` follow from the zero-order-hold inverse below.
* ``open-loop``: ``u`` is the total command ``v``; ``(A, B)`` are the open loop, the feedback
  ``K`` is fitted as the static regression of ``v - v_hat`` on the state (plus an offset), and
  ``A_cl = A + B K``.

Zero-order-hold inverse (inputs held over each period):

.. math::

    \exp\left(\begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix} T\right)
    = \begin{bmatrix} A_d & B_d \\ 0 & I \end{bmatrix}
    \quad\Rightarrow\quad
    \begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix}
    = \frac{1}{T}\operatorname{logm}\begin{bmatrix} A_d & B_d \\ 0 & I \end{bmatrix},

which has a real solution when ``A_d`` has no eigenvalue on the closed negative real axis.

Fit quality (:class:`StateSpaceFit`): normalised RMS error (RMS of the error over the standard
deviation of the state) of the one-step prediction and of the free-run simulation from each
segment's first state with the logged inputs, per state, and the eigenvalues of ``A_cl``.
Too few samples, inputs that are not excited independently of the state and of the circle's
periodic terms, or a logarithm that does not exist raise
:class:`~ilctool.errors.IdentificationError`.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.core.types import ClosedLoopModel, HarmonicModel, complex_to_harmonic
from ilctool.errors import IdentificationError

__all__ = [
    "INPUT_KINDS",
    "MIN_SAMPLES_PER_UNKNOWN",
    "StateSegment",
    "StateSpaceFit",
    "StateSpaceOptions",
    "discrete_to_continuous",
    "continuous_to_discrete",
    "discrete_harmonic_matrix",
    "HOLD_PHASES",
    "identify_state_space",
    "nrmse",
]

#: What the input of the identified model is (module docstring).
INPUT_KINDS = ("closed-loop", "open-loop")
#: Where in its hold interval the flight system evaluates the correction.
HOLD_PHASES = ("middle", "start")
#: Transitions needed per unknown of one state's regression.
MIN_SAMPLES_PER_UNKNOWN = 3
#: Relative singular value below which regressors count as collinear.
_COLLINEAR_RTOL = 1e-7


@dataclass(frozen=True, eq=False)
class StateSegment:
    """A uniformly sampled stretch of a log.

    Attributes
    ----------
    x : (T, n) array
        Logged state at the sample times (absolute values).
    u : (T, m) array
        Input held from each sample time to the next (the correction for ``closed-loop``, the
        total command for ``open-loop``).
    theta : (T,) array
        Phase of the circle at the sample times, rad.
    correction : (T, m) array, optional
        The correction part of ``u`` (``open-loop`` only; fits the feedback ``K``).
    label : str
        Where it came from.
    """

    x: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    correction: np.ndarray | None = None
    label: str = ""

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=float)
        u = np.asarray(self.u, dtype=float)
        th = np.asarray(self.theta, dtype=float).reshape(-1)
        name = self.label or "segment"
        if x.ndim != 2 or u.ndim != 2 or x.shape[0] != u.shape[0] or th.size != x.shape[0]:
            raise IdentificationError(
                f"{name}: state {x.shape}, input {u.shape} and phase {th.shape} do not have one "
                "row per sample")
        for what, arr in (("state", x), ("input", u), ("phase", th)):
            if not np.all(np.isfinite(arr)):
                raise IdentificationError(f"{name}: {what} contains NaN or infinite values")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "theta", th)
        if self.correction is not None:
            corr = np.asarray(self.correction, dtype=float)
            if corr.shape != u.shape or not np.all(np.isfinite(corr)):
                raise IdentificationError(f"{name}: correction must match the input {u.shape} "
                                          "and be finite")
            object.__setattr__(self, "correction", corr)

    def __len__(self) -> int:
        return int(self.x.shape[0])


@dataclass(frozen=True, eq=False)
class StateSpaceFit:
    """The identified closed loop and how well it fits.

    Attributes
    ----------
    model : ClosedLoopModel or None
        Continuous-time ``A_cl`` (1/s) and ``B`` (and ``A``, ``K`` for ``open-loop``); None
        when the discrete model has no real continuous equivalent (see ``continuous_problem``).
    harmonic : HarmonicModel
        ``J_0 .. J_N`` of the identified discrete closed loop (:func:`discrete_harmonic_matrix`),
        always available.
    Ad, Bd : arrays
        Discrete-time estimates (per sample period); open loop for ``open-loop``.
    offset : (n,) array
        Affine term ``c``.
    periodic : (n, 2 N_d) array
        Coefficients of ``cos k theta, sin k theta`` (k = 1..N_d).
    sample_s : float
    input_kind : str
    one_step_nrmse, free_run_nrmse : (n,) arrays
        Normalised RMS prediction errors per state (NaN for a state that does not vary).
    eigenvalues : (n,) complex array
        Of the continuous ``A_cl`` (1/s); of ``log(eig(Ad_cl)) / T`` without a continuous model.
    n_samples : int
        Transitions used.
    condition : float
        Condition number of the column-scaled regressor matrix.
    states : tuple of str
    labels : tuple of str
    feedback_nrmse : (m,) array or None
        ``open-loop``: how well ``v - v_hat = K x + v0`` explains the logged feedback.
    continuous_problem : str or None
        Why there is no continuous model.
    K : array or None
        Fitted feedback gain (``open-loop``).
    hold_phase : str
    disturbance_order : int
    """

    model: ClosedLoopModel | None
    harmonic: HarmonicModel
    Ad: np.ndarray
    Bd: np.ndarray
    offset: np.ndarray
    periodic: np.ndarray
    sample_s: float
    input_kind: str
    one_step_nrmse: np.ndarray
    free_run_nrmse: np.ndarray
    eigenvalues: np.ndarray
    n_samples: int
    condition: float
    states: tuple[str, ...]
    labels: tuple[str, ...] = ()
    feedback_nrmse: np.ndarray | None = None
    continuous_problem: str | None = None
    K: np.ndarray | None = None
    hold_phase: str = "middle"
    disturbance_order: int = 1

    def report(self) -> dict[str, Any]:
        """JSON-able fit-quality report (for the model's ``parameters``)."""
        def _l(a: np.ndarray) -> list[float | None]:
            return [None if not np.isfinite(v) else float(v) for v in a]

        out: dict[str, Any] = {
            "method": "state-space",
            "input_kind": self.input_kind,
            "hold_phase": self.hold_phase,
            "disturbance_order": self.disturbance_order,
            "sample_s": self.sample_s,
            "n_samples": self.n_samples,
            "segments": list(self.labels),
            "condition": float(self.condition) if np.isfinite(self.condition) else None,
            "one_step_nrmse": dict(zip(self.states, _l(self.one_step_nrmse), strict=True)),
            "free_run_nrmse": dict(zip(self.states, _l(self.free_run_nrmse), strict=True)),
            "eigenvalues_real": _l(self.eigenvalues.real),
            "eigenvalues_imag": _l(self.eigenvalues.imag),
            "slowest_pole_real_1_s": float(np.max(self.eigenvalues.real)),
            "continuous_model": self.model is not None,
        }
        if self.continuous_problem:
            out["continuous_problem"] = self.continuous_problem
        if self.feedback_nrmse is not None:
            out["feedback_nrmse"] = dict(zip(self.harmonic.inputs, _l(self.feedback_nrmse),
                                             strict=True))
        return out


def nrmse(actual: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Per column ``rms(actual - predicted) / std(actual)`` (NaN where ``std == 0``)."""
    a = np.asarray(actual, dtype=float)
    e = np.sqrt(np.mean((a - np.asarray(predicted, dtype=float)) ** 2, axis=0))
    s = np.std(a, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s > 1e-12 * np.maximum(1.0, np.abs(a).max(axis=0)), e / s, np.nan)


def discrete_to_continuous(Ad: np.ndarray, Bd: np.ndarray, sample_s: float
                           ) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the continuous system whose zero-order-hold discretisation is ``(Ad, Bd)``.

    Raises
    ------
    IdentificationError
        ``Ad`` has an eigenvalue on the closed negative real axis (no real logarithm), or the
        sample period is not positive.
    """
    from scipy.linalg import logm

    Ad = np.asarray(Ad, dtype=float)
    Bd = np.asarray(Bd, dtype=float)
    if not sample_s > 0:
        raise IdentificationError(f"sample period must be positive, got {sample_s}")
    n, m = Bd.shape
    eig = np.linalg.eigvals(Ad)
    bad = eig[(np.abs(eig.imag) <= 1e-9 * np.maximum(1.0, np.abs(eig))) & (eig.real <= 0)]
    if bad.size:
        raise IdentificationError(
            f"discrete-time A has eigenvalue {bad[0].real:.4g} on the negative real axis: no "
            "continuous-time equivalent (the data are too poor or the sample period too long)")
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ad
    M[:n, n:] = Bd
    M[n:, n:] = np.eye(m)
    L = logm(M)
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-8 * max(1.0, float(np.max(np.abs(L.real)))):
            raise IdentificationError("matrix logarithm of the discrete model is not real")
        L = L.real
    L = np.asarray(L) / sample_s
    return L[:n, :n], L[:n, n:]


def continuous_to_discrete(A: np.ndarray, B: np.ndarray, sample_s: float
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Ad, Bd)`` of ``(A, B)`` (block matrix exponential)."""
    from scipy.linalg import expm

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * sample_s)
    return E[:n, :n], E[:n, n:]


def discrete_harmonic_matrix(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, omega: float,
                             sample_s: float, k: int, hold_phase: str = "middle") -> np.ndarray:
    r"""``J_k`` of a sampled closed loop ``x_{t+1} = A_d x_t + B_d u_t``, ``y = C x``.

    A correction ``v_hat = Re((r - js) e^{jk theta})`` held over each sample period and
    evaluated at its middle (``hold_phase="middle"``, as ilctool's simulated flight system
    does; the hold then adds no delay) or at its start gives, at the sample times,

    .. math::  C a_k - j C b_k = C (z I - A_d)^{-1} B_d\, z^{\delta} (r_k - j s_k),
               \qquad z = e^{j k \omega T},

    with :math:`\delta = 1/2` (middle) or 0 (start); converted to the real (2p x 2m) form by
    :func:`~ilctool.core.harmonic.complex_to_harmonic`. For k = 0:
    :math:`J_0 = C (I - A_d)^{-1} B_d` (p x m).
    """
    Ad = np.asarray(Ad, dtype=float)
    n = Ad.shape[0]
    if k == 0:
        return np.asarray(C) @ np.linalg.solve(np.eye(n) - Ad, np.asarray(Bd, dtype=float))
    z = np.exp(1j * k * omega * sample_s)
    shift = np.exp(0.5j * k * omega * sample_s) if hold_phase == "middle" else 1.0
    G = np.asarray(C) @ np.linalg.solve(z * np.eye(n) - Ad, np.asarray(Bd) * shift)
    return complex_to_harmonic(G)


def _periodic(theta: np.ndarray, order: int) -> np.ndarray:
    cols = [np.ones_like(theta)]
    for k in range(1, order + 1):
        cols += [np.cos(k * theta), np.sin(k * theta)]
    return np.column_stack(cols)


def _check_excitation(Z: np.ndarray, n: int, m: int, names: Sequence[str]) -> float:
    """Condition number of the scaled regressors; IdentificationError when collinear."""
    scale = np.sqrt(np.mean(Z**2, axis=0))
    zero = [names[i] for i in range(Z.shape[1]) if scale[i] == 0.0]
    if zero:
        raise IdentificationError(
            f"regressor(s) {', '.join(zero)} are identically zero: nothing excites them")
    Zs = Z / scale
    sv = np.linalg.svd(Zs, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if sv[-1] > _COLLINEAR_RTOL * sv[0]:
        return cond
    # Which block is to blame? Inputs projected on the state and periodic regressors.
    D = np.column_stack([Zs[:, :n], Zs[:, n + m:]])
    U = Zs[:, n:n + m]
    coef, *_ = np.linalg.lstsq(D, U, rcond=None)
    R = U - D @ coef
    su = np.linalg.svd(R, compute_uv=False)
    rank_u = int(np.sum(su > _COLLINEAR_RTOL * max(sv[0], 1e-300)))
    if rank_u < m:
        raise IdentificationError(
            f"collinear excitation: the inputs span only {rank_u} of {m} directions once the "
            "state and the circle's periodic terms are accounted for (a single correction at "
            "the circle's harmonics is indistinguishable from a repeatable disturbance); fly "
            "several different corrections (the excitation set) or add noise to the inputs")
    raise IdentificationError(
        f"collinear regressors (condition number {cond:.3g}): the states are not excited "
        "independently; more data or excitation is needed")


def _lstsq(Z: np.ndarray, Y: np.ndarray, ridge: float) -> np.ndarray:
    if ridge > 0:
        scale = np.sqrt(np.mean(Z**2, axis=0))
        Zs = Z / scale
        G = Zs.T @ Zs + ridge * len(Z) * np.eye(Z.shape[1])
        return np.linalg.solve(G, Zs.T @ Y) / scale[:, None]
    coef, *_ = np.linalg.lstsq(Z, Y, rcond=None)
    return coef


@dataclass(frozen=True)
class StateSpaceOptions:
    """How :func:`identify_state_space` fits the model, checked when made.

    Parameters
    ----------
    input_kind : {"closed-loop", "open-loop"}
        What the input of the identified model is (module docstring).
    disturbance_order : int
        Harmonics of the periodic disturbance terms (0: affine term only).
    harmonic_order : int
        N of the harmonic form computed from the discrete model.
    hold_phase : {"middle", "start"}
        Where in each hold interval the flight system evaluates ``v_hat`` (see
        :func:`discrete_harmonic_matrix`).
    no_effect : sequence of str
        Inputs left out of the regression (their columns of ``B`` are zero), e.g. a channel
        that was never excited (an excited input that drives any state must stay in).
    ridge : float
        Optional Tikhonov weight on the column-scaled coefficients (0: plain least squares).

    Raises
    ------
    TypeError
        A value of the wrong type (the message names the field).
    IdentificationError
        A value outside its choices or range (a ``ValueError``).
    """

    input_kind: str = "closed-loop"
    disturbance_order: int = 1
    harmonic_order: int = 1
    hold_phase: str = "middle"
    no_effect: tuple[str, ...] = ()
    ridge: float = 0.0

    def __post_init__(self) -> None:
        if self.input_kind not in INPUT_KINDS:
            raise IdentificationError(f"unknown input kind {self.input_kind!r}; choose one of "
                                      f"{', '.join(INPUT_KINDS)}")
        if self.hold_phase not in HOLD_PHASES:
            raise IdentificationError(f"unknown hold phase {self.hold_phase!r}; choose one of "
                                      f"{', '.join(HOLD_PHASES)}")
        for name in ("harmonic_order", "disturbance_order"):
            value: Any = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                    float(value) != int(float(value)):
                raise TypeError(f"{name} must be an integer, got {value!r}")
            if value < 0:
                what = name.replace("_", " ")
                raise IdentificationError(f"{what} must be >= 0, got {value}")
            object.__setattr__(self, name, int(float(value)))
        if isinstance(self.no_effect, str) or not all(isinstance(n, str)
                                                      for n in self.no_effect):
            raise TypeError(f"no_effect must be a sequence of input names, got "
                            f"{self.no_effect!r}")
        object.__setattr__(self, "no_effect", tuple(self.no_effect))
        if isinstance(self.ridge, bool) or not isinstance(self.ridge, numbers.Real):
            raise TypeError(f"ridge must be a number, got {self.ridge!r}")
        if not self.ridge >= 0:
            raise IdentificationError(f"ridge must be >= 0, got {self.ridge}")

    @classmethod
    def merged(cls, options: StateSpaceOptions | None, changes: Mapping[str, Any],
               caller: str) -> StateSpaceOptions:
        """``options`` (default all defaults) with the keyword arguments ``changes`` of
        ``caller`` applied and checked; an unknown name is a ``TypeError`` naming it."""
        names = {f.name for f in dataclasses.fields(cls)}
        for name in changes:
            if name not in names:
                raise TypeError(f"{caller}() got an unexpected keyword argument {name!r}")
        base = cls() if options is None else options
        if not isinstance(base, cls):
            raise TypeError(f"options must be {cls.__name__}, got {type(base).__name__}")
        return dataclasses.replace(base, **changes) if changes else base


def identify_state_space(
    segments: Sequence[StateSegment],
    sample_s: float,
    *,
    states: Sequence[str],
    inputs: Sequence[str],
    outputs: Sequence[str],
    omega: float,
    options: StateSpaceOptions | None = None,
    parameters: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
    **changes: Any,
) -> StateSpaceFit:
    r"""Fit the discrete-time model of the module docstring and convert it to ``(A_cl, B)``.

    Parameters
    ----------
    segments : sequence of StateSegment
        Uniformly sampled stretches (one per flight or iteration), sharing states and inputs.
    sample_s : float
        Sample period ``T``, s (the control period: 0.02 s on the rig).
    states, inputs, outputs : sequence of str
        State and input names (columns of ``x`` and ``u``); outputs are states (C selects them).
    omega : float
        Circle rate of the model, rad/s.
    options : StateSpaceOptions, optional
        How the model is fitted (input kind, disturbance and harmonic orders, hold phase,
        no-effect inputs, ridge); default :class:`StateSpaceOptions`.
    parameters, provenance : mapping, optional
        Copied into the ``parameters`` and ``provenance`` of the returned models.
    **changes
        Fields of :class:`StateSpaceOptions` overriding those of ``options``
        (``input_kind="open-loop"``, ``harmonic_order=2``, ...).

    Returns
    -------
    StateSpaceFit

    Raises
    ------
    TypeError
        An unknown keyword argument or an option of the wrong type.
    IdentificationError
        Too few samples, collinear regressors (message says whether the inputs or the states
        lack excitation), no real matrix logarithm, an unstable identified loop, unknown names,
        an option outside its choices.
    """
    opts = StateSpaceOptions.merged(options, changes, "identify_state_space")
    input_kind, hold_phase = opts.input_kind, opts.hold_phase
    harmonic_order, no_effect, ridge = opts.harmonic_order, opts.no_effect, opts.ridge
    if not segments:
        raise IdentificationError("no data segments given")
    states, inputs, outputs = tuple(states), tuple(inputs), tuple(outputs)
    n, m = len(states), len(inputs)
    for seg in segments:
        if seg.x.shape[1] != n or seg.u.shape[1] != m:
            raise IdentificationError(
                f"{seg.label or 'segment'}: {seg.x.shape[1]} state and {seg.u.shape[1]} input "
                f"columns, expected {n} ({', '.join(states)}) and {m} ({', '.join(inputs)})")
        if input_kind == "open-loop" and seg.correction is None:
            raise IdentificationError(f"{seg.label or 'segment'}: open-loop identification "
                                      "needs the correction part of the command")
    missing = [o for o in outputs if o not in states]
    if missing or not outputs:
        raise IdentificationError(f"outputs {missing or list(outputs)} are not states "
                                  f"({', '.join(states)})")
    nd = opts.disturbance_order
    unknown_inputs = [i for i in no_effect if i not in inputs]
    if unknown_inputs or len(set(no_effect)) == m:
        raise IdentificationError(f"no-effect inputs {list(no_effect)} must be some (not all) "
                                  f"of {', '.join(inputs)}")
    n_unknown = n + m - len(set(no_effect)) + 1 + 2 * nd
    rows_x, rows_u, rows_d, rows_y = [], [], [], []
    for seg in segments:
        if len(seg) < 2:
            continue
        rows_x.append(seg.x[:-1])
        rows_u.append(seg.u[:-1])
        rows_d.append(_periodic(seg.theta[:-1], nd))
        rows_y.append(seg.x[1:])
    n_t = int(sum(len(r) for r in rows_x))
    need = MIN_SAMPLES_PER_UNKNOWN * n_unknown
    if n_t < need:
        raise IdentificationError(
            f"too few samples: {n_t} transitions for {n_unknown} unknowns per state, need at "
            f"least {need} (log longer flights)")
    X, U, D, Y = (np.vstack(r) for r in (rows_x, rows_u, rows_d, rows_y))
    used = [j for j, name in enumerate(inputs) if name not in set(no_effect)]
    mu = len(used)
    Z = np.column_stack([X, U[:, used], D])
    dnames = ["1"] + [f"{f}({k} theta)" for k in range(1, nd + 1) for f in ("cos", "sin")]
    names = ([f"state {s}" for s in states] + [f"input {inputs[j]}" for j in used] + dnames)
    cond = _check_excitation(Z, n, mu, names)
    coef = _lstsq(Z, Y, ridge)                                        # (n + mu + 1 + 2nd, n)
    Ad = coef[:n].T
    Bd = np.zeros((n, m))
    Bd[:, used] = coef[n:n + mu].T
    offset, periodic = coef[n + mu].copy(), coef[n + mu + 1:].T.copy()
    one_step = nrmse(Y, Z @ coef)

    C = np.zeros((len(outputs), n))
    for row, name in enumerate(outputs):
        C[row, states.index(name)] = 1.0
    K = None
    feedback_nrmse = None
    ck = np.zeros((n + 1, m))
    if input_kind == "open-loop":
        Xs = np.vstack([s.x for s in segments])
        F = np.vstack([s.u - s.correction for s in segments])
        Zk = np.column_stack([Xs, np.ones(len(Xs))])
        ck, *_ = np.linalg.lstsq(Zk, F, rcond=None)
        K = ck[:n].T
        feedback_nrmse = nrmse(F, Zk @ ck)
        Ad_cl = Ad + Bd @ K
    else:
        Ad_cl = Ad
    eig_d = np.linalg.eigvals(Ad_cl)
    if np.max(np.abs(eig_d)) >= 1.0:
        worst = eig_d[np.argmax(np.abs(eig_d))]
        raise IdentificationError(
            f"identified closed loop is not stable (discrete eigenvalue {worst:.4g}, |z| = "
            f"{abs(worst):.4g} >= 1): the data do not determine the dynamics (more excitation "
            "or samples needed) or the loop is not linear time-invariant")
    harmonic = HarmonicModel(
        omega=omega, inputs=inputs, outputs=outputs,
        J0=discrete_harmonic_matrix(Ad_cl, Bd, C, omega, sample_s, 0, hold_phase),
        J=np.array([discrete_harmonic_matrix(Ad_cl, Bd, C, omega, sample_s, k, hold_phase)
                    for k in range(1, harmonic_order + 1)]).reshape(
                        harmonic_order, 2 * len(outputs), 2 * m),
        method="state-space-id", parameters=dict(parameters or {}),
        provenance=dict(provenance or {}))

    model = None
    problem = None
    eig = np.log(eig_d.astype(complex)) / sample_s
    try:
        A_c, B_c = discrete_to_continuous(Ad, Bd, sample_s)
    except IdentificationError as exc:
        problem = str(exc)
    else:
        A_cl = A_c + B_c @ K if K is not None else A_c
        eig_c = np.linalg.eigvals(A_cl)
        if np.max(eig_c.real) >= 0:
            problem = (f"continuous closed loop is not stable (eigenvalue "
                       f"{eig_c[np.argmax(eig_c.real)]:.4g} 1/s)")
        else:
            eig = eig_c
            model = ClosedLoopModel(
                A_cl=A_cl, B=B_c, C=C, omega=omega, states=states, inputs=inputs,
                outputs=outputs, A=A_c if K is not None else None, K=K,
                parameters=dict(parameters or {}), provenance=dict(provenance or {}))

    free = _free_run(segments, Ad, Bd, offset, periodic, nd,
                     None if K is None else (K, ck[n]))
    x_all = np.vstack([s.x for s in segments])
    free_nrmse = nrmse(x_all, free)

    fit = StateSpaceFit(model=model, harmonic=harmonic, Ad=Ad, Bd=Bd, offset=offset,
                        periodic=periodic, sample_s=float(sample_s), input_kind=input_kind,
                        one_step_nrmse=one_step, free_run_nrmse=free_nrmse, eigenvalues=eig,
                        n_samples=n_t, condition=cond, states=states,
                        labels=tuple(s.label for s in segments), feedback_nrmse=feedback_nrmse,
                        continuous_problem=problem, K=K, hold_phase=hold_phase,
                        disturbance_order=nd)
    return fit


def _free_run(segments: Sequence[StateSegment], Ad: np.ndarray, Bd: np.ndarray,
              offset: np.ndarray, periodic: np.ndarray, nd: int,
              feedback: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Simulate each segment from its first state with the logged inputs.

    ``closed-loop``: the fitted discrete model driven by the logged correction. ``open-loop``:
    the fitted open loop closed with the fitted feedback, ``u = K x + v0 + v_hat``, driven by the
    logged correction (so the free run tests the loop the learning will use).
    """
    out = []
    for seg in segments:
        xh = np.empty_like(seg.x)
        xh[0] = seg.x[0]
        P = _periodic(seg.theta, nd)[:, 1:]
        if feedback is None:
            A_step = Ad
            drive = seg.u @ Bd.T + offset + P @ periodic.T
        else:
            K, v0 = feedback
            A_step = Ad + Bd @ K
            drive = (seg.correction + v0) @ Bd.T + offset + P @ periodic.T
        for t in range(len(seg) - 1):
            xh[t + 1] = A_step @ xh[t] + drive[t]
        out.append(xh)
    return np.vstack(out)
