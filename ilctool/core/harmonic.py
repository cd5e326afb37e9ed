r"""Harmonic response of a closed loop: the matrices :math:`J_k` of the learning law.

For a periodic correction :math:`\hat v(\theta) = r_0 + \sum_k r_k \cos k\theta + s_k \sin k\theta`
with :math:`\theta = \omega t`, the steady periodic state of :math:`\dot x = A_{cl} x + B \hat v`
has coefficients :math:`a_k, b_k` that satisfy (paper Eq. 24)

.. math::

    \begin{bmatrix} -k\omega I & -A_{cl} \\ -A_{cl} & k\omega I \end{bmatrix}
    \begin{bmatrix} a_k \\ b_k \end{bmatrix}
    = \begin{bmatrix} B & 0 \\ 0 & B \end{bmatrix} \begin{bmatrix} s_k \\ r_k \end{bmatrix},
    \qquad
    J_k = \begin{bmatrix} C & 0 \\ 0 & C \end{bmatrix} (\cdot)^{-1}
          \begin{bmatrix} B & 0 \\ 0 & B \end{bmatrix},

so :math:`J_k` (2p x 2m) maps ``[s_k; r_k]`` to ``[C a_k; C b_k]``. For k = 0,
:math:`0 = A_{cl} a_0 + B r_0` gives :math:`J_0 = -C A_{cl}^{-1} B` (p x m).

Equivalently, with :math:`G(s) = C (sI - A_{cl})^{-1} B`:
:math:`C a_k - j C b_k = G(jk\omega)(r_k - j s_k)`; :func:`complex_to_harmonic` converts.
"""

from __future__ import annotations

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.types import ClosedLoopModel
from ilctool.errors import ModelError

__all__ = [
    "check_stable",
    "dc_matrix",
    "harmonic_matrix",
    "harmonic_matrices",
]

#: Block matrices whose reciprocal condition number falls below this are treated as singular.
SINGULAR_RCOND = 1e-12


def check_stable(model: ClosedLoopModel) -> float:
    """Return the largest real part of the eigenvalues of ``A_cl`` (1/s).

    Raises
    ------
    ModelError
        If ``A_cl`` is not Hurwitz: the periodic steady state (and so ``J_k``) does not exist.
    """
    eig = np.linalg.eigvals(model.A_cl)
    worst = float(np.max(eig.real))
    if worst >= 0.0:
        raise ModelError(
            f"closed loop is not stable: A_cl has an eigenvalue with real part {worst:.4g} >= 0 "
            f"(at {eig[np.argmax(eig.real)]:.4g}); the learning law needs a stable closed loop"
        )
    return worst


def _solve(M: np.ndarray, rhs: np.ndarray, what: str) -> np.ndarray:
    rc = 1.0 / np.linalg.cond(M) if np.all(np.isfinite(M)) else 0.0
    if not np.isfinite(rc) or rc < SINGULAR_RCOND:
        raise ModelError(f"{what} is singular (reciprocal condition number {rc:.3g})")
    return np.linalg.solve(M, rhs)


def dc_matrix(model: ClosedLoopModel, *, check: bool = True) -> np.ndarray:
    """``J_0 = -C A_cl^{-1} B`` (p x m): steady error per unit constant correction ``r0``."""
    if check:
        check_stable(model)
    return np.asarray(-model.C @ _solve(model.A_cl, model.B, "A_cl (harmonic 0)"))


def harmonic_matrix(model: ClosedLoopModel, k: int, *, check: bool = True) -> np.ndarray:
    """``J_k`` of paper Eq. 24: (2p x 2m) for k >= 1, ``J_0`` (p x m) for k = 0.

    Parameters
    ----------
    model : ClosedLoopModel
    k : int
        Harmonic number, >= 0. The frequency is ``k * model.omega`` rad/s.
    check : bool
        Verify that ``A_cl`` is Hurwitz first.

    Raises
    ------
    ModelError
        Non-Hurwitz ``A_cl`` or a singular block matrix (an eigenvalue at ``±j k omega``).
    """
    if k < 0 or int(k) != k:
        raise ModelError(f"harmonic number must be a non-negative integer, got {k}")
    if k == 0:
        return dc_matrix(model, check=check)
    if check:
        check_stable(model)
    n, m, p = model.n_states, model.n_inputs, model.n_outputs
    kw = k * model.omega
    eye = np.eye(n)
    M = np.block([[-kw * eye, -model.A_cl], [-model.A_cl, kw * eye]])
    BB = np.zeros((2 * n, 2 * m))
    BB[:n, :m] = model.B
    BB[n:, m:] = model.B
    X = _solve(M, BB, f"harmonic {k} block matrix")
    CC = np.zeros((2 * p, 2 * n))
    CC[:p, :n] = model.C
    CC[p:, n:] = model.C
    return np.asarray(CC @ X)


def harmonic_matrices(model: ClosedLoopModel, order: int) -> list[np.ndarray]:
    """``[J_0, J_1, ..., J_N]`` for ``order`` N (stability checked once)."""
    check_stable(model)
    return [harmonic_matrix(model, k, check=False) for k in range(order + 1)]


#: Names that moved (old import path of a notebook -> their home), kept for one release.
__getattr__ = deprecated_names(__name__, globals(), {
    "complex_to_harmonic": "ilctool.core.types:complex_to_harmonic",
    "harmonic_to_complex": "ilctool.core.types:harmonic_to_complex"})
