"""A setpoint-offset model from ordinary flights, written to a file (``ilctool identify --method
reference``): :func:`identify_reference_file` reads the flights (or each log's pass of a
trajectory), fits the closed loop's setpoint response
(:func:`ilctool.workflows.setpoint_model.identify_reference`), compares it with a reference
model, attaches the verdict and writes the model."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.paths.nominal import AXES
from ilctool.core.types import HarmonicModel
from ilctool.errors import IdentificationError, IlcError, ModelError, SegmentationError
from ilctool.io.files import read_model, write_model
from ilctool.workflows._options import check_int, check_path, merged
from ilctool.workflows.nominal_flight import read_pass_flight
from ilctool.workflows.setpoint_learning import read_flight
from ilctool.workflows.setpoint_model import DEFAULT_HARMONICS, identify_reference, model_at
from ilctool.workflows.verdicts import model_verdict

__all__ = ["POOLS", "ReferenceOptions", "ReferenceOutcome", "identify_reference_file"]

#: How :func:`identify_reference_file` pools the axes: one fit for x and y, or one per axis.
POOLS = ("horizontal", "each")


@dataclass(frozen=True)
class ReferenceOptions:
    """How :func:`identify_reference_file` reads the flights and fits the model.

    Parameters
    ----------
    harmonics : int
        Harmonics ``J_k`` the model file carries.
    pool : {"horizontal", "each"}
        One parametric fit for x and y together, or one per axis (:data:`POOLS`).
    frame : str
        The frame of the setpoint offsets (``inertial``).
    read : mapping
        Keyword arguments of :func:`ilctool.workflows.setpoint_learning.read_flight` (topic
        map, stamp, format, laps, window, path kind).
    trajectory : NominalTrajectory, optional
        The trajectory each log flew once (``--nominal TRAJ.csv``): each log's pass is its one
        lap, and a log given as ``LOG=S`` flew it at timescale ``S``.
    reference_path : path, optional
        A harmonic-form setpoint model to compare with.

    Raises
    ------
    TypeError
        A value of the wrong type.
    IdentificationError
        ``harmonics`` below 1 or ``pool`` not a choice (a ``ValueError``).
    """

    harmonics: int = DEFAULT_HARMONICS
    pool: str = "horizontal"
    frame: str = "inertial"
    read: Mapping[str, Any] = field(default_factory=dict)
    trajectory: Any = None
    reference_path: str | os.PathLike[str] | None = None

    def __post_init__(self) -> None:
        check_int(self, "harmonics", 1)
        if self.pool not in POOLS:
            raise IdentificationError(f"pool must be one of {', '.join(POOLS)}, got "
                                      f"{self.pool!r}")
        if not isinstance(self.read, Mapping):
            raise TypeError("read must be a mapping of read_flight's keyword arguments")
        check_path(self, "reference_path")


@dataclass(frozen=True, eq=False)
class ReferenceOutcome:
    """What :func:`identify_reference_file` identified and wrote.

    Attributes
    ----------
    model : HarmonicModel
        The setpoint-offset model as written (its verdict in ``parameters``).
    points : list of ResponsePoint
        The measured responses ``G(j k w)`` per axis.
    fits : list of SecondOrderDelay
        The parametric fit of each axis of :attr:`axes`.
    axes : tuple of str
        The axes, in the order of :attr:`fits`.
    reference_difference : list of float or None
        Per harmonic ``k = 1..``, ``|J_k - J_ref| / |J_ref|`` with the reference model.
    verdict : str
        ``ok`` or ``poor`` (:func:`ilctool.workflows.verdicts.model_verdict`).
    reasons : tuple of str
        Why poor.
    warnings : tuple of str
        The model's warnings (also in the file).
    flights : int
        The flights read.
    path : Path
        The model file written.
    """

    model: HarmonicModel
    points: list[Any]
    fits: list[Any]
    axes: tuple[str, ...]
    reference_difference: list[float] | None
    verdict: str
    reasons: tuple[str, ...]
    warnings: tuple[str, ...]
    flights: int
    path: Path


def _pass_flights(logs: Sequence[str], trajectory: Any, read: Mapping[str, Any]) -> list[Any]:
    """Each log's pass of the trajectory as a one-lap flight; a log given as ``LOG=S`` was
    flown at timescale S (else the trajectory's own)."""
    flights = []
    for item in logs:
        path, sep, scale = item.rpartition("=")
        spec = trajectory
        if sep:
            try:
                spec = replace(trajectory, trajectory=trajectory.trajectory.with_timescale(
                    float(scale)))
            except (ValueError, IlcError):
                raise SegmentationError(f"{item}: LOG=S gives the timescale S > 0 the log "
                                        f"flew the trajectory at, got {scale!r}") from None
        else:
            path = item
        flights.append(read_pass_flight(path, spec, topic_map=read["topic_map"],
                                        stamp=read["stamp"], fmt=read["fmt"],
                                        window=read["window"]))
    return flights


def identify_reference_file(output: str | os.PathLike[str], logs: Sequence[str], *,
                            options: ReferenceOptions | None = None, force: bool = False,
                            **changes: Any) -> ReferenceOutcome:
    """A setpoint-offset model from ordinary flights (``ilctool identify --method
    reference``), with its verdict, written to ``output``.

    Parameters
    ----------
    output : path
        The model file to write (the caller guards it first; the write checks again).
    logs : sequence of str
        The flights' logs (``LOG=S`` with a trajectory: flown at timescale S).
    options : ReferenceOptions, optional
        Default :class:`ReferenceOptions`.
    force : bool
        Replace an existing ``output``.
    **changes
        Fields of :class:`ReferenceOptions` overriding those of ``options``.

    Raises
    ------
    ModelError
        The reference model is not a harmonic-form setpoint model.
    IlcError
        From reading the flights and fitting the model.
    """
    opts = merged(ReferenceOptions, options, changes, "identify_reference_file")
    harmonics = opts.harmonics
    ref: HarmonicModel | None = None
    if opts.reference_path is not None:  # before the work: a wrong kind of model is refused
        read = read_model(opts.reference_path)
        if not isinstance(read, HarmonicModel):
            raise ModelError(f"{Path(opts.reference_path).name}: --reference-model needs a "
                             "harmonic-form setpoint model")
        ref = read
    if opts.trajectory is not None:
        flights = _pass_flights(logs, opts.trajectory, opts.read)
    else:
        flights = [read_flight(path, **opts.read) for path in logs]
    model, points, fits = identify_reference(flights, harmonics=harmonics, frame=opts.frame,
                                             pool=opts.pool)
    difference = None
    if ref is not None:
        ref_h = model_at(ref, model.omega, harmonics)
        difference = [float(np.linalg.norm(model.J[k - 1] - ref_h.J[k - 1])
                            / max(float(np.linalg.norm(ref_h.J[k - 1])), 1e-300))
                      for k in range(1, harmonics + 1)]
    verdict, reasons = model_verdict(model.parameters)
    warnings = tuple(f"verdict: poor: {r}; the model does not explain its own data, so update "
                     "and predict with it are unreliable (more laps, more speeds, or --pool "
                     "each)" for r in reasons)
    model = replace(model, parameters={**model.parameters,
                                       "verdict": {"verdict": verdict, "reasons": reasons}},
                    warnings=warnings)
    path = write_model(output, model, force=force)
    return ReferenceOutcome(model=model, points=list(points), fits=list(fits),
                            axes=tuple(AXES), reference_difference=difference,
                            verdict=verdict, reasons=tuple(reasons), warnings=warnings,
                            flights=len(flights), path=path)
