"""The bundled quad: its truth (linear G(jw), steady error), logs, schedule, scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.paths.nominal import NominalPath
from ilctool.errors import CrashError, ScenarioError, SimulationError
from ilctool.io.readers import open_log
from ilctool.io.setpoints import read_setpoints, setpoint_table, write_setpoints
from ilctool.sim.quad.linear import closed_loop_poles, frequency_response, steady_error
from ilctool.sim.quad.params import QuadParameters
from ilctool.sim.quad.run import QuadConfig, simulate_quad
from ilctool.sim.quad.scenarios import (
    QUAD_SCENARIOS,
    CommandDelay,
    QuadScenario,
    TiltLag,
    load_quad_scenario,
)
from ilctool.sim.quad.schedule import schedule
from ilctool.workflows.quad import fly_quad, load_setpoints, quad_config


def circle(radius: float = 1.0, period: float = 2 * math.pi, z_amp: float = 0.0) -> NominalPath:
    """Circle of ``radius`` at 1 m (counter-clockwise), optional height wave z_amp sin(2 th)."""
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    a[0, 0], b[0, 1], b[1, 2] = radius, radius, z_amp
    return NominalPath(period, [0.0, 0.0, 1.0], a, b)


def steady(result, skip_laps: float = 2.0):  # noqa: ANN001, ANN201
    m = result.lap_mask(skip_laps)
    return m, result.position[m] - result.schedule.position[m]


def test_steady_error_is_the_linear_prediction() -> None:
    path = circle(1.0, z_amp=0.2)
    result = simulate_quad(QuadConfig(path, laps=4, scenario="none"))
    m, err = steady(result)
    pred = steady_error(path).evaluate(path.phase_at(result.schedule.tau_s[m]))
    assert np.sqrt(np.mean(np.sum(pred**2, axis=1))) > 0.1  # a real error: 12 cm
    # within 2 mm (1.5 % of the error): the tilt geometry is second order in the tilt
    np.testing.assert_allclose(err, pred, atol=2e-3)
    small = circle(0.05)
    result = simulate_quad(QuadConfig(small, laps=4, scenario="none"))
    m, err = steady(result)
    pred = steady_error(small).evaluate(small.phase_at(result.schedule.tau_s[m]))
    # linear regime: 30 um of 6 mm (what is left is the slow integrator mode of the approach)
    np.testing.assert_allclose(err, pred, atol=3e-5)


@pytest.mark.parametrize("scenario", ["none", "default"])
def test_frequency_response_matches_the_flight(scenario: str) -> None:
    """Small sinusoids per axis at 3 harmonics: the measured G is the linear model's."""
    period = 4.0
    a = np.zeros((3, 3))
    b = np.zeros((3, 3))
    a[0, 0], b[1, 1], a[2, 2] = 0.03, 0.02, 0.01  # x at w, y at 2w, z at 3w
    path = NominalPath(period, [0.0, 0.0, 1.0], a, b)
    scen = load_quad_scenario(scenario)
    quiet = QuadScenario(thrust=scen.thrust, wind=scen.wind, tilt_lag=scen.tilt_lag,
                         delay=scen.delay)  # no noise, no gusts: deterministic
    result = simulate_quad(QuadConfig(path, laps=6, scenario=quiet))
    m = result.lap_mask(3.0)
    theta = path.phase_at(result.schedule.tau_s[m])
    w = 2 * math.pi / period
    g = frequency_response([w, 2 * w, 3 * w], scenario=quiet)
    for axis, k, amp, cos in ((0, 1, 0.03, True), (1, 2, 0.02, False), (2, 3, 0.01, True)):
        y = result.position[m, axis]
        basis = np.column_stack((np.ones_like(theta), np.cos(k * theta), np.sin(k * theta)))
        coef = np.linalg.lstsq(basis, y, rcond=None)[0]
        measured = coef[1] - 1j * coef[2]
        c_in = amp if cos else -1j * amp
        np.testing.assert_allclose(measured / c_in, g[k - 1, axis], rtol=0.01, atol=0.003)
    assert abs(g[0, 0]) != pytest.approx(1.0, abs=0.01)  # the loop is not perfect


def test_model_is_stable_and_unit_gain_at_zero() -> None:
    for scen in QUAD_SCENARIOS:
        assert all(np.abs(p).max() < 1.0 for p in closed_loop_poles(scenario=scen))
        np.testing.assert_allclose(frequency_response([0.0, 1e-4], scenario=scen), 1.0,
                                   atol=1e-6)
    for params in (QuadParameters.crazyflie(), QuadParameters.px4()):
        assert all(np.abs(p).max() < 1.0 for p in closed_loop_poles(params, "default"))
    slow = QuadScenario(tilt_lag=TiltLag(0.3), delay=CommandDelay(0.2))
    assert max(np.abs(p).max() for p in closed_loop_poles(QuadParameters(kv_xy=12.0), slow)) > 1


