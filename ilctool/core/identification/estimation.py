r"""Identification of the harmonic response :math:`J_k` from correction experiments.

Pure numpy, no I/O. The closed loop maps the correction coefficients of harmonic k,
:math:`c_k = [s_k; r_k]` (:math:`c_0 = r_0`), to the error coefficients
:math:`e_k = [a_k; b_k]` (:math:`e_0 = a_0`), see :mod:`ilctool.core.harmonic`. A flight with
correction :math:`c_k^j` measures

.. math::  e_k^j = d_k + J_k c_k^j + \varepsilon_k^j ,

where :math:`d_k` is the error the repeatable disturbances cause (the same in every flight) and
:math:`\varepsilon` the fit's noise (standard errors from the spread between circles). This is the
maneuver-Jacobian idea of the paper's reference [8]: fly corrections that differ in known ways and
solve, per harmonic and per output coefficient (row i), the weighted least-squares problem

.. math::  \min_{d_{k,i},\, J_{k,i}} \sum_j
           \frac{(e_{k,i}^j - d_{k,i} - J_{k,i} c_k^j)^2}{\sigma_{k,i}^{j\,2}} ,

with regressors :math:`[1, c_k^{jT}]`. The covariance of the estimate is
:math:`(X^T W X)^{-1}`, inflated by the reduced chi-square when that exceeds 1 (model error or
underestimated noise shows up as scatter beyond the fits' standard errors). At least ``q + 1``
distinct experiments are needed, ``q = 2m`` coefficients for k >= 1 (``m`` for k = 0), and their
changes must span all ``q`` directions; otherwise :class:`~ilctool.errors.IdentificationError`
says which harmonic, what rank was reached and which coefficients were not excited independently.

``structured=True`` uses that a linear time-invariant loop has :math:`J_k` of the form
:func:`~ilctool.core.harmonic.complex_to_harmonic` (``a - jb = G (r - js)``): a complex

The design of the experiments is :mod:`ilctool.core.identification.excitation`, the refinement of a
prior from a learning history :mod:`ilctool.core.identification.refinement`, the robust convergence
check
:mod:`ilctool.core.learning.convergence`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.core.types import (
    OMEGA_RTOL,
    Corrections,
    FourierFit,
    HarmonicModel,
    complex_to_harmonic,
)
from ilctool.errors import IdentificationError

__all__ = [
    "DEFAULT_MAX_CONDITION",
    "Experiment",
    "HarmonicEstimate",
    "JacobianEstimate",
    "coefficient_names",
    "correction_vector",
    "error_vector",
    "estimate_jacobians",
    "prediction_nrmse",
]

#: Largest condition number of the (column-scaled, centred) excitation matrix accepted: beyond it
#: the experiments are treated as collinear.
DEFAULT_MAX_CONDITION = 1e6
#: Relative tolerance below which two correction vectors count as the same experiment.
_DISTINCT_RTOL = 1e-9


# ------------------------------------------------------------------------------------------
# experiments and coefficient vectors
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Experiment:
    """One flight: the correction flown and the fit of the error it left.

    Attributes
    ----------
    corrections : Corrections
        What the flight system added to its feedback input (known exactly).
    fit : FourierFit
        Error coefficients (and their standard errors) measured with it.
    label : str
        Where it came from (log file, iteration), for messages.
    """

    corrections: Corrections
    fit: FourierFit
    label: str = ""


def coefficient_names(k: int, inputs: Sequence[str]) -> list[str]:
    """Names of the entries of ``c_k``: ``r0[a], ...`` or ``s_k[a], ..., r_k[a], ...``."""
    if k == 0:
        return [f"r0[{n}]" for n in inputs]
    return [f"s_{k}[{n}]" for n in inputs] + [f"r_{k}[{n}]" for n in inputs]


def correction_vector(corrections: Corrections, k: int) -> np.ndarray:
    """``c_k`` of a correction (``r0`` or ``[s_k; r_k]``); zero beyond its order."""
    if k > corrections.order:
        return np.zeros(corrections.n_inputs if k == 0 else 2 * corrections.n_inputs)
    return corrections.harmonic_vector(k)


def error_vector(fit: FourierFit, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(e_k, se_k)`` of a fit: ``a0`` or ``[a_k; b_k]`` and their standard errors."""
    if k == 0:
        return np.array(fit.a0), np.array(fit.a0_se)
    return fit.harmonic_error(k), np.concatenate([fit.a_se[k - 1], fit.b_se[k - 1]])


