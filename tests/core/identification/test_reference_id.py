"""core.reference_id: G from lap harmonics, the parametric fit, offset J_k against the rig's."""

import numpy as np

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.identification.reference_id import (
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


def test_lead_zero_is_fitted_from_three_frequencies_and_held_at_zero_below() -> None:
    from ilctool.core.identification.reference_id import ResponsePoint

    true = SecondOrderDelay(1.6, 0.7, 0.05, lead_s=0.45)
    ws = (0.5, 0.75, 1.0)
    pts = [ResponsePoint(a, 1, w, complex(true.response(w)), 0.005, 1.0, 4)
           for a in (0, 1) for w in ws]
    fit = fit_response(pts)
    assert fit.fixed == () and fit.rms < 0.05
    for w in (0.25, *ws, 1.5):  # the fitted response is the true one, between and near
        assert abs(fit.response(w) - true.response(w)) < 0.01
    # two frequencies: four real numbers, b held at 0 and said so
    two = fit_response([p for p in pts if p.omega < 0.9])
    assert two.lead_s == 0.0 and "lead" in two.fixed
    # and a file round-trips b (an old file without it reads as b = 0)
    back = SecondOrderDelay.from_dict(fit.as_dict())
    assert back.lead_s == fit.lead_s
    old = {k: v for k, v in fit.as_dict().items() if k != "lead_s"}
    assert SecondOrderDelay.from_dict(old).lead_s == 0.0


def test_pooled_standard_error_includes_the_scatter_between_logs() -> None:
    from ilctool.core.identification.reference_id import ResponsePoint, pool_points

    def pt(value: complex, se: float, src: str) -> ResponsePoint:
        return ResponsePoint(0, 1, 1.0, value, se, 1.0, 3, src)

    # equal weights w: chi^2 = w d^2 / 2 over 1 degree of freedom, so SE = d / 2
    (p,) = pool_points([pt(1.0 + 0j, 0.001, "a"), pt(1.1 + 0j, 0.001, "b")])
    assert abs(p.value - 1.05) < 1e-12 and abs(p.se - 0.05) < 1e-12
    # logs that agree within their SEs keep 1 / sqrt(sum w)
    (q,) = pool_points([pt(1.0 + 0j, 0.01, "a"), pt(1.001 + 0j, 0.01, "b")])
    assert abs(q.se - 0.01 / np.sqrt(2)) < 1e-12
    # a single-lap log (no SE): the scatter of the values, sqrt(sum |v - m|^2 / (n-1) / n)
    (r,) = pool_points([pt(1.0 + 0j, float("nan"), "a"), pt(1.0 + 0.1j, 0.001, "b")])
    assert abs(r.se - 0.05) < 1e-12


def test_static_offset_is_the_mean_lap_difference() -> None:
    from ilctool.core.identification.reference_id import lap_means, static_offset

    th = np.tile(np.linspace(0, 2 * np.pi, 200, endpoint=False), 3)
    lab = np.repeat([0, 1, 2], 200)
    ref = np.column_stack([np.cos(th), np.sin(th), np.ones_like(th)])
    d_lap = np.array([[0.01, 0.0, 0.03], [0.0, -0.01, 0.02], [0.02, 0.01, 0.04]])
    meas = ref + d_lap[lab] + 0.2 * np.column_stack([np.cos(th - 0.5), np.sin(th - 0.5),
                                                     np.zeros_like(th)])
    R, P = lap_means(th, ref, lab, 2), lap_means(th, meas, lab, 2)
    np.testing.assert_allclose(P - R, d_lap, atol=1e-12)
    d, se = static_offset(R, P)
    np.testing.assert_allclose(d, d_lap.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(se, d_lap.std(axis=0, ddof=1) / np.sqrt(3), atol=1e-12)
