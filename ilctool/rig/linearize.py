r"""Linearization of the rotating-frame dynamics about the nominal circle.

About the nominal point ``(x_bar, v_bar)`` of :func:`ilctool.rig.parameters.nominal` the
rotating-frame dynamics of SPEC 3.4 are time-invariant, so

.. math:: \dot{\tilde x} = A \tilde x + B \tilde v, \qquad
    \tilde x = x - \bar x, \quad \tilde v = v - \bar v,

with ``A = df/dx`` (13 x 13, 1/s) and ``B = df/dv`` (13 x 4) in the orders
:data:`~ilctool.rig.parameters.STATE_NAMES` and :data:`~ilctool.rig.parameters.INPUT_NAMES`. Two
independent routes are provided and tested against each other: central differences of
:func:`~ilctool.rig.physics.rotating_derivative`, and the Jacobians written out by hand.
"""

from __future__ import annotations

import numpy as np

from ilctool.rig.parameters import (
    INPUT_NAMES,
    N_INPUTS,
    N_STATES,
    STATE_NAMES,
    RigParameters,
    nominal,
)
from ilctool.rig.physics import rotating_derivative

__all__ = ["linearize_numeric", "linearize_analytic"]

_S = {name: i for i, name in enumerate(STATE_NAMES)}
_I = {name: i for i, name in enumerate(INPUT_NAMES)}


def linearize_numeric(params: RigParameters, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` by central differences of the rotating-frame dynamics about the nominal.

    Parameters
    ----------
    params : RigParameters
    eps : float
        Perturbation of each state and input (in its own unit). The truncation error is
        O(eps^2), the rounding error O(1e-16 / eps).

    Returns
    -------
    A : (13, 13) ndarray
    B : (13, 4) ndarray
    """
    nom = nominal(params, check_limits=False)
    x0, v0 = np.array(nom.x_bar), np.array(nom.v_bar)
    A = np.empty((N_STATES, N_STATES))
    B = np.empty((N_STATES, N_INPUTS))
    for j in range(N_STATES):
        d = np.zeros(N_STATES)
        d[j] = eps
        A[:, j] = (rotating_derivative(x0 + d, v0, params)
                   - rotating_derivative(x0 - d, v0, params)) / (2.0 * eps)
    for j in range(N_INPUTS):
        d = np.zeros(N_INPUTS)
        d[j] = eps
        B[:, j] = (rotating_derivative(x0, v0 + d, params)
                   - rotating_derivative(x0, v0 - d, params)) / (2.0 * eps)
    return A, B


def linearize_analytic(params: RigParameters) -> tuple[np.ndarray, np.ndarray]:
    r"""``(A, B)`` from the Jacobians of SPEC 3.4 written out at the nominal point.

    At the nominal ``nu = q = u' = v' = w' = p' = q' = 0``, ``u = R``, ``p = p_bar``,
    ``mu = mu_bar``, ``a = a_bar``; write ``s = sin mu_bar``, ``c = cos mu_bar``,
    ``zeta = sqrt(L^2 - p_bar^2)``, ``S = p_bar s + zeta c`` and
    ``lambda_bar = (a_bar S - Omega^2 p_bar^2) / L^2``. With ``n = (s, 0, c)``,
    ``dn/dmu = (c, 0, -s)``, ``dn/dnu = (0, -1, 0)``, and noting that ``zeta'`` enters only
    squared (so not to first order):

    .. math::

        \partial\lambda/\partial p &= (\bar a (s - c\,\bar p/\zeta) - 2\Omega^2 \bar p)/L^2, \quad
        \partial\lambda/\partial \dot q = -2\Omega \bar p / L^2, \\
        \partial\lambda/\partial\mu &= \bar a (\bar p c - \zeta s)/L^2, \quad
        \partial\lambda/\partial a = S / L^2, \quad
        \partial\lambda/\partial(q, \dot p, \nu) = 0;

    translation: ``u'' ~ Omega^2 u + 2 Omega v' + a_bar c mu + s a``,
    ``v'' ~ Omega^2 v - 2 Omega u' - a_bar nu``, ``w'' ~ -a_bar s mu + c a``;
    pendulum: ``p'' ~ (Omega^2 + lambda_bar + p_bar dlambda/dp) p + 2 Omega (1 - p_bar^2/L^2) q'
    + (p_bar dlambda/dmu - a_bar c) mu + (p_bar S / L^2 - s) a``,
    ``q'' ~ (Omega^2 + lambda_bar) q - 2 Omega p' + a_bar nu``; and ``alpha, mu, nu`` integrate
    ``alpha_dot, mu_dot, nu_dot``. Yaw enters nothing else (a decoupled integrator).
    """
    nom = nominal(params, check_limits=False)
    W, L = params.omega, params.pendulum_length_m
    W2, L2 = W * W, params.pendulum_length_m ** 2
    a, p, mu = nom.a_bar, nom.p_bar, nom.mu_bar
    s, c = np.sin(mu), np.cos(mu)
    zeta = np.sqrt(L * L - p * p)
    S = p * s + zeta * c
    lam = (a * S - W2 * p * p) / L2
    dlam_dp = (a * (s - c * p / zeta) - 2.0 * W2 * p) / L2
    dlam_dqd = -2.0 * W * p / L2
    dlam_dmu = a * (p * c - zeta * s) / L2
    dlam_da = S / L2

    A = np.zeros((N_STATES, N_STATES))
    B = np.zeros((N_STATES, N_INPUTS))
    i = _S
    # kinematics
    for pos, vel in (("u", "u_dot"), ("v", "v_dot"), ("w", "w_dot"), ("p", "p_dot"),
                     ("q", "q_dot")):
        A[i[pos], i[vel]] = 1.0
    B[i["alpha"], _I["alpha_dot"]] = 1.0
    B[i["mu"], _I["mu_dot"]] = 1.0
    B[i["nu"], _I["nu_dot"]] = 1.0
    # u'' = a n_x + W^2 u + 2 W v'
    A[i["u_dot"], i["u"]] = W2
    A[i["u_dot"], i["v_dot"]] = 2.0 * W
    A[i["u_dot"], i["mu"]] = a * c
    B[i["u_dot"], _I["a"]] = s
    # v'' = a n_y - 2 W u' + W^2 v
    A[i["v_dot"], i["v"]] = W2
    A[i["v_dot"], i["u_dot"]] = -2.0 * W
    A[i["v_dot"], i["nu"]] = -a
    # w'' = a n_z - g
    A[i["w_dot"], i["mu"]] = -a * s
    B[i["w_dot"], _I["a"]] = c
    # p'' = 2 W q' + W^2 p - a n_x + lambda p
    A[i["p_dot"], i["p"]] = W2 + lam + p * dlam_dp
    A[i["p_dot"], i["q_dot"]] = 2.0 * W + p * dlam_dqd
    A[i["p_dot"], i["mu"]] = -a * c + p * dlam_dmu
    B[i["p_dot"], _I["a"]] = -s + p * dlam_da
    # q'' = -2 W p' + W^2 q - a n_y + lambda q
    A[i["q_dot"], i["q"]] = W2 + lam
    A[i["q_dot"], i["p_dot"]] = -2.0 * W
    A[i["q_dot"], i["nu"]] = a
    return A, B