def _channel_columns(k: int, all_inputs: Sequence[str], chosen: Sequence[str]) -> np.ndarray:
    idx = [list(all_inputs).index(n) for n in chosen]
    if k == 0:
        return np.array(idx, dtype=int)
    m = len(all_inputs)
    return np.array(idx + [m + i for i in idx], dtype=int)


def _embed(J: np.ndarray, k: int, all_inputs: Sequence[str], chosen: Sequence[str]
           ) -> np.ndarray:
    """Columns of the identified channels placed in a J with zero columns for the others."""
    if len(chosen) == len(all_inputs):
        return np.asarray(J)
    q = len(all_inputs) if k == 0 else 2 * len(all_inputs)
    out = np.zeros((J.shape[0], q))
    out[:, _channel_columns(k, all_inputs, chosen)] = J
    return out


def _check_experiments(experiments: Sequence[Experiment], order: int | None
                       ) -> tuple[int, float, tuple[str, ...], tuple[str, ...]]:
    if len(experiments) == 0:
        raise IdentificationError("no experiments given")
    first = experiments[0]
    inputs = tuple(first.corrections.inputs)
    outputs = tuple(first.fit.outputs)
    omegas = []
    for ex in experiments:
        name = ex.label or "an experiment"
        if tuple(ex.corrections.inputs) != inputs:
            raise IdentificationError(
                f"{name}: corrections name inputs {list(ex.corrections.inputs)}, the others "
                f"{list(inputs)}")
        if tuple(ex.fit.outputs) != outputs:
            raise IdentificationError(
                f"{name}: fit has outputs {list(ex.fit.outputs)}, the others {list(outputs)}")
        omegas.append(ex.fit.omega)
    omega = float(np.median(omegas))
    for ex, w in zip(experiments, omegas, strict=True):
        if np.sign(w) != np.sign(omega) or abs(w - omega) > OMEGA_RTOL * abs(omega):
            raise IdentificationError(
                f"{ex.label or 'an experiment'}: circle rate {w:.6g} rad/s differs from the "
                f"others' {omega:.6g} rad/s by more than {OMEGA_RTOL:.0%}: not the same motion")
        c = ex.corrections
        if abs(c.omega - w) > OMEGA_RTOL * abs(w):
            raise IdentificationError(
                f"{ex.label or 'an experiment'}: corrections are for omega {c.omega:.6g} rad/s "
                f"but the flight's circle rate is {w:.6g} rad/s")
    max_order = min(ex.fit.order for ex in experiments)
    if order is None:
        order = max_order
    if order < 0 or int(order) != order:
        raise IdentificationError(f"order must be a non-negative integer, got {order}")
    if order > max_order:
        raise IdentificationError(
            f"order {order} requested but a fit has only order {max_order}")
    return int(order), omega, inputs, outputs


# ------------------------------------------------------------------------------------------
# estimate
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class HarmonicEstimate:
    """Least-squares estimate of one ``J_k``.

    Attributes
    ----------
    k : int
    J, J_se : arrays
        Estimate (p x m for k = 0, else 2p x 2m) and its standard errors.
    offset, offset_se : arrays
        ``d_k``: the error with zero correction (p or 2p), and its standard errors.
    n_experiments, n_distinct : int
        Experiments used, and how many flew different corrections.
    rank : int
        Rank of the centred excitation (== the number of coefficients).
    condition : float
        Condition number of the column-scaled centred excitation matrix.
    dof : int
        Residual degrees of freedom (experiments minus unknowns per row).
    chi2_dof : float or None
        Reduced chi-square of the residuals against the fits' standard errors (None without
        residual degrees of freedom or without standard errors). Near 1: the linear model
        explains the experiments within their noise.
    residual_rms : array
        RMS of the residuals per output coefficient (p or 2p).
    se_source : str
        ``fits``, ``fits+residuals`` (inflated by the reduced chi-square), ``residuals``
        (fits without standard errors) or ``none`` (exactly determined and noise-free).
    cross_coupling : float or None
        With ``cross_harmonics``: Frobenius norm of the response of ``e_k`` to the other
        harmonics' corrections relative to ``||J_k||``.
    """

    k: int
    J: np.ndarray
    J_se: np.ndarray
    offset: np.ndarray
    offset_se: np.ndarray
    n_experiments: int
    n_distinct: int
    rank: int
    condition: float
    dof: int
    chi2_dof: float | None
    residual_rms: np.ndarray
    se_source: str
    cross_coupling: float | None = None

    @property
    def relative_se(self) -> float:
        """``||J_se||_F / ||J||_F`` (inf for a zero J)."""
        nj = float(np.linalg.norm(self.J))
        return float(np.linalg.norm(self.J_se)) / nj if nj > 0 else float("inf")


