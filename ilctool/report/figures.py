"""The report figures of a learning run (matplotlib, imported lazily, Agg backend).

- Fig. 4 of the paper: norms of the error Fourier coefficients per iteration (``||a0||``,
  ``||a_k||``, ``||b_k||``) plus the peak horizontal and height errors, with the noise floor.
- Fig. 5 of the paper: the horizontal path before learning and after the last iteration, with the
  nominal circle dotted. Paths come from the logs (measured pose over the fitted circles).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import FileFormatError, IlcError, OutputExistsError
from ilctool.report.history import IterationRow, RunHistory

__all__ = ["horizontal_path", "plot_convergence", "plot_paths", "render_report"]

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


def plot_convergence(ax: Any, run: RunHistory) -> None:
    """Fig. 4: coefficient norms and peaks per iteration."""
    its = [r.iteration for r in run.rows]
    norms = [r.norms for r in run.rows]
    N = max(r.fit.order for r in run.rows)
    ax.plot(its, [n["a0"] for n in norms], "o-", label=r"$\|a_0\|$")
    for k in range(N):
        ax.plot(its, [n["a"][k] if k < len(n["a"]) else np.nan for n in norms], "s-",
                label=rf"$\|a_{k + 1}\|$")
        ax.plot(its, [n["b"][k] if k < len(n["b"]) else np.nan for n in norms], "^-",
                label=rf"$\|b_{k + 1}\|$")
    peaks = [r.fit.peak_horizontal for r in run.rows]
    if all(p is not None for p in peaks):
        ax.plot(its, peaks, "k--", lw=1, label="peak horizontal error")
    if run.noise_floor is not None:
        fl = run.noise_floor
        ax.axhline(fl.norms["a0"], color="C0", ls=":", lw=1)
        if fl.fit.peak_horizontal is not None:
            ax.axhline(fl.fit.peak_horizontal, color="k", ls=":", lw=1,
                       label="noise floor (peak)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("error coefficient norm [m]")
    ax.set_title("Convergence of the error Fourier coefficients")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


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


def render_report(run: RunHistory, output: str | os.PathLike[str], table: str, *,
                  force: bool = False) -> Path:
    """Write the figure (PNG or PDF by suffix) with both plots and the numbers as a table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ilctool.io.files import atomic_write_bytes

    out = Path(output)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise FileFormatError(f"{out}: report format must be .png, .pdf or .svg")
    if out.exists() and not force:  # before the slow rendering; the write checks again
        raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")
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
    import io

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=fmt, dpi=110)
    finally:
        plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue(), force=force)
