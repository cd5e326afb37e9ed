r"""Regularised, constrained update law solved with cvxpy (``method="cvxpy"`` of
:data:`ilctool.core.learning.pinv.METHODS`).

All harmonics are solved jointly:

.. math::

    \min_{\delta}\ \sum_{k=0}^{N} \| W^{1/2} (\gamma e_k + J_k \delta_k) \|^2
        + \lambda \sum_k \|\delta_k\|^2 + \sigma \sum_{k \ge 1} k^2 \|c_k + \delta_k\|^2

subject to, on a phase grid :math:`\theta_j`,
:math:`|\hat v_i(\theta_j)| \le \bar v_i` for every input channel i with a bound, where
:math:`\hat v` is the *resulting* correction (previous plus change), and optionally the trust
region :math:`\|\delta\|_2 \le \rho`. ``W`` weights the outputs (diagonal). Targeting
:math:`\gamma e_k` rather than :math:`e_k` makes the unconstrained solution with
:math:`\lambda \to 0` equal the pseudo-inverse law :math:`\delta_k = -\gamma J_k^+ e_k`
(minimum-norm for rank-deficient :math:`J_k`, thanks to the vanishing ridge term).

The solver is Clarabel, falling back to SCS (and OSQP when no trust region makes it a QP); the
one used is reported. Infeasible or failed solves raise :class:`~ilctool.errors.SolverError`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError, SolverError

__all__ = ["DEFAULT_LAMBDA", "PHASE_GRID", "solve_regularized"]

#: Default ridge weight lambda (per unit of the inputs squared); small, so that unconstrained
#: updates stay close to the pinv law.
DEFAULT_LAMBDA = 1e-6
#: Number of phase samples over one period on which amplitude bounds are enforced.
PHASE_GRID = 72
_SOLVERS = ("CLARABEL", "SCS", "OSQP")


def _bounds_vector(inputs: Sequence[str], bounds: Mapping[str, float]) -> np.ndarray:
    unknown = sorted(set(bounds) - set(inputs))
    if unknown:
        raise CorrectionsError(f"bounds name unknown input(s) {', '.join(unknown)}; inputs are "
                               f"{', '.join(inputs)}")
    out = np.full(len(inputs), np.inf)
    for i, name in enumerate(inputs):
        if name in bounds:
            b = float(bounds[name])
            if not b > 0:
                raise CorrectionsError(f"bound on {name} must be positive, got {b}")
            out[i] = b
    return out


def solve_regularized(
    Js: Sequence[np.ndarray],
    errors: Sequence[np.ndarray],
    gamma: float,
    previous: Corrections,
    options: Mapping[str, Any],
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Solve the regularised problem; returns the per-harmonic changes and a record of it.

    Options
    -------
    lambda : float
        Ridge weight on the change (default :data:`DEFAULT_LAMBDA`).
    smoothness : float
        Weight sigma of the ``k^2``-weighted penalty on the resulting coefficients (default 0).
    bounds : mapping of input name -> float
        Amplitude bound of the resulting correction per channel (units of the channel).
    trust_region : float or None
        Bound rho on the 2-norm of the stacked change.
    output_weights : sequence of float
        Diagonal of W, one per output (default ones).
    solver : str
        Force a cvxpy solver name instead of the fallback chain.
    """
    import importlib

    # cvxpy's atoms are untyped module attributes: one Any at the boundary
    cp: Any = importlib.import_module("cvxpy")

    lam = float(options.get("lambda", DEFAULT_LAMBDA))
    sigma = float(options.get("smoothness", 0.0))
    rho = options.get("trust_region")
    if lam < 0 or sigma < 0 or (rho is not None and not float(rho) > 0):
        raise CorrectionsError("lambda and smoothness must be >= 0 and trust_region > 0")
    N = len(Js) - 1
    m = previous.n_inputs
    p = Js[0].shape[0]
    given = options.get("output_weights")
    weights = np.ones(p) if given is None else np.asarray(given, dtype=float)
    if weights.shape != (p,) or np.any(weights < 0):
        raise CorrectionsError(f"output_weights must be {p} non-negative numbers")
    bound = _bounds_vector(previous.inputs, options.get("bounds") or {})

    deltas = [cp.Variable(m if k == 0 else 2 * m, name=f"delta_{k}") for k in range(N + 1)]
    objective = 0
    for k, (J, e, d) in enumerate(zip(Js, errors, deltas, strict=True)):
        w = np.sqrt(weights) if k == 0 else np.sqrt(np.r_[weights, weights])
        objective += cp.sum_squares(cp.multiply(w, gamma * e + J @ d)) + lam * cp.sum_squares(d)
        if sigma > 0 and k >= 1:
            objective += sigma * k**2 * cp.sum_squares(previous.harmonic_vector(k) + d)

    constraints = []
    bounded = np.flatnonzero(np.isfinite(bound))
    theta = 2 * np.pi * np.arange(PHASE_GRID) / PHASE_GRID
    vhat = None
    if bounded.size:
        # Resulting v_hat on the grid: (grid, m), affine in the deltas.
        row = (1, m)
        vhat = previous.evaluate(theta) + np.ones((PHASE_GRID, 1)) @ cp.reshape(deltas[0], row,
                                                                                 order="C")
        for k in range(1, N + 1):
            ds, dr = deltas[k][:m], deltas[k][m:]
            vhat = (vhat + np.cos(k * theta)[:, None] @ cp.reshape(dr, (1, m), order="C")
                    + np.sin(k * theta)[:, None] @ cp.reshape(ds, (1, m), order="C"))
        for i in bounded:
            constraints.append(cp.abs(vhat[:, i]) <= bound[i])
    stacked = cp.hstack(deltas)
    if rho is not None:
        constraints.append(cp.norm(stacked, 2) <= float(rho))

    problem = cp.Problem(cp.Minimize(objective), constraints)
    chain = [options["solver"]] if options.get("solver") else list(_SOLVERS)
    available = set(cp.installed_solvers())
    tried: list[str] = []
    for name in chain:
        if name not in available or (name == "OSQP" and rho is not None):
            continue
        tried.append(name)
        try:
            problem.solve(solver=name)
        except cp.error.SolverError:
            continue
        if problem.status in ("infeasible", "infeasible_inaccurate"):
            raise SolverError(
                "cvxpy update is infeasible: the previous correction already violates the "
                "amplitude bounds or the trust region is too small (solver "
                f"{name}); relax --bound/--trust-region")
        if problem.status in ("optimal", "optimal_inaccurate"):
            break
    else:
        names = ", ".join(tried) or "none installed"
        raise SolverError(f"cvxpy update failed with every solver tried ({names}); "
                          f"last status {problem.status!r}")

    values = [np.asarray(d.value, dtype=float).reshape(-1) for d in deltas]
    active: list[str] = []
    if vhat is not None:
        v = np.asarray(vhat.value)
        for i in bounded:
            if np.max(np.abs(v[:, i])) >= bound[i] * (1 - 1e-4):
                active.append(f"bound:{previous.inputs[i]}")
    if rho is not None and np.linalg.norm(np.concatenate(values)) >= float(rho) * (1 - 1e-4):
        active.append("trust_region")
    info: dict[str, Any] = {
        "solver": name,
        "status": problem.status,
        "fallback": tried[:-1],
        "lambda": lam,
        "smoothness": sigma,
        "bounds": {previous.inputs[i]: float(bound[i]) for i in bounded},
        "trust_region": None if rho is None else float(rho),
        "phase_grid": PHASE_GRID,
        "active": active,
    }
    return values, info

