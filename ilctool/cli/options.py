"""Options shared by several commands, defined once."""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from ilctool.errors import FileFormatError, LogFormatError, SegmentationError
from ilctool.workflows.fit_options import LAPS, LogFiles, resolve_laps

if TYPE_CHECKING:
    from ilctool.workflows.command_io import TopicMap
    from ilctool.workflows.fit_options import FitOptions

__all__ = ["ORDER", "GAMMA", "CircleCount", "InputPath", "OrderType", "GammaType",
           "LAPS", "FIT_LAPS", "PREDICT_LAPS", "lap_default_text", "resolve_laps",
           "LogOptions", "LOG_OPTION_NAMES", "PATH_CHOICES", "FRAME_CHOICES", "DEFAULT_ORDER",
           "log_options", "fit_extra_options", "fit_options", "force_option", "law_options",
           "name_values", "output_option", "parse_outputs", "parse_window", "progress_enabled",
           "resolve_law", "topic_map_from_options", "add_global_options", "apply_verbosity"]


class InputPath(click.Path):
    """A path that must exist, checked the way every input file is: a missing path is one
    line ``error: <path>: no such file or directory`` and exit 1 (an :class:`IlcError` through
    the command line's error boundary), not a click usage error.

    ``kind`` picks the error class: ``"log"`` (:class:`LogFormatError`, a flight log) or
    ``"file"`` (:class:`FileFormatError`, an ilctool JSON file).
    """

    def __init__(self, kind: str = "log", *, dir_okay: bool = True) -> None:
        super().__init__(exists=False, dir_okay=dir_okay)
        self.kind = kind

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        path = super().convert(value, param, ctx)
        if not os.path.lexists(os.fsdecode(path)):
            error = LogFormatError if self.kind == "log" else FileFormatError
            raise error(f"{os.fsdecode(path)}: no such file or directory")
        return path


force_option = click.option(
    "--force", is_flag=True, help="Overwrite an existing output file."
)


def output_option(help_text: str = "Output file.", required: bool = True, *,
                  aliases: Sequence[str] = (), dest: str = "output", directory: bool = False):
    """``-o/--output PATH`` (every command that writes a file or a directory); ``aliases``:
    older spellings kept (``--out``)."""
    kind = click.Path(file_okay=False) if directory else click.Path(dir_okay=False)
    return click.option("-o", "--output", *aliases, dest, type=kind, required=required,
                        help=help_text)


def progress_enabled(ctx: click.Context) -> bool:
    """Show progress bars unless ``--quiet`` was given."""
    root = ctx.find_root()
    return not (root.obj or {}).get("quiet", False)


