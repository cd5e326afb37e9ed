"""Options shared by several commands, defined once."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import click

from ilctool.errors import FileFormatError, LogFormatError, SegmentationError

if TYPE_CHECKING:
    from ilctool.core.types import FourierFit
    from ilctool.io.topics import LapDefaults, TopicMap

__all__ = ["ORDER", "CircleCount", "InputPath", "OrderType", "fit_from_options",
           "FIT_LAPS", "PREDICT_LAPS", "lap_default_text", "resolve_laps",
           "fit_log_options", "fit_options", "force_option", "frame_option", "law_options",
           "log_source_options",
           "name_values", "output_option", "parse_outputs", "parse_window", "progress_enabled",
           "resolve_law", "stack_read_options", "topic_map_from_options"]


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


def output_option(help_text: str = "Output file.", required: bool = True):
    """``-o/--output PATH``."""
    return click.option(
        "-o", "--output", "output", type=click.Path(dir_okay=False), required=required,
        help=help_text,
    )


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


def _topic_options() -> list[Any]:
    """``--preset`` and ``--topics``: which topics of a log hold which role."""
    from ilctool.io.topics import PRESET_NAMES

    return [
        click.option("--preset", "preset_name", type=click.Choice(list(PRESET_NAMES)), default=None,
                     help="Topic preset (default: the first preset whose topics the log has)."),
        click.option("--topics", "topics_file", type=click.Path(dir_okay=False), default=None,
                     help="TOML topic map: role -> topic, fields, child_frame."),
    ]


def _reading_options() -> list[Any]:
    """``--stamp`` and ``--format``: how a log's samples are read."""
    return [
        click.option("--stamp", type=click.Choice(["header", "log"]), default="header",
                     show_default=True, help="Sample time: header stamp or record (log) time."),
        click.option("--format", "fmt", default=None, help="Log format (default: detected)."),
    ]


def log_source_options(func):
    """``--preset``, ``--topics``, ``--stamp``, ``--format`` (``inspect``, ``batch inspect``)."""
    for decorator in reversed([*_topic_options(), *_reading_options()]):
        func = decorator(func)
    return func


def _builtin_laps(settle: int, circles: int | str | None, settle_time_s: float) -> LapDefaults:
    from ilctool.io.topics import LapDefaults

    return LapDefaults(settle, circles, settle_time_s)


#: Built-in lap choice of ``fit``, ``update``, ``batch`` and ``identify`` (the simulator's
#: flights: 2 settling circles, the last 3 measured; laps start where the path does).
FIT_LAPS = _builtin_laps(2, 3, 0.0)
#: Built-in lap choice of ``predict LOG``: every complete lap after the first.
PREDICT_LAPS = _builtin_laps(1, "all", 0.0)


def lap_default_text(key: str, builtin: object, *, preset_applies: str = "") -> str:
    """What ``--help`` shows as the default of ``--settle``, ``--circles`` or ``--settle-time``
    (``key``: a :class:`~ilctool.io.topics.LapDefaults` field): the built-in value and where
    a preset's or a topic map's ``[defaults]`` replace it (``preset_applies``: when, if not
    always)."""
    from ilctool.io.topics import TABLE_PRESETS

    def text(value: object) -> str:
        return f"{value:g}" if isinstance(value, float) else str(value)

    parts = [text(builtin)]
    for name, factory in TABLE_PRESETS.items():
        value = getattr(factory().defaults, key)
        if value is not None and text(value) != text(builtin):
            parts.append(f"{text(value)} with --preset {name}")
    parts.append("a --topics map's [defaults]")
    return ", or ".join(parts) + (f" ({preset_applies})" if preset_applies else "")


def resolve_laps(tmap: TopicMap | None, builtin: LapDefaults, *, settle: int | None,
                 circles: int | str | None, settle_time: float | None = None
                 ) -> tuple[int, int | str | None, float]:
    """``(settle, circles, settle_time)``: an option given on the command line (not ``None``)
    wins, then the topic map's :class:`~ilctool.io.topics.LapDefaults` (``--preset
    nanobench``, a ``--topics`` map's ``[defaults]``), then the command's ``builtin``."""

    def pick(given: Any, key: str) -> Any:
        if given is not None:
            return given
        mapped = getattr(tmap.defaults, key) if tmap is not None else None
        return mapped if mapped is not None else getattr(builtin, key)

    return (int(pick(settle, "settle")), pick(circles, "circles"),
            float(pick(settle_time, "settle_time_s")))


