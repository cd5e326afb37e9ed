"""The report figures of a learning run (matplotlib, imported lazily, Agg backend).

- Fig. 4 of the paper: norms of the error Fourier coefficients per iteration (``||a0||``,
  ``||a_k||``, ``||b_k||``) plus the peak horizontal and height errors, with the noise floor,
  on a logarithmic axis, the learning settings in the title.
- Fig. 5 of the paper: the horizontal path before learning and after the last iteration, with the
  nominal circle dotted. Paths come from the logs (measured pose over the fitted circles).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import FileFormatError, IlcError
from ilctool.report.history import IterationRow, RunHistory

__all__ = ["ZERO_RELATIVE", "check_report_output", "figure_format", "horizontal_path",
           "plot_convergence", "plot_corrections", "plot_paths", "render_report", "run_inputs",
           "write_figure"]

POSE_TOPIC = "/vehicle/pose"
REFERENCE_TOPIC = "/vehicle/reference"


def _window(row: IterationRow) -> tuple[int | None, int | None]:
    win = row.fit.source.get("window_ns")
    if isinstance(win, (list, tuple)) and len(win) == 2:
        return int(win[0]), int(win[1])
    return None, None


def horizontal_path(row: IterationRow) -> dict[str, np.ndarray] | None:
    """Measured and reference (x, y) of an iteration's fitted window, or None without a log."""
    if row.log_path is None or not Path(row.log_path).exists():
        return None
    from ilctool.io.readers import open_log

    start, end = _window(row)
    topics = row.fit.source.get("topics") or {}
    pose = topics.get("measured", POSE_TOPIC) if isinstance(topics, dict) else POSE_TOPIC
    ref = topics.get("reference", REFERENCE_TOPIC) if isinstance(topics, dict) else REFERENCE_TOPIC
    with open_log(row.log_path) as reader:
        meas = reader.read(pose, start_ns=start, end_ns=end)
        refs = reader.read(ref, start_ns=start, end_ns=end)
    return {"x": meas.column("x"), "y": meas.column("y"),
            "x_ref": refs.column("x"), "y_ref": refs.column("y")}