@dataclass(frozen=True, eq=False)
class JacobianEstimate:
    """Estimates of ``J_0 .. J_N`` from a set of experiments.

    ``full`` (with ``cross_harmonics``) is the whole maneuver Jacobian: rows ``e_0, e_1, ...``
    stacked, columns ``c_0, c_1, ...``; ``J_k`` are its diagonal blocks.
    """

    omega: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    harmonics: tuple[HarmonicEstimate, ...]
    structured: bool
    labels: tuple[str, ...] = ()
    full: np.ndarray | None = None
    full_se: np.ndarray | None = None
    no_effect: tuple[str, ...] = ()

    @property
    def order(self) -> int:
        return len(self.harmonics) - 1

    def jacobians(self) -> list[np.ndarray]:
        """``[J_0, ..., J_N]``."""
        return [np.array(h.J) for h in self.harmonics]

    def to_model(self, *, method: str = "correction-experiments",
                 parameters: Mapping[str, Any] | None = None,
                 provenance: Mapping[str, Any] | None = None) -> HarmonicModel:
        """The estimate as a harmonic-form model (with standard errors)."""
        params = {"identification": self.summary()}
        params.update(dict(parameters or {}))
        hs = self.harmonics
        return HarmonicModel(
            omega=self.omega, inputs=self.inputs, outputs=self.outputs, J0=hs[0].J,
            J=np.array([h.J for h in hs[1:]]).reshape(len(hs) - 1, 2 * len(self.outputs),
                                                       2 * len(self.inputs)),
            J0_se=hs[0].J_se,
            J_se=np.array([h.J_se for h in hs[1:]]).reshape(len(hs) - 1, 2 * len(self.outputs),
                                                            2 * len(self.inputs)),
            method=method, parameters=params, provenance=dict(provenance or {}))

    def summary(self) -> dict[str, Any]:
        """JSON-able per-harmonic quality figures."""
        return {
            "structured": self.structured,
            "cross_harmonics": self.full is not None,
            "no_effect": list(self.no_effect),
            "experiments": list(self.labels),
            "harmonics": [
                {"k": h.k, "relative_se": _finite_or_none(h.relative_se),
                 "n_experiments": h.n_experiments, "n_distinct": h.n_distinct,
                 "condition": _finite_or_none(h.condition), "dof": h.dof,
                 "chi2_dof": _finite_or_none(h.chi2_dof), "se_source": h.se_source,
                 "cross_coupling": _finite_or_none(h.cross_coupling),
                 "offset": h.offset.tolist(), "offset_se": h.offset_se.tolist()}
                for h in self.harmonics],
        }


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def _distinct(C: np.ndarray) -> int:
    scale = np.max(np.abs(C), axis=0)
    scale[scale == 0] = 1.0
    key = np.round(C / scale / _DISTINCT_RTOL).astype(np.int64) if C.size else C
    return int(np.unique(key, axis=0).shape[0]) if C.size else 1


def _what(k: int, q: int, n_inputs: int, structured: bool) -> str:
    if k < 0:
        return f"the {q} coefficients of all harmonics of {n_inputs} inputs"
    if k == 0:
        return f"the {q} coefficients r0 of {n_inputs} inputs"
    if structured:
        return f"the {q} complex coefficients r_{k} - j s_{k} of {n_inputs} inputs"
    return f"the {q} coefficients [s_{k}; r_{k}] of {n_inputs} inputs"


