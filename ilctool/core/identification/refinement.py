r"""Refinement of a prior :math:`J_k` from the learning history itself.

Pure numpy, no I/O. Consecutive iterations of a learning run are pairs
:math:`(\delta c_k, \delta e_k)`: the change of the correction and the change of the error it
caused. :func:`broyden_update` and :func:`rls_update` correct a prior :math:`J_k` (e.g. of the
physics model) with each pair; :func:`refine_jacobians` runs them over a history.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilctool.core.identification.estimation import Experiment, correction_vector, error_vector
from ilctool.errors import IdentificationError

__all__ = ["DEFAULT_PRIOR_REL_SE", "RefinementResult", "broyden_update", "history_pairs",
           "refine_jacobians", "rls_update"]

#: Prior relative standard error of a model's J_k used by :func:`refine_jacobians` ("rls") when
#: the prior carries no standard errors.
DEFAULT_PRIOR_REL_SE = 0.3


def history_pairs(experiments: Sequence[Experiment], k: int
                  ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(delta c_k, delta e_k, se of delta e_k)`` of consecutive experiments (flight order)."""
    out = []
    for prev, cur in zip(experiments, experiments[1:], strict=False):
        e1, s1 = error_vector(prev.fit, k)
        e2, s2 = error_vector(cur.fit, k)
        dc = correction_vector(cur.corrections, k) - correction_vector(prev.corrections, k)
        out.append((dc, e2 - e1, np.sqrt(s1**2 + s2**2)))
    return out


def broyden_update(J: np.ndarray, dc: np.ndarray, de: np.ndarray, *,
                   weights: np.ndarray | None = None) -> np.ndarray:
    r"""Broyden's rank-one update: the J closest to ``J`` that explains the pair exactly.

    .. math::  J^+ = J + \frac{(\Delta e - J \Delta c)\,(W \Delta c)^T}{\Delta c^T W \Delta c}

    minimises :math:`\|(J^+ - J) W^{-1/2}\|_F` subject to :math:`J^+ \Delta c = \Delta e`.
    ``weights`` (diagonal of W, one per entry of ``c``; default 1) balances channels of
    different units. A zero ``dc`` leaves ``J`` unchanged.
    """
    J = np.asarray(J, dtype=float)
    dc = np.asarray(dc, dtype=float)
    w = np.ones_like(dc) if weights is None else np.asarray(weights, dtype=float)
    wdc = w * dc
    den = float(dc @ wdc)
    if den <= 0.0:
        return J.copy()
    return np.asarray(J + np.outer(np.asarray(de, dtype=float) - J @ dc, wdc) / den)


def rls_update(J: np.ndarray, P: np.ndarray, dc: np.ndarray, de: np.ndarray, *,
               noise_var: float = 1.0, forgetting: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray]:
    r"""One recursive least-squares step on ``de = J dc + noise``.

    Every row of ``J`` is a parameter vector with the common (scaled) covariance ``P`` (q x q),
    the regressor ``dc`` and measurement noise variance ``noise_var``:

    .. math::

        g = \frac{P \Delta c}{\lambda\sigma^2 + \Delta c^T P \Delta c}, \quad
        J^+ = J + (\Delta e - J \Delta c)\, g^T, \quad
        P^+ = (P - g \Delta c^T P) / \lambda

    with forgetting factor :math:`\lambda \in (0, 1]`. With ``P`` the prior covariance of the
    entries this is the Bayesian update of a Gaussian prior; directions ``dc`` never excited keep
    their prior value.
    """
    if not 0.0 < forgetting <= 1.0:
        raise IdentificationError(f"forgetting factor must lie in (0, 1], got {forgetting}")
    J = np.asarray(J, dtype=float)
    P = np.asarray(P, dtype=float)
    dc = np.asarray(dc, dtype=float)
    Pdc = P @ dc
    den = forgetting * float(noise_var) + float(dc @ Pdc)
    if den <= 0.0:
        return J.copy(), P.copy()
    g = Pdc / den
    J_new = J + np.outer(np.asarray(de, dtype=float) - J @ dc, g)
    P_new = (P - np.outer(g, Pdc)) / forgetting
    return J_new, 0.5 * (P_new + P_new.T)


@dataclass(frozen=True, eq=False)
class RefinementResult:
    """Jacobians refined from a learning history, with what was used."""

    jacobians: tuple[np.ndarray, ...]
    jacobians_se: tuple[np.ndarray, ...] | None
    method: str
    pairs_used: tuple[int, ...]
    info: Mapping[str, Any] = field(default_factory=dict)


