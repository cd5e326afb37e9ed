r"""The robust convergence check of the learning law, used by ``update`` and ``identify``.

Pure numpy, no I/O. Learning with :math:`J_{model}` on a loop whose truth is :math:`J_{true}`
propagates the error of harmonic k as

.. math::  e_k^i = (I - \gamma J_{true,k} J_{model,k}^+)\, e_k^{i-1} ,

so it converges when the spectral radius of that matrix (:func:`iteration_matrix`) is below 1
for every harmonic (:func:`convergence_radii`), or, with the coupling between harmonics, of the
full maneuver Jacobian (:func:`full_convergence_radius`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ilctool.errors import IdentificationError

__all__ = ["convergence_radii", "full_convergence_radius", "iteration_matrix",
           "iterations_to_reduce", "relative_difference", "spectral_radius"]


def iteration_matrix(J_true: np.ndarray, J_model: np.ndarray, gamma: float,
                     rcond: float = 1e-6) -> np.ndarray:
    r"""``I - gamma J_true pinv(J_model)``: how the error of one harmonic propagates from one
    iteration to the next when the update uses ``J_model`` and the loop is ``J_true``."""
    Jt = np.asarray(J_true, dtype=float)
    Jm = np.asarray(J_model, dtype=float)
    if Jt.shape != Jm.shape:
        raise IdentificationError(f"J_true has shape {Jt.shape} but J_model {Jm.shape}")
    return np.asarray(np.eye(Jt.shape[0]) - float(gamma) * Jt @ np.linalg.pinv(Jm, rcond=rcond))


def spectral_radius(M: np.ndarray) -> float:
    """Largest absolute eigenvalue of a square matrix."""
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(M, dtype=float)))))


def convergence_radii(true_jacobians: Sequence[np.ndarray], model_jacobians: Sequence[np.ndarray],
                      gamma: float, rcond: float = 1e-6) -> list[float]:
    """Spectral radius of :func:`iteration_matrix` per harmonic (all < 1: learning converges).

    For a tall ``J_true`` (more error coefficients than corrections) the part of the error
    outside its range is untouched, so the radius is at least 1 there (paper Eq. 35).
    """
    if len(true_jacobians) != len(model_jacobians):
        raise IdentificationError(f"{len(true_jacobians)} true and {len(model_jacobians)} model "
                                  "harmonic matrices")
    return [spectral_radius(iteration_matrix(Jt, Jm, gamma, rcond))
            for Jt, Jm in zip(true_jacobians, model_jacobians, strict=True)]


def full_convergence_radius(full_true: np.ndarray, model_jacobians: Sequence[np.ndarray],
                            gamma: float, rcond: float = 1e-6) -> float:
    r"""Spectral radius of ``I - gamma J_full blockdiag(pinv(J_k))`` over all harmonics.

    ``full_true`` is the maneuver Jacobian with the coupling between harmonics
    (:attr:`JacobianEstimate.full`: rows ``e_0, e_1, ...``, columns ``c_0, c_1, ...``); the
    update law inverts only the diagonal blocks of its model. Coupling can make learning
    diverge although every per-harmonic radius is below 1, or the reverse.
    """
    blocks = [np.linalg.pinv(np.asarray(J, dtype=float), rcond=rcond) for J in model_jacobians]
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    F = np.asarray(full_true, dtype=float)
    if F.shape != (cols, rows):
        raise IdentificationError(f"full Jacobian has shape {F.shape}, the model's harmonics "
                                  f"need {(cols, rows)}")
    P = np.zeros((rows, cols))
    r = c = 0
    for b in blocks:
        P[r:r + b.shape[0], c:c + b.shape[1]] = b
        r += b.shape[0]
        c += b.shape[1]
    return spectral_radius(np.eye(cols) - float(gamma) * F @ P)


def relative_difference(J_a: np.ndarray, J_b: np.ndarray) -> float:
    """``||J_a - J_b||_F / ||J_b||_F``."""
    nb = float(np.linalg.norm(J_b))
    diff = float(np.linalg.norm(np.asarray(J_a) - np.asarray(J_b)))
    return diff / nb if nb > 0 else float("inf")


def iterations_to_reduce(radius: float, factor: float = 10.0) -> float:
    """Iterations for an error mode to shrink by ``factor`` at spectral radius ``radius``
    (inf when it does not converge)."""
    if radius >= 1.0:
        return float("inf")
    if radius <= 0.0:
        return 1.0
    return float(np.log(factor) / -np.log(radius))
