"""The closed-loop simulation: accuracy, determinism, crashes, and corrections vs the model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ilctool.core.harmonic import dc_matrix, harmonic_matrix
from ilctool.core.types import Corrections
from ilctool.errors import CrashError, MismatchError, SimulationError
from ilctool.rig import physics as ph
from ilctool.rig.parameters import INPUT_NAMES, RigParameters
from ilctool.sim.rig.run import SimConfig, rotating_error, simulate
from ilctool.sim.scenarios import Scenario, load_scenario, scenario_from_mapping

PARAMS = RigParameters()


def corrections(r0=(0.0, 0.0, 0.0, 0.0), r1=None, s1=None, *, iteration=1, omega=None):
    order = 0 if r1 is None and s1 is None else 1
    z = np.zeros((order, 4))
    return Corrections(iteration=iteration, order=order,
                       omega=PARAMS.omega if omega is None else omega, inputs=INPUT_NAMES,
                       r0=np.array(r0), r=z if r1 is None else [r1],
                       s=z if s1 is None else [s1])


@pytest.fixture(scope="module")
def none_flight():
    return simulate(SimConfig(scenario="none", circles=6))


def test_result_layout(none_flight):
    r = none_flight
    n = len(r.t_s)
    assert n == 4 * len(r.t_control_s) + 1
    assert r.state.shape == (n, 16) and r.error.shape == (n, 13)
    assert r.pose_measured.shape == (n, 6) and r.pendulum_measured.shape == (n, 3)
    assert r.command.shape == r.correction.shape == (len(r.t_control_s), 4)
    assert r.estimate.shape == (len(r.t_control_s), 13)
    np.testing.assert_allclose(np.diff(r.t_s), 0.005)
    np.testing.assert_allclose(r.t_control_s - r.t_publish_s, 0.02)
    assert r.duration_s == pytest.approx(6 * PARAMS.period_s, abs=0.02)
    # starts exactly on the nominal circle at theta = 0
    np.testing.assert_allclose(r.state[0], ph.nominal_plant_state(PARAMS, 0.0), atol=1e-12)
    assert not r.state.flags.writeable


def test_without_disturbance_the_error_is_the_constant_rate_lag_offset(none_flight):
    """No disturbance, no noise: the flight settles to a constant rotating-frame offset of 3 cm.

    It comes from the 20 ms lag of the on-board rate loop, which the controller's model lacks
    (the nominal body rates turn with the circle, so the lagging rates leave the thrust
    direction behind by tau * |omega_body| = 2 deg). The next test shows it vanishes with the lag.
    """
    r = none_flight
    w = r.window(2)
    e = r.error[w, :3]
    assert np.abs(e.mean(axis=0)).max() < 0.035
    assert np.abs(e - e.mean(axis=0)).max() < 2e-3  # constant in the rotating frame
    assert 0.02 < r.peak_horizontal_m(2) < 0.035


def test_with_a_fast_rate_loop_the_vehicle_stays_on_the_circle():
    params = RigParameters(rate_time_constant_s=0.001)
    r = simulate(SimConfig(scenario="none", circles=3, params=params, integration_hz=2000))
    assert r.peak_horizontal_m() < 2e-3 and r.peak_height_m() < 1e-3


@pytest.mark.parametrize("hz, tol", [(None, 2e-5), (100, 2e-5), (200, 2e-6)])
def test_integration_accuracy_against_2_khz(hz, tol):
    cfg = SimConfig(scenario="paper", circles=2)
    ref = simulate(dataclasses.replace(cfg, integration_hz=2000))
    r = simulate(dataclasses.replace(cfg, integration_hz=hz))
    assert np.abs(r.error[:, :3] - ref.error[:, :3]).max() < tol
    # the odd samples at 100 Hz come from the dense output: as accurate as the others
    odd = np.abs(r.state[1::2, :9] - ref.state[1::2, :9]).max()
    even = np.abs(r.state[::2, :9] - ref.state[::2, :9]).max()
    assert odd < 3 * even + 1e-9


def test_integration_rate_follows_the_rate_lag():
    fast = scenario_from_mapping({"rate_lag": {"time_constant_s": 0.004}}, name="fast")
    r = simulate(SimConfig(scenario=fast, circles=1))  # auto: 400 Hz (step <= tau / 2)
    ref = simulate(SimConfig(scenario=fast, circles=1, integration_hz=2000))
    assert np.abs(r.error[:, :3] - ref.error[:, :3]).max() < 1e-5
    with pytest.raises(SimulationError, match="too low for the 4 ms rate lag"):
        simulate(SimConfig(scenario=fast, circles=1, integration_hz=100))


def test_rotating_error_matches_physics(none_flight):
    r = none_flight
    for i in (0, 100, 777, len(r.t_s) - 1):
        ref = ph.inertial_to_rotating(r.state[i], r.theta[i], PARAMS) - r.nominal.x_bar
        np.testing.assert_allclose(r.error[i], ref, atol=1e-12)
    np.testing.assert_allclose(rotating_error(r.state[:5], r.theta[:5], PARAMS, r.nominal),
                               r.error[:5])


def test_same_seed_same_flight_different_seed_different_noise():
    cfg = SimConfig(scenario="noise-only", circles=3, seed=5)
    a, b = simulate(cfg), simulate(cfg)
    for name in ("state", "pose_measured", "pendulum_measured", "command", "estimate"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = simulate(dataclasses.replace(cfg, seed=6))
    assert not np.array_equal(a.pose_measured, c.pose_measured)
    # only the noise differs: the flown paths agree to centimetres, the repeatable part to mm
    assert np.abs(a.error[:, :3] - c.error[:, :3]).max() < 0.05
    assert abs(a.error[:, :3].mean() - c.error[:, :3].mean()) < 5e-3


def test_measurement_noise_has_the_scenario_level():
    r = simulate(SimConfig(scenario="noise-only", circles=2))
    noise = r.pose_measured[:, :3] - r.state[:, :3]
    np.testing.assert_allclose(noise.std(axis=0), load_scenario("noise-only").noise.position_m,
                               rtol=0.1)


def test_mocap_offset_is_invisible_to_the_controller_but_moves_the_truth():
    scen = Scenario(name="offset", mocap=dataclasses.replace(load_scenario("none").mocap,
                                                             offset_m=(0.1, 0.0, 0.05)))
    r = simulate(SimConfig(scenario=scen, circles=5))
    w = r.window(3)
    none = simulate(SimConfig(scenario="none", circles=5))
    np.testing.assert_allclose(r.measured_error()[w], none.measured_error()[w], atol=2e-3)
    # truth: the circle flown is shifted by -offset (a harmonic-1 error in the rotating frame)
    dx = r.state[w, 0] - none.state[w, 0]
    dz = r.state[w, 2] - none.state[w, 2]
    assert abs(dx.mean() + 0.1) < 5e-3 and abs(dz.mean() + 0.05) < 2e-3


def test_huge_wind_crashes_with_time_and_reason():
    storm = scenario_from_mapping({"wind": {"velocity_m_s": [12.0, 0.0, 0.0],
                                            "drag_horizontal_1_s": 0.5}}, name="storm")
    with pytest.raises(CrashError, match=r"(pendulum fell at t=\d+\.\d\d s \(\d+ deg\))|"
                                         r"(vehicle diverged at t=\d+\.\d\d s)"):
        simulate(SimConfig(scenario=storm, circles=4))


def test_pendulum_fall_is_reported_in_degrees():
    # a rate loop five times slower than the controller can live with: the balance goes unstable
    wrong = scenario_from_mapping({"rate_lag": {"time_constant_s": 0.1}}, name="sluggish")
    with pytest.raises(CrashError, match=r"pendulum fell at t=\d+\.\d\d s \((5\d|[6-9]\d) deg\)"):
        simulate(SimConfig(scenario=wrong, circles=4))
    # the message carries the time: the crash happens within the flight, after the start
    with pytest.raises(CrashError) as err:
        simulate(SimConfig(scenario=wrong, circles=4))
    t = float(str(err.value).split("t=")[1].split(" s")[0])
    assert 0.1 < t < 4 * PARAMS.period_s


def test_constant_correction_moves_the_circle_as_j0_predicts(none_flight):
    """+0.2 m/s^2 on the thrust channel: steady-state delta y = J_0 r0 (J_0 = -C A_cl^-1 B)."""
    r0 = np.array([0.2, 0.0, 0.0, 0.0])
    shifted = simulate(SimConfig(scenario="none", circles=6, corrections=corrections(r0)))
    w = none_flight.window(3)
    delta = (shifted.error[w, :3] - none_flight.error[w, :3]).mean(axis=0)
    m = none_flight.model
    J0 = -m.C @ np.linalg.solve(m.A_cl, m.B)
    np.testing.assert_allclose(J0, dc_matrix(m), rtol=1e-9, atol=1e-12)
    predicted = J0 @ r0
    assert np.linalg.norm(delta - predicted) < 0.03 * np.linalg.norm(predicted)
    np.testing.assert_allclose(shifted.correction, np.tile(r0, (len(shifted.correction), 1)))
    assert (shifted.iteration == 1).all()


def test_harmonic_correction_moves_the_error_as_j1_predicts(none_flight):
    r1 = np.array([0.3, 0.0, 0.0, 0.0])
    s1 = np.array([0.0, 0.0, 0.03, 0.0])
    flown = simulate(SimConfig(scenario="none", circles=6,
                               corrections=corrections(r1=r1, s1=s1)))
    w = none_flight.window(3)
    th = none_flight.theta[w]
    D = np.column_stack((np.ones_like(th), np.cos(th), np.sin(th)))
    c, *_ = np.linalg.lstsq(D, flown.error[w, :3] - none_flight.error[w, :3], rcond=None)
    measured = np.concatenate((c[1], c[2]))          # [a_1; b_1]
    predicted = harmonic_matrix(none_flight.model, 1) @ np.concatenate((s1, r1))
    assert np.linalg.norm(measured - predicted) < 0.1 * np.linalg.norm(predicted)
    # the applied correction is v_hat at the middle of each hold interval
    mid = flown.theta_control + 0.5 * 0.02 * PARAMS.omega
    np.testing.assert_allclose(flown.correction[:, 0], 0.3 * np.cos(mid), atol=1e-12)
    np.testing.assert_allclose(flown.correction[:, 2], 0.03 * np.sin(mid), atol=1e-12)


def test_schedule_switches_at_circle_boundaries():
    c1, c2 = corrections((0.1, 0, 0, 0), iteration=1), corrections((0.2, 0, 0, 0), iteration=2)
    r = simulate(SimConfig(scenario="none", circles=4, corrections=[(0, c1), (2, c2)]))
    boundary = 2 * PARAMS.period_s
    before = r.t_control_s < boundary - 0.02  # hold intervals starting before the boundary
    after = r.t_control_s >= boundary
    assert set(r.iteration[before]) == {1} and set(r.iteration[after]) == {2}
    np.testing.assert_allclose(r.correction[after, 0], 0.2)
    # a schedule starting later begins with no correction (iteration 0)
    late = simulate(SimConfig(scenario="none", circles=2, corrections=[(1, c1)]))
    assert late.iteration[0] == 0 and late.iteration[-1] == 1


def test_mismatched_corrections_are_rejected():
    with pytest.raises(MismatchError, match="omega"):
        simulate(SimConfig(scenario="none", circles=1, corrections=corrections(omega=3.0)))
    bad = Corrections(iteration=1, order=0, omega=PARAMS.omega, inputs=("a", "b", "c", "d"),
                      r0=np.zeros(4), r=np.zeros((0, 4)), s=np.zeros((0, 4)))
    with pytest.raises(MismatchError, match="inputs"):
        simulate(SimConfig(scenario="none", circles=1, corrections=bad))
    with pytest.raises(SimulationError, match="start circles must increase"):
        simulate(SimConfig(scenario="none", circles=1,
                           corrections=[(2, corrections()), (1, corrections())]))


@pytest.mark.parametrize("kw, match", [
    ({"circles": 0.0}, "circles must be positive"),
    ({"run_in_circles": -1.0}, "run_in_circles"),
    ({"integration_hz": 150}, "100 or a multiple of 200"),
    ({"latency_measurement_s": 0.007}, "multiple of 5 ms"),
    ({"latency_command_s": 0.0}, "at least one control period"),
    ({"circles": float("nan")}, "circles must be positive"),
    ({"run_in_circles": float("nan")}, "run_in_circles"),
    ({"integration_hz": 400.0}, "100 or a multiple of 200"),
    ({"latency_measurement_s": float("inf")}, "must be finite"),
])
def test_bad_configuration(kw, match):
    with pytest.raises(SimulationError, match=match):
        simulate(SimConfig(scenario="none", **kw))


def test_run_in_removes_the_start_transient():
    cold = simulate(SimConfig(scenario="paper", circles=2, seed=1))
    warm = simulate(SimConfig(scenario="paper", circles=2, seed=1, run_in_circles=3))
    assert warm.t_s[0] == 0.0 and warm.theta[0] == 0.0
    steady = simulate(SimConfig(scenario="paper", circles=5, seed=1)).peak_horizontal_m(3)
    assert cold.peak_horizontal_m() > warm.peak_horizontal_m()
    assert warm.peak_horizontal_m() == pytest.approx(steady, rel=0.1)


def test_radius_and_rate_come_from_the_parameters():
    params = RigParameters(radius_m=0.4, omega_rad_s=3.5)
    r = simulate(SimConfig(scenario="none", circles=2, params=params))
    np.testing.assert_allclose(np.hypot(r.reference[:, 0], r.reference[:, 1]), 0.4)
    np.testing.assert_allclose(r.theta, 3.5 * r.t_s)
    assert r.model.omega == 3.5 and r.peak_horizontal_m(1) < 0.05


def test_progress_adds_up_to_the_control_periods():
    from ilctool.sim.rig.run import control_periods

    cfg = SimConfig(scenario="none", circles=2.3, run_in_circles=0.5)
    ticks: list[int] = []
    r = simulate(cfg, progress=ticks.append)
    assert sum(ticks) == control_periods(cfg) == len(r.t_control_s) + round(
        0.5 * PARAMS.period_s * 50 + 0.5)
    assert r.duration_s >= 2.3 * PARAMS.period_s


def test_model_for_another_circle_is_rejected(none_flight):
    with pytest.raises(MismatchError, match="controller model is for omega"):
        simulate(SimConfig(scenario="none", circles=1, model=none_flight.model,
                           params=RigParameters(omega_rad_s=3.9)))
