"""Named disturbance scenarios of the simulator, bundled as TOML files or given by the user.

A scenario bundles the disturbances of :mod:`ilctool.sim.disturbances`. Three ship with ilctool
(``ilctool/sim/scenarios/*.toml``): ``none`` (the controller's model is exact, no noise),
``noise-only`` (motion-capture noise and light turbulence, nothing repeatable) and ``paper``
(calibrated to the paper's errors before learning). A user's scenario is a TOML file of the same
layout::

    name = "gusty"
    description = "strong wind from the west"

    [thrust]
    gain = 0.97                      # actual / commanded thrust

    [wind]
    velocity_m_s = [2.0, 0.0, 0.0]
    drag_horizontal_1_s = 0.3        # linear drag, 1/s
    drag_vertical_1_s = 0.1

    [mocap]
    offset_m = [0.0, 0.0, 0.0]
    tilt_deg = [0.0, 0.0]            # about x, then y (or tilt_rad)

    [pendulum]
    length_m = 0.60                  # the real pendulum; the controller assumes the rig's L

    [rate_lag]
    time_constant_s = 0.03           # the real rate loop

    [noise]
    position_m = 0.0005
    attitude_deg = 0.2               # (or attitude_rad)
    pendulum_m = 0.001

    [turbulence]
    std_m_s2 = 0.05
    vertical_ratio = 0.5
    correlation_time_s = 0.5

Every table and key is optional; an unknown one is an error (so a typo cannot silently disable a
disturbance).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from ilctool.errors import ScenarioError
from ilctool.io.safe_load import MAX_TOML_BYTES, loads_toml, read_bounded
from ilctool.sim.disturbances import (
    MeasurementNoise,
    MocapFrame,
    PendulumMismatch,
    RateLag,
    ThrustGain,
    Turbulence,
    Wind,
)

__all__ = ["Scenario", "BUILTIN_SCENARIOS", "scenario_names", "load_scenario",
           "scenario_document", "scenario_from_mapping", "checked_tables", "disturbance_table",
           "located"]

#: Names of the bundled scenarios (files ``ilctool/sim/scenarios/<name>.toml``).
BUILTIN_SCENARIOS: tuple[str, ...] = ("none", "noise-only", "paper")


@dataclass(frozen=True)
class Scenario:
    """The disturbances of one simulated flight.

    Attributes
    ----------
    name : str
        Scenario name (written to the log's ``ilctool.run`` metadata).
    description : str
        One line for humans.
    thrust, wind, mocap, pendulum, rate_lag : repeatable disturbances
    noise, turbulence : non-repeatable disturbances
    source : str
        Where it was loaded from (``builtin:<name>`` or a file path).
    """

    name: str = "none"
    description: str = ""
    thrust: ThrustGain = field(default_factory=ThrustGain)
    wind: Wind = field(default_factory=Wind)
    mocap: MocapFrame = field(default_factory=MocapFrame)
    pendulum: PendulumMismatch = field(default_factory=PendulumMismatch)
    rate_lag: RateLag = field(default_factory=RateLag)
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    turbulence: Turbulence = field(default_factory=Turbulence)
    source: str = ""

    @property
    def repeatable(self) -> bool:
        """Whether any repeatable disturbance is active."""
        return any(d.active for d in (self.thrust, self.wind, self.mocap, self.pendulum,
                                      self.rate_lag))

    def without_noise(self) -> Scenario:
        """The same scenario with its non-repeatable disturbances (noise, turbulence) removed:
        what corrections can learn. Named ``<name>-repeatable``."""
        from dataclasses import replace

        return replace(self, noise=MeasurementNoise(), turbulence=Turbulence(),
                       name=f"{self.name}-repeatable",
                       description=f"{self.description} (no noise, no turbulence)")

    @property
    def random(self) -> bool:
        """Whether any non-repeatable (seeded random) disturbance is active."""
        return self.noise.active or self.turbulence.active

    def as_dict(self) -> dict[str, Any]:
        """The scenario as the nested mapping of its TOML file (SI units, radians)."""
        return {"name": self.name, "description": self.description,
                **{table: disturbance_table(getattr(self, table)) for table in _TABLES}}


_TABLES: dict[str, tuple[str, ...]] = {
    "thrust": ("gain",),
    "wind": ("velocity_m_s", "drag_horizontal_1_s", "drag_vertical_1_s"),
    "mocap": ("offset_m", "tilt_deg", "tilt_rad"),
    "pendulum": ("length_m",),
    "rate_lag": ("time_constant_s",),
    "noise": ("position_m", "attitude_deg", "attitude_rad", "pendulum_m"),
    "turbulence": ("std_m_s2", "vertical_ratio", "correlation_time_s"),
}
_TOP_KEYS = ("name", "description")


#: Physically meaningful range of each value (SI units, after deg -> rad): a value outside is
#: refused with one line before the simulator divides by it or integrates with it.
_RANGES: dict[tuple[str, str], tuple[float, float]] = {
    ("thrust", "gain"): (0.25, 4.0),
    ("wind", "velocity_m_s"): (-50.0, 50.0),
    ("wind", "drag_horizontal_1_s"): (0.0, 10.0),
    ("wind", "drag_vertical_1_s"): (0.0, 10.0),
    ("mocap", "offset_m"): (-100.0, 100.0),
    ("pendulum", "length_m"): (0.05, 20.0),
    ("rate_lag", "time_constant_s"): (1e-3, 0.2),
    ("turbulence", "correlation_time_s"): (1e-3, 1e3),
}


def _check_ranges(parts: Mapping[str, Any]) -> None:
    """Refuse a disturbance value outside :data:`_RANGES` (``ScenarioError``, one line)."""
    for (table, key), (lo, hi) in _RANGES.items():
        part = parts.get(table)
        value = getattr(part, key, None) if part is not None else None
        if value is None:
            continue
        for v in (value if isinstance(value, tuple) else (value,)):
            if not lo <= v <= hi:
                raise ScenarioError(f"{table}.{key} must be within [{lo:g}, {hi:g}], got {v:g}")


def scenario_names() -> tuple[str, ...]:
    """Names of the bundled scenarios."""
    return BUILTIN_SCENARIOS


def _in_radians(table: Mapping[str, Any], stem: str, where: str) -> dict[str, Any]:
    """Copy of ``table`` with ``<stem>_deg`` (a number or a list) replaced by ``<stem>_rad``."""
    deg, rad = f"{stem}_deg", f"{stem}_rad"
    if deg in table and rad in table:
        raise ScenarioError(f"{where}: give either {deg} or {rad}, not both")
    out = dict(table)
    if deg in out:
        value = out.pop(deg)
        if isinstance(value, list):
            out[rad] = [math.radians(_float(v, f"{where}: {deg}")) for v in value]
        else:
            out[rad] = math.radians(_float(value, f"{where}: {deg}"))
    return out


def _float(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{what} must be a number, got {value!r}")
    return float(value)


def checked_tables(data: Mapping[str, Any], tables: Mapping[str, tuple[str, ...]],
                   where: str) -> dict[str, Mapping[str, Any]]:
    """The tables ``tables`` names, taken from ``data`` (an absent one is empty), checked.

    Parameters
    ----------
    data : mapping
        Parsed scenario document.
    tables : mapping of str to tuple of str
        Each table's name and the keys it may hold.
    where : str
        Prefix of error messages (``scenario <source>``).

    Raises
    ------
    ScenarioError
        A named entry that is not a table, or a key the table may not hold.
    """
    out: dict[str, Mapping[str, Any]] = {}
    for table, keys in tables.items():
        value = data.get(table, {})
        if not isinstance(value, Mapping):
            raise ScenarioError(f"{where}: [{table}] must be a table, got {value!r}")
        for key in value:
            if key not in keys:
                raise ScenarioError(
                    f"{where}: unknown key {key!r} in [{table}]; expected {', '.join(keys)}")
        out[table] = value
    return out


@contextmanager
def located(where: str) -> Iterator[None]:
    """Re-raise a disturbance's ``ScenarioError`` (``scenario: <problem>``) as
    ``<where>: <problem>``, so the message names the scenario it came from."""
    try:
        yield
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {str(exc).removeprefix('scenario: ')}") from None


def disturbance_table(part: Any, *, drop_none: bool = False) -> dict[str, Any]:
    """The TOML table of one disturbance dataclass: its fields by name (SI units, radians).

    Tuples become lists; with ``drop_none`` a field that is ``None`` (the vehicle's nominal)
    is left out.
    """
    out: dict[str, Any] = {}
    for f in fields(part):
        value = getattr(part, f.name)
        if value is None and drop_none:
            continue
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def scenario_from_mapping(data: Mapping[str, Any], *, name: str | None = None,
                          source: str = "") -> Scenario:
    """Build a :class:`Scenario` from the parsed contents of a scenario TOML file.

    Parameters
    ----------
    data : mapping
        Tables as described in the module docstring.
    name : str, optional
        Name to use when ``data`` has no ``name`` key.
    source : str
        Origin, used in error messages and kept in :attr:`Scenario.source`.

    Raises
    ------
    ScenarioError
        On an unknown table or key, or a bad value.
    """
    where = f"scenario {source or name or '?'}"
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: expected a table of disturbances")
    for key in data:
        if key not in _TABLES and key not in _TOP_KEYS:
            raise ScenarioError(
                f"{where}: unknown entry {key!r}; expected {', '.join(_TOP_KEYS + tuple(_TABLES))}")
    t = checked_tables(data, _TABLES, where)
    with located(where):
        kwargs: dict[str, Any] = {}
        if "gain" in t["thrust"]:
            kwargs["thrust"] = ThrustGain(gain=t["thrust"]["gain"])
        kwargs["wind"] = Wind(**t["wind"])
        kwargs["mocap"] = MocapFrame(**_in_radians(t["mocap"], "tilt", "[mocap]"))
        kwargs["pendulum"] = PendulumMismatch(**t["pendulum"])
        kwargs["rate_lag"] = RateLag(**t["rate_lag"])
        kwargs["noise"] = MeasurementNoise(
            **_in_radians(t["noise"], "attitude", "[noise]"))
        kwargs["turbulence"] = Turbulence(**t["turbulence"])
        _check_ranges(kwargs)
    scen_name = data.get("name", name or "custom")
    description = data.get("description", "")
    if not isinstance(scen_name, str) or not scen_name:
        raise ScenarioError(f"{where}: name must be a non-empty string")
    if not isinstance(description, str):
        raise ScenarioError(f"{where}: description must be a string")
    return Scenario(name=scen_name, description=description, source=source, **kwargs)


def _parse_toml(text: str | bytes, where: str) -> dict[str, Any]:
    # bounded parse (nesting, dotted keys, 64-bit integers): ilctool.io.safe_load
    return loads_toml(text, f"scenario {where}", "scenario file", ScenarioError)


def scenario_document(name_or_path: str | Path, *, builtins: Sequence[str], package: str,
                      kind: str = "scenario",
                      source_prefix: str = "") -> tuple[dict[str, Any], str, str]:
    """The table of a bundled scenario or of a user's ``.toml`` file, its name and its source.

    A ``str`` in ``builtins`` names the file ``scenarios/<name>.toml`` of ``package`` (source
    ``builtin:<source_prefix><name>``); anything else ending in ``.toml`` or naming an existing
    file is read (bounded, :data:`~ilctool.io.safe_load.MAX_TOML_BYTES`), named by its stem.
    What :func:`load_scenario` and :func:`ilctool.sim.quad.scenarios.load_quad_scenario` share.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists ``builtins``), a missing, unreadable or invalid file.
    """
    text_name = str(name_or_path)
    if text_name in builtins and not isinstance(name_or_path, Path):
        ref = resources.files(package).joinpath("scenarios", f"{text_name}.toml")
        source = f"builtin:{source_prefix}{text_name}"
        return _parse_toml(ref.read_text(encoding="utf-8"), source), text_name, source
    path = Path(name_or_path)
    if path.suffix.lower() == ".toml" or path.is_file():
        if not path.exists():
            raise ScenarioError(f"scenario file {path} does not exist")
        raw = read_bounded(path, "scenario file", MAX_TOML_BYTES, ScenarioError)
        return _parse_toml(raw, str(path)), path.stem, str(path)
    raise ScenarioError(f"unknown {kind} {text_name!r}; known: {', '.join(builtins)} "
                        "(or the path of a .toml file)")


def load_scenario(name_or_path: str | Path | Scenario) -> Scenario:
    """Load a bundled scenario by name, or a user's scenario from a ``.toml`` file.

    Parameters
    ----------
    name_or_path : str, Path or Scenario
        One of :data:`BUILTIN_SCENARIOS`, or the path of a TOML file (anything ending in
        ``.toml`` or naming an existing file). A :class:`Scenario` is returned unchanged.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the known ones), unreadable or invalid file.
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    data, name, source = scenario_document(name_or_path, builtins=BUILTIN_SCENARIOS,
                                           package="ilctool.sim")
    return scenario_from_mapping(data, name=name, source=source)
