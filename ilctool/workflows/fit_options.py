"""How a log (or plain arrays) is fitted, as one frozen, checked object.

:class:`FitOptions` is what :func:`~ilctool.workflows.fit.fit_log` and
:func:`~ilctool.workflows.fit.fit_arrays` take; a notebook passes the same names as keyword
arguments (``fit_log(path, order=2, circles="all")``), checked into a :class:`FitOptions`
(:meth:`FitOptions.merged`: an unknown name or a wrong type is a :class:`TypeError` naming
it). The values are checked against each other when a fit starts, so those messages name the
file (:meth:`FitOptions.segment_options`).

:class:`LogFiles` holds the files a command names beside its log (a topic map, a nominal path
or trajectory), read by the workflow the command calls once its outputs are checked.

Importing this module is light (no numpy): the command line builds these objects.

>>> options = FitOptions(order="auto", circles="all", settle=0)    # doctest: +SKIP
>>> fit = fit_log("flight.csv", options)                           # doctest: +SKIP
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ilctool.core.paths.segmentation import SegmentOptions
from ilctool.io.topics import LapDefaults, load_topic_map, preset
from ilctool.workflows._options import merged
from ilctool.workflows.fit_nominal import is_trajectory_file
from ilctool.workflows.fit_periodic import check_path_options, load_nominal
from ilctool.workflows.update_nominal import corrections_trajectory

if TYPE_CHECKING:
    from ilctool.core.paths.nominal import NominalPath
    from ilctool.core.paths.segmentation import SegmentOptions
    from ilctool.io.topics import TopicMap
    from ilctool.workflows.fit_nominal import NominalTrajectory

__all__ = ["DEFAULT_MAX_GAP_S", "LAPS", "LOG_FIELDS", "FitOptions", "LogFiles", "resolve_laps"]

#: Default longest gap between samples inside the fitted window, s.
DEFAULT_MAX_GAP_S = 0.25

#: Built-in lap choice of every command that reads a log (the simulator's flights: 2 settling
#: circles, the last 3 measured; laps start where the path does). A preset's or a topic
#: map's ``[defaults]`` replace it (:func:`resolve_laps`).
LAPS = LapDefaults(2, 3, 0.0)

#: The fields of :class:`FitOptions` that say how a log is read (not used on arrays).
LOG_FIELDS: tuple[str, ...] = ("topic_map", "stamp", "fmt", "iteration")

#: What ``stamp`` may be.
STAMPS: tuple[str, ...] = ("header", "log")


def resolve_laps(tmap: TopicMap | None, builtin: LapDefaults, *, settle: int | None,
                 circles: int | str | None, settle_time: float | None = None
                 ) -> tuple[int, int | str | None, float]:
    """``(settle, circles, settle_time)``: a value given (not ``None``) wins, then the topic
    map's :class:`~ilctool.io.topics.LapDefaults` (``--preset nanobench``, a ``--topics``
    map's ``[defaults]``), then ``builtin``."""

    def pick(given: Any, key: str) -> Any:
        if given is not None:
            return given
        mapped = getattr(tmap.defaults, key) if tmap is not None else None
        return mapped if mapped is not None else getattr(builtin, key)

    return (int(pick(settle, "settle")), pick(circles, "circles"),
            float(pick(settle_time, "settle_time_s")))


