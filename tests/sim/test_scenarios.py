"""Scenario loading and the calibration of the bundled scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilctool.core.harmonic import dc_matrix, harmonic_matrix
from ilctool.core.types import Corrections
from ilctool.errors import ScenarioError
from ilctool.rig.parameters import INPUT_NAMES
from ilctool.sim.rig.run import SimConfig, simulate
from ilctool.sim.scenarios import (
    BUILTIN_SCENARIOS,
    Scenario,
    load_scenario,
    scenario_from_mapping,
    scenario_names,
)


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtin_scenarios_load(name):
    s = load_scenario(name)
    assert s.name == name and s.source == f"builtin:{name}" and s.description
    assert isinstance(s.as_dict(), dict)


def test_builtin_kinds():
    assert scenario_names() == ("none", "noise-only", "paper")
    none, noise, paper = (load_scenario(n) for n in BUILTIN_SCENARIOS)
    assert not none.repeatable and not none.random
    assert not noise.repeatable and noise.random
    assert paper.repeatable and paper.random


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="unknown scenario 'windy'; known: none, noise-only, "
                                            "paper"):
        load_scenario("windy")


def test_scenario_passes_through():
    s = Scenario(name="x")
    assert load_scenario(s) is s


def test_user_toml_file(tmp_path):
    p = tmp_path / "gusty.toml"
    p.write_text('description = "test"\n[wind]\nvelocity_m_s = [1, 2, 0]\n'
                 'drag_horizontal_1_s = 0.3\n[mocap]\ntilt_deg = [1.0, 0]\n'
                 '[noise]\nattitude_deg = 0.5\n', encoding="utf-8")
    s = load_scenario(str(p))
    assert s.name == "gusty" and s.source == str(p)
    assert s.wind.velocity_m_s == (1.0, 2.0, 0.0) and s.wind.drag_horizontal_1_s == 0.3
    assert s.mocap.tilt_rad == pytest.approx((math.radians(1.0), 0.0))
    assert s.noise.attitude_rad == pytest.approx(math.radians(0.5))
    assert load_scenario(p).wind == s.wind  # a Path works too


@pytest.mark.parametrize("text, match", [
    ("[wnd]\nx = 1\n", "unknown entry 'wnd'"),
    ("[wind]\nspeed = 1\n", "unknown key 'speed' in \\[wind\\]"),
    ("[thrust]\ngain = -1\n", "thrust.gain must be positive"),
    ("[mocap]\ntilt_deg = [1, 0]\ntilt_rad = [0, 0]\n", "either tilt_deg or tilt_rad"),
    ("[noise]\nattitude_deg = 'a'\n", "must be a number"),
    ("wind = 3\n", "\\[wind\\] must be a table"),
    ("name = 5\n", "name must be a non-empty string"),
    ("[wind\n", "not valid TOML"),
])
def test_bad_toml_files(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError, match=match) as err:
        load_scenario(p)
    assert "bad.toml" in str(err.value)


def test_missing_toml_file(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "nope.toml")


def test_mapping_round_trip():
    paper = load_scenario("paper")
    d = paper.as_dict()
    d["mocap"]["tilt_rad"] = list(d["mocap"]["tilt_rad"])
    again = scenario_from_mapping({k: v for k, v in d.items()
                                   if k not in ("pendulum", "rate_lag")} | {
        "pendulum": {"length_m": paper.pendulum.length_m},
        "rate_lag": {"time_constant_s": paper.rate_lag.time_constant_s}})
    for part in ("thrust", "wind", "mocap", "pendulum", "rate_lag", "noise", "turbulence"):
        assert getattr(again, part) == getattr(paper, part)


@pytest.fixture(scope="module")
def paper_flight():
    return simulate(SimConfig(scenario="paper", circles=8))


def test_paper_scenario_error_magnitudes(paper_flight):
    """Calibration stated in paper.toml: several decimetres before learning, pendulum up."""
    r = paper_flight
    e = r.measured_error()
    steady = r.window(2)
    peak_h = np.hypot(e[steady, 0], e[steady, 1]).max()
    peak_w = np.abs(e[steady, 2]).max()
    assert 0.35 < peak_h < 0.55, peak_h
    assert 0.28 < peak_w < 0.46, peak_w
    # start transient: larger, still bounded
    assert r.peak_horizontal_m() < 0.65 and r.peak_height_m() < 0.55
    assert r.peak_tilt_deg() < 25.0  # cup limit 50 deg


def test_paper_error_is_mostly_harmonics_0_and_1(paper_flight):
    r = paper_flight
    w = r.window(2)
    th = r.theta[w]
    e = r.measured_error()[w]
    D = np.column_stack((np.ones_like(th), np.cos(th), np.sin(th)))
    coef, *_ = np.linalg.lstsq(D, e, rcond=None)
    residual = e - D @ coef
    assert np.hypot(coef[1], coef[2]).max() > 0.2          # a large error at Omega ...
    assert np.abs(coef[0]).max() > 0.03                    # ... and a mean offset
    assert np.abs(residual).max() < 0.2 * np.abs(e).max()  # little else


def test_noise_only_repeats_nothing():
    r = simulate(SimConfig(scenario="noise-only", circles=6))
    none = simulate(SimConfig(scenario="none", circles=6))
    w = r.window(2)
    diff = r.error[w, :3] - none.error[w, :3]
    assert np.sqrt((diff**2).mean()) < 0.02
    th = r.theta[w]
    D = np.column_stack((np.ones_like(th), np.cos(th), np.sin(th)))
    coef, *_ = np.linalg.lstsq(D, diff, rcond=None)
    assert np.abs(coef).max() < 0.01  # the noise averages out over circles


def test_paper_scenario_is_learnable_by_the_13_state_model():
    """Paper's scheme (N = 1, gamma 0.3, 3 of 5 circles): >= 5x lower peak in 10 iterations."""
    base = simulate(SimConfig(scenario="none", circles=0.5))
    model = base.model
    J0, J1 = dc_matrix(model), harmonic_matrix(model, 1)
    r0, r1, s1 = np.zeros(4), np.zeros(4), np.zeros(4)
    peaks = []
    for i in range(11):
        corr = Corrections(iteration=i, order=1, omega=model.omega, inputs=INPUT_NAMES, r0=r0,
                           r=[r1], s=[s1])
        res = simulate(SimConfig(scenario="paper", circles=5, corrections=corr, seed=i))
        w = res.window(2)
        th, e = res.theta[w], res.measured_error()[w]
        D = np.column_stack((np.ones_like(th), np.cos(th), np.sin(th)))
        c, *_ = np.linalg.lstsq(D, e, rcond=None)
        peaks.append((np.hypot(e[:, 0], e[:, 1]).max(), np.abs(e[:, 2]).max()))
        r0 = r0 - 0.3 * np.linalg.pinv(J0) @ c[0]
        sr = np.concatenate((s1, r1)) - 0.3 * np.linalg.pinv(J1) @ np.concatenate((c[1], c[2]))
        s1, r1 = sr[:4], sr[4:]
    assert peaks[10][0] < peaks[0][0] / 5.0, peaks
    assert peaks[10][1] < peaks[0][1] / 5.0, peaks