def _excitation_check(C: np.ndarray, k: int, names: Sequence[str], n_inputs: int,
                      structured: bool, max_condition: float) -> tuple[int, float, int]:
    """Rank and condition of the centred excitation; IdentificationError when degenerate.

    ``k = -1`` stands for the joint regression on all harmonics (``cross_harmonics``).
    """
    n, q = C.shape
    need = q + 1
    where = "all harmonics jointly" if k < 0 else f"harmonic {k}"
    what = _what(k, q, n_inputs, structured)
    hint = ("fly the excitation set (each input channel, cosine and sine, for every harmonic: "
            "ilctool identify --fly-excitation, or ilctool.sim.rig.excitation)")
    n_distinct = _distinct(np.column_stack([C.real, C.imag]) if np.iscomplexobj(C) else C)
    D = C - C.mean(axis=0)
    scale = np.sqrt(np.mean(np.abs(D) ** 2, axis=0))
    never = [names[i] for i in range(q) if scale[i] == 0.0]
    unvaried = (f"; never varied: {', '.join(never)} (a channel without effect on the "
                "outputs can be declared no-effect, --no-effect)") if never else ""
    if n_distinct < need:
        raise IdentificationError(
            f"{where}: {n_distinct} distinct experiment(s) (of {n}), need at least {need}: "
            f"{what} plus the unperturbed error{unvaried}; {hint}")
    if never:
        raise IdentificationError(
            f"{where}: excitation has rank {q - len(never)} of {q} needed for {what}"
            f"{unvaried}; {hint}")
    Ds = D / scale
    _, sv, Vh = np.linalg.svd(Ds, full_matrices=True)
    cond = float(sv[0] / sv[-1]) if sv.size == q and sv[-1] > 0 else float("inf")
    rank = int(np.sum(sv > sv[0] / max_condition))
    if rank < q or cond > max_condition:
        null = Vh[rank:] if rank < q else Vh[-1:]
        weight = np.sqrt(np.sum(np.abs(null) ** 2, axis=0))
        order = np.argsort(-weight)
        involved = [names[i] for i in order if weight[i] > 0.3 * weight[order[0]]][:8]
        raise IdentificationError(
            f"{where}: collinear excitation: the experiments' corrections span only "
            f"{rank} of the {q} directions of {what} (condition number "
            f"{cond:.3g} > {max_condition:.3g}); not excited independently: "
            f"{', '.join(involved)}; {hint}")
    return rank, cond, n_distinct


def _wls_rows(X: np.ndarray, Y: np.ndarray, S: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float | None, str]:
    """Row-wise weighted LS ``Y[:, i] ~ X beta_i`` with standard errors ``S[:, i]``.

    Works for real or complex X, Y (complex: circular noise of variance S^2 per sample).
    Returns ``beta (q1, r)``, ``beta_se (q1, r)`` (for complex: SE of real and imaginary part
    each), ``residual_rms (r,)``, ``dof``, ``chi2_dof`` and the SE source.
    """
    n, q1 = X.shape
    r = Y.shape[1]
    dof = n - q1
    have_se = bool(np.any(S > 0))
    positive = S[S > 0]
    floor = 1e-6 * float(np.median(positive)) if have_se else 1.0
    beta = np.zeros((q1, r), dtype=X.dtype)
    beta_se = np.zeros((q1, r))
    res_rms = np.zeros(r)
    chi2_total, n_rows = 0.0, 0
    covs = []
    for i in range(r):
        s = np.maximum(S[:, i], floor) if have_se else np.ones(n)
        w = 1.0 / s**2
        Xw = X * np.sqrt(w)[:, None]
        yw = Y[:, i] * np.sqrt(w)
        b, *_ = np.linalg.lstsq(Xw, yw, rcond=None)
        beta[:, i] = b
        resid = Y[:, i] - X @ b
        res_rms[i] = float(np.sqrt(np.mean(np.abs(resid) ** 2)))
        cov = np.linalg.pinv(Xw.conj().T @ Xw).real
        chi2 = float(np.sum(w * np.abs(resid) ** 2))
        covs.append((cov, chi2))
        chi2_total += chi2
        n_rows += 1
    chi2_dof = chi2_total / (dof * n_rows) if dof > 0 and have_se else None
    if have_se:
        source = "fits"
    elif dof > 0:
        source = "residuals"
    else:
        source = "none"
    for i, (cov, chi2) in enumerate(covs):
        if have_se:
            scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
            if dof > 0 and chi2 / dof > 1.0:
                source = "fits+residuals"
        else:
            scale = chi2 / dof if dof > 0 else 0.0
        var = np.diag(cov) * scale
        if np.iscomplexobj(X):
            var = 0.5 * var
        beta_se[:, i] = np.sqrt(np.maximum(var, 0.0))
    return beta, beta_se, res_rms, dof, chi2_dof, source


