"""Disturbance scenarios of the bundled quad, bundled as TOML files or given by the user.

The quad shares the rig's disturbance models (:mod:`ilctool.sim.disturbances`) and their TOML
tables, parsed by the rig's :func:`ilctool.sim.scenarios.scenario_from_mapping`:

* ``[thrust] gain``: the rotors deliver ``gain`` times the commanded thrust (thrust mismatch);
* ``[wind] velocity_m_s, drag_horizontal_1_s, drag_vertical_1_s``: constant wind and the linear
  drag through which it (and the vehicle's own motion) acts, ``d = D (w - v)``;
* ``[noise] position_m, attitude_deg | attitude_rad``: motion-capture noise of the pose (the
  controller flies on the noisy position);
* ``[turbulence] std_m_s2, vertical_ratio, correlation_time_s``: Gauss-Markov gusts, seeded;

plus two tables of its own (what a cascaded position controller has and the pendulum rig has
not):

* ``[tilt_lag] time_constant_s``: the attitude loop, a first-order lag from commanded to actual
  roll and pitch (default: :attr:`QuadParameters.tilt_time_constant_s`);
* ``[delay] command_s``: time from the position controller's output to its taking effect
  (radio, estimator, scheduling), a multiple of the control period (default:
  :attr:`QuadParameters.command_delay_s`).

The rig's ``[mocap]``, ``[pendulum]``, ``[rate_lag]`` tables and ``[noise] pendulum_m`` do not
apply to the quad and are errors. Bundled (``ilctool/sim/quad/scenarios/*.toml``): ``none``,
``noise-only`` and ``default`` (every disturbance).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ilctool.errors import ScenarioError
from ilctool.sim.disturbances import MeasurementNoise, ThrustGain, Turbulence, Wind
from ilctool.sim.scenarios import (
    checked_tables,
    disturbance_table,
    located,
    scenario_document,
    scenario_from_mapping,
)

__all__ = ["QuadScenario", "TiltLag", "CommandDelay", "QUAD_SCENARIOS", "load_quad_scenario",
           "quad_scenario_from_mapping"]

#: Names of the bundled quad scenarios.
QUAD_SCENARIOS: tuple[str, ...] = ("none", "noise-only", "default")

_OWN_TABLES: dict[str, tuple[str, ...]] = {"tilt_lag": ("time_constant_s",),
                                           "delay": ("command_s",)}
_RIG_ONLY = ("mocap", "pendulum", "rate_lag")
#: The tables of :meth:`QuadScenario.as_dict`, in its order.
_TABLES = ("thrust", "wind", "noise", "turbulence", "tilt_lag", "delay")


def _optional_number(value: Any, what: str, maximum: float) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"scenario: {what} must be a number, got {value!r}")
    out = float(value)
    if not (math.isfinite(out) and 0.0 <= out <= maximum):
        raise ScenarioError(f"scenario: {what} must lie in [0, {maximum:g}], got {out}")
    return out


@dataclass(frozen=True)
class TiltLag:
    r"""The attitude loop: actual roll and pitch follow the commanded ones with a lag.

    .. math:: \dot\phi = (\phi_c - \phi) / \tau, \qquad \dot\vartheta = (\vartheta_c - \vartheta)
              / \tau

    Attributes
    ----------
    time_constant_s : float or None
        ``tau``, s, in [0, 0.5] (0: instantaneous; ``None``: the vehicle's nominal).
    """

    time_constant_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_constant_s", _optional_number(
            self.time_constant_s, "tilt_lag.time_constant_s", 0.5))

    @property
    def active(self) -> bool:
        return self.time_constant_s is not None


@dataclass(frozen=True)
class CommandDelay:
    """A transport delay between the position controller's output and the vehicle.

    Attributes
    ----------
    command_s : float or None
        Delay, s, in [0, 0.5], a multiple of the control period (``None``: the vehicle's nominal).
    """

    command_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "command_s", _optional_number(
            self.command_s, "delay.command_s", 0.5))

    @property
    def active(self) -> bool:
        return self.command_s is not None


@dataclass(frozen=True)
class QuadScenario:
    """The disturbances of one flight of the quad (see the module docstring).

    Attributes
    ----------
    name, description, source : str
    thrust : ThrustGain
    wind : Wind
    noise : MeasurementNoise
        ``pendulum_m`` is always 0.
    turbulence : Turbulence
    tilt_lag : TiltLag
    delay : CommandDelay
    """

    name: str = "none"
    description: str = ""
    thrust: ThrustGain = field(default_factory=ThrustGain)
    wind: Wind = field(default_factory=Wind)
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    turbulence: Turbulence = field(default_factory=Turbulence)
    tilt_lag: TiltLag = field(default_factory=TiltLag)
    delay: CommandDelay = field(default_factory=CommandDelay)
    source: str = ""

    @property
    def repeatable(self) -> bool:
        """Whether any repeatable disturbance is active."""
        return any(d.active for d in (self.thrust, self.wind, self.tilt_lag, self.delay))

    @property
    def random(self) -> bool:
        """Whether any seeded random disturbance is active."""
        return self.noise.active or self.turbulence.active

    def as_dict(self) -> dict[str, Any]:
        """The scenario as the nested mapping of its TOML file (SI units, radians); a lag or
        delay left at the vehicle's nominal is an empty table."""
        tables = {table: disturbance_table(getattr(self, table), drop_none=True)
                  for table in _TABLES}
        del tables["noise"]["pendulum_m"]
        return {"name": self.name, "description": self.description, **tables}


def quad_scenario_from_mapping(data: Mapping[str, Any], *, name: str | None = None,
                               source: str = "") -> QuadScenario:
    """Build a :class:`QuadScenario` from the parsed contents of a scenario TOML file.

    Raises
    ------
    ScenarioError
        Unknown or rig-only table or key, bad value.
    """
    where = f"scenario {source or name or '?'}"
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: expected a table of disturbances")
    own = checked_tables(data, _OWN_TABLES, where)
    shared = {key: value for key, value in data.items() if key not in _OWN_TABLES}
    for table in _RIG_ONLY:
        if table in shared:
            raise ScenarioError(f"{where}: [{table}] applies to the pendulum rig, not the quad")
    noise = shared.get("noise")
    if isinstance(noise, Mapping) and "pendulum_m" in noise:
        raise ScenarioError(f"{where}: [noise] pendulum_m applies to the pendulum rig, not the "
                            "quad")
    base = scenario_from_mapping(shared, name=name, source=source)
    with located(where):
        tilt = TiltLag(own["tilt_lag"].get("time_constant_s"))
        delay = CommandDelay(own["delay"].get("command_s"))
    return QuadScenario(name=base.name, description=base.description, thrust=base.thrust,
                        wind=base.wind, noise=base.noise, turbulence=base.turbulence,
                        tilt_lag=tilt, delay=delay, source=source)


def load_quad_scenario(name_or_path: str | Path | QuadScenario) -> QuadScenario:
    """A bundled quad scenario by name (:data:`QUAD_SCENARIOS`) or a user's ``.toml`` file.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the known ones), unreadable or invalid file.
    """
    if isinstance(name_or_path, QuadScenario):
        return name_or_path
    data, name, source = scenario_document(name_or_path, builtins=QUAD_SCENARIOS,
                                           package="ilctool.sim.quad", kind="quad scenario",
                                           source_prefix="quad/")
    return quad_scenario_from_mapping(data, name=name, source=source)