def test_unstable_loop_is_a_crash() -> None:
    slow = QuadScenario(tilt_lag=TiltLag(0.3), delay=CommandDelay(0.2))
    with pytest.raises(CrashError, match="left its setpoint"):
        simulate_quad(QuadConfig(circle(0.5), laps=20, scenario=slow,
                                 params=QuadParameters(kv_xy=12.0)))


def test_schedule_approach_is_smooth_and_loops_the_table() -> None:
    path = circle(1.0, period=5.0)
    table = setpoint_table(path, 100.0)
    s = schedule(table, 2.0, dt_s=0.01)
    assert s.approach_s == pytest.approx(2.5)
    np.testing.assert_allclose(s.velocity[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(s.acceleration[0], 0.0, atol=1e-15)
    # hover at a point on the path, half the approach before phase 0
    np.testing.assert_allclose(s.position[0], path.evaluate(path.phase_at(-1.25))[0],
                               atol=1e-9)
    # no jumps: consecutive samples differ by what the derivatives say
    dt = 0.01
    np.testing.assert_allclose(np.diff(s.position, axis=0),
                               0.5 * (s.velocity[1:] + s.velocity[:-1]) * dt, atol=2e-6)
    np.testing.assert_allclose(np.diff(s.velocity, axis=0),
                               0.5 * (s.acceleration[1:] + s.acceleration[:-1]) * dt,
                               atol=2e-5)
    # after the approach: exactly the rows of the table, looped from row 0
    k_a = 250
    loop = np.arange(len(s.t_s) - k_a)
    np.testing.assert_array_equal(s.position[k_a:], table.position[loop % len(table)])
    np.testing.assert_array_equal(s.acceleration[k_a:], table.acceleration[loop % len(table)])


def test_table_at_another_rate_is_interpolated_to_the_path() -> None:
    path = circle(1.0, period=5.0, z_amp=0.1)
    coarse = setpoint_table(path, 20.0)
    s = schedule(coarse, 1.0, dt_s=0.01)
    exact = path.state(s.tau_s)
    for got, want, tol in zip((s.position, s.velocity, s.acceleration), exact,
                              (2e-7, 2e-5, 2e-3), strict=True):
        rate = np.ones((len(s.t_s), 1))
        sel = s.tau_s >= 0
        np.testing.assert_allclose(got[sel], (want * rate)[sel], atol=tol)


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2", "rosbag2-mcap", "rosbag1"])
def test_flies_an_exported_table_and_logs_it(tmp_path: Path, fmt: str) -> None:
    path = circle(0.8, period=3.0).shaped([0.01, 0.0, -0.02], [[0.0, 0.03, 0.0]],
                                          [[0.02, 0.0, 0.0]])
    write_setpoints(tmp_path / "path1.csv", path)
    table, sha = load_setpoints(tmp_path / "path1.csv")
    config = quad_config(table, laps=2, scenario="default", seed=3, iteration=4,
                         setpoints_sha256=sha)
    name = {"mcap": "f.mcap", "rosbag1": "f.bag"}.get(fmt, "f")
    flight = fly_quad(config, tmp_path / name, fmt=fmt)
    assert flight.log is not None and flight.fmt == fmt
    with open_log(flight.log) as log:
        ref = log.read("/cf1/cmd_full_state")
        pose = log.read("/cf1/pose")
        meta = log.metadata()
    assert meta["ilctool.path"]["period_s"] == "3.0"
    assert meta["ilctool.run"]["setpoints_sha256"] == sha
    assert meta["ilctool.run"]["iteration"] == "4" and meta["ilctool.run"]["vehicle"] == "quad"
    phase0 = float(meta["ilctool.path"]["phase0_s"])
    t = (ref.t_ns - ref.t_ns[0]) * 1e-9
    laps = t >= phase0 - 1e-9
    rows = np.arange(int(laps.sum())) % len(table)
    # the logged reference is the table, row 0 at phase 0, looped
    np.testing.assert_allclose(ref.values[laps][:, :3], table.position[rows], atol=1e-12)
    np.testing.assert_allclose(ref.values[laps][:, 7:10], table.velocity[rows], atol=1e-12)
    np.testing.assert_allclose(ref.values[laps][:, 13:16], table.acceleration[rows],
                               atol=1e-12)
    np.testing.assert_array_equal(pose.t_ns, ref.t_ns)
    np.testing.assert_allclose(pose.values[:, :3], flight.result.position_measured,
                               atol=1e-12)
    assert read_setpoints(tmp_path / "path1.csv").period_s == pytest.approx(3.0)


def test_ilctool_topics_and_reproducibility(tmp_path: Path) -> None:
    path = circle(0.5, period=3.0)
    cfg = QuadConfig(path, laps=1, scenario="noise-only", seed=5)
    a = fly_quad(cfg, tmp_path / "a.mcap", topics="ilctool")
    b = fly_quad(cfg)
    c = fly_quad(QuadConfig(path, laps=1, scenario="noise-only", seed=6))
    np.testing.assert_array_equal(a.result.position_measured, b.result.position_measured)
    assert not np.array_equal(a.result.position_measured, c.result.position_measured)
    assert b.log is None
    assert a.log is not None
    with open_log(a.log) as log:
        assert {"/vehicle/pose", "/vehicle/reference"} <= {t.topic for t in log.topics()}
    with pytest.raises(SimulationError, match="topic set"):
        fly_quad(cfg, topics="px4")


def test_disturbances_add_error_and_noise_only_adds_little() -> None:
    path = circle(1.0)
    rms = {s: simulate_quad(QuadConfig(path, laps=3, scenario=s)).rms_error_m(1.0)
           for s in QUAD_SCENARIOS}
    assert rms["default"] > rms["none"] + 0.01
    assert abs(rms["noise-only"] - rms["none"]) < 0.005


def test_scenarios(tmp_path: Path) -> None:
    scen = load_quad_scenario("default")
    assert scen.repeatable and scen.random and scen.source == "builtin:quad/default"
    assert scen.tilt_lag.time_constant_s == 0.08 and scen.delay.command_s == 0.03
    assert scen.thrust.gain == 0.95 and scen.noise.position_m == 0.0005
    assert not load_quad_scenario("none").repeatable
    f = tmp_path / "gusty.toml"
    f.write_text('[wind]\nvelocity_m_s = [2.0, 0.0, 0.0]\ndrag_horizontal_1_s = 0.3\n'
                 '[tilt_lag]\ntime_constant_s = 0.1\n')
    user = load_quad_scenario(str(f))
    assert user.name == "gusty" and user.wind.velocity_m_s == (2.0, 0.0, 0.0)
    assert user.as_dict()["tilt_lag"] == {"time_constant_s": 0.1}
    for text, match in [("[pendulum]\nlength_m = 0.6\n", "pendulum rig"),
                        ("[noise]\npendulum_m = 0.001\n", "pendulum rig"),
                        ("[delay]\nseconds = 0.1\n", "unknown key"),
                        ("[tilt_lag]\ntime_constant_s = 2.0\n", r"\[0, 0.5\]"),
                        ("[wind]\nspeed = 1\n", "unknown key"),
                        ("[delay]\ncommand_s = true\n", "number")]:
        f.write_text(text)
        with pytest.raises(ScenarioError, match=match):
            load_quad_scenario(str(f))
    with pytest.raises(ScenarioError, match="known: none, noise-only, default"):
        load_quad_scenario("paper")
    odd = QuadScenario(delay=CommandDelay(0.015))
    with pytest.raises(SimulationError, match="multiple of the control period"):
        simulate_quad(QuadConfig(circle(), laps=1, scenario=odd))


@pytest.mark.parametrize(("scenario", "before", "after"), [("none", 0.09, 0.001),
                                                            ("default", 0.1, 0.01)])
def test_inverting_the_true_response_removes_the_error(scenario: str, before: float,
                                                       after: float) -> None:
    """Offsets c_k (G_k^-1 - 1) p_k exported as a table: the flight follows the nominal path."""
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0], b[1, 1], a[0, 2] = 1.3, 0.4, 0.1
    nominal = NominalPath(8.0, [0.0, 0.0, 1.0], a, b)
    g = frequency_response(np.arange(1, 3) * nominal.omega, scenario=scenario)
    c = (nominal.a - 1j * nominal.b) * (1.0 / g - 1.0)
    shaped = nominal.shaped(np.zeros(3), c.real, -c.imag)
    rms = []
    for flown in (nominal, shaped):
        result = simulate_quad(QuadConfig(setpoint_table(flown), laps=4, scenario=scenario))
        m = result.lap_mask(2.0)
        err = result.position_measured[m] - nominal.evaluate(
            nominal.phase_at(result.schedule.tau_s[m]))
        rms.append(float(np.sqrt(np.mean(np.sum(err**2, axis=1)))))
    assert rms[0] > before and rms[1] < after  # measured: 11 cm -> 0.2 mm; 12 cm -> 7 mm


def test_fit_of_a_quad_circle_log_is_the_true_response(tmp_path: Path) -> None:
    """The rig's pipeline reads the quad's log (crazyswarm2 topics): the rotating-frame error
    of a circle of radius R at w is (G(jw) - 1) R, u + j v, of the linear truth."""
    from ilctool.workflows.fit import fit_log

    path = circle(1.0)
    write_setpoints(tmp_path / "circle.csv", path)
    table, sha = load_setpoints(tmp_path / "circle.csv")
    flight = fly_quad(quad_config(table, laps=5, scenario="none", setpoints_sha256=sha),
                      tmp_path / "circle.mcap")
    assert flight.log is not None
    fit = fit_log(flight.log)
    g = frequency_response([1.0], scenario="none")[0, 0]
    assert abs(g - 1.0) > 0.1  # 12 cm of error on the 1 m circle
    np.testing.assert_allclose(fit.a0[:2], [(g - 1.0).real, (g - 1.0).imag], atol=1e-4)
    assert abs(fit.a0[2]) < 1e-5