def fit_options(func):
    """The options of fitting a log (``ilctool fit``, ``ilctool update LOG``)."""
    decorators = [
        click.option("--order", type=ORDER, default="1", show_default=True,
                     help="Harmonics N of the Fourier series, or 'auto': the highest harmonic "
                          "significant against its standard error (recorded with the reason)."),
        click.option("--circles", type=CircleCount(), default=None,
                     show_default=lap_default_text("circles", FIT_LAPS.circles),
                     help="Average the last M complete circles of the iteration; 'all': "
                          "every complete circle after --settle (short real flights)."),
        click.option("--settle", type=click.IntRange(min=0), default=None,
                     show_default=lap_default_text("settle", FIT_LAPS.settle),
                     help="Complete circles skipped after the start and after each iteration "
                          "change."),
        click.option("--window", metavar="T0:T1", default=None,
                     help="Use every complete circle inside T0..T1 s (since the log start) "
                          "instead."),
        click.option("--iteration", type=int, default=None,
                     help="Learning iteration to fit (default: the last in the log)."),
        *_topic_options(),
        click.option("--max-gap", "max_gap", type=float, default=0.25, show_default=True,
                     help="Longest gap between samples inside the window, s."),
        *_reading_options(),
        click.option("--pendulum-length", "pendulum_length", type=float, default=None,
                     help="Pendulum length L, m, for the nominal p_bar (default: log "
                          "metadata, else the mean of p)."),
    ]
    for decorator in reversed(decorators):
        func = decorator(func)
    return func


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
    from ilctool.core.segmentation import OUTPUTS

    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in OUTPUTS]
    if not names or bad or len(set(names)) != len(names):
        raise SegmentationError(
            f"--outputs must be distinct names from {','.join(OUTPUTS)}, got {text!r}"
        )
    return names


def topic_map_from_options(preset_name: str | None, topics_file: str | None) -> TopicMap | None:
    """The topic map of ``--preset`` and ``--topics`` (``None``: auto-detect)."""
    from ilctool.io.topics import load_topic_map, preset

    if preset_name is None and topics_file is None:
        return None
    base = preset(preset_name) if preset_name is not None else None
    if topics_file is not None:
        return load_topic_map(topics_file, base)
    return base


def fit_log_options(*, order: int | str, circles: int | str | None, settle: int | None,
                    window: str | None, iteration: int | None, preset_name: str | None,
                    topics_file: str | None, max_gap: float, stamp: str, fmt: str | None,
                    pendulum_length: float | None,
                    settle_time: float | None = None) -> dict[str, Any]:
    """The values of :func:`fit_options` as keyword arguments of
    :func:`~ilctool.workflows.fit.fit_log` (all but ``outputs``); ``--settle``, ``--circles``
    and ``--settle-time`` not given (``None``) are the topic map's defaults, else
    :data:`FIT_LAPS`."""
    if not (math.isfinite(max_gap) and max_gap > 0):
        raise SegmentationError(f"--max-gap must be a positive number of seconds, got {max_gap}")
    tmap = topic_map_from_options(preset_name, topics_file)
    settle, circles, settle_s = resolve_laps(tmap, FIT_LAPS, settle=settle, circles=circles,
                                             settle_time=settle_time)
    return {"order": order, "circles": circles, "settle": settle, "window": parse_window(window),
            "topic_map": tmap, "settle_time": settle_s,
            "iteration": iteration, "max_gap_s": max_gap, "stamp": stamp, "fmt": fmt,
            "pendulum_length_m": pendulum_length}


def fit_from_options(log_path: str, outputs: tuple[str, ...], **fit_opts: Any) -> FourierFit:
    """Run :func:`~ilctool.workflows.fit.fit_log` with the values of :func:`fit_options`."""
    from ilctool.workflows.fit import fit_log

    return fit_log(log_path, outputs=outputs, **fit_log_options(**fit_opts))


