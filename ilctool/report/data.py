"""What a report shows, gathered from any report target into plain objects (numbers, no plotting).

Both outputs draw from :class:`ReportData`: the static figure (:mod:`ilctool.report.figures`)
and the interactive page (:mod:`ilctool.report.html`).
:func:`ilctool.report.gather_kinds.gather` makes one from

- a directory written by ``ilctool learn`` (``history.json``; the rig),
- a directory written by ``ilctool learn --vehicle quad`` (``flight<i>.mcap`` flown with
  ``corr<i>.json``, ``model.json``; its fits are made here from the flights, as the loop made
  them, :func:`ilctool.workflows.setpoint_learning.error_fit`),
- a directory of fit (and corrections) files, or one fit file,
- a ``batch`` output directory (``summary.csv``; :mod:`ilctool.report.batch_data`).

Iterations keep the numbers their files record; fits that record none are placed in file-name
order and the axis says so. Samples drawn (paths, errors over a lap) are decimated to
:data:`MAX_POINTS_PER_TRACE` per flight so a page stays small.

long module: one gatherer per kind of target and the per-view arrays they share; each piece is a
short function, split further only at the cost of passing the same few objects around.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool.core.learning.pinv import model_jacobians
from ilctool.core.types import FourierFit, HarmonicModel, harmonic_to_complex
from ilctool.errors import IlcError
from ilctool.io.files import read_corrections, read_model
from ilctool.io.topics import PRESET_NAMES, preset
from ilctool.rig.parameters import INPUT_UNITS
from ilctool.workflows.log_tracks import open_reader, read_signal, role_track

if TYPE_CHECKING:
    from ilctool.io.topics import TopicMap
    from ilctool.report.batch_data import BatchTable

__all__ = ["CorrectionCurve", "FitEntry", "LapError", "MAX_POINTS_PER_TRACE", "ModelGain",
           "PathTrace", "ReportData", "Series", "convergence_series", "decimate", "fitted_series",
           "iteration_means",
           "log_warning", "model_gains", "phase_grid", "points_per_flight", "read_positions",
           "sha256_of", "traces_of", "versions", "PHASE_GRID_POINTS"]

#: Samples of one flight drawn at most (paths, measured errors over a lap).
MAX_POINTS_PER_TRACE = 600
#: Samples of all flights of a view drawn at most: many flights share it (at least
#: :data:`MIN_POINTS_PER_TRACE` each): the paths (lines), and the measured errors over a lap
#: (markers, slower to draw: fewer).
MAX_POINTS_PER_VIEW = 20_000
MAX_ERROR_POINTS_PER_VIEW = 6_000
MIN_POINTS_PER_TRACE = 60


def points_per_flight(flights: int, budget: int = MAX_POINTS_PER_VIEW) -> int:
    """Samples kept of each of ``flights`` flights in one view of ``budget`` samples."""
    return max(MIN_POINTS_PER_TRACE,
               min(MAX_POINTS_PER_TRACE, budget // max(flights, 1)))
#: Points of a fitted series or a correction over one lap.
PHASE_GRID_POINTS = 181
#: Quad setpoint offsets are limited to this unless the corrections record a limit, m
#: (:data:`ilctool.workflows.setpoint_learning.DEFAULT_OFFSET_LIMIT_M`).
QUAD_OFFSET_LIMIT_M = 1.0


@dataclass(frozen=True)
class FitEntry:
    """One fitted flight: its iteration as its files record it (None: not recorded)."""

    iteration: int | None
    label: str
    fit: FourierFit
    fit_path: Path | None = None
    log_path: Path | None = None
    corrections_path: Path | None = None
    verdict: str | None = None
    action: str | None = None
    predicted_norm: float | None = None
    measured_norm: float | None = None


@dataclass(frozen=True)
class Series:
    """One convergence series: a value per entry (None: not defined), m, and its noise floor."""

    key: str
    label: str
    group: str  # "harmonic" or "peak"
    values: tuple[float | None, ...]
    floor: float | None


@dataclass(frozen=True, eq=False)
class PathTrace:
    """The path one flight flew over its fitted laps (decimated), with the nominal.

    ``measured``, ``reference``: (n, 3) m; ``phase_deg``: phase within the lap, deg;
    ``lap``: lap index; ``error_m``: 3-D distance measured - reference, m."""

    label: str
    iteration: int | None
    measured: np.ndarray
    reference: np.ndarray
    phase_deg: np.ndarray
    lap: np.ndarray
    error_m: np.ndarray


@dataclass(frozen=True, eq=False)
class LapError:
    """The error of one flight over one lap in the fit's frame: measured samples (decimated,
    possibly none when the frame cannot be rebuilt from the log) and the fitted series."""

    label: str
    iteration: int | None
    frame: str
    outputs: tuple[str, ...]
    theta_deg: np.ndarray
    measured: np.ndarray
    lap: np.ndarray
    grid_deg: np.ndarray
    fitted: np.ndarray


@dataclass(frozen=True, eq=False)
class CorrectionCurve:
    """The corrections flown in one iteration over one lap, per input (units in ``units``)."""

    label: str
    iteration: int
    inputs: tuple[str, ...]
    units: tuple[str, ...]
    grid_deg: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class ModelGain:
    """Gain and phase of one output/input pair of the model at harmonic ``k``."""

    k: int
    output: str
    input: str
    gain: float
    gain_se: float | None
    phase_deg: float
    phase_se_deg: float | None
    unit: str


@dataclass
class ReportData:
    """Everything a report draws and lists (see the module docstring)."""

    kind: str  # learn, learn-quad, fits, fit, batch
    target: Path
    title: str
    subtitle: str
    entries: list[FitEntry] = field(default_factory=list)
    floor: FitEntry | None = None
    series: list[Series] = field(default_factory=list)
    iteration_axis: str = "iteration"
    paths: list[PathTrace] = field(default_factory=list)
    lap_errors: list[LapError] = field(default_factory=list)
    corrections: list[CorrectionCurve] = field(default_factory=list)
    limits: dict[str, float] = field(default_factory=dict)
    model_gains: list[ModelGain] = field(default_factory=list)
    model_note: str = ""
    warnings: list[tuple[str, str]] = field(default_factory=list)
    settings: list[tuple[str, str]] = field(default_factory=list)
    provenance: list[tuple[str, str, str]] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)
    batch: BatchTable | None = None

    @property
    def x_values(self) -> list[float]:
        """Where each entry sits on the iteration axis: its iteration, else its position."""
        if self.iteration_axis == "iteration":
            return [float(e.iteration) for e in self.entries]  # type: ignore[arg-type]
        return [float(i) for i in range(len(self.entries))]


# ------------------------------------------------------------------------------ computations
def convergence_series(entries: Sequence[FitEntry], floor: FitEntry | None) -> list[Series]:
    """``||a0||``, ``||a_k||``, ``||b_k||`` over all outputs (m), the peak horizontal and height
    errors, a value per entry, each with the same quantity of the noise-floor fit (if any).
    Zero or missing values are None (nothing to draw on a log axis)."""
    order = max((e.fit.order for e in entries), default=0)

    def norm_of(fit: FourierFit, key: str) -> float | None:
        if key == "a0":
            v = float(np.linalg.norm(fit.a0))
        elif key == "peak_h":
            v = fit.peak_horizontal if fit.peak_horizontal is not None else float("nan")
        elif key == "peak_z":
            names = fit.outputs
            out = "w" if "w" in names else "z" if "z" in names else None
            v = (float(fit.peak[names.index(out)]) if out is not None and fit.peak is not None
                 else float("nan"))
        else:
            k = int(key[1:])
            if k > fit.order:
                return None
            v = float(np.linalg.norm((fit.a if key[0] == "a" else fit.b)[k - 1]))
        return v if np.isfinite(v) and v > 0 else None

    keys: list[tuple[str, str, str]] = [("a0", "‖a0‖", "harmonic")]
    for k in range(1, order + 1):
        keys += [(f"a{k}", f"‖a{k}‖", "harmonic"), (f"b{k}", f"‖b{k}‖", "harmonic")]
    keys += [("peak_h", "peak horizontal error", "peak"), ("peak_z", "peak height error", "peak")]
    out = []
    for key, label, group in keys:
        values = tuple(norm_of(e.fit, key) for e in entries)
        if all(v is None for v in values):
            continue
        out.append(Series(key, label, group, values,
                          norm_of(floor.fit, key) if floor is not None else None))
    return out


def iteration_means(xs: Sequence[float], values: Sequence[float | None]
                    ) -> tuple[list[float], list[float]]:
    """Per distinct ``xs`` (in increasing order) the geometric mean of its positive values:
    the line of a convergence series with several flights per iteration (the points are the
    flights)."""
    groups: dict[float, list[float]] = {}
    for x, v in zip(xs, values, strict=True):
        if v is not None and v > 0:
            groups.setdefault(float(x), []).append(float(v))
    xs_out = sorted(groups)
    return xs_out, [float(np.exp(np.mean(np.log(groups[x])))) for x in xs_out]


def decimate(n: int, limit: int = MAX_POINTS_PER_TRACE) -> np.ndarray:
    return np.arange(n) if n <= limit else np.linspace(0, n - 1, limit).round().astype(int)


def fitted_series(fit: FourierFit, grid_rad: np.ndarray) -> np.ndarray:
    """The fit's series ``a0 + sum a_k cos k theta + b_k sin k theta`` at ``grid_rad``, m."""
    return fit.evaluate(grid_rad)