def name_values(items: tuple[str, ...] | list[str], option: str,
                names: tuple[str, ...] | list[str]) -> dict[str, float]:
    """Parse repeated ``NAME=VALUE`` options, checking names against ``names``."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise click.BadParameter(f"expected NAME=VALUE, got {item!r}", param_hint=option)
        if name not in names:
            raise click.BadParameter(f"unknown name {name!r}; choose from {', '.join(names)}",
                                     param_hint=option)
        try:
            out[name] = float(value)
        except ValueError:
            raise click.BadParameter(f"{value!r} is not a number", param_hint=option) from None
    return out


class OrderType(click.ParamType):
    """``--order``: a non-negative integer or ``auto``."""

    name = "N|auto"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> int | str:
        if isinstance(value, int) and not isinstance(value, bool):
            n = value
        elif str(value).strip().lower() == "auto":
            return "auto"
        else:
            try:
                n = int(str(value))
            except ValueError:
                self.fail(f"{value!r} is neither a non-negative integer nor 'auto'", param, ctx)
        if n < 0:
            self.fail(f"{n} is negative", param, ctx)
        return n


ORDER = OrderType()


class CircleCount(click.ParamType):
    """``--circles``: a positive integer, or ``all`` (every complete circle after settling)."""

    name = "M|all"

    def convert(self, value: object, param: click.Parameter | None,
                ctx: click.Context | None) -> int | str:
        if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
            return value
        text = str(value).strip().lower()
        if text == "all":
            return "all"
        try:
            count = int(text)
        except ValueError:
            self.fail(f"{value!r} is neither a positive integer nor 'all'", param, ctx)
        if count < 1:
            self.fail(f"{value!r} is not a positive integer", param, ctx)
        return count


#: The same lap choice under its older names (``fit`` and ``predict`` share :data:`LAPS`).
FIT_LAPS = LAPS
PREDICT_LAPS = LAPS


def lap_default_text(key: str, builtin: object, *, preset_applies: str = "") -> str:
    """What ``--help`` shows as the default of ``--settle``, ``--circles`` or ``--settle-time``
    (``key``: a :class:`~ilctool.io.topics.LapDefaults` field): the built-in value and where
    a preset's or a topic map's ``[defaults]`` replace it (``preset_applies``: when, if not
    always)."""
    from ilctool.workflows.command_io import TABLE_PRESETS

    def text(value: object) -> str:
        return f"{value:g}" if isinstance(value, float) else str(value)

    parts = [text(builtin)]
    for name, factory in TABLE_PRESETS.items():
        value = getattr(factory().defaults, key)
        if value is not None and text(value) != text(builtin):
            parts.append(f"{text(value)} with --preset {name}")
    parts.append("a --topics map's [defaults]")
    return ", or ".join(parts) + (f" ({preset_applies})" if preset_applies else "")


# ---------------------------------------------------------------------------------------
# The options of every command that reads a log, declared once
# ---------------------------------------------------------------------------------------
#: ``--path`` choices: ``auto`` (a circle when the reference is one, else periodic).
PATH_CHOICES: tuple[str, ...] = ("auto", "circle", "periodic")
#: ``--frame`` choices (``auto``: rotating on a circle with the rig's model, else inertial).
FRAME_CHOICES: tuple[str, ...] = ("auto", "rotating", "inertial", "path")
#: The order every command fits unless told (the paper's N = 1).
DEFAULT_ORDER = 1
#: The shared options' parameter names, in the order ``--help`` lists them.
LOG_OPTION_NAMES: tuple[str, ...] = (
    "path_kind", "settle", "circles", "settle_time", "window", "frame", "order", "preset_name",
    "topics_file", "stamp", "fmt", "nominal_file", "timescale", "relative")


@dataclass(frozen=True)
class LogOptions:
    """The shared options of a command that reads a log, parsed and checked once.

    Attributes
    ----------
    path_kind : {"auto", "circle", "periodic"}
        How the reference's phase is found (``auto``: a circle when the reference is one,
        else any periodic path; one detection,
        :func:`ilctool.workflows.fit_periodic.detect_path`).
    settle, circles, settle_time : optional
        The lap choice given on the command line (``None``: the topic map's
        ``[defaults]``, else :data:`LAPS`; :meth:`laps`).
    window : (float, float), optional
        ``--window T0:T1``, s since the log's start.
    frame : str, optional
        Error frame (``None``: auto, the path's natural frame).
    order : int or "auto"
    preset_name, topics_file : str, optional
        The topic map (:meth:`topic_map`).
    stamp, fmt : str
        How samples are read.
    nominal_path : Path, optional
        ``--nominal FILE``: the trajectory given by file.
    timescale : float
        ``--timescale S``: that trajectory's time scale (1: as given).
    relative : bool
        ``--relative``: that trajectory relative to where the flight starts.
    """

    path_kind: str = "auto"
    settle: int | None = None
    circles: int | str | None = None
    settle_time: float | None = None
    window: tuple[float, float] | None = None
    frame: str | None = None
    order: int | str = DEFAULT_ORDER
    preset_name: str | None = None
    topics_file: str | None = None
    stamp: str = "header"
    fmt: str | None = None
    nominal_path: Path | None = None
    timescale: float = 1.0
    relative: bool = False

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> LogOptions:
        """From the values click parsed (:data:`LOG_OPTION_NAMES`)."""
        frame = params.get("frame")
        nominal = params.get("nominal_file")
        timescale = float(params.get("timescale", 1.0))
        if not (math.isfinite(timescale) and timescale > 0):
            raise click.BadParameter(f"must be a positive number, got {timescale:g}",
                                     param_hint="--timescale")
        return cls(path_kind=params.get("path_kind") or "auto", settle=params.get("settle"),
                   circles=params.get("circles"), settle_time=params.get("settle_time"),
                   window=parse_window(params.get("window")),
                   frame=None if frame in (None, "auto") else str(frame),
                   order=params.get("order", DEFAULT_ORDER),
                   preset_name=params.get("preset_name"), topics_file=params.get("topics_file"),
                   stamp=params.get("stamp") or "header", fmt=params.get("fmt"),
                   nominal_path=None if nominal is None else Path(nominal),
                   timescale=timescale, relative=bool(params.get("relative", False)))

    def given(self) -> dict[str, str]:
        """The options that differ from their defaults: field name -> option as typed."""
        default = LogOptions()
        return {f.name: _FLAGS[f.name] for f in fields(self)
                if getattr(self, f.name) != getattr(default, f.name)}

    def refuse(self, command: str, unsupported: Sequence[str]) -> None:
        """One line for the first option of ``unsupported`` (field names) that was given
        (no option is silently ignored): ``--nominal (the trajectory given by file) is not
        supported by ilctool COMMAND yet``, ``--order is not used by ilctool COMMAND``."""
        given = self.given()
        for name in unsupported:
            if name not in given:
                continue
            if name in ("nominal_path", "timescale", "relative"):
                raise click.UsageError(f"{given[name]} (the trajectory given by file) is not "
                                       f"supported by ilctool {command} yet")
            raise click.UsageError(f"{given[name]} is not used by ilctool {command}")

    def topic_map(self) -> TopicMap | None:
        """The topic map of ``--preset`` and ``--topics`` (``None``: auto-detect)."""
        return self.files().topic_map()

    def files(self) -> LogFiles:
        """The files named beside the log (topic map, ``--nominal``), for the workflow to
        read; ``timescale`` ``None`` unless ``--timescale`` was given."""
        return LogFiles(self.preset_name, self.topics_file, self.nominal_path,
                        self.timescale if "timescale" in self.given() else None,
                        self.relative)

    def fit_options(self, *, iteration: int | None = None, max_gap: float = 0.25,
                    pendulum_length: float | None = None,
                    outputs: tuple[str, ...] = ("u", "v", "w"),
                    order_cap: int = 10) -> FitOptions:
        """The :class:`~ilctool.workflows.fit_options.FitOptions` of these options (laps not
        given: ``None``, the topic map's ``[defaults]`` once the workflow has read it; the
        topic map and the nominal path by file: :meth:`files`)."""
        from ilctool.workflows.fit_options import FitOptions

        return FitOptions(order=self.order, circles=self.circles, settle=self.settle,
                          settle_time=self.settle_time, window=self.window, outputs=outputs,
                          iteration=iteration, max_gap_s=max_gap,
                          pendulum_length_m=pendulum_length, path_kind=self.path_kind,
                          frame=self.frame, order_cap=order_cap, stamp=self.stamp,
                          fmt=self.fmt)

    def laps(self, tmap: TopicMap | None = None) -> tuple[int, int | str | None, float]:
        """``(settle, circles, settle_time)``: the command line, else ``tmap``'s
        ``[defaults]``, else :data:`LAPS`."""
        return resolve_laps(tmap, LAPS, settle=self.settle, circles=self.circles,
                            settle_time=self.settle_time)

    def fit_kwargs(self, *, iteration: int | None = None, max_gap: float = 0.25,
                   pendulum_length: float | None = None) -> dict[str, Any]:
        """Keyword arguments of :func:`~ilctool.workflows.fit.fit_log` (all but
        ``outputs`` and ``nominal``)."""
        if not (math.isfinite(max_gap) and max_gap > 0):
            raise SegmentationError(f"--max-gap must be a positive number of seconds, got "
                                    f"{max_gap}")
        tmap = self.topic_map()
        settle, circles, settle_s = self.laps(tmap)
        return {"order": self.order, "circles": circles, "settle": settle,
                "window": self.window, "topic_map": tmap, "settle_time": settle_s,
                "iteration": iteration, "max_gap_s": max_gap, "stamp": self.stamp,
                "fmt": self.fmt, "pendulum_length_m": pendulum_length,
                "path_kind": self.path_kind, "frame": self.frame}

    def read_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`ilctool.workflows.setpoint_learning.read_flight`
        (setpoint-offset commands: ``update`` with such a model, ``identify --method reference``,
        ``predict``)."""
        tmap = self.topic_map()
        settle, circles, settle_s = self.laps(tmap)
        return {"topic_map": tmap, "stamp": self.stamp, "fmt": self.fmt, "settle": settle,
                "circles": None if circles in (None, "all") else int(circles),
                "window": self.window, "settle_s": settle_s, "path_kind": self.path_kind}

    def trajectory(self, *, shaped: bool = False) -> Any:
        """The :class:`~ilctool.workflows.fit_nominal.NominalTrajectory` of ``--nominal`` when
        it is a piecewise polynomial trajectory CSV (``Duration,x^0..x^7,...``, flown once per
        flight), at ``--timescale``, ``--relative``; with ``shaped``, also when it is the
        corrections file of such a trajectory (the trajectory its offsets shape, what a flight
        of its export flies: ``fit``, ``inspect``, ``batch fit``); ``None`` otherwise (no
        ``--nominal``, or a corrections file or setpoint table of a periodic path).

        Raises
        ------
        click.UsageError
            ``--timescale`` or ``--relative`` without a trajectory CSV.
        """
        if self.trajectory_kind(shaped=shaped) is None:
            return None
        return self.files().trajectory(shaped=shaped)

    def trajectory_kind(self, *, shaped: bool = False) -> str | None:
        """Whether ``--nominal`` is a trajectory (``"csv"``; ``"corrections"``: with
        ``shaped``, the corrections file of one) or not (``None``), read from the file's
        first lines only (:meth:`~ilctool.workflows.fit_options.LogFiles.trajectory_kind`).

        Raises
        ------
        click.UsageError
            ``--timescale`` or ``--relative`` without a trajectory.
        """
        kind = self.files().trajectory_kind(shaped=shaped)
        if kind is None:
            given = self.given()
            for name in ("timescale", "relative"):
                if name in given:
                    raise click.UsageError(f"{given[name]} says how a trajectory was flown: "
                                           "give it with --nominal TRAJ.csv "
                                           "(Duration,x^0..x^7,...)")
        return kind

    def setpoint_frame(self) -> str:
        """The frame of setpoint offsets: ``inertial`` unless ``--frame`` says otherwise
        (the workflow refuses a frame it does not learn in)."""
        return self.frame or "inertial"


_FLAGS: dict[str, str] = {
    "path_kind": "--path", "settle": "--settle", "circles": "--circles",
    "settle_time": "--settle-time", "window": "--window", "frame": "--frame",
    "order": "--order", "preset_name": "--preset", "topics_file": "--topics",
    "stamp": "--stamp", "fmt": "--format", "nominal_path": "--nominal",
    "timescale": "--timescale", "relative": "--relative"}


def _log_option_decorators() -> list[Any]:
    """The click options of :class:`LogOptions`, each with its default and where it comes
    from."""
    from ilctool.workflows.command_io import PRESET_NAMES

    return [
        click.option("--path", "path_kind", type=click.Choice(PATH_CHOICES), default="auto",
                     show_default="auto: circle when the reference is a circle, else periodic",
                     help="Reference path: the paper's circle (angle phase), any periodic path "
                          "(phase 2 pi (t - t0)/T, laps counted like circles), or auto."),
        click.option("--settle", type=click.IntRange(min=0), default=None,
                     show_default=lap_default_text("settle", LAPS.settle),
                     help="Complete laps (circles) skipped after the start and after each "
                          "iteration change."),
        click.option("--circles", type=CircleCount(), default=None,
                     show_default=lap_default_text("circles", LAPS.circles),
                     help="Average the last M complete laps (circles) of the iteration; "
                          "'all': every complete lap after --settle (short real flights)."),
        click.option("--settle-time", "settle_time", type=click.FloatRange(min=0.0),
                     default=None,
                     show_default=lap_default_text("settle_time_s", LAPS.settle_time_s),
                     help="Seconds after the path begins before the first lap (the entry "
                          "transient of a vehicle stepping onto its path from a hover)."),
        click.option("--window", metavar="T0:T1", default=None,
                     show_default="none: the laps --settle and --circles choose",
                     help="Use every complete lap inside T0..T1 s (since the log start) "
                          "instead."),
        click.option("--frame", type=click.Choice(FRAME_CHOICES), default="auto",
                     show_default="auto: rotating on a circle with the rig's model, inertial "
                                  "on other paths and for setpoint offsets",
                     help="Error frame: rotating (circle: u radial, v tangential, w "
                          "vertical), inertial (x, y, z), path (along, cross, normal)."),
        click.option("--order", type=ORDER, default=str(DEFAULT_ORDER),
                     show_default=f"{DEFAULT_ORDER}, the paper's N",
                     help="Harmonics N of the Fourier series, or 'auto': the highest harmonic "
                          "significant against its standard error (recorded with the reason)."),
        click.option("--preset", "preset_name", type=click.Choice(list(PRESET_NAMES)),
                     default=None, show_default="the first preset whose topics the log has",
                     help="Topic preset: which topics hold which role."),
        click.option("--topics", "topics_file", type=click.Path(dir_okay=False), default=None,
                     show_default="none: the preset's topics",
                     help="TOML topic map: role -> topic, fields, child_frame, [defaults]."),
        click.option("--stamp", type=click.Choice(["header", "log"]), default="header",
                     show_default="header, the time of validity",
                     help="Sample time: header stamp or record (log) time."),
        click.option("--format", "fmt", default=None,
                     show_default="detected from the suffix and the magic bytes",
                     help="Log format."),
        click.option("--nominal", "nominal_file", type=click.Path(dir_okay=False),
                     default=None, show_default="none: the reference the log recorded",
                     help="Trajectory given by file: a piecewise polynomial trajectory CSV "
                          "(Duration,x^0..x^7,..., Crazyswarm's figure8.csv) flown once per "
                          "flight, whose passes are found in the log; or a corrections file "
                          "(its nominal path shaped by its offsets) or a setpoint table (.csv): "
                          "the phase of a periodic path."),
        click.option("--timescale", type=float, default=1.0,
                     show_default="1.0, as the file gives it",
                     help="Trajectory given by file: its time scale, S > 0 (Crazyswarm's "
                          "startTrajectory(timescale=S): its time t is flown at wall time "
                          "S*t)."),
        click.option("--relative", is_flag=True, default=False,
                     show_default="off: absolute positions",
                     help="Trajectory given by file: relative to where the flight starts "
                          "(the offset is found in each pass)."),
    ]


def log_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The shared options of a command that reads a log (:data:`LOG_OPTION_NAMES`), passed
    to the command as one keyword argument ``log`` (:class:`LogOptions`)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        params = {name: kwargs.pop(name) for name in LOG_OPTION_NAMES if name in kwargs}
        return func(*args, log=LogOptions.from_params(params), **kwargs)

    out: Callable[..., Any] = wrapper
    for decorator in reversed(_log_option_decorators()):
        out = decorator(out)
    return out


def fit_extra_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The options of fitting a log beyond :func:`log_options` (``fit``, ``update LOG``,
    ``batch fit|update``): ``--iteration``, ``--max-gap``, ``--pendulum-length``."""
    decorators = [
        click.option("--iteration", type=int, default=None,
                     show_default="the last in the log",
                     help="Learning iteration to fit."),
        click.option("--max-gap", "max_gap", type=float, default=0.25, show_default=True,
                     help="Longest gap between samples inside the window, s."),
        click.option("--pendulum-length", "pendulum_length", type=float, default=None,
                     show_default="log metadata, else the mean of p",
                     help="Pendulum length L, m, for the nominal p_bar."),
    ]
    for decorator in reversed(decorators):
        func = decorator(func)
    return func


def fit_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """:func:`log_options` and :func:`fit_extra_options`."""
    return log_options(fit_extra_options(func))


def parse_window(text: str | None) -> tuple[float, float] | None:
    """``"T0:T1"`` (seconds since the log start) -> ``(T0, T1)``."""
    if text is None:
        return None
    a, sep, b = text.partition(":")
    try:
        if not sep:
            raise ValueError
        t0, t1 = float(a), float(b)
    except ValueError:
        raise SegmentationError(f"--window must be T0:T1 in seconds, got {text!r}") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise SegmentationError(f"--window T0:T1 needs finite T1 > T0, got {text!r}")
    return t0, t1


def parse_outputs(text: str) -> tuple[str, ...]:
    """``"u,v,w"`` -> ``("u", "v", "w")`` (names from u, v, w, p, q)."""
    from ilctool.workflows.command_io import output_names

    OUTPUTS = output_names()
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in OUTPUTS]
    if not names or bad or len(set(names)) != len(names):
        raise SegmentationError(
            f"--outputs must be distinct names from {','.join(OUTPUTS)}, got {text!r}"
        )
    return names


def topic_map_from_options(preset_name: str | None, topics_file: str | None) -> TopicMap | None:
    """The topic map of ``--preset`` and ``--topics`` (``None``: auto-detect)."""
    return LogFiles(preset_name, topics_file).topic_map()


class GammaType(click.ParamType):
    """A learning rate ``0 < gamma <= 1`` or ``auto``."""

    name = "GAMMA|auto"

    def convert(self, value, param, ctx):
        if isinstance(value, float) or value == "auto":
            return value
        try:
            g = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is neither a number nor 'auto'", param, ctx)
        if not 0.0 < g <= 1.0:
            self.fail(f"gamma must satisfy 0 < gamma <= 1, got {value}", param, ctx)
        return g


GAMMA = GammaType()


def law_options(func):
    """The learning law and the convergence monitor (``update`` and ``learn``)."""
    from ilctool.workflows.command_io import law_defaults

    law = law_defaults()
    DEFAULT_PROCESS_NOISE, DEFAULT_ALPHA = law["process_noise"], law["alpha"]
    ON_DIVERGENCE, DEFAULT_GAMMA, LAWS = law["on_divergence"], law["gamma"], law["laws"]

    options = [
        click.option("--gamma", type=GAMMA, default=DEFAULT_GAMMA, show_default=True,
                     help="Learning rate 0 < gamma <= 1, or auto: the Kalman law (full step "
                          "on the Kalman estimate of the repeatable error, large while it is "
                          "uncertain, shrinking as it settles)."),
        click.option("--law", type=click.Choice(LAWS), default=None,
                     help="fixed: step -gamma pinv(J) e on the measured error (Eq. 25); "
                          "kalman: on the filtered error (gamma scales it). Default: kalman "
                          "with --gamma auto, else fixed."),
        click.option("--process-noise", type=click.FloatRange(0.0, None), default=None,
                     help="kalman: drift of each repeatable error coefficient per iteration, "
                          f"m (default {DEFAULT_PROCESS_NOISE:g}, or that of --previous)."),
        click.option("--on-divergence", type=click.Choice(ON_DIVERGENCE), default="warn",
                     show_default=True,
                     help="When the error grew against the prediction: warn, or roll back to "
                          "the best corrections so far with a halved step."),
        click.option("--alarm-probability", "alpha", default=DEFAULT_ALPHA, show_default=True,
                     type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True),
                     help="False-alarm probability of the monitor's chi-square test."),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def resolve_law(gamma: float | str, law: str | None) -> tuple[str, float]:
    """``(law, gamma)`` from ``--gamma`` and ``--law``: ``auto`` means the Kalman law with a
    full step."""
    if gamma == "auto":
        if law == "fixed":
            raise click.UsageError("--gamma auto is the kalman law; it cannot go with "
                                   "--law fixed")
        return "kalman", 1.0
    return law or "fixed", float(gamma)


# ---------------------------------------------------------------------------------------
# -v and -q: before or after the command's name
# ---------------------------------------------------------------------------------------
#: Commands whose standard output is the result asked for (not a summary): -q keeps it.
QUIET_KEEPS_OUTPUT = frozenset({"inspect"})


def apply_verbosity(ctx: click.Context, *, verbose: int = 0, quiet: bool = False) -> None:
    """Record ``-v`` (counted) and ``-q`` on the root context and set logging and standard
    output accordingly (``-q``: no summaries on stdout, warnings and errors stay on stderr);
    called by the group for options before the command's name and by every command for
    those after it, so both add up."""
    import contextlib
    import logging
    import sys

    root = ctx.find_root()
    root.ensure_object(dict)
    obj = root.obj
    obj["verbose"] = int(obj.get("verbose", 0)) + int(verbose)
    was_quiet = bool(obj.get("quiet", False))
    obj["quiet"] = was_quiet or quiet
    level = (logging.WARNING if obj["quiet"] else
             (logging.DEBUG if obj["verbose"] > 1 else logging.INFO))
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr, force=True)
    if obj["quiet"] and not was_quiet and not obj.get("stdout_silenced"):
        # the command's name: the group's invoked subcommand, or a command's own path
        words = ctx.command_path.split()
        command = (root.invoked_subcommand if ctx is root
                   else (words[1] if len(words) > 1 else None))
        if command not in QUIET_KEEPS_OUTPUT:
            obj["stdout_silenced"] = True
            devnull = root.with_resource(open(os.devnull, "w"))  # closed after the command
            root.with_resource(contextlib.redirect_stdout(devnull))


def _verbosity_callback(kind: str) -> Callable[[click.Context, click.Parameter, Any], None]:
    def callback(ctx: click.Context, _param: click.Parameter, value: Any) -> None:
        if ctx.resilient_parsing or not value:
            return
        if kind == "verbose":
            apply_verbosity(ctx, verbose=int(value))
        else:
            apply_verbosity(ctx, quiet=True)
    return callback


def add_global_options(command: click.Command) -> click.Command:
    """Give ``command`` (and, for a group, each of its commands) ``-v/--verbose`` and
    ``-q/--quiet`` after its name, as the ``ilctool`` group has them before it."""
    names = {opt for p in command.params for opt in getattr(p, "opts", [])}
    if "-v" not in names:
        command.params.append(click.Option(
            ["-v", "--verbose"], count=True, expose_value=False,
            callback=_verbosity_callback("verbose"),
            help="More output; tracebacks on errors (also before the command's name)."))
    if "-q" not in names:
        command.params.append(click.Option(
            ["-q", "--quiet"], is_flag=True, expose_value=False,
            callback=_verbosity_callback("quiet"),
            help="Only warnings and errors (also before the command's name)."))
    if isinstance(command, click.Group):
        for sub in command.commands.values():
            add_global_options(sub)
    return command