def stack_read_options(*, circles: int | str | None, settle: int | None, window: str | None,
                       preset_name: str | None, topics_file: str | None, stamp: str = "header",
                       fmt: str | None = None, settle_time: float | None = None,
                       builtin: LapDefaults = FIT_LAPS) -> dict[str, Any]:
    """Keyword arguments of :func:`ilctool.workflows.stack.read_flight` from the fit options
    (setpoint-offset commands: ``update`` with such a model, ``identify --method reference``,
    ``predict``); options not given (``None``) are the topic map's defaults, else
    ``builtin``'s (:func:`resolve_laps`)."""
    tmap = topic_map_from_options(preset_name, topics_file)
    settle, circles, settle_s = resolve_laps(tmap, builtin, settle=settle, circles=circles,
                                             settle_time=settle_time)
    return {"topic_map": tmap, "stamp": stamp, "fmt": fmt, "settle": settle,
            "circles": None if circles in (None, "all") else int(circles),
            "window": parse_window(window), "settle_s": settle_s}


#: ``--settle-time`` of ``fit`` and the setpoint-offset commands (``identify --method
#: reference``, ``predict``, ``update`` with a setpoint-offset model).
settle_time_option = click.option(
    "--settle-time", type=click.FloatRange(min=0.0), default=None,
    show_default=lap_default_text("settle_time_s", FIT_LAPS.settle_time_s),
    help="Seconds after the path begins before the first lap (the entry transient of a "
         "vehicle stepping onto its path from a hover).")


frame_option = click.option(
    "--frame", type=click.Choice(["inertial"]), default="inertial", show_default=True,
    help="Frame of setpoint offsets and their error (x, y, z; m).")


class _Gamma(click.ParamType):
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


def law_options(func):
    """The learning law and the convergence monitor (``update`` and ``learn``)."""
    from ilctool.core.kalman import DEFAULT_PROCESS_NOISE
    from ilctool.core.learning import DEFAULT_GAMMA
    from ilctool.core.monitor import DEFAULT_ALPHA, ON_DIVERGENCE
    from ilctool.core.supervised import LAWS

    options = [
        click.option("--gamma", type=_Gamma(), default=DEFAULT_GAMMA, show_default=True,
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


# -------------------------------------------------- flights of an uploaded trajectory (once)
def trajectory_options(func=None, *, per_log: bool = False):  # noqa: ANN001, ANN201
    """``--timescale`` and ``--relative``: how the trajectory of ``--nominal TRAJ.csv`` (a
    piecewise polynomial CSV, Crazyswarm's ``figure8.csv`` layout) was flown. ``per_log``:
    ``--timescale`` may list one value per LOG (``2,2,1``; commands that read several logs)."""
    if func is None:
        return lambda f: trajectory_options(f, per_log=per_log)
    decorators = [
        click.option("--timescale", type=str if per_log else float,
                     default="1" if per_log else 1.0, show_default=True,
                     help="With --nominal TRAJ.csv: the trajectory was started at this "
                          "timescale (Crazyswarm's startTrajectory(timescale=S): its time t is "
                          "flown at wall time S*t)"
                          + ("; one for every LOG or a comma-separated list, one per LOG."
                             if per_log else ".")),
        click.option("--relative", is_flag=True,
                     help="With --nominal TRAJ.csv: the trajectory was started relative to the "
                          "vehicle's position (the offset is found in each pass)."),
    ]
    for decorator in reversed(decorators):
        func = decorator(func)
    return func


def nominal_trajectory(nominal_file: str | None, timescale: float, relative: bool) -> Any:
    """The :class:`~ilctool.workflows.fit_nominal.NominalTrajectory` of ``--nominal`` when it
    is a trajectory CSV, else ``None`` (a corrections file or a setpoint table: the periodic
    path's nominal).

    Raises
    ------
    SegmentationError
        ``--timescale`` or ``--relative`` without a trajectory file.
    """
    from ilctool.workflows.fit_nominal import is_trajectory_file, load_trajectory

    if nominal_file is not None and is_trajectory_file(nominal_file):
        return load_trajectory(nominal_file, timescale=timescale, relative=relative)
    if timescale != 1.0 or relative:
        raise SegmentationError("--timescale and --relative say how a trajectory was flown: "
                                "give it with --nominal TRAJ.csv (Duration,x^0..x^7,...)")
    return None


def parse_timescales(text: str, count: int) -> list[float]:
    """``--timescale`` of a command that reads ``count`` logs: one value for all, or one per
    log (``"2,2,1"``).

    Raises
    ------
    SegmentationError
        Not numbers, or a list of another length.
    """
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise SegmentationError(f"--timescale must be a number or a comma-separated list of "
                                f"numbers, got {text!r}") from None
    if len(values) == 1:
        return values * count
    if len(values) != count:
        raise SegmentationError(f"--timescale lists {len(values)} values for {count} logs")
    return values