def phase_grid() -> np.ndarray:
    return np.linspace(0.0, 2.0 * np.pi, PHASE_GRID_POINTS)


def rebuild_error(fit: FourierFit, t_s: np.ndarray, reference: np.ndarray,
                  measured: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The error samples in the fit's frame from positions at the reference's stamps.

    Returns ``(theta_rad, values (n, p), lap)`` over the fit's window, or None when the fit's
    frame or phase cannot be rebuilt from positions alone (the ``path`` frame of a periodic
    fit, or outputs other than u, v, w / x, y, z). The phase follows ``fit.phase``: a circle's
    unwrapped angle about its centre (``docs/conventions.md``), or ``2 pi (t - t0) / T``.
    """
    phase = fit.phase if isinstance(fit.phase, Mapping) else {}
    err = measured - reference
    if phase.get("kind") == "circle":
        cx, cy = float(phase.get("cx", 0.0)), float(phase.get("cy", 0.0))
        theta = np.unwrap(np.arctan2(reference[:, 1] - cy, reference[:, 0] - cx))
        c, s = np.cos(theta), np.sin(theta)
        rot = np.column_stack([c * err[:, 0] + s * err[:, 1], -s * err[:, 0] + c * err[:, 1],
                               err[:, 2]])
        names = ("u", "v", "w")
        first = int(fit.circles[0]) if fit.circles else 0
        turns = (theta - theta[0]) * np.sign(float(fit.omega) or 1.0) if theta.size else theta
        lap = first + np.floor(turns / (2 * np.pi) + 1e-9).astype(int)
        values_all = rot
    elif phase.get("kind") == "periodic" and fit.frame in (None, "inertial"):
        period, t0 = float(phase["period_s"]), float(phase["t0_s"])
        theta = 2 * np.pi * (t_s - t0) / period
        lap = np.floor((t_s - t0) / period + 1e-9).astype(int)
        names = ("x", "y", "z")
        values_all = err
    else:
        return None
    if not all(o in names for o in fit.outputs):
        return None
    cols = [names.index(o) for o in fit.outputs]
    return theta, values_all[:, cols], lap


# --------------------------------------------------------------------------------- log reading
def read_positions(fit: FourierFit, log: Path, topic_map: TopicMap | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference and measured positions of the fit's window of ``log``: ``(t_s, reference,
    measured)`` at the measurement's stamps (the reference interpolated onto them), m.

    The topics and stamp are those the fit records; the topic map is ``topic_map``, else the
    preset the fit records (a CSV of a ``--preset nanobench`` fit reads through it).

    Raises
    ------
    IlcError
        Unreadable log, missing topics, a table log without its map.
    """
    src = fit.source
    name = src.get("preset")
    tmap = topic_map
    if tmap is None:
        tmap = preset(name if isinstance(name, str) and name in PRESET_NAMES else "ilctool")
    found = src.get("topics")
    topics: Mapping[str, Any] = found if isinstance(found, Mapping) else {}
    win = src.get("window_ns")
    lo = hi = None
    if isinstance(win, Sequence) and len(win) == 2:
        lo, hi = int(win[0]) - 500_000_000, int(win[1]) + 500_000_000
    stamp = str(src.get("stamp", "header"))
    t0_ns = int(src.get("log_start_ns", 0))
    roles = tmap.roles()
    with open_reader(log, None, tmap) as reader:
        ref_topic = str(topics.get("reference") or roles["reference"].topics[0])
        meas_topic = str(topics.get("measured") or roles["measured"].topics[0])
        ref = role_track(reader, tmap, read_signal(reader, tmap, ref_topic, "reference", stamp,
                                                   lo, hi), "reference", t0_ns)
        meas = role_track(reader, tmap, read_signal(reader, tmap, meas_topic, "measured", stamp,
                                                    lo, hi), "measured", t0_ns)
    ws = src.get("window_s")
    t = meas.t_s
    if isinstance(ws, Sequence) and len(ws) == 2:
        t = t[(t >= float(ws[0])) & (t <= float(ws[1]))]
    t = t[(t >= ref.t_s[0]) & (t <= ref.t_s[-1])] if ref.t_s.size else t[:0]
    r = np.column_stack([np.interp(t, ref.t_s, ref.values[:, i]) for i in range(3)])
    m = np.column_stack([np.interp(t, meas.t_s, meas.values[:, i]) for i in range(3)])
    return t, r, m


def traces_of(entry: FitEntry, t_s: np.ndarray, reference: np.ndarray, measured: np.ndarray,
              flights: int = 1) -> tuple[PathTrace, LapError]:
    """The path and error-over-a-lap views of one flight from its positions, decimated for a
    view of ``flights`` flights (:func:`points_per_flight`)."""
    fit = entry.fit
    rebuilt = rebuild_error(fit, t_s, reference, measured)
    grid = phase_grid()
    fitted = fitted_series(fit, grid)
    if rebuilt is None:
        theta = np.zeros(0)
        vals = np.zeros((0, len(fit.outputs)))
        lap = np.zeros(0, dtype=int)
        phase_deg = np.zeros(t_s.size)
        laps_all = np.zeros(t_s.size, dtype=int)
    else:
        theta, vals, lap = rebuilt
        phase_deg = np.degrees(np.mod(theta * np.sign(float(fit.omega) or 1.0), 2 * np.pi))
        laps_all = lap
    idx = decimate(t_s.size, points_per_flight(flights))
    path = PathTrace(entry.label, entry.iteration, measured[idx], reference[idx],
                     phase_deg[idx] if phase_deg.size else phase_deg, laps_all[idx],
                     np.linalg.norm(measured[idx] - reference[idx], axis=1))
    idx_e = decimate(theta.size, points_per_flight(flights, MAX_ERROR_POINTS_PER_VIEW))
    lap_err = LapError(entry.label, entry.iteration, fit.frame or "rotating", tuple(fit.outputs),
                       np.degrees(np.mod(theta[idx_e] * np.sign(float(fit.omega) or 1.0),
                                         2 * np.pi)) if theta.size else theta,
                       vals[idx_e], lap[idx_e], np.degrees(grid),
                       _fitted_in_direction(fit, grid, fitted))
    return path, lap_err


def _fitted_in_direction(fit: FourierFit, grid: np.ndarray, fitted: np.ndarray) -> np.ndarray:
    """The fitted series at the phase the plot shows (the direction of travel, 0..360 deg):
    a clockwise circle (omega < 0) runs its phase backwards."""
    if float(fit.omega) < 0:
        return fitted_series(fit, -grid)
    return fitted


def lap_error_fitted_only(entry: FitEntry) -> LapError:
    """The error view of a fit whose log is not at hand: the fitted series alone."""
    fit = entry.fit
    grid = phase_grid()
    return LapError(entry.label, entry.iteration, fit.frame or "rotating", tuple(fit.outputs),
                    np.zeros(0), np.zeros((0, len(fit.outputs))), np.zeros(0, dtype=int),
                    np.degrees(grid), _fitted_in_direction(fit, grid, fitted_series(fit, grid)))


def corrections_curve(path: Path, label: str) -> CorrectionCurve:
    """The corrections of ``path`` over one lap, per input, with their units."""
    corr = read_corrections(path)
    grid = phase_grid()
    units = tuple(INPUT_UNITS.get(n, "m" if n in ("x", "y", "z") else "?") for n in corr.inputs)
    return CorrectionCurve(label, int(corr.iteration), tuple(corr.inputs), units,
                           np.degrees(grid), corr.evaluate(grid))


def model_gains(model_path: Path, order: int) -> tuple[list[ModelGain], str]:
    """Gain and phase of every output/input pair of a model file at harmonics 0..order, with
    standard errors when the model records them (a harmonic model identified from flights);
    pairs whose gain is below 1e-6 of the largest at every harmonic are left out.

    Returns the gains and a note saying what the model is."""
    model = read_model(model_path)
    order = max(order, 1)
    Js = model_jacobians(model, order)
    se: list[np.ndarray | None] = [None] * (order + 1)
    if isinstance(model, HarmonicModel):
        if model.J0_se is not None:
            se[0] = np.asarray(model.J0_se)
        if model.J_se is not None:
            for k in range(1, min(order, len(model.J_se)) + 1):
                se[k] = np.asarray(model.J_se[k - 1])
        note = f"harmonic model ({model.method or 'identified'}) from {model_path.name}"
    else:
        note = f"state-space model from {model_path.name}: no standard errors"
    p, m = len(model.outputs), len(model.inputs)
    rows: list[ModelGain] = []
    G_all = [np.asarray(Js[0], dtype=complex)] + [harmonic_to_complex(J) for J in Js[1:]]
    gmax = max(float(np.max(np.abs(G))) for G in G_all) or 1.0
    keep = [(i, j) for i in range(p) for j in range(m)
            if any(abs(G[i, j]) > 1e-6 * gmax for G in G_all)]
    for k, G in enumerate(G_all):
        for i, j in keep:
            g = complex(G[i, j])
            gain = abs(g)
            gse = pse = None
            S = se[k]
            if S is not None:
                if k == 0:
                    gse, pse = float(S[i, j]), None
                else:  # harmonic_to_complex's halves of two entries each
                    sr = 0.5 * float(np.hypot(S[i, m + j], S[p + i, j]))
                    si = 0.5 * float(np.hypot(S[i, j], S[p + i, m + j]))
                    if gain > 0:
                        gse = float(np.hypot(g.real * sr, g.imag * si) / gain)
                        pse = float(np.degrees(np.hypot(g.imag * sr, g.real * si) / gain**2))
            unit_in = INPUT_UNITS.get(model.inputs[j], "m")
            rows.append(ModelGain(k, model.outputs[i], model.inputs[j], gain, gse,
                                  float(np.degrees(np.angle(g))) if gain > 0 else 0.0, pse,
                                  f"m/({unit_in})"))
    return rows, note


def sha256_of(path: Path) -> str:
    """The file's sha256 (hex); a directory or missing file: ``-``."""
    if not path.is_file():
        return "-"
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def versions() -> dict[str, str]:
    """The versions of the tool and the libraries a report depends on."""
    from importlib import metadata

    out = {}
    for name in ("ilctool", "numpy", "scipy", "bokeh", "matplotlib"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed" if name != "ilctool" else "source tree"
    import platform

    out["python"] = platform.python_version()
    return out


def log_warning(data: ReportData, file: Path | str, err: IlcError | str) -> None:
    """Record a warning about ``file`` for the report (and stderr, by the caller)."""
    data.warnings.append((str(file), str(err)))
