"""What ``ilctool fit`` and ``ilctool inspect`` do, from their parsed options to the file
written and what they print: the outputs checked first (before any slow reading), then the
files named beside the log read (topic map, nominal path or trajectory), the log fitted or
described, the result written.

>>> result = fit_to_file(FitRequest(Path("flight.csv"), Path("fit.json"),
...                                 FitOptions(path_kind="auto")))   # doctest: +SKIP
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ilctool.core.types import FourierFit
from ilctool.errors import SegmentationError
from ilctool.io.files import write_fit
from ilctool.io.outputs import atomic_write_text, check_outputs
from ilctool.workflows.fit import LogDescription, describe_log
from ilctool.workflows.fit_options import FitOptions, LogFiles

__all__ = ["FitRequest", "FitResult", "fit_to_file", "InspectRequest", "Inspection",
           "inspect_log"]


@dataclass(frozen=True)
class FitRequest:
    """What ``ilctool fit`` was asked.

    Attributes
    ----------
    log, output : Path
        The log, and the fit file to write.
    options : FitOptions
        How the log is read and fitted; its ``topic_map`` and ``nominal`` come from
        ``files``, ``path_kind="auto"`` with a nominal path of a periodic path is periodic,
        and a ``None`` of the laps is the topic map's ``[defaults]``.
    files : LogFiles
        The topic map and the nominal path or trajectory, by file.
    force : bool
        Overwrite an existing output.
    """

    log: Path
    output: Path
    options: FitOptions
    files: LogFiles = field(default_factory=LogFiles)
    force: bool = False


@dataclass(frozen=True)
class FitResult:
    """The fit written, where, and how long fitting took (s, wall clock, without writing)."""

    fit: FourierFit
    path: Path
    elapsed_s: float


def fit_to_file(request: FitRequest) -> FitResult:
    """Fit ``request.log`` and write the fit file.

    A trajectory flown once per flight (``files.nominal_file`` a trajectory CSV, or the
    corrections file of one): every pass found (inside ``window``) is fitted, inertial x, y,
    z (:func:`~ilctool.workflows.fit_nominal.fit_nominal_log`); else the laps
    (:func:`~ilctool.workflows.fit.fit_log`), the phase of a periodic path aligned to a
    nominal path when one is given.

    Raises
    ------
    OutputExistsError, OutputError
        The output exists (without ``force``) or is an input; checked first.
    IlcError
        The log, the topic map or the nominal file refused (one line naming the file).
    """
    files, opts = request.files, request.options
    check_outputs([request.output], inputs=[request.log, files.topics_file, files.nominal_file],
                  force=request.force)
    t_start = time.perf_counter()
    trajectory = files.trajectory(shaped=True)
    fit: FourierFit
    if trajectory is not None:
        from ilctool.workflows.fit_nominal import fit_nominal_log

        fit = fit_nominal_log(request.log, trajectory, order=opts.order, window=opts.window,
                              topic_map=files.topic_map(), stamp=opts.stamp, fmt=opts.fmt,
                              max_gap_s=opts.max_gap_s, order_cap=opts.order_cap,
                              frame=opts.frame)
    else:
        from ilctool.workflows.fit import fit_log

        check_max_gap(opts.max_gap_s)
        opts = replace(opts, topic_map=files.topic_map())
        nominal = files.periodic_nominal()
        if nominal is not None:
            # the phase of a nominal path is a periodic path's
            opts = replace(opts, nominal=nominal, path_kind="periodic"
                           if opts.path_kind == "auto" else opts.path_kind)
        fit = fit_log(request.log, opts)
    elapsed = time.perf_counter() - t_start
    write_fit(request.output, fit, force=request.force)
    return FitResult(fit, request.output, elapsed)


def check_max_gap(max_gap_s: float) -> None:
    """Refuse a ``--max-gap`` that is not a positive number of seconds.

    Raises
    ------
    SegmentationError
    """
    if not (isinstance(max_gap_s, int | float) and 0 < max_gap_s < float("inf")):
        raise SegmentationError(f"--max-gap must be a positive number of seconds, got "
                                f"{max_gap_s}")


@dataclass(frozen=True)
class InspectRequest:
    """What ``ilctool inspect`` was asked.

    Attributes
    ----------
    log : Path
    files : LogFiles
        The topic map, and a trajectory whose passes to find.
    path_kind : {"auto", "circle", "periodic"}
        Also describe the periodic path (``periodic``; ``auto``: when there is no circle).
    stamp, fmt : str
        How samples are read.
    output : Path, optional
        Also write the description as JSON here.
    force : bool
        Overwrite an existing ``output``.
    """

    log: Path
    files: LogFiles = field(default_factory=LogFiles)
    path_kind: str = "auto"
    stamp: str = "header"
    fmt: str | None = None
    output: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class Inspection:
    """A log described: the description, its JSON document (with ``nominal``: the passes of
    the trajectory when one was given) and those passes (or ``None``)."""

    description: LogDescription
    document: dict[str, Any]
    passes: dict[str, Any] | None


def inspect_log(request: InspectRequest) -> Inspection:
    """Describe a log (:func:`~ilctool.workflows.fit.describe_log`), the passes of a trajectory
    in it (:func:`~ilctool.workflows.fit_nominal.describe_passes`), and write the JSON document
    to ``output`` when asked (checked before the log is read).

    Raises
    ------
    OutputExistsError, OutputError, LogFormatError, TopicError, FileFormatError
        One line naming the file.
    """
    files = request.files
    if request.output is not None:
        check_outputs([request.output], inputs=[request.log, files.topics_file,
                                                files.nominal_file], force=request.force)
    trajectory = files.trajectory(shaped=True)
    desc = describe_log(request.log, files.topic_map(), fmt=request.fmt, stamp=request.stamp,
                        path_kind=request.path_kind)
    doc = desc.to_dict()
    passes = None
    if trajectory is not None:
        from ilctool.workflows.fit_nominal import describe_passes

        passes = describe_passes(request.log, trajectory, topic_map=files.topic_map(),
                                 stamp=request.stamp, fmt=request.fmt)
        doc["nominal"] = passes
    if request.output is not None:
        atomic_write_text(request.output, json.dumps(doc, indent=2, sort_keys=True) + "\n",
                          force=request.force)
    return Inspection(desc, doc, passes)
