"""Which topics of a log play which role: topic maps, presets and ``--topics FILE.toml``.

Segmentation needs up to four signals, called *roles*:

============= ======== =========================================================================
role          required what
============= ======== =========================================================================
``measured``  yes      the vehicle's measured position (x, y, z in m, z up)
``reference`` yes      the reference position on the circle
``pendulum``  for p, q the pendulum position (r, s) relative to its base
``iteration`` no       the active learning iteration (a number; splits the log at changes)
============= ======== =========================================================================

A :class:`RoleSpec` names the topic (or several candidates, the first present wins), the three
(pendulum: two) columns of the topic's :class:`~ilctool.io.signals.Signal` to use, and the child
frame for ``tf2_msgs/msg/TFMessage`` topics. A candidate may be a shell-style pattern
(``*``, ``?``, ``[...]``, :func:`fnmatch.fnmatchcase`): it must match one topic of the log, or
several that differ only in a trailing version suffix ``_v<N>`` (PX4 v1.16+ appends the message
version to the ROS 2 topic of a versioned message, ``/fmu/out/vehicle_local_position_v1``), of
which the highest version is used.

Presets (:data:`PRESETS`, ``--preset NAME``):

=============== ================================== ============================================
preset          measured                           reference
=============== ================================== ============================================
``ilctool``     ``/vehicle/pose``                  ``/vehicle/reference`` (+ ``/pendulum/
                                                   position``, ``/ilc/iteration``); default
``px4``         ``vehicle_local_position`` (ULog;  ``trajectory_setpoint``, else
                ROS 2: ``/fmu/out/...``, also      ``vehicle_local_position_setpoint``
                ``..._v<N>``), NED converted by    (ROS 2: ``/fmu/in/...``)
                the reader
``mavros``      ``/mavros/local_position/pose``    ``/mavros/setpoint_position/local``
``crazyswarm2`` ``/cf1/pose``                      ``/cf1/cmd_full_state`` (``crazyflie_
                                                   interfaces/msg/FullState``)
``crazyflie``   ``stateEstimateZ``, else           ``ctrltargetZ``, else ``ctrltarget``
                ``stateEstimate`` (uSD deck log)
``ardupilot``   ``PSC/position``, else ``NTUN/     ``PSC/target``, else ``NTUN/target``
                position`` (DataFlash; derived     (the position controller's target)
                from PSCN/PSCE/PSCD or NTUN+CTUN,
                NED converted by the reader)
``mavlink``     ``LOCAL_POSITION_NED`` (tlog; NED  ``POSITION_TARGET_LOCAL_NED``
                converted by the reader)
``generic``     ``measured``                       ``reference`` (+ ``pendulum``,
                                                   ``iteration``): tables with role-named topics
=============== ================================== ============================================

A TOML topic map (``--topics FILE.toml``) has one table per role; keys ``topic`` (string or list
of candidates), optional ``fields`` (list of column names) and ``child_frame``; an optional top
level ``preset = "NAME"`` starts from a preset::

    preset = "mavros"
    [measured]
    topic = "/vrpn/cf1/pose"
    [pendulum]
    topic = "/pole/position"
    fields = ["x", "y"]

Table maps
----------
A CSV or Parquet log in any column layout (one row per sample, one column per value) reads
through a map with a ``[table]`` section: ``time`` names the time column, ``time_unit`` its unit
(``"s"``, the default, ``"ms"``, ``"us"`` or ``"ns"``; epoch times are fine), and each role lists
its columns in ``fields`` (no ``topic``: the role's signal is the rows where any of its columns
is filled)::

    [table]
    time = "t"
    time_unit = "s"
    [measured]
    fields = ["px", "py", "pz"]
    [reference]
    fields = ["sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z"]

The reader then presents one topic per role, named after the role (:data:`TABLE_TOPICS`).
Shipped maps live in ``ilctool/io/maps/`` (:data:`MAP_FILES`) and are presets too
(``--preset nanobench``: the NanoBench Crazyflie dataset).

Lap defaults
------------
A map (a table map or a topic map) may say how the laps of its logs are chosen when the
command line does not (:class:`LapDefaults`): real flights hold 2-5 laps and enter their path
from a hover, where the built-in ``--settle 2 --circles 3`` expects a simulator's 5::

    [defaults]
    settle = 0            # --settle: complete laps skipped after the start
    circles = "all"       # --circles: laps used (a positive integer or "all")
    settle_time = 2.0     # --settle-time: s after the path begins before the first lap

An option given on the command line always wins; then the map's value; then the command's
built-in default.
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ilctool.errors import TopicError
from ilctool.io.safe_load import MAX_TOML_BYTES, loads_toml, read_bounded

__all__ = ["RoleSpec", "TableSpec", "TopicMap", "LapDefaults", "PRESETS", "ROLES", "TIME_UNITS",
           "MAP_FILES", "TABLE_PRESETS", "PRESET_NAMES",
           "MAPS_DIR", "preset", "load_topic_map", "resolve_topic_map"]

#: Role names in the order they are read.
ROLES: tuple[str, ...] = ("measured", "reference", "pendulum", "iteration")

_XYZ = ("x", "y", "z")
_DEFAULT_FIELDS: Mapping[str, tuple[str, ...]] = {
    "measured": _XYZ, "reference": _XYZ, "pendulum": ("x", "y"), "iteration": ("data",),
}


@dataclass(frozen=True)
class RoleSpec:
    """Where one role's signal is in a log.

    Attributes
    ----------
    topics : tuple of str
        Candidate topic names; the first present in the log is used.
    fields : tuple of str
        Columns of the topic's Signal: ``x, y, z`` positions (measured, reference), ``r, s`` as
        the first two columns of the pendulum, the number for the iteration.
    child_frame : str or None
        Child frame for ``tf2_msgs/msg/TFMessage`` topics.
    """

    topics: tuple[str, ...]
    fields: tuple[str, ...] = _XYZ
    child_frame: str | None = None

    def __post_init__(self) -> None:
        topics = (self.topics,) if isinstance(self.topics, str) else tuple(self.topics)
        if not topics or not all(isinstance(t, str) and t for t in topics):
            raise TopicError(f"a topic map entry needs a non-empty topic name, got {self.topics!r}")
        object.__setattr__(self, "topics", topics)
        object.__setattr__(self, "fields", tuple(str(f) for f in self.fields))

    @property
    def topic(self) -> str:
        """The first candidate topic."""
        return self.topics[0]


#: Units of a table's time column -> nanoseconds per unit.
TIME_UNITS: Mapping[str, int] = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}

#: Directory of the topic maps shipped with ilctool.
MAPS_DIR = Path(__file__).resolve().parent / "maps"
#: preset name -> file name (in :data:`MAPS_DIR`) of the shipped table maps.
MAP_FILES: Mapping[str, str] = {"nanobench": "nanobench.toml"}


@dataclass(frozen=True)
class TableSpec:
    """How a table in its own column layout holds the roles (``[table]`` of a topic map).

    Attributes
    ----------
    time : str
        Name of the time column.
    time_unit : str
        Its unit, a key of :data:`TIME_UNITS`.
    columns : tuple of (str, tuple of str)
        ``(role, columns)`` per role, in :data:`ROLES` order.
    """

    time: str
    time_unit: str = "s"
    columns: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.time, str) or not self.time.strip():
            raise TopicError("[table] time must name a column")
        if self.time_unit not in TIME_UNITS:
            raise TopicError(f"[table] time_unit {self.time_unit!r} is not one of "
                             f"{', '.join(TIME_UNITS)}")

    @property
    def ns_per_unit(self) -> int:
        """Nanoseconds per unit of the time column."""
        return TIME_UNITS[self.time_unit]


@dataclass(frozen=True)
class LapDefaults:
    """How the laps of a map's logs are chosen unless the command line says (``[defaults]``).

    Attributes
    ----------
    settle : int or None
        ``--settle``: complete laps skipped after the start (``None``: the command's own).
    circles : int, "all" or None
        ``--circles``: the last M complete laps, or every one after ``settle``.
    settle_time_s : float or None
        ``--settle-time``: seconds after the path begins before the first lap, s.
    """

    settle: int | None = None
    circles: int | str | None = None
    settle_time_s: float | None = None

    def describe(self) -> str:
        """The values set, as command-line flags (``"--settle 0 --circles all"``)."""
        parts = []
        if self.settle is not None:
            parts.append(f"--settle {self.settle}")
        if self.circles is not None:
            parts.append(f"--circles {self.circles}")
        if self.settle_time_s is not None:
            parts.append(f"--settle-time {self.settle_time_s:g}")
        return " ".join(parts)


#: Keys of a ``[defaults]`` table -> LapDefaults field.
_DEFAULT_KEYS: Mapping[str, str] = {"settle": "settle", "circles": "circles",
                                    "settle_time": "settle_time_s"}


def _lap_defaults(name: str, entry: Any) -> LapDefaults:
    """The ``[defaults]`` table of map ``name`` (module docstring), checked."""
    if not isinstance(entry, dict):
        raise TopicError(f"{name}: [defaults] must be a table with keys "
                         f"{', '.join(_DEFAULT_KEYS)}")
    bad = [k for k in entry if k not in _DEFAULT_KEYS]
    if bad:
        raise TopicError(f"{name}: [defaults] has unknown key(s) {', '.join(bad)}; keys: "
                         f"{', '.join(_DEFAULT_KEYS)}")
    settle = entry.get("settle")
    if settle is not None and (isinstance(settle, bool) or not isinstance(settle, int)
                               or not 0 <= settle <= 1_000_000):
        raise TopicError(f"{name}: [defaults] settle must be an integer >= 0, got {settle!r}")
    circles = entry.get("circles")
    if circles is not None and circles != "all" and (
            isinstance(circles, bool) or not isinstance(circles, int)
            or not 1 <= circles <= 1_000_000):
        raise TopicError(f"{name}: [defaults] circles must be a positive integer or \"all\", "
                         f"got {circles!r}")
    settle_time = entry.get("settle_time")
    if settle_time is not None and (
            isinstance(settle_time, bool) or not isinstance(settle_time, int | float)
            or not 0.0 <= float(settle_time) <= 1e6):
        raise TopicError(f"{name}: [defaults] settle_time must be a number of seconds >= 0, "
                         f"got {settle_time!r}")
    return LapDefaults(settle, circles,
                       None if settle_time is None else float(settle_time))


@dataclass(frozen=True)
class TopicMap:
    """Topics per role (see the module docstring). Defaults: the simulator's topics.

    ``defaults`` (:class:`LapDefaults`): how the laps of the map's logs are chosen when the
    command line does not say (a map's ``[defaults]`` table; ``--preset nanobench``'s).
    """

    measured: RoleSpec = field(default_factory=lambda: RoleSpec(("/vehicle/pose",)))
    reference: RoleSpec = field(default_factory=lambda: RoleSpec(("/vehicle/reference",)))
    pendulum: RoleSpec | None = field(
        default_factory=lambda: RoleSpec(("/pendulum/position",), ("x", "y")))
    iteration: RoleSpec | None = field(
        default_factory=lambda: RoleSpec(("/ilc/iteration",), ("data",)))
    name: str = "ilctool"
    table: TableSpec | None = None
    defaults: LapDefaults = field(default_factory=LapDefaults)

    def __post_init__(self) -> None:
        for role in ROLES:
            spec = getattr(self, role)
            if spec is None:
                continue
            need = 1 if role == "iteration" else (2 if role == "pendulum" else 3)
            if len(spec.fields) < need:
                raise TopicError(f"topic map: role {role} needs {need} field(s), "
                                 f"got {list(spec.fields)}")

    def roles(self) -> dict[str, RoleSpec]:
        """The roles that are set."""
        return {r: getattr(self, r) for r in ROLES if getattr(self, r) is not None}


def _px4() -> TopicMap:
    return TopicMap(
        measured=RoleSpec(("vehicle_local_position", "/fmu/out/vehicle_local_position",
                           "/fmu/out/vehicle_local_position_v[0-9]*")),
        reference=RoleSpec(("trajectory_setpoint", "/fmu/in/trajectory_setpoint",
                            "/fmu/in/trajectory_setpoint_v[0-9]*",
                            "vehicle_local_position_setpoint")),
        pendulum=None, iteration=None, name="px4")


def _mavros() -> TopicMap:
    return TopicMap(measured=RoleSpec(("/mavros/local_position/pose",)),
                    reference=RoleSpec(("/mavros/setpoint_position/local",)),
                    pendulum=None, iteration=None, name="mavros")


def _crazyswarm2() -> TopicMap:
    return TopicMap(measured=RoleSpec(("/cf1/pose",)),
                    reference=RoleSpec(("/cf1/cmd_full_state",)),
                    pendulum=None, iteration=None, name="crazyswarm2")


def _crazyflie() -> TopicMap:
    # uSD deck log groups (ilctool.io.readers.cfusd): the int16 mm groups, read in m, else the
    # float ones
    return TopicMap(measured=RoleSpec(("stateEstimateZ", "stateEstimate")),
                    reference=RoleSpec(("ctrltargetZ", "ctrltarget")),
                    pendulum=None, iteration=None, name="crazyflie")
def _ardupilot() -> TopicMap:
    # DataFlash: the derived topics of the position controller (ilctool.io.readers.ardupilot)
    return TopicMap(measured=RoleSpec(("PSC/position", "NTUN/position")),
                    reference=RoleSpec(("PSC/target", "NTUN/target")),
                    pendulum=None, iteration=None, name="ardupilot")


def _mavlink() -> TopicMap:
    return TopicMap(measured=RoleSpec(("LOCAL_POSITION_NED",)),
                    reference=RoleSpec(("POSITION_TARGET_LOCAL_NED",)),
                    pendulum=None, iteration=None, name="mavlink")


def _generic() -> TopicMap:
    return TopicMap(measured=RoleSpec(("measured",)), reference=RoleSpec(("reference",)),
                    pendulum=RoleSpec(("pendulum",), ("x", "y")),
                    iteration=RoleSpec(("iteration",), ("data",)), name="generic")


def _shipped(name: str) -> Any:
    def factory() -> TopicMap:
        return replace(load_topic_map(MAPS_DIR / MAP_FILES[name]), name=name)

    return factory


#: preset name -> factory of its TopicMap (the log presets, tried in this order when none is
#: given).
PRESETS: Mapping[str, Any] = {
    "ilctool": TopicMap,
    "px4": _px4,
    "mavros": _mavros,
    "crazyswarm2": _crazyswarm2,
    "crazyflie": _crazyflie,
    "ardupilot": _ardupilot,
    "mavlink": _mavlink,
    "generic": _generic,
}
#: preset name -> factory of the shipped table maps (used only when named: they name columns).
TABLE_PRESETS: Mapping[str, Any] = {name: _shipped(name) for name in MAP_FILES}
#: Every preset name ``--preset`` accepts.
PRESET_NAMES: tuple[str, ...] = (*PRESETS, *TABLE_PRESETS)


def preset(name: str) -> TopicMap:
    """The topic map of preset ``name``.

    Raises
    ------
    TopicError
        Unknown preset (lists the presets).
    """
    factory = PRESETS.get(name) or TABLE_PRESETS.get(name)
    if factory is None:
        raise TopicError(f"unknown topic preset {name!r}; presets: {', '.join(PRESET_NAMES)}")
    return factory()


def _str_list(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, list) and value and all(isinstance(v, str) and v for v in value):
        return tuple(value)
    raise TopicError(f"{where} must be a string or a list of strings")


def load_topic_map(path: Path | str, base: TopicMap | None = None) -> TopicMap:
    """Read a TOML topic map (format: module docstring) on top of ``base`` (or its preset).

    Raises
    ------
    TopicError
        Unreadable TOML, unknown roles or keys, wrong value types (one line naming the file).
    """
    p = Path(path)
    if not p.exists():
        raise TopicError(f"{p.name}: topic map file not found")
    doc = loads_toml(read_bounded(p, "topic map", MAX_TOML_BYTES, TopicError), p.name,
                     "topic map", TopicError)
    unknown = [k for k in doc if k not in ROLES and k not in ("preset", "table", "defaults")]
    if unknown:
        raise TopicError(f"{p.name}: unknown key(s) {', '.join(unknown)}; "
                         f"roles: {', '.join(ROLES)} (and 'preset', 'table', 'defaults')")
    defaults = _lap_defaults(p.name, doc["defaults"]) if "defaults" in doc else None
    if "table" in doc:
        table_map = _table_map(p.name, doc)
        return table_map if defaults is None else replace(table_map, defaults=defaults)
    if "preset" in doc:
        if not isinstance(doc["preset"], str):
            raise TopicError(f"{p.name}: preset must be a string")
        tmap = preset(doc["preset"])
    else:
        tmap = base or TopicMap()
    changes: dict[str, Any] = {"name": f"{tmap.name}+{p.name}"}
    if defaults is not None:
        changes["defaults"] = defaults
    for role in ROLES:
        if role not in doc:
            continue
        entry = doc[role]
        if entry is False or entry == {}:
            if role in ("measured", "reference"):
                raise TopicError(f"{p.name}: role {role} cannot be disabled")
            changes[role] = None
            continue
        if not isinstance(entry, dict):
            raise TopicError(f"{p.name}: [{role}] must be a table (or false to disable)")
        bad = [k for k in entry if k not in ("topic", "fields", "child_frame")]
        if bad:
            raise TopicError(f"{p.name}: [{role}] has unknown key(s) {', '.join(bad)}; "
                             "keys: topic, fields, child_frame")
        old = getattr(tmap, role)
        if "topic" not in entry and old is None:
            raise TopicError(f"{p.name}: [{role}] needs a topic")
        topics = _str_list(entry["topic"], f"{p.name}: [{role}] topic") if "topic" in entry \
            else old.topics
        fields = (_str_list(entry["fields"], f"{p.name}: [{role}] fields")
                  if "fields" in entry else (old.fields if old else _DEFAULT_FIELDS[role]))
        child = entry.get("child_frame", old.child_frame if old else None)
        if child is not None and not isinstance(child, str):
            raise TopicError(f"{p.name}: [{role}] child_frame must be a string")
        try:
            changes[role] = RoleSpec(topics, fields, child)
        except TopicError as err:
            raise TopicError(f"{p.name}: [{role}]: {err}") from None
    try:
        return replace(tmap, **changes)
    except TopicError as err:
        raise TopicError(f"{p.name}: {err}") from None


def _table_map(name: str, doc: Mapping[str, Any]) -> TopicMap:
    """The topic map of a document with a ``[table]`` section (module docstring)."""
    table = doc["table"]
    if not isinstance(table, dict):
        raise TopicError(f"{name}: [table] must be a table with keys time, time_unit")
    bad = [k for k in table if k not in ("time", "time_unit")]
    if bad:
        raise TopicError(f"{name}: [table] has unknown key(s) {', '.join(bad)}; "
                         "keys: time, time_unit")
    if "preset" in doc:
        raise TopicError(f"{name}: a map with a [table] section cannot start from a preset")
    if "time" not in table:
        raise TopicError(f"{name}: [table] needs time = \"<column>\"")
    if not isinstance(table["time"], str):
        raise TopicError(f"{name}: [table] time must be a string (a column name)")
    unit = table.get("time_unit", "s")
    if not isinstance(unit, str):
        raise TopicError(f"{name}: [table] time_unit must be a string")
    specs: dict[str, RoleSpec | None] = {}
    columns: list[tuple[str, tuple[str, ...]]] = []
    for role in ROLES:
        entry = doc.get(role)
        if entry is None or entry is False or entry == {}:
            if role in ("measured", "reference"):
                raise TopicError(f"{name}: a table map needs [{role}] fields = [...]")
            specs[role] = None
            continue
        if not isinstance(entry, dict):
            raise TopicError(f"{name}: [{role}] must be a table")
        bad = [k for k in entry if k != "fields"]
        if bad:
            raise TopicError(f"{name}: [{role}] of a table map has unknown key(s) "
                             f"{', '.join(bad)}; key: fields (the role's columns)")
        if "fields" not in entry:
            raise TopicError(f"{name}: [{role}] needs fields = [...] (its columns)")
        fields = _str_list(entry["fields"], f"{name}: [{role}] fields")
        if table["time"] in fields:
            raise TopicError(f"{name}: [{role}] lists the time column {table['time']!r}")
        specs[role] = RoleSpec((role,), fields)
        columns.append((role, fields))
    try:
        spec = TableSpec(table["time"], unit, tuple(columns))
        return TopicMap(measured=specs["measured"], reference=specs["reference"],  # type: ignore[arg-type]
                        pendulum=specs["pendulum"], iteration=specs["iteration"],
                        name=f"table+{name}", table=spec)
    except TopicError as err:
        raise TopicError(f"{name}: {err}") from None


_PATTERN_CHARS = frozenset("*?[")
#: A trailing message version; at most 9 digits, so a hostile name cannot make a huge integer.
_VERSION = re.compile(r"^(?P<base>.*)_v(?P<version>[0-9]{1,9})$")


def _match(candidate: str, have: set[str], source: str, role: str) -> str | None:
    """The topic of ``have`` that ``candidate`` (a name or a pattern) names, or ``None``."""
    if not _PATTERN_CHARS.intersection(candidate):
        return candidate if candidate in have else None
    hits = sorted(t for t in have if fnmatch.fnmatchcase(t, candidate))
    if len(hits) <= 1:
        return hits[0] if hits else None
    versions = [_VERSION.match(t) for t in hits]
    if all(versions) and len({m.group("base") for m in versions if m}) == 1:
        # one topic in several message versions: the newest
        return max(versions, key=lambda m: int(m.group("version"))).string  # type: ignore[union-attr]
    raise TopicError(f"{source}: {role} topic pattern {candidate!r} matches several topics: "
                     f"{', '.join(hits)}; name one")


def resolve_topic_map(tmap: TopicMap, present: Sequence[str], source: str = "log",
                      *, required: Sequence[str] = ("measured", "reference")
                      ) -> dict[str, str | None]:
    """Pick the topic of each role among the topics ``present`` in a log.

    Returns
    -------
    dict
        role -> topic name, or ``None`` for an optional role whose topics are all absent.

    Raises
    ------
    TopicError
        A required role has none of its candidate topics; the message lists the topics present.
    """
    have = set(present)
    out: dict[str, str | None] = {}
    for role, spec in tmap.roles().items():
        found = next((m for t in spec.topics
                      if (m := _match(t, have, source, role)) is not None), None)
        if found is None and role in required:
            wanted = " or ".join(repr(t) for t in spec.topics)
            listing = ", ".join(sorted(have)) if have else "(none)"
            raise TopicError(f"{source}: no {role} topic {wanted} (preset {tmap.name}); "
                             f"topics present: {listing}")
        out[role] = found
    for role in ROLES:
        out.setdefault(role, None)
    return out
