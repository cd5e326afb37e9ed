"""An approach flown along the path at another speed (the bundled quad's: it hovers on the path
and speeds up along it) is not a lap: the detected period, phase and path model are the
simulator's known ones.

The reference is the quad's setpoint (:func:`ilctool.sim.quad.schedule.schedule`), checked here
against its closed form: over the approach ``0 <= t < T_a`` the table time is
``tau = -T_a/2 + T_a (5/2 u^4 - 3 u^5 + u^6)``, ``u = t / T_a`` (the integral of the rate
``10u^3 - 15u^4 + 6u^5``), then ``tau = t - T_a``; the position is ``P(2 pi tau / T)``. So
phase 0 of the path is at ``t = T_a + k T`` and the path at phase ``theta`` is the path's own
``P(theta)``. Before the path model was fitted to the complete laps alone, the approach (on the
curve, up to 30 cm behind its phase) bent the model of the 1 m circle by 9 cm in its second
harmonic and its alignment to the nominal path was 30 ms off.
"""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.paths.circles import Track
from ilctool.core.paths.periodic import align_phase, detect_periodic
from ilctool.sim.paths import CirclePath, Figure8Path, LissajousPath
from ilctool.sim.paths import Path as SimPath
from ilctool.sim.quad.schedule import PathSource, schedule

PATHS: dict[str, SimPath] = {"circle": CirclePath(1.0), "figure8": Figure8Path(),
                             "lissajous": LissajousPath()}
LAPS = 5


def _flight(path: SimPath) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(t, reference, T, T_a) of the quad's setpoint at 1 m/s mean speed, 5 laps."""
    period = path.period_for_speed(1.0)
    s = schedule(PathSource(path, period), LAPS, dt_s=0.01)
    u = np.clip(s.t_s / s.approach_s, 0.0, 1.0)
    tau = np.where(s.t_s < s.approach_s,
                   s.approach_s * (-0.5 + 2.5 * u**4 - 3 * u**5 + u**6), s.t_s - s.approach_s)
    np.testing.assert_allclose(s.tau_s, tau, atol=1e-12)  # the closed form above
    np.testing.assert_allclose(s.position, path.position(2 * np.pi * tau / period), atol=1e-12)
    return s.t_s, s.position, period, s.approach_s


@pytest.mark.parametrize("name", list(PATHS))
def test_an_approach_along_the_path_is_not_a_lap(name: str) -> None:
    path = PATHS[name]
    t, ref, period, t_a = _flight(path)
    p = detect_periodic(Track("reference", t, ref))
    # measured: 1.5e-6 / 1.3e-6 / 3.5e-7 (5.4e-5 / 3.5e-5 / 7.1e-6 before)
    assert p.period_s == pytest.approx(period, rel=1e-5)
    assert p.laps == LAPS
    # the path begins where the approach is on the path at its phase, late in the approach
    # (measured 0.44, 0.38, 0.46 s before phase 0; 1.67, 1.63, 1.90 s before)
    assert t_a - 0.6 < p.t_start < t_a
    # the model is the path's closed form at the phase 2 pi (t - t0)/T: measured 0.28 / 0.17 /
    # 0.09 mm (1.1 m / 0.53 m / 0.09 m before)
    th = 2 * np.pi * np.arange(720) / 720
    truth = path.position(th + 2 * np.pi * (p.t0_s - t_a) / period)
    assert np.max(np.linalg.norm(p.model.evaluate(th) - truth, axis=1)) < 5e-4
    # aligned to the nominal path (the path itself), phase 0 is the simulator's: measured
    # 0.03 / 0.02 / 0.01 ms (30 ms / 8 ms / 0.8 ms before)
    aligned = align_phase(p, path.position)
    offset = (aligned.t0_s - t_a + period / 2) % period - period / 2
    assert abs(offset) < 5e-4
    assert aligned.alignment_rms is not None and aligned.alignment_rms < 1e-3


@pytest.mark.parametrize("name", list(PATHS))
def test_the_model_is_the_least_squares_series_of_the_complete_laps(name: str) -> None:
    t, ref, _, _ = _flight(PATHS[name])
    p = detect_periodic(Track("reference", t, ref))
    sel = (t >= p.bounds[0] - 1e-9) & (t < p.bounds[-1] - 1e-9)
    th = 2 * np.pi * (t[sel] - p.t0_s) / p.period_s
    k = np.arange(1, p.model.order + 1)
    X = np.column_stack([np.ones(th.size), np.cos(np.outer(th, k)), np.sin(np.outer(th, k))])
    coef, *_ = np.linalg.lstsq(X, ref[sel], rcond=None)
    n = p.model.order
    np.testing.assert_allclose(p.model.a0, coef[0], atol=1e-9)
    np.testing.assert_allclose(p.model.a, coef[1:n + 1], atol=1e-9)
    np.testing.assert_allclose(p.model.b, coef[n + 1:], atol=1e-9)
    rms = np.sqrt(np.mean(np.sum((ref[sel] - X @ coef) ** 2, axis=1)))
    assert p.residual_rms == pytest.approx(rms, rel=1e-6)