def estimate_jacobians(
    experiments: Sequence[Experiment],
    order: int | None = None,
    *,
    no_effect: Sequence[str] = (),
    structured: bool = False,
    cross_harmonics: bool = False,
    max_condition: float = DEFAULT_MAX_CONDITION,
) -> JacobianEstimate:
    r"""Least-squares estimate of ``J_0 .. J_N`` and their standard errors from experiments.

    Parameters
    ----------
    experiments : sequence of Experiment
        Flights with known, different corrections (one may be the unperturbed one). All must
        name the same inputs and outputs and fly the same circle.
    order : int, optional
        N; default the lowest order of the fits.
    no_effect : sequence of str
        Input channels assumed to have no effect on the outputs: their columns of ``J_k`` are
        zero (standard error zero) and they need no excitation; experiments may still vary
        them. The rig's ``alpha_dot`` (it only turns the yaw) is such a channel: estimating its
        zero columns adds noise that the pseudo-inverse then uses.
    structured : bool
        Impose the linear time-invariant structure of ``J_k`` (complex least squares, module
        docstring): ``m + 1`` experiments suffice per harmonic instead of ``2m + 1``.
    cross_harmonics : bool
        Regress every harmonic's error on the corrections of all harmonics (the full maneuver
        Jacobian). A loop flying far from the nominal circle (large repeatable errors, large
        corrections) is linear about a periodic orbit, not a point, and couples the harmonics:
        a constant correction changes the first harmonic of the error. Ignoring that coupling
        biases ``J_k`` when experiments perturb several harmonics; with it, ``J_k`` is the
        diagonal block and :attr:`HarmonicEstimate.cross_coupling` says how strong the rest is.
        Needs ``m (2N + 1) + 1`` distinct experiments (the ``separate`` design exactly).
    max_condition : float
        Excitation whose column-scaled, centred matrix has a larger condition number is refused
        as collinear.

    Returns
    -------
    JacobianEstimate

    Raises
    ------
    IdentificationError
        Mismatched experiments, too few distinct experiments, never-varied or collinear
        excitation (the message names the harmonic, the rank reached and what is missing).
    """
    order, omega, all_inputs, outputs = _check_experiments(experiments, order)
    unknown = [n for n in no_effect if n not in all_inputs]
    if unknown:
        raise IdentificationError(f"no-effect input(s) {unknown} are not among the corrections' "
                                  f"inputs {list(all_inputs)}")
    chosen = tuple(n for n in all_inputs if n not in set(no_effect))
    if not chosen:
        raise IdentificationError("every input is declared to have no effect: nothing to "
                                  "identify")
    if cross_harmonics and structured:
        raise IdentificationError("cross_harmonics and structured cannot be combined (the "
                                  "coupling between harmonics has no complex structure)")
    m, p = len(chosen), len(outputs)
    Cs, EYs, ESs = [], [], []
    for k in range(order + 1):
        C_all = np.array([correction_vector(ex.corrections, k) for ex in experiments])
        cols = _channel_columns(k, all_inputs, chosen)
        Cs.append(C_all[:, cols])
        EYs.append(np.array([error_vector(ex.fit, k)[0] for ex in experiments]))
        ESs.append(np.array([error_vector(ex.fit, k)[1] for ex in experiments]))
    full: np.ndarray | None = None
    full_se: np.ndarray | None = None
    if cross_harmonics:
        C_full = np.hstack(Cs)
        names_full = [n for k in range(order + 1) for n in coefficient_names(k, chosen)]
        rank_f, cond_f, distinct_f = _excitation_check(C_full, -1, names_full, m, False,
                                                       max_condition)
        X_full = np.column_stack([np.ones(len(C_full)), C_full])
        starts = np.cumsum([0] + [c.shape[1] for c in Cs])
        full = np.zeros((sum(e.shape[1] for e in EYs), C_full.shape[1]))
        full_se = np.zeros_like(full)
    harmonics = []
    row0 = 0
    for k in range(order + 1):
        C, EY, ES = Cs[k], EYs[k], ESs[k]
        names = coefficient_names(k, chosen)
        cross = None
        if cross_harmonics:
            rank, cond, n_distinct = rank_f, cond_f, distinct_f
            beta, beta_se, res, dof, chi2, src = _wls_rows(X_full, EY, ES)
            B, B_se = beta[1:].T, beta_se[1:].T
            assert full is not None and full_se is not None
            full[row0:row0 + B.shape[0]] = B
            full_se[row0:row0 + B.shape[0]] = B_se
            row0 += B.shape[0]
            J, J_se = B[:, starts[k]:starts[k + 1]], B_se[:, starts[k]:starts[k + 1]]
            offset, offset_se = beta[0], beta_se[0]
            rest = np.delete(B, np.arange(starts[k], starts[k + 1]), axis=1)
            nj = float(np.linalg.norm(J))
            cross = float(np.linalg.norm(rest)) / nj if nj > 0 else float("inf")
        elif k >= 1 and structured:
            W = C[:, m:] - 1j * C[:, :m]                                 # r - j s
            Z = EY[:, :p] - 1j * EY[:, p:]                               # a - j b
            S = np.sqrt(ES[:, :p] ** 2 + ES[:, p:] ** 2)
            cnames = [f"r_{k}[{n}] - j s_{k}[{n}]" for n in chosen]
            rank, cond, n_distinct = _excitation_check(W, k, cnames, m, True, max_condition)
            X = np.column_stack([np.ones(len(W), dtype=complex), W])
            beta, beta_se, res, dof, chi2, src = _wls_rows(X, Z, S)
            G = beta[1:].T                                               # (p, m)
            G_se = beta_se[1:].T
            J = complex_to_harmonic(G)
            J_se = np.block([[G_se, G_se], [G_se, G_se]])
            d = beta[0]
            offset = np.concatenate([d.real, -d.imag])
            offset_se = np.concatenate([beta_se[0], beta_se[0]])
            res = np.concatenate([res, res])
            rank *= 2
        else:
            rank, cond, n_distinct = _excitation_check(C, k, names, m, False, max_condition)
            X = np.column_stack([np.ones(len(C)), C])
            beta, beta_se, res, dof, chi2, src = _wls_rows(X, EY, ES)
            J, J_se = beta[1:].T, beta_se[1:].T
            offset, offset_se = beta[0], beta_se[0]
        J, J_se = _embed(J, k, all_inputs, chosen), _embed(J_se, k, all_inputs, chosen)
        harmonics.append(HarmonicEstimate(
            k=k, J=np.asarray(J, dtype=float), J_se=np.asarray(J_se, dtype=float),
            offset=np.asarray(offset, dtype=float), offset_se=np.asarray(offset_se, dtype=float),
            n_experiments=len(experiments), n_distinct=n_distinct, rank=rank, condition=cond,
            dof=dof, chi2_dof=chi2, residual_rms=np.asarray(res, dtype=float), se_source=src,
            cross_coupling=cross))
    if full is not None and full_se is not None and len(chosen) < len(all_inputs):
        cols_full = np.concatenate([
            _channel_columns(k, all_inputs, chosen) + sum(
                (len(all_inputs) if j == 0 else 2 * len(all_inputs)) for j in range(k))
            for k in range(order + 1)])
        width = len(all_inputs) * (2 * order + 1)
        f, fse = np.zeros((full.shape[0], width)), np.zeros((full.shape[0], width))
        f[:, cols_full], fse[:, cols_full] = full, full_se
        full, full_se = f, fse
    return JacobianEstimate(omega=omega, inputs=all_inputs, outputs=outputs,
                            harmonics=tuple(harmonics), structured=structured,
                            labels=tuple(ex.label for ex in experiments), full=full,
                            full_se=full_se, no_effect=tuple(n for n in all_inputs
                                                             if n not in chosen))


def prediction_nrmse(jacobians: Sequence[np.ndarray], experiments: Sequence[Experiment]
                     ) -> list[float | None]:
    r"""How well given ``J_k`` predict the differences between experiments, per harmonic.

    With the centred corrections :math:`\tilde C_k` and errors :math:`\tilde E_k` (each
    experiment minus the mean over experiments, which removes the unknown offset), returns
    :math:`\|\tilde E_k - \tilde C_k J_k^T\|_F / \|\tilde E_k\|_F`: 0 for a perfect model,
    about 1 for one that explains nothing (None when the experiments do not vary). A check of
    any model (state space, physics) against correction experiments.
    """
    out: list[float | None] = []
    for k, J in enumerate(jacobians):
        C = np.array([correction_vector(ex.corrections, k) for ex in experiments])
        E = np.array([error_vector(ex.fit, k)[0] for ex in experiments])
        Cc, Ec = C - C.mean(axis=0), E - E.mean(axis=0)
        den = float(np.linalg.norm(Ec))
        out.append(float(np.linalg.norm(Ec - Cc @ np.asarray(J).T)) / den if den > 0 else None)
    return out