def plot_convergence(ax: Any, run: RunHistory, *, title: str | None = None) -> None:
    """Fig. 4: coefficient norms and peak errors per iteration, on a log axis.

    Draws ``||a0||``, ``||a_k||``, ``||b_k||`` (m) and the peak horizontal and peak height
    errors (m) of each iteration, and, if the run measured one, the noise floor of ``||a0||``
    and of the peak horizontal error as labelled horizontal lines. The y axis is logarithmic
    (convergence is geometric: a straight line), the x ticks are the integer iterations, and the
    title names the learning settings (:func:`~ilctool.report.history.settings_text`) unless
    ``title`` is given.
    """
    from matplotlib.ticker import MaxNLocator

    from ilctool.report.history import settings_text

    its = [r.iteration for r in run.rows]
    norms = [r.norms for r in run.rows]
    N = max(r.fit.order for r in run.rows)
    ax.plot(its, _positive([n["a0"] for n in norms]), "o-", color="C0", label=r"$\|a_0\|$")
    for k in range(N):
        ax.plot(its, _positive([n["a"][k] if k < len(n["a"]) else np.nan for n in norms]),
                "s-", color=f"C{(2 * k + 1) % 10}", label=rf"$\|a_{k + 1}\|$")
        ax.plot(its, _positive([n["b"][k] if k < len(n["b"]) else np.nan for n in norms]),
                "^-", color=f"C{(2 * k + 2) % 10}", label=rf"$\|b_{k + 1}\|$")
    peaks = [r.fit.peak_horizontal for r in run.rows]
    if any(p is not None for p in peaks):
        ax.plot(its, _positive([np.nan if p is None else p for p in peaks]), "k--", lw=1,
                label="peak horizontal error")
    heights = [r.peak_of("w") for r in run.rows]
    if any(h is not None for h in heights):
        ax.plot(its, _positive([np.nan if h is None else h for h in heights]), "--",
                color="C7", lw=1, label="peak height error")
    if run.noise_floor is not None:
        fl = run.noise_floor
        if fl.norms["a0"] > 0:
            ax.axhline(fl.norms["a0"], color="C0", ls=":", lw=1,
                       label=r"noise floor $\|a_0\|$")
        if fl.fit.peak_horizontal is not None and fl.fit.peak_horizontal > 0:
            ax.axhline(fl.fit.peak_horizontal, color="k", ls=":", lw=1,
                       label="noise floor (peak horizontal)")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration")
    ax.set_ylabel("error coefficient norm, peak error [m]")
    ax.set_title(title if title is not None else
                 "Convergence of the error Fourier coefficients\n" + settings_text(run),
                 fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def _positive(values: list[float]) -> np.ndarray:
    """Values for a log axis: zeros and negatives (nothing to draw) become NaN."""
    arr = np.asarray(values, dtype=float)
    return np.where(arr > 0, arr, np.nan)


def plot_paths(ax: Any, run: RunHistory) -> bool:
    """Fig. 5: horizontal path before learning and after the last iteration. False if no logs."""
    first, last = run.rows[0], run.rows[-1]
    try:
        before = horizontal_path(first)
        after = horizontal_path(last) if last is not first else None
    except IlcError:
        return False
    if before is None:
        return False
    ax.plot(before["x_ref"], before["y_ref"], "k:", lw=1.5, label="nominal")
    ax.plot(before["x"], before["y"], "C3-", lw=0.8, label=f"iteration {first.iteration}")
    if after is not None:
        ax.plot(after["x"], after["y"], "C2-", lw=0.8, label=f"iteration {last.iteration}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Horizontal path")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return True


def figure_format(output: str | os.PathLike[str]) -> str:
    """The format of a figure file from its suffix: ``png``, ``pdf`` or ``svg``.

    Raises
    ------
    FileFormatError
        Any other suffix.
    """
    fmt = Path(output).suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise FileFormatError(f"{output}: report format must be .png, .pdf or .svg")
    return fmt


def run_inputs(run: RunHistory) -> list[Path]:
    """The files a report of ``run`` reads: its directory, ``history.json`` and every
    iteration's fit, log and corrections file (an output must not replace one)."""
    rows = (*run.rows, *((run.noise_floor,) if run.noise_floor is not None else ()))
    return [run.directory, run.directory / "history.json",
            *(p for r in rows for p in (r.fit_path, r.log_path, r.corrections_path)
              if p is not None)]


def check_report_output(output: str | os.PathLike[str], *, run: RunHistory | None = None,
                        force: bool = False) -> Path:
    """The figure path, refused before any work: a suffix other than .png/.pdf/.svg, one of the
    files of ``run`` (:func:`run_inputs`, whatever ``force`` says), or an existing file without
    ``force`` (the write checks again, atomically).

    Raises
    ------
    FileFormatError
        Unknown figure format.
    OutputError
        ``output`` is one of the run's files or its directory.
    OutputExistsError
        ``output`` exists and ``force`` is false.
    """
    from ilctool.io.outputs import check_outputs

    figure_format(output)
    return check_outputs([output], inputs=run_inputs(run) if run is not None else (),
                         force=force)[0]


def write_figure(fig: Any, output: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Render the matplotlib figure ``fig`` in the format of ``output``'s suffix, close it and
    write the bytes atomically (:func:`ilctool.io.outputs.atomic_write_bytes`)."""
    import io

    import matplotlib.pyplot as plt

    from ilctool.io.outputs import atomic_write_bytes

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=figure_format(output), dpi=110)
    finally:
        plt.close(fig)
    return atomic_write_bytes(output, buf.getvalue(), force=force)


#: A correction channel whose peak over every iteration is below this fraction of the largest
#: channel's (relative to its unit) is numerically zero: drawn as 0, marked "no correction".
ZERO_RELATIVE = 1e-9


def plot_corrections(axes: Any, run: RunHistory, *, points: int = 361) -> list[str]:
    """The correction inputs ``v_hat(theta)`` flown in each iteration over one period, one axis
    per input channel, with the channel's unit on the y axis.

    A channel that is numerically zero in every iteration (peak below :data:`ZERO_RELATIVE`
    times the largest peak, e.g. the rig's heading rate ``alpha_dot``, whose 1e-15 values are
    round-off) is drawn as an exact zero and titled "no correction". Returns those channels.
    ``axes`` holds one matplotlib axis per input; iterations without corrections are skipped.
    """
    from ilctool.io.files import read_corrections
    from ilctool.model.rig import INPUT_UNITS

    theta = np.linspace(0.0, 2.0 * np.pi, points)
    flown = [(row.iteration, read_corrections(row.corrections_path))
             for row in run.rows if row.corrections_path is not None]
    axes = list(np.ravel(axes))
    if not flown:
        return []
    inputs = flown[0][1].inputs
    values = [corr.evaluate(theta) for _, corr in flown]
    peaks = np.max(np.abs(np.stack(values)), axis=(0, 1))
    zero = [name for j, name in enumerate(inputs)
            if peaks[j] <= ZERO_RELATIVE * max(float(peaks.max()), 1e-300)]
    for j, name in enumerate(inputs[:len(axes)]):
        ax = axes[j]
        for (it, _), v in zip(flown, values, strict=True):
            ax.plot(np.degrees(theta), np.zeros_like(theta) if name in zero else v[:, j],
                    label=f"iteration {it}")
        ax.set_title(f"{name}: no correction (numerically zero)" if name in zero else name,
                     fontsize=10)
        ax.set_xlabel("phase theta [deg]")
        ax.set_ylabel(f"{name} [{INPUT_UNITS.get(name, '?')}]")
        ax.xaxis.set_major_locator(_degree_ticks())
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    return zero


def _degree_ticks() -> Any:
    from matplotlib.ticker import MultipleLocator

    return MultipleLocator(90)


def render_report(run: RunHistory, output: str | os.PathLike[str], table: str, *,
                  force: bool = False) -> Path:
    """Write the figure (PNG, PDF or SVG by suffix) with both plots and the numbers as a table.

    Raises
    ------
    FileFormatError, OutputError, OutputExistsError
        As for :func:`check_report_output` (checked before the rendering).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = check_report_output(output, run=run, force=force)  # before the slow rendering
    fig = plt.figure(figsize=(12, 7.5))
    grid = fig.add_gridspec(2, 2, height_ratios=[3, 1.3])
    plot_convergence(fig.add_subplot(grid[0, 0]), run)
    ax_path = fig.add_subplot(grid[0, 1])
    if not plot_paths(ax_path, run):
        ax_path.text(0.5, 0.5, "no logs found for the path plot", ha="center", va="center")
        ax_path.set_axis_off()
    ax_tab = fig.add_subplot(grid[1, :])
    ax_tab.set_axis_off()
    ax_tab.text(0.0, 1.0, table, family="monospace", fontsize=8, va="top", ha="left")
    fig.suptitle(f"ilctool report: {run.directory.name}")
    fig.tight_layout()
    return write_figure(fig, out, force=force)
