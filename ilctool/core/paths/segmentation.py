r"""Circle geometry, phase, complete circles, iterations and the rotating-frame error.

Pure numpy, no I/O: the functions take time in float seconds (relative to any origin, the caller
picks the log's start) and positions in metres in the z-up frame of SPEC 2, and return frozen
dataclasses. :func:`segment` chains them; the pieces are public for ``inspect`` and for tests.

The steps
---------
1. *Circle* (:func:`~ilctool.core.paths.circles.estimate_circle`, re-exported here with
   :class:`Track`, :class:`Circle`, :func:`fit_circle` and :func:`circle_phase`): a robust
   circle fit of the reference's horizontal positions and the interval where the reference is
   on it (take-off, approach, landing and run-off excluded, repeated samples and short sags
   tolerated); its rate is the least-squares slope of the unwrapped phase.

2. *Complete circles* (:func:`circle_table`): with the progress
   :math:`s = \operatorname{sign}(\Omega)(\theta - \theta_{start})`, circle ``k`` is the time
   span in which :math:`2\pi k \le s < 2\pi (k+1)`; only circles covered to their end count.
3. *Iterations* (:func:`iteration_segments`): the log is split wherever the active learning
   iteration changes value; the first ``settle`` complete circles after each change (and after
   the start of the circle) are skipped, then the last ``circles`` complete circles of the
   chosen iteration are used (:func:`select_circles`), or every complete circle in a window.
4. *Rotating-frame error* (:func:`rotating_error`, SPEC 2, paper Eqs. 5 and 7): on the stamps of
   the measurement, with the reference interpolated in polar coordinates about the centre
   (exact for a circle),

   .. math::  [\tilde u, \tilde v] = R_z(-\theta)\,[x - x_{ref},\ y - y_{ref}], \quad
              \tilde w = z - z_{ref}, \quad [p, q] = R_z(-\theta)\,[r, s],\quad
              \tilde p = p - \bar p,\ \tilde q = q .

Bad samples (NaN, duplicated or backwards stamps, gaps longer than ``max_gap_s``) raise
:class:`~ilctool.errors.LogFormatError`; a reference that is not a circle, too few complete
circles or an unusable window raise :class:`~ilctool.errors.SegmentationError`. Messages are one
line and name the signal; callers prefix the file name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ilctool.core.paths.circles import (
    Circle,
    Track,
    check_finite,
    check_gaps,
    check_stamps,
    circle_phase,
    drop_duplicate_samples,
    estimate_circle,
)
from ilctool.errors import LogFormatError, SegmentationError

__all__ = [
    "OUTPUTS",
    "ALL",
    "CircleTable",
    "IterationSegment",
    "Selection",
    "RotatingError",
    "SegmentOptions",
    "Segmentation",
    "Plan",
    "plan_circles",
    "short_flight_hint",
    "circle_table",
    "iteration_segments",
    "select_circles",
    "rotating_error",
    "nominal_p_bar",
    "segment",
]

#: The rotating-frame error signals :func:`rotating_error` can produce, in SPEC order.
OUTPUTS: tuple[str, ...] = ("u", "v", "w", "p", "q")

#: ``circles`` value that selects every complete circle after settling.
ALL = "all"

#: Standard gravity used for the nominal pendulum offset, m/s^2.
G_M_S2 = 9.81


# ------------------------------------------------------------------------------------------
# value types
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CircleTable:
    """The complete circles of a reference.

    Attributes
    ----------
    t_ref : (n,) array
        Stamps of the reference samples on the circle, s.
    theta_ref : (n,) array
        Their unwrapped phase, rad.
    rho_ref, z_ref : (n,) arrays
        Their distance from the centre and height, m.
    bounds : (M + 1,) array
        Start times of the complete circles and the end of the last, s: circle ``k`` spans
        ``bounds[k] <= t < bounds[k + 1]``.
    """

    t_ref: np.ndarray
    theta_ref: np.ndarray
    rho_ref: np.ndarray
    z_ref: np.ndarray
    bounds: np.ndarray

    @property
    def count(self) -> int:
        """Number of complete circles."""
        return max(int(self.bounds.shape[0]) - 1, 0)

    def span(self, k: int) -> tuple[float, float]:
        """``(start, end)`` of circle ``k``, s."""
        return float(self.bounds[k]), float(self.bounds[k + 1])


@dataclass(frozen=True)
class IterationSegment:
    """A stretch of the log with one active learning iteration.

    ``start`` is the stamp of the first sample with this value (``-inf`` for the first
    segment), ``end`` the stamp of the next change (``inf`` for the last), s; ``circles`` the
    indices of the complete circles inside it.
    """

    iteration: int | None
    start: float
    end: float
    circles: tuple[int, ...] = ()


@dataclass(frozen=True)
class Selection:
    """Which complete circles are averaged, and why."""

    circles: tuple[int, ...]
    t_start: float
    t_end: float
    iteration: int | None
    skipped: tuple[int, ...] = ()


@dataclass(frozen=True, eq=False)
class RotatingError:
    """The rotating-frame error over the selected circles.

    Attributes
    ----------
    t_s : (n,) array
        Sample times (the measurement's stamps inside the window), s.
    theta : (n,) array
        Phase at those times, rad (unwrapped).
    groups : (n,) int array
        Index of the complete circle each sample belongs to.
    outputs : tuple of str
        Names of the columns of ``values`` (subset of :data:`OUTPUTS`).
    values : (n, p) array
        The errors, m.
    p_bar : float or None
        Offset subtracted from ``p`` (m), when ``p`` is an output.
    """

    t_s: np.ndarray
    theta: np.ndarray
    groups: np.ndarray
    outputs: tuple[str, ...]
    values: np.ndarray
    p_bar: float | None = None


@dataclass(frozen=True)
class SegmentOptions:
    """Settings of :func:`segment` (the CLI options of ``ilctool fit``).

    Attributes
    ----------
    circles : int or "all"
        Average the last ``circles`` complete circles of the iteration (default 3, as the paper);
        ``"all"``: every complete circle after settling (a short real flight has 2-5).
    settle : int
        Complete circles skipped after the start and after each iteration change (default 2).
    settle_time_s : float
        Seconds after the first complete circle of the iteration begins within which no
        averaged circle may start (the entry transient of a vehicle stepping onto its path
        from a hover; default 0).
    window : (float, float) or None
        ``(t0, t1)``, s: use every complete circle inside this window instead (``circles``,
        ``settle`` and ``iteration`` are then ignored; the window must not span a change).
    iteration : int or None
        Which iteration to fit (default: the last one in the log).
    outputs : tuple of str
        Error signals to produce, from :data:`OUTPUTS`.
    max_gap_s : float
        Longest gap between samples of any signal inside the window, s.
    min_radius_m : float
        Smallest radius accepted as a circle, m.
    p_bar : float or None
        Nominal pendulum offset ``p_bar`` (m). ``None``: from ``pendulum_length_m`` and the
        circle (:func:`nominal_p_bar`) when that is given, else the mean of ``p`` over the
        window.
    pendulum_length_m : float or None
        Pendulum length L (base to centre of mass), m.
    """

    circles: int | str = 3
    settle: int = 2
    window: tuple[float, float] | None = None
    iteration: int | None = None
    outputs: tuple[str, ...] = ("u", "v", "w")
    settle_time_s: float = 0.0
    max_gap_s: float = 0.25
    min_radius_m: float = 0.05
    p_bar: float | None = None
    pendulum_length_m: float | None = None

    def __post_init__(self) -> None:
        if self.circles != ALL and not _is_count(self.circles, 1):
            raise SegmentationError(f"circles must be a positive integer or 'all', "
                                    f"got {self.circles!r}")
        if not _is_count(self.settle, 0):
            raise SegmentationError(f"settle must be a non-negative integer, got {self.settle!r}")
        if isinstance(self.settle_time_s, bool) or not isinstance(self.settle_time_s, int | float) \
                or not 0.0 <= float(self.settle_time_s) < float("inf"):
            raise SegmentationError(f"settle time must be a number >= 0 s, "
                                    f"got {self.settle_time_s!r}")
        if self.window is not None:
            try:
                t0, t1 = (float(v) for v in self.window)
            except (TypeError, ValueError):
                raise SegmentationError(f"window must be (T0, T1) in s, got {self.window!r}") \
                    from None
            if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
                raise SegmentationError(f"window must be T0:T1 with T1 > T0, got {t0:g}:{t1:g}")
            object.__setattr__(self, "window", (t0, t1))
        outputs = tuple(self.outputs)
        bad = [o for o in outputs if o not in OUTPUTS]
        if bad or not outputs or len(set(outputs)) != len(outputs):
            raise SegmentationError(
                f"outputs must be distinct names from {','.join(OUTPUTS)}, got {','.join(outputs)}"
            )
        object.__setattr__(self, "outputs", outputs)
        if not _is_positive(self.max_gap_s):
            raise SegmentationError(f"max gap must be a positive number of seconds, "
                                    f"got {self.max_gap_s!r}")
        if not _is_positive(self.min_radius_m):
            raise SegmentationError(f"min radius must be positive, got {self.min_radius_m!r}")


def _is_count(value: object, minimum: int) -> bool:
    """Whether ``value`` is an integer (``3`` or ``3.0``, not ``True``) of at least ``minimum``."""
    if isinstance(value, bool):
        return False
    try:
        return int(value) == value and value >= minimum  # type: ignore[call-overload,operator]
    except (TypeError, ValueError, OverflowError):
        return False


def _is_positive(value: object) -> bool:
    """Whether ``value`` is a finite number > 0."""
    try:
        if isinstance(value, (str, bytes, bool)):
            return False
        number = float(value)  # type: ignore[arg-type]
        return bool(np.isfinite(number) and number > 0)
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Everything :func:`segment` found: circle, complete circles, iterations, selection, error."""

    circle: Circle
    table: CircleTable
    iterations: tuple[IterationSegment, ...]
    selection: Selection
    error: RotatingError
    options: SegmentOptions = field(default_factory=SegmentOptions)


# ------------------------------------------------------------------------------------------
# complete circles
# ------------------------------------------------------------------------------------------
def circle_table(reference: Track, circle: Circle) -> CircleTable:
    """The complete circles of ``reference`` on ``circle`` (see the module docstring).

    Raises
    ------
    LogFormatError
        The reference steps more than a quarter circle between two samples (too sparse to
        unwrap its phase).
    """
    t = reference.t_s
    i0 = int(np.searchsorted(t, circle.t_start, side="left"))
    i1 = int(np.searchsorted(t, circle.t_end, side="right"))
    xyz = reference.values[i0:i1, :3]
    finite = np.all(np.isfinite(xyz), axis=1)
    tt = t[i0:i1]
    if not finite.all():
        tt, xyz = tt[finite], xyz[finite]
    xyz = np.ascontiguousarray(xyz.T)  # rows x, y, z: contiguous columns
    theta = circle_phase(tt, xyz[:2].T, circle.cx, circle.cy)
    if theta.size > 1 and np.max(np.abs(np.diff(theta))) > np.pi / 2:
        raise LogFormatError(
            f"{reference.name}: the reference moves more than a quarter circle between two "
            "samples; it is sampled too sparsely to follow its phase"
        )
    rho = np.hypot(xyz[0] - circle.cx, xyz[1] - circle.cy)
    sgn = 1.0 if circle.omega > 0 else -1.0
    progress = np.maximum.accumulate(sgn * (theta - theta[0]))
    n_complete = int(np.floor(progress[-1] / (2 * np.pi) + 1e-12))
    levels = 2 * np.pi * np.arange(n_complete + 1)
    # Time at which the progress first reaches each level (progress is non-decreasing).
    bounds = np.interp(levels, progress, tt) if n_complete > 0 else np.empty(0)
    if n_complete > 0:
        bounds[0] = tt[0]
    return CircleTable(t_ref=tt, theta_ref=theta, rho_ref=rho, z_ref=xyz[2],
                       bounds=np.asarray(bounds, dtype=np.float64))


# ------------------------------------------------------------------------------------------
# iterations and circle selection
# ------------------------------------------------------------------------------------------
def iteration_segments(
    table: CircleTable, iteration: Track | None, default: int | None = None
) -> tuple[IterationSegment, ...]:
    """Split the log where the active iteration changes value.

    Parameters
    ----------
    table : CircleTable
    iteration : Track or None
        Stamps and values of the iteration topic (first column); ``None``: one segment.
    default : int or None
        Iteration number of a log without an iteration topic.

    Returns
    -------
    tuple of IterationSegment
        In time order, each with the complete circles that lie entirely inside it. The change
        time is known to within one sample of the iteration signal: a circle that begins
        between the last sample of the old value and the first of the new counts for the new
        iteration, if it begins at most 1.5 reference sample intervals before that first
        sample (a topic published only on change leaves a long interval between its samples,
        which must not hand the old iteration's circles to the new one).
    """
    n = table.count

    def circles_in(lo: float, hi: float) -> tuple[int, ...]:
        return tuple(k for k in range(n) if table.bounds[k] >= lo and table.bounds[k + 1] <= hi)

    if iteration is None or len(iteration) == 0:
        return (IterationSegment(default, -np.inf, np.inf, circles_in(-np.inf, np.inf)),)
    vals = iteration.values[:, 0]
    t = iteration.t_s
    ok = np.isfinite(vals)
    vals, t = vals[ok], t[ok]
    if vals.size == 0:
        return (IterationSegment(default, -np.inf, np.inf, circles_in(-np.inf, np.inf)),)
    change = np.flatnonzero(np.diff(vals) != 0) + 1
    starts = np.concatenate([[0], change])
    # How long before the first sample of a new value the change may have happened, s.
    slack_s = 1.5 * float(np.median(np.diff(table.t_ref))) if table.t_ref.size > 1 else 0.0
    segs = []
    claimed: set[int] = set()
    for j in range(starts.size - 1, -1, -1):  # later segments claim shared circles first
        i = starts[j]
        lo = -np.inf if j == 0 else float(t[i])
        hi = float(t[starts[j + 1]]) if j + 1 < starts.size else np.inf
        # The change happened between the last sample of the old value and the first of the
        # new one: a circle beginning in that interval (and within slack_s of its end) counts
        # for the new iteration.
        member_lo = -np.inf if j == 0 else max(float(t[i - 1]), float(t[i]) - slack_s)
        circles = tuple(k for k in circles_in(member_lo, hi) if k not in claimed)
        claimed.update(circles)
        segs.append(IterationSegment(int(round(vals[i])), lo, hi, circles))
    return tuple(reversed(segs))


def select_circles(
    table: CircleTable,
    segments: Sequence[IterationSegment],
    *,
    circles: int | str = 3,
    settle: int = 2,
    iteration: int | None = None,
    window: tuple[float, float] | None = None,
    settle_time_s: float = 0.0,
) -> Selection:
    """Choose the complete circles to average.

    Without a window: the iteration ``iteration`` (default: the last segment of the log; a
    number that occurs in several segments picks the last of them), its first ``settle``
    complete circles skipped, and those that start less than ``settle_time_s`` after its first
    complete circle, then its last ``circles`` complete circles (``"all"``: every one
    left). With a window
    ``(t0, t1)``: every complete circle inside it.

    Raises
    ------
    SegmentationError
        Unknown iteration (lists those present), fewer complete circles than asked (says how
        many there are), a window without complete circles or spanning an iteration change.
    """
    if not segments:
        raise SegmentationError("no iterations")
    if window is not None:
        t0, t1 = window
        for seg in segments[1:]:
            if t0 < seg.start < t1:
                raise SegmentationError(
                    f"window {t0:g}:{t1:g} s spans the change to iteration {seg.iteration} "
                    f"at t={seg.start:.3f} s"
                )
        chosen = tuple(k for k in range(table.count)
                       if table.bounds[k] >= t0 and table.bounds[k + 1] <= t1)
        if not chosen:
            if table.count:
                span = f"complete circles span {table.bounds[0]:.3f}..{table.bounds[-1]:.3f} s"
            else:
                span = "the log has no complete circle"
            raise SegmentationError(f"no complete circle inside the window {t0:g}:{t1:g} s "
                                    f"({span})")
        seg_of = next((s for s in segments if s.start <= table.bounds[chosen[0]] < s.end),
                      segments[-1])
        return Selection(chosen, float(table.bounds[chosen[0]]),
                         float(table.bounds[chosen[-1] + 1]), seg_of.iteration)
    if iteration is None:
        seg = segments[-1]
    else:
        matches = [s for s in segments if s.iteration == iteration]
        if not matches:
            present = sorted({s.iteration for s in segments if s.iteration is not None})
            if not present:
                raise SegmentationError(f"iteration {iteration} is not in the log: it records no "
                                        "iteration (no iteration topic or metadata)")
            listing = ", ".join(str(i) for i in present)
            raise SegmentationError(f"iteration {iteration} is not in the log; "
                                    f"iterations present: {listing}")
        seg = matches[-1]
    usable = seg.circles[settle:]
    skip = f"{settle} settling circle(s)"
    if settle_time_s > 0 and seg.circles:
        begins = float(table.bounds[seg.circles[0]]) + float(settle_time_s)
        usable = tuple(k for k in usable if table.bounds[k] >= begins - 1e-9)
        skip += f" and those starting within {settle_time_s:g} s"
    label = "" if seg.iteration is None else f" of iteration {seg.iteration}"
    want = max(len(usable), 1) if circles == ALL else int(circles)
    if len(usable) < want:
        total = f"{len(seg.circles)} complete{label}"
        if len(seg.circles) != table.count:
            total += f", {table.count} in the log"
        hint = short_flight_hint(len(seg.circles), want, circles == ALL)
        if settle_time_s > 0 and seg.circles:   # the flags above count every circle
            hint += " and --settle-time 0"
        raise SegmentationError(
            f"only {len(usable)} complete circle(s){label} after skipping {skip} "
            f"({total}); asked for {circles}{hint}"
        )
    chosen = usable[-want:]
    skipped = tuple(k for k in seg.circles if k not in chosen)
    return Selection(tuple(chosen), float(table.bounds[chosen[0]]),
                     float(table.bounds[chosen[-1] + 1]), seg.iteration, skipped)


def short_flight_hint(have: int, want: int, every: bool, unit: str = "circle") -> str:
    """What a flight with ``have`` complete circles (laps: ``unit``) can be fitted with: the
    ``--settle``/``--circles`` flags that work (``want``: circles asked for; ``every``:
    ``--circles all`` was asked), as the tail of a one-line error."""
    if have == 0:
        return f": the flight has no complete {unit}"
    if every:
        return (f"; the flight has {have} complete {unit}(s): use --settle N --circles all with "
                f"N <= {have - 1} (--settle 0 keeps all {have})")
    ways = []
    if have >= want:
        ways.append(f"--settle {have - want} --circles {want}")
    else:
        ways.append(f"--settle 0 --circles {have}")
        if have > 1:
            ways.append(f"--settle 1 --circles {have - 1}")
    ways.append(f"--settle 0 --circles all (every complete {unit})")
    return f"; the flight has {have} complete {unit}(s): use " + ", or ".join(ways)


# ------------------------------------------------------------------------------------------
# the rotating-frame error
# ------------------------------------------------------------------------------------------
def nominal_p_bar(omega: float, radius: float, length_m: float, g: float = G_M_S2) -> float:
    r"""The nominal pendulum offset: the root in :math:`(-R, 0)` of
    :math:`\Omega^2 (R + p) + g\,p / \sqrt{L^2 - p^2} = 0` (SPEC 3.4, paper Eq. 12), m.

    Raises
    ------
    SegmentationError
        ``L <= R`` or non-positive inputs (no root).
    """
    R, L, w2 = float(radius), float(length_m), float(omega) ** 2
    if not (R > 0 and L > R and w2 > 0):
        raise SegmentationError(f"no nominal pendulum offset for R={R:g} m, L={L:g} m")

    def f(p: float) -> float:
        return float(w2 * (R + p) + g * p / np.sqrt(L * L - p * p))

    lo, hi = -R, 0.0  # f(lo) < 0 < f(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-15:
            break
    return 0.5 * (lo + hi)


def rotating_error(
    table: CircleTable,
    circle: Circle,
    selection: Selection,
    measured: Track,
    *,
    pendulum: Track | None = None,
    outputs: Sequence[str] = ("u", "v", "w"),
    p_bar: float | None = None,
) -> RotatingError:
    """The rotating-frame error on the measurement stamps inside the selected circles.

    The reference is interpolated onto the measurement stamps in polar coordinates about the
    centre (phase, distance and height linearly), the pendulum (columns ``r, s``) linearly.

    Raises
    ------
    SegmentationError
        No measurement sample in the window, or ``p``/``q`` asked without a pendulum.
    """
    outputs = tuple(outputs)
    t0, t1 = selection.t_start, selection.t_end
    sel = (measured.t_s >= t0) & (measured.t_s < t1)
    t = measured.t_s[sel]
    if t.size == 0:
        raise SegmentationError(f"{measured.name}: no samples in the window {t0:.3f}..{t1:.3f} s")
    xyz = measured.values[sel][:, :3]
    theta = np.interp(t, table.t_ref, table.theta_ref)
    rho = np.interp(t, table.t_ref, table.rho_ref)
    z_ref = np.interp(t, table.t_ref, table.z_ref)
    c, s = np.cos(theta), np.sin(theta)
    ex = xyz[:, 0] - (circle.cx + rho * c)
    ey = xyz[:, 1] - (circle.cy + rho * s)
    cols: dict[str, np.ndarray] = {
        "u": c * ex + s * ey,
        "v": -s * ex + c * ey,
        "w": xyz[:, 2] - z_ref,
    }
    used_p_bar = None
    if "p" in outputs or "q" in outputs:
        if pendulum is None:
            raise SegmentationError("outputs p and q need a pendulum topic")
        r = np.interp(t, pendulum.t_s, pendulum.values[:, 0])
        sp = np.interp(t, pendulum.t_s, pendulum.values[:, 1])
        p = c * r + s * sp
        used_p_bar = float(np.mean(p)) if p_bar is None else float(p_bar)
        cols["p"] = p - used_p_bar
        cols["q"] = -s * r + c * sp
    values = np.column_stack([cols[o] for o in outputs])
    groups = np.searchsorted(table.bounds, t, side="right") - 1
    return RotatingError(t_s=t, theta=theta, groups=groups.astype(np.int64), outputs=outputs,
                         values=values, p_bar=used_p_bar)


@dataclass(frozen=True, eq=False)
class Plan:
    """The reference's part of a segmentation: circle, complete circles, iterations, selection.

    It needs only the reference and the iteration signal, so a reader can then load the
    (larger) measurement for ``selection.t_start .. selection.t_end`` alone.
    """

    circle: Circle
    table: CircleTable
    iterations: tuple[IterationSegment, ...]
    selection: Selection


def plan_circles(
    reference: Track,
    *,
    iteration: Track | None = None,
    options: SegmentOptions | None = None,
    default_iteration: int | None = None,
) -> Plan:
    """Steps 1-3 of the module docstring: circle, complete circles, iterations, selection.

    Raises
    ------
    LogFormatError
        Bad stamps of the reference or the iteration signal.
    SegmentationError
        No circular reference, too few complete circles, bad window or iteration.
    """
    opts = options or SegmentOptions()
    reference = drop_duplicate_samples(reference)
    for tr in [reference] + ([iteration] if iteration is not None and len(iteration) else []):
        check_stamps(tr)
    circle = estimate_circle(reference, min_radius_m=opts.min_radius_m)
    table = circle_table(reference, circle)
    segs = iteration_segments(table, iteration, default_iteration)
    selection = select_circles(table, segs, circles=opts.circles, settle=opts.settle,
                               iteration=opts.iteration, window=opts.window,
                               settle_time_s=opts.settle_time_s)
    return Plan(circle, table, segs, selection)


def segment(
    reference: Track,
    measured: Track,
    *,
    pendulum: Track | None = None,
    iteration: Track | None = None,
    options: SegmentOptions | None = None,
    default_iteration: int | None = None,
    plan: Plan | None = None,
) -> Segmentation:
    """Find the circle, its complete circles and iterations, select circles, compute the error.

    Parameters
    ----------
    reference, measured : Track
        Positions ``x, y, z`` (m, z up) with stamps (s). ``measured`` need only cover the
        selected circles.
    pendulum : Track, optional
        Pendulum ``r, s`` (m) relative to its base; needed for outputs ``p``, ``q``.
    iteration : Track, optional
        The active learning iteration over time; absent: the log is one iteration.
    options : SegmentOptions
    default_iteration : int, optional
        Iteration number of a log without an iteration topic (e.g. from its metadata).
    plan : Plan, optional
        The result of :func:`plan_circles` for the same reference, iteration and options
        (computed when not given).

    Returns
    -------
    Segmentation

    Raises
    ------
    LogFormatError
        Duplicated, backwards or non-finite stamps; NaN samples or gaps inside the window.
    SegmentationError
        No circular reference, too few complete circles, bad window or iteration.
    """
    opts = options or SegmentOptions()
    needs_pendulum = "p" in opts.outputs or "q" in opts.outputs
    if needs_pendulum and pendulum is None:
        raise SegmentationError("outputs p and q need a pendulum topic")
    if plan is None:
        plan = plan_circles(reference, iteration=iteration, options=opts,
                            default_iteration=default_iteration)
    circle, table, selection = plan.circle, plan.table, plan.selection
    tracks = [measured] + ([pendulum] if needs_pendulum and pendulum else [])
    for tr in tracks:
        check_stamps(tr)
    t0, t1 = selection.t_start, selection.t_end
    for tr in [reference] + tracks:
        cols = [0, 1] if tr is pendulum else [0, 1, 2]
        check_finite(tr, t0 - opts.max_gap_s, t1 + opts.max_gap_s, cols)
        check_gaps(tr, t0, t1, opts.max_gap_s)
    p_bar = opts.p_bar
    if needs_pendulum and p_bar is None and opts.pendulum_length_m is not None:
        p_bar = nominal_p_bar(circle.omega, circle.radius, opts.pendulum_length_m)
    err = rotating_error(table, circle, selection, measured, pendulum=pendulum,
                         outputs=opts.outputs, p_bar=p_bar)
    return Segmentation(circle=circle, table=table, iterations=plan.iterations,
                        selection=selection, error=err, options=opts)
