"""Fleet members of the bundled quad: seeded, of one type, with the spread asked for."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.errors import ScenarioError
from ilctool.sim.quad.fleet import MIN_THRUST_GAIN, fleet, fleet_member
from ilctool.sim.quad.linear import frequency_response
from ilctool.sim.quad.scenarios import load_quad_scenario


def test_same_seed_same_vehicle_and_zero_spread_is_the_type():
    assert fleet_member(3) == fleet_member(3)
    assert fleet_member(3) != fleet_member(4)
    base = load_quad_scenario("default")
    same = fleet_member(7, spread=0.0)
    assert same.thrust == base.thrust and same.wind == base.wind
    assert same.tilt_lag.time_constant_s == pytest.approx(base.tilt_lag.time_constant_s)
    assert same.delay.command_s == pytest.approx(base.delay.command_s)
    # the room is shared: wind velocity, turbulence and noise are the base scenario's
    assert same.noise == base.noise and same.turbulence == base.turbulence


def test_spread_of_the_parameters():
    base = load_quad_scenario("default")
    members = fleet(200, spread=0.1)
    gain = np.array([m.thrust.gain for m in members]) / base.thrust.gain
    drag = np.array([m.wind.drag_horizontal_1_s for m in members]) / base.wind.drag_horizontal_1_s
    tau = np.array([m.tilt_lag.time_constant_s for m in members]) / base.tilt_lag.time_constant_s
    # thrust over mass: two 10 % factors, about 14 % together; drag and lag 10 % each
    assert 0.11 < np.std(gain) < 0.17 and 0.08 < np.std(drag) < 0.12
    assert 0.08 < np.std(tau) < 0.12
    assert np.all([m.thrust.gain >= MIN_THRUST_GAIN for m in members])
    delays = {round(m.delay.command_s * 100) for m in members}
    assert delays <= {2, 3, 4} and len(delays) >= 2  # whole control periods
    assert all(m.wind.velocity_m_s == base.wind.velocity_m_s for m in members)
    # members of one type: their closed loops differ a little at the path's frequency
    G = np.array([frequency_response([1.0], scenario=m)[0, 0] for m in members[:10]])
    assert 1e-3 < np.std(np.abs(G)) < 0.1


def test_bad_spread_is_refused():
    with pytest.raises(ScenarioError, match="spread"):
        fleet_member(0, spread=0.5)
    with pytest.raises(ScenarioError, match="count"):
        fleet(0)
