"""core.reference_id: G from lap harmonics, the parametric fit, offset J_k against the rig's."""

import numpy as np

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.reference_id import (
    SecondOrderDelay,
    fit_response,
    lap_harmonics,
    offset_jacobians,
    response_points,
)
from ilctool.core.types import ClosedLoopModel


def test_offset_jacobians_equal_state_space_harmonic_matrices() -> None:
    m = ClosedLoopModel(-np.eye(1), np.eye(1), np.eye(1), 0.7, ("s",), ("x",), ("x",))
    Js = harmonic_matrices(m, 2)
    G = np.array([[1, 1, 1]] + [[1 / (1j * k * 0.7 + 1)] * 3 for k in (1, 2)])
    _, J = offset_jacobians(G)
    np.testing.assert_allclose(J[1][np.ix_([0, 3], [0, 3])], Js[2], atol=1e-12)


def test_response_points_and_fit_recover_a_known_loop() -> None:
    true = SecondOrderDelay(4.0, 0.5, 0.05)
    rng = np.random.default_rng(0)
    pts = []
    for w in (0.8, 1.6):
        t = np.arange(0, 4 * 2 * np.pi / w, 0.01)
        th = w * t
        ref = np.column_stack([np.cos(th) + 0.2 * np.sin(2 * th), np.sin(th), np.zeros_like(th)])
        G1, G2 = true.response(w), true.response(2 * w)
        meas = np.column_stack([
            np.real(G1 * np.exp(1j * th)) + 0.2 * np.real(-1j * G2 * np.exp(2j * th)),
            np.real(-1j * G1 * np.exp(1j * th)), np.zeros_like(th)])
        meas += 1e-4 * rng.standard_normal(meas.shape)
        lab = (th // (2 * np.pi)).astype(int)
        R = lap_harmonics(th, ref, lab, 3)
        P = lap_harmonics(th, meas, lab, 3)
        pts += response_points(R, P, w)
    x_pts = [p for p in pts if p.axis == 0]
    assert {round(p.omega, 3) for p in x_pts} == {0.8, 1.6, 3.2}
    for p in pts:
        assert abs(p.value - true.response(p.omega)) < 5e-3
        assert p.se < 1e-2
    fit = fit_response(x_pts)
    w = np.array([0.5, 1.0, 3.0])
    np.testing.assert_allclose(fit.response(w), true.response(w), atol=0.02)