def _is_int(value: object) -> bool:
    """An integer (numpy's too), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    """A real number (numpy's too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class FitOptions:
    """How a fit chooses its laps, frame, phase and order (and, for a log, how it is read).

    Attributes
    ----------
    order : int or "auto"
        N, harmonics fitted; ``"auto"``: chosen from the data
        (:func:`~ilctool.core.order.choose_order`, up to ``order_cap``).
    circles : int, "all" or None
        Average the last ``circles`` complete circles (laps) of the iteration (``"all"``:
        every complete circle after settling; ``None``: the topic map's ``[defaults]``, else
        3).
    settle : int or None
        Complete circles (laps) skipped after the start and after each iteration change
        (``None``: the topic map's ``[defaults]``, else 2).
    settle_time : float or None
        Also skip the circles that start less than this many seconds after the iteration's
        first complete circle (an entry transient), s (``None``: the map's, else 0).
    window : (float, float), optional
        ``(t0, t1)`` in s since the log's start (arrays: in their times): use every complete
        circle inside instead.
    outputs : tuple of str
        Error signals to fit, from ``u, v, w, p, q`` (m).
    max_gap_s : float
        Longest gap between samples inside the window, s.
    min_radius_m : float
        Smallest radius accepted as a circle, m.
    pendulum_length_m : float, optional
        L for the nominal ``p_bar``; default from the log's metadata, else ``p_bar`` is the
        mean of ``p`` over the window.
    path_kind : {"circle", "periodic", "auto"}
        The paper's circle, any periodic path (phase ``2 pi (t - t0)/T``), or a circle if it
        is one, else periodic (:mod:`ilctool.workflows.fit_periodic`).
    frame : {"rotating", "inertial", "path"}, optional
        Error frame (default: ``rotating`` for a circle, else ``inertial``: x, y, z; ``path``:
        along, cross, normal; ``outputs`` then ignored, p and q refused).
    order_cap : int
        Highest order ``order="auto"`` tests.
    nominal : NominalPath, optional
        ``path_kind="periodic"``: the phase is this path's own phase (t0 aligned to it)
        instead of starting at the first complete lap
        (:func:`~ilctool.workflows.fit_periodic.load_nominal` reads one from a file).
    topic_map : TopicMap, optional
        A log: roles -> topics; ``None`` auto-detects a preset.
    stamp : {"header", "log"}
        A log: the time of a sample, its header stamp (time of validity) or its record time.
    fmt : str, optional
        A log's format; detected from suffix and magic bytes when ``None``.
    iteration : int, optional
        A log: the learning iteration to fit; default the last one in the log.

    Raises
    ------
    TypeError, ValueError
        A field of the wrong type (or a ``stamp`` or ``order_cap`` out of range), naming it.
        The laps, the frame, the path and the order are checked when a fit starts
        (:meth:`segment_options`), in messages naming the file.
    """

    order: int | str = 1
    circles: int | str | None = 3
    settle: int | None = 2
    settle_time: float | None = 0.0
    window: tuple[float, float] | None = None
    outputs: tuple[str, ...] = ("u", "v", "w")
    max_gap_s: float = DEFAULT_MAX_GAP_S
    min_radius_m: float = 0.05
    pendulum_length_m: float | None = None
    path_kind: str = "circle"
    frame: str | None = None
    order_cap: int = 10
    nominal: NominalPath | None = None
    topic_map: TopicMap | None = None
    stamp: str = "header"
    fmt: str | None = None
    iteration: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.outputs, (bytes, Mapping)) or not hasattr(self.outputs, "__iter__"):
            raise TypeError(f"outputs must be a sequence of output names, got {self.outputs!r}")
        object.__setattr__(self, "outputs", tuple(self.outputs))
        if not all(isinstance(o, str) for o in self.outputs):
            raise TypeError(f"outputs must be names (str), got {self.outputs!r}")
        if self.iteration is not None and not _is_int(self.iteration):
            raise TypeError(f"iteration must be an integer or None, got {self.iteration!r}")
        if self.pendulum_length_m is not None and not _is_number(self.pendulum_length_m):
            raise TypeError(f"pendulum_length_m must be a number (m) or None, got "
                            f"{self.pendulum_length_m!r}")
        if not _is_int(self.order_cap):
            raise TypeError(f"order_cap must be an integer, got {self.order_cap!r}")
        if self.order_cap < 1:
            raise ValueError(f"order_cap must be at least 1, got {self.order_cap!r}")
        if not isinstance(self.stamp, str):
            raise TypeError(f"stamp must be one of {', '.join(STAMPS)}, got {self.stamp!r}")
        if self.stamp not in STAMPS:
            raise ValueError(f"stamp must be one of {', '.join(STAMPS)}, got {self.stamp!r}")
        for name in ("fmt", "frame"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise TypeError(f"{name} must be a str or None, got {value!r}")
        if not isinstance(self.path_kind, str):
            raise TypeError(f"path_kind must be a str, got {self.path_kind!r}")
        if self.topic_map is not None:
            from ilctool.io.topics import TopicMap

            if not isinstance(self.topic_map, TopicMap):
                raise TypeError(f"topic_map must be a TopicMap or None, got "
                                f"{type(self.topic_map).__name__}")
        if self.nominal is not None:
            from ilctool.core.paths.nominal import NominalPath

            if not isinstance(self.nominal, NominalPath):
                raise TypeError(f"nominal must be a NominalPath or None, got "
                                f"{type(self.nominal).__name__}")

    @classmethod
    def merged(cls, caller: str, options: FitOptions | None, kwargs: Mapping[str, Any], *,
               exclude: tuple[str, ...] = ()) -> FitOptions:
        """``options`` (default :class:`FitOptions`) with the keyword arguments ``kwargs`` of
        ``caller`` (a function's name, for messages) replacing its fields.

        Raises
        ------
        TypeError
            ``options`` not a :class:`FitOptions`; a name that is no field (or one of
            ``exclude``); a field of the wrong type.
        """
        for name in kwargs:
            if name in exclude:
                raise TypeError(f"{caller}() got an unexpected keyword argument {name!r}")
        return merged(cls, options, kwargs, caller)

    def with_laps(self) -> FitOptions:
        """The lap choice resolved: a ``None`` of ``settle``, ``circles`` or ``settle_time``
        is the topic map's ``[defaults]``, else :data:`LAPS`."""
        if None not in (self.settle, self.circles, self.settle_time):
            return self
        settle, circles, settle_s = resolve_laps(self.topic_map, LAPS, settle=self.settle,
                                                 circles=self.circles,
                                                 settle_time=self.settle_time)
        return replace(self, settle=settle, circles=circles, settle_time=settle_s)

    def segment_options(self) -> SegmentOptions:
        """The options checked against each other (path, frame, order, outputs, nominal) and
        the segmentation's part of them (laps resolved by :meth:`with_laps` first).

        Raises
        ------
        SegmentationError, FitError
            One line saying what is allowed (the caller prefixes the file name).
        """
        opts = self.with_laps()
        check_path_options(opts.path_kind, opts.frame, opts.order, opts.outputs, opts.nominal)
        assert opts.circles is not None and opts.settle is not None
        return SegmentOptions(circles=opts.circles, settle=opts.settle, window=opts.window,
                              iteration=opts.iteration, outputs=opts.outputs,
                              max_gap_s=opts.max_gap_s, min_radius_m=opts.min_radius_m,
                              pendulum_length_m=opts.pendulum_length_m,
                              settle_time_s=opts.settle_time
                              if opts.settle_time is not None else 0.0)


@dataclass(frozen=True)
class LogFiles:
    """The files a command names beside its log, read when the workflow needs them.

    Attributes
    ----------
    preset_name, topics_file : str, optional
        The topic map: a preset, a TOML map (on the preset, when both), or neither
        (auto-detect).
    nominal_file : Path, optional
        A trajectory CSV flown once per flight, a corrections file, or a setpoint table.
    timescale : float, optional
        The trajectory's time scale (``None``: not given; 1 for a trajectory CSV, the
        record's for a corrections file).
    relative : bool
        The trajectory relative to where the flight starts.
    """

    preset_name: str | None = None
    topics_file: str | None = None
    nominal_file: Path | None = None
    timescale: float | None = None
    relative: bool = False

    def __post_init__(self) -> None:
        if self.timescale is not None and not (math.isfinite(self.timescale)
                                               and self.timescale > 0):
            raise ValueError(f"timescale must be a positive number, got {self.timescale!r}")

    def topic_map(self) -> TopicMap | None:
        """The topic map of the preset and the TOML file (``None``: auto-detect).

        Raises
        ------
        TopicError, FileFormatError
            An unreadable map (one line naming it).
        """
        if self.preset_name is None and self.topics_file is None:
            return None
        base = preset(self.preset_name) if self.preset_name is not None else None
        if self.topics_file is not None:
            return load_topic_map(self.topics_file, base)
        return base

    def trajectory_kind(self, *, shaped: bool = False) -> str | None:
        """``"csv"``: ``nominal_file`` is a trajectory CSV (``Duration,x^0..x^7,...``);
        ``"corrections"`` (with ``shaped``): the corrections file of such a trajectory;
        ``None``: no trajectory (no file, or one of a periodic path). Reads only the file's
        first lines."""
        if self.nominal_file is None:
            return None
        if is_trajectory_file(self.nominal_file):
            return "csv"
        if shaped and shapes_a_trajectory(self.nominal_file):
            return "corrections"
        return None

    def trajectory(self, *, shaped: bool = False) -> NominalTrajectory | None:
        """The trajectory of ``nominal_file`` (:meth:`trajectory_kind`) at ``timescale``,
        ``relative``; ``None`` when there is none.

        Raises
        ------
        FileFormatError, TrajectoryError, CorrectionsError
            An unreadable file, a bad timescale (one line naming the file).
        """
        kind = self.trajectory_kind(shaped=shaped)
        if kind is None:
            return None
        assert self.nominal_file is not None
        if kind == "csv":
            from ilctool.workflows.fit_nominal import load_trajectory

            return load_trajectory(self.nominal_file, timescale=self.timescale or 1.0,
                                   relative=self.relative)
        return corrections_trajectory(self.nominal_file, relative=self.relative,
                                      timescale=self.timescale)

    def periodic_nominal(self) -> NominalPath | None:
        """The periodic path of ``nominal_file`` (a corrections file or a setpoint table,
        :func:`~ilctool.workflows.fit_periodic.load_nominal`); ``None`` without one."""
        if self.nominal_file is None:
            return None
        return load_nominal(self.nominal_file)


def shapes_a_trajectory(path: Path) -> bool:
    """Whether ``path`` is a corrections file whose nominal path is a trajectory flown once
    (a JSON document with ``nominal.trajectory``; cheap: only the text is searched)."""
    if path.suffix.lower() != ".json":
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read(1 << 24)
    except OSError:
        return False
    return '"ilctool.corrections/1"' in text and '"trajectory"' in text
