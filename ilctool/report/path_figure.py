r"""The path figure of a periodic fit (matplotlib, imported lazily, Agg backend).

For a fit of any periodic path (``ilctool fit --path periodic``; phase
:math:`\theta = 2\pi (t - t_0)/T`) and its log, four panels:

- ``path x-y``: the reference (dotted) and the measured path over the fitted laps, lap starts
  marked; ``path x-z`` beside it when the height varies (a loop in a vertical plane);
- ``error per harmonic``: :math:`\sqrt{a_k^2 + b_k^2}` per output, ``k = 0..N``
  (:math:`|a_0|` at ``k = 0``), m;
- ``error over a period``: the measured error (measured minus reference, in the fit's frame when
  it is ``inertial``) against the phase modulo :math:`2\pi`, points, and the fitted series
  :math:`a_0 + \sum_k a_k \cos k\theta + b_k \sin k\theta`, lines.

:func:`path_figure` draws from arrays (:class:`PathData`); :func:`read_path_data` reads them
from the fit's log (topics and window recorded in the fit); :func:`render_path_report` writes
the figure of a run's last iteration.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool.core.types import FourierFit
from ilctool.errors import IlcError
from ilctool.report.data import read_positions
from ilctool.report.figures import (
    check_report_output,
    figure_format,
    write_figure,
)
from ilctool.report.history import IterationRow, RunHistory

if TYPE_CHECKING:
    from ilctool.io.topics import TopicMap

__all__ = ["PathData", "is_periodic_fit", "read_path_data", "path_figure", "render_path_report",
           "PANEL_TITLES"]

#: Titles of the panels (a test finds the axes by them).
PANEL_TITLES = {"xy": "path x-y", "xz": "path x-z", "harmonics": "error per harmonic",
                "period": "error over a period"}

#: The x-z panel is drawn when the reference's height range exceeds this share of its extent.
Z_VARIES_REL = 0.05


@dataclass(frozen=True, eq=False)
class PathData:
    """Reference and measured positions over the fitted laps.

    Attributes
    ----------
    t_s : (n,) array
        Times, s since the log's start (the fit's phase clock).
    reference, measured : (n, 3) arrays
        Positions at ``t_s``, m (measured interpolated onto the reference's stamps).
    """

    t_s: np.ndarray
    reference: np.ndarray
    measured: np.ndarray


def is_periodic_fit(fit: FourierFit) -> bool:
    """Whether ``fit`` is of a periodic path (phase ``2 pi (t - t0)/T``)."""
    return isinstance(fit.phase, Mapping) and fit.phase.get("kind") == "periodic"


def read_path_data(fit: FourierFit, log: str | os.PathLike[str],
                   topic_map: TopicMap | None = None) -> PathData:
    """The reference and measured positions of ``log`` over the fit's window, read through
    ``topic_map`` or the preset the fit records (:func:`ilctool.report.data.read_positions`).

    Raises
    ------
    IlcError
        Unreadable log, missing topics.
    """
    t, r, m = read_positions(fit, Path(log), topic_map)
    return PathData(t, r, m)


def _series(fit: FourierFit, theta: np.ndarray) -> np.ndarray:
    k = np.arange(1, fit.order + 1)
    arg = np.outer(theta, k)
    return fit.a0 + np.cos(arg) @ fit.a + np.sin(arg) @ fit.b


def path_figure(fit: FourierFit, data: PathData) -> Any:
    """The figure (module docstring) of a periodic ``fit`` and its ``data``.

    Returns
    -------
    matplotlib.figure.Figure
        Axes titled by :data:`PANEL_TITLES` (``path x-z`` only when the height varies).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phase = fit.phase or {}
    period, t0 = float(phase["period_s"]), float(phase["t0_s"])
    ref, meas, t = data.reference, data.measured, data.t_s
    extent = float(np.max(np.ptp(ref, axis=0))) if ref.size else 0.0
    z_varies = ref.size > 0 and float(np.ptp(ref[:, 2])) > Z_VARIES_REL * extent
    fig = plt.figure(figsize=(12, 8))
    grid = fig.add_gridspec(2, 2)
    planes = [("xy", 0, 1)] + ([("xz", 0, 2)] if z_varies else [])
    laps = np.floor((t - t0) / period + 1e-9).astype(int) if t.size else np.zeros(0, int)
    starts = np.flatnonzero(np.diff(laps)) + 1 if t.size else np.zeros(0, int)
    for col, (key, i, j) in enumerate(planes):
        ax = fig.add_subplot(grid[0, col])
        ax.plot(ref[:, i], ref[:, j], "k:", lw=1.5, label="reference")
        ax.plot(meas[:, i], meas[:, j], "C3-", lw=0.8, label="measured")
        ax.plot(ref[starts, i], ref[starts, j], "ko", ms=5,
                label=f"lap starts ({len(set(laps.tolist()))} laps)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{'xyz'[i]} [m]")
        ax.set_ylabel(f"{'xyz'[j]} [m]")
        ax.set_title(PANEL_TITLES[key])
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    ax = fig.add_subplot(grid[1, 0] if z_varies else grid[0, 1])
    k = np.arange(fit.order + 1)
    width = 0.8 / max(len(fit.outputs), 1)
    for o, name in enumerate(fit.outputs):
        amp = np.concatenate([[abs(fit.a0[o])], np.hypot(fit.a[:, o], fit.b[:, o])])
        ax.bar(k + (o - (len(fit.outputs) - 1) / 2) * width, amp, width, label=name)
    ax.set_xticks(k)
    ax.set_xlabel("harmonic k")
    ax.set_ylabel(r"$\sqrt{a_k^2 + b_k^2}$ [m]")
    ax.set_title(PANEL_TITLES["harmonics"])
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax = fig.add_subplot(grid[1, 1] if z_varies else grid[1, :])
    theta = np.mod(2 * np.pi * (t - t0) / period, 2 * np.pi)
    err = meas - ref
    th = np.linspace(0.0, 2 * np.pi, 361)
    fitted = _series(fit, th)
    for o, name in enumerate(fit.outputs):
        if fit.frame == "inertial" and name in "xyz" and t.size:
            ax.plot(theta, err[:, "xyz".index(name)], ".", ms=1.5, color=f"C{o}", alpha=0.4,
                    label=f"{name} measured")
        ax.plot(th, fitted[:, o], "-", color=f"C{o}", lw=1.5, label=f"{name} fitted")
    ax.set_xlim(0.0, 2 * np.pi)
    ax.set_xlabel(r"phase $\theta$ mod $2\pi$ [rad]")
    ax.set_ylabel(f"error ({fit.frame} frame) [m]")
    ax.set_title(PANEL_TITLES["period"])
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.suptitle(f"{fit.source.get('file', '')}: periodic path T = {period:.4f} s, "
                 f"laps {list(fit.circles)}, order {fit.order}")
    fig.tight_layout()
    return fig


def _log_of(row: IterationRow, directory: Path) -> Path | None:
    """The iteration's log: from the history, else the file the fit names, beside it."""
    if row.log_path is not None and row.log_path.exists():
        return row.log_path
    name = row.fit.source.get("file")
    cand = directory / str(name) if isinstance(name, str) and name else None
    return cand if cand is not None and cand.exists() else None


def render_path_report(run: RunHistory, output: str | os.PathLike[str], *,
                       force: bool = False, topic_map: TopicMap | None = None) -> Path | None:
    """Write the path figure of the run's last iteration (PNG, PDF or SVG by suffix).

    Returns
    -------
    Path or None
        The file written; ``None`` when the last fit is not of a periodic path or its log is
        not found or not readable (nothing written; the report's warnings say why).

    Raises
    ------
    FileFormatError, OutputError, OutputExistsError
        Bad suffix; the output is one of the run's files; it exists and not ``force``.
    """
    row = run.rows[-1]
    figure_format(output)
    if not is_periodic_fit(row.fit):
        return None
    log = _log_of(row, run.directory)
    if log is None:
        return None
    out = check_report_output(output, run=run, force=force)
    try:
        data = read_path_data(row.fit, log, topic_map)
    except IlcError:
        return None
    return write_figure(path_figure(row.fit, data), out, force=force)