def refine_jacobians(
    jacobians: Sequence[np.ndarray],
    experiments: Sequence[Experiment],
    *,
    method: str = "rls",
    jacobians_se: Sequence[np.ndarray] | None = None,
    prior_rel_se: float = DEFAULT_PRIOR_REL_SE,
    forgetting: float = 1.0,
    min_step_rel: float = 1e-9,
) -> RefinementResult:
    r"""Refine prior ``J_k`` from the pairs (delta c_k, delta e_k) of consecutive iterations.

    Parameters
    ----------
    jacobians : sequence of arrays
        Prior ``[J_0, ..., J_N]`` (e.g. of the physics model).
    experiments : sequence of Experiment
        The learning history in flight order (iteration 0, 1, ...): each flight's corrections
        and fit.
    method : {"rls", "broyden"}
        ``rls``: Bayesian recursive least squares with the prior covariance from
        ``jacobians_se`` (or ``prior_rel_se`` times the RMS entry of each column of ``J_k``) and
        the noise of each ``delta e`` from the fits' standard errors; returns standard errors.
        ``broyden``: rank-one secant updates (no statistics), each pair explained exactly.
    forgetting : float
        RLS forgetting factor in (0, 1] (1: no forgetting).
    min_step_rel : float
        Pairs whose ``|delta c|`` is below this fraction of the largest are skipped.

    Returns
    -------
    RefinementResult
    """
    if method not in ("rls", "broyden"):
        raise IdentificationError(f"unknown refinement method {method!r}; choose rls or broyden")
    if len(experiments) < 2:
        raise IdentificationError(
            f"refinement needs at least 2 consecutive iterations, got {len(experiments)}")
    order = len(jacobians) - 1
    if any(ex.fit.order < order for ex in experiments):
        raise IdentificationError(f"a fit has lower order than the prior model ({order})")
    Js, Ses, used = [], [], []
    for k in range(order + 1):
        J = np.array(jacobians[k], dtype=float)
        pairs = history_pairs(experiments, k)
        q = J.shape[1]
        if any(dc.shape != (q,) or de.shape != (J.shape[0],) for dc, de, _ in pairs):
            raise IdentificationError(f"harmonic {k}: prior J_{k} of shape {J.shape} does not "
                                      "match the corrections and fits")
        biggest = max(float(np.linalg.norm(dc)) for dc, _, _ in pairs)
        if method == "broyden":
            scale = _column_scale(J, None, prior_rel_se)
            n_used = 0
            for dc, de, _ in pairs:
                if np.linalg.norm(dc) <= min_step_rel * biggest or biggest == 0:
                    continue
                J = broyden_update(J, dc, de, weights=scale**2)
                n_used += 1
            Js.append(J)
            used.append(n_used)
            continue
        se_prior = (np.asarray(jacobians_se[k], dtype=float) if jacobians_se is not None
                    else None)
        col = _column_scale(J, se_prior, prior_rel_se)
        P = np.diag(col**2)
        n_used = 0
        for dc, de, se in pairs:
            if np.linalg.norm(dc) <= min_step_rel * biggest or biggest == 0:
                continue
            noise = float(np.mean(se**2)) if np.any(se > 0) else 1e-12 * float(np.max(col**2))
            J, P = rls_update(J, P, dc, de, noise_var=noise, forgetting=forgetting)
            n_used += 1
        Js.append(J)
        Ses.append(np.broadcast_to(np.sqrt(np.maximum(np.diag(P), 0.0)), J.shape).copy())
        used.append(n_used)
    return RefinementResult(jacobians=tuple(Js),
                            jacobians_se=tuple(Ses) if method == "rls" else None,
                            method=method, pairs_used=tuple(used),
                            info={"forgetting": forgetting, "prior_rel_se": prior_rel_se})


def _column_scale(J: np.ndarray, se: np.ndarray | None, rel: float) -> np.ndarray:
    """Prior standard deviation per column of J (entries of c)."""
    if se is not None and np.all(np.isfinite(se)) and np.any(se > 0):
        col = np.sqrt(np.mean(se**2, axis=0))
    else:
        col = rel * np.sqrt(np.mean(J**2, axis=0))
    overall = rel * float(np.sqrt(np.mean(J**2))) if J.size else 0.0
    floor = overall if overall > 0 else 1.0
    return np.where(col > 0, col, floor)
