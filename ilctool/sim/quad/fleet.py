r"""A fleet of bundled quads of one type: seeded spread of mass, drag, thrust and lags.

Vehicles built alike differ a little: a heavier battery, a worn propeller, another radio. A
member of a fleet is the base scenario (``default``: the room's wind, the type's lags) with,
per vehicle and drawn from its seed, independent relative deviations ``e ~ N(0, spread^2)``
(clipped to ``+-2 spread``) of

* the mass ``m (1 + e_m)`` and the rotors' thrust ``T (1 + e_T)``: the mass-normalised thrust
  gain becomes ``g_T (1 + e_T) / (1 + e_m)``, kept within [:data:`MIN_THRUST_GAIN`, 1.3] (below,
  the hover needs more than the integrator may hold);
* the linear drag ``D (1 + e_D)`` (horizontal and vertical alike: the airframe);
* the attitude loop's lag ``tau (1 + e_tau)``;
* the command delay ``d (1 + e_d)``, rounded to the control period (the simulator delays by
  whole ticks).

The wind, turbulence and motion-capture noise stay those of the room (the base scenario).
Pure construction: :func:`fleet_member` returns a :class:`~ilctool.sim.quad.scenarios.QuadScenario`
to fly like any other.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ilctool.errors import ScenarioError
from ilctool.sim.disturbances import ThrustGain, Wind
from ilctool.sim.quad.params import QuadParameters
from ilctool.sim.quad.run import effective_lags
from ilctool.sim.quad.scenarios import CommandDelay, QuadScenario, TiltLag, load_quad_scenario

__all__ = ["fleet_member", "fleet", "DEFAULT_SPREAD", "MIN_THRUST_GAIN"]

#: Relative standard deviation of each parameter unless told otherwise.
DEFAULT_SPREAD = 0.1
#: Smallest thrust gain of a member (the bundled quad's integrator limit of 4 m/s^2 holds the
#: hover down to 9.81 / 13.81 = 0.71).
MIN_THRUST_GAIN = 0.75


def fleet_member(seed: int, spread: float = DEFAULT_SPREAD,
                 base: str | QuadScenario = "default",
                 params: QuadParameters | None = None) -> QuadScenario:
    """The scenario of fleet member ``seed`` (module docstring).

    Parameters
    ----------
    seed : int
        The vehicle (same seed, same vehicle).
    spread : float
        Relative standard deviation of each parameter, in [0, 0.3].
    base : str or QuadScenario
        The type and the room (a bundled name or a TOML file).
    params : QuadParameters, optional
        The controller (its nominal lag and delay when the base leaves them open).

    Raises
    ------
    ScenarioError
        A spread outside [0, 0.3].
    """
    if not (isinstance(spread, int | float) and 0.0 <= float(spread) <= 0.3):
        raise ScenarioError(f"fleet: spread must lie in [0, 0.3], got {spread!r}")
    scen = load_quad_scenario(base)
    p = params or QuadParameters()
    rng = np.random.default_rng([int(seed), 0x51EE7])
    e_m, e_t, e_d, e_tau, e_delay = np.clip(rng.normal(0.0, float(spread), 5),
                                            -2 * spread, 2 * spread)
    tau, delay_steps = effective_lags(p, scen)
    delay_s = round(delay_steps * (1.0 + e_delay)) * p.dt_s
    wind = scen.wind
    return replace(
        scen, name=f"{scen.name}-fleet{int(seed)}",
        description=f"{scen.description}; fleet member {int(seed)} (spread {spread:g})",
        thrust=ThrustGain(min(max(scen.thrust.gain * (1.0 + e_t) / (1.0 + e_m),
                                  MIN_THRUST_GAIN), 1.3)),
        wind=Wind(velocity_m_s=wind.velocity_m_s,
                  drag_horizontal_1_s=wind.drag_horizontal_1_s * (1.0 + e_d),
                  drag_vertical_1_s=wind.drag_vertical_1_s * (1.0 + e_d)),
        tilt_lag=TiltLag(min(tau * (1.0 + e_tau), 0.5)),
        delay=CommandDelay(min(max(delay_s, 0.0), 0.5)))


def fleet(count: int, spread: float = DEFAULT_SPREAD, base: str | QuadScenario = "default",
          first_seed: int = 0) -> list[QuadScenario]:
    """Members ``first_seed .. first_seed + count - 1`` (:func:`fleet_member`)."""
    if not 1 <= int(count) <= 10_000:
        raise ScenarioError(f"fleet: count must lie in [1, 10000], got {count!r}")
    return [fleet_member(first_seed + i, spread, base) for i in range(int(count))]
