"""Synthetic flight logs with a known rotating-frame error, for the ingest/segmentation tests.

The measured pose is built from a chosen Fourier series of the error in the rotating frame,

    u~(theta) = a0_u + sum_k a_k,u cos k theta + b_k,u sin k theta   (same for v, w, p, q)

so the fit must recover those coefficients within its standard errors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ilctool.io.signals import Recording, TopicData, as_metadata

__all__ = ["Truth", "random_truth", "SyntheticLog", "synthetic_log", "write_any", "LOG_SUFFIX",
           "ROS_FORMATS", "TABLE_FORMATS"]

T0_NS = 1_700_000_000_000_000_000
ROS_FORMATS = ("mcap", "rosbag2", "rosbag2-mcap", "rosbag1")
TABLE_FORMATS = ("csv", "parquet")
LOG_SUFFIX = {"mcap": ".mcap", "rosbag2": "", "rosbag2-mcap": "", "rosbag1": ".bag",
              "csv": ".csv", "parquet": ".parquet"}


@dataclass
class Truth:
    """The error series of one iteration: a0 (p,), a, b (N, p) for outputs u, v, w, p, q."""

    a0: np.ndarray
    a: np.ndarray
    b: np.ndarray

    def evaluate(self, theta: np.ndarray) -> np.ndarray:
        out = np.broadcast_to(self.a0, theta.shape + (self.a0.size,)).copy()
        for k in range(1, self.a.shape[0] + 1):
            out += np.cos(k * theta)[:, None] * self.a[k - 1]
            out += np.sin(k * theta)[:, None] * self.b[k - 1]
        return out


def random_truth(rng: np.random.Generator, order: int = 1, scale: float = 0.05) -> Truth:
    return Truth(a0=rng.normal(0, scale, 5), a=rng.normal(0, scale, (order, 5)),
                 b=rng.normal(0, scale, (order, 5)))


@dataclass
class SyntheticLog:
    recording: Recording
    truths: dict[int, Truth]
    omega: float
    radius: float
    centre: tuple[float, float]
    z0: float
    period_s: float
    t_circle0_s: float
    changes_s: list[float] = field(default_factory=list)


def synthetic_log(
    *,
    omega: float = 4.146,
    radius: float = 0.3,
    centre: tuple[float, float] = (0.4, -0.7),
    z0: float = 1.5,
    phase0: float = 0.2,
    n_circles: float = 8.3,
    lead_in_s: float = 0.0,
    truths: dict[int, Truth] | None = None,
    iteration_changes: Sequence[tuple[float, int]] = (),
    transient_after_change: float = 0.0,
    settle_circles: int = 2,
    noise_m: float = 0.002,
    p_bar: float = -0.15,
    meas_rate_hz: float = 200.0,
    ref_rate_hz: float = 50.0,
    seed: int = 0,
    names: dict[str, str] | None = None,
    reference_type: str = "geometry_msgs/msg/PoseStamped",
    measured_type: str = "geometry_msgs/msg/PoseStamped",
    with_pendulum: bool = True,
    with_iteration: bool = True,
    metadata: bool = True,
) -> SyntheticLog:
    """A log: a reference flying ``n_circles`` rounds, a measured pose with a known error.

    ``iteration_changes``: ``(t_s, iteration)`` pairs (times since the circle start); the
    iteration before the first change is the key of ``truths`` not named by any change (or
    0). For ``settle_circles`` rounds after each change (and after the start) the error gets
    an extra ``transient_after_change`` metres on every output, so that not skipping them
    biases the fit.
    """
    rng = np.random.default_rng(seed)
    names = {"measured": "/vehicle/pose", "reference": "/vehicle/reference",
             "pendulum": "/pendulum/position", "iteration": "/ilc/iteration",
             **(names or {})}
    if truths is None:
        truths = {0: random_truth(rng)}
    first_it = next((k for k in truths if k not in {i for _, i in iteration_changes}), 0)
    period = 2 * np.pi / abs(omega)
    duration = n_circles * period
    # measured and pendulum stamps: jittered 200 Hz; reference: exact 50 Hz.
    t_ref = np.arange(-lead_in_s, duration, 1.0 / ref_rate_hz)
    t_meas = np.arange(-lead_in_s, duration, 1.0 / meas_rate_hz)
    t_meas = t_meas + rng.uniform(-0.2, 0.2, t_meas.size) / meas_rate_hz

    def iteration_at(t: np.ndarray) -> np.ndarray:
        it = np.full(t.shape, first_it, dtype=np.int64)
        for tc, val in iteration_changes:
            it[t >= tc] = val
        return it

    def error_at(t: np.ndarray) -> np.ndarray:
        th = omega * t + phase0
        it = iteration_at(t)
        out = np.zeros((t.size, 5))
        for val, truth in truths.items():
            sel = it == val
            out[sel] = truth.evaluate(th[sel])
        if transient_after_change:
            starts = [0.0] + [tc for tc, _ in iteration_changes]
            for tc in starts:  # until the end of the settle-th complete circle after tc
                end = (np.ceil(tc / period - 1e-9) + settle_circles) * period
                sel = (t >= tc) & (t < end)
                out[sel] += transient_after_change
        return out

    def circle_xyz(t: np.ndarray) -> np.ndarray:
        th = omega * np.clip(t, 0, None) + phase0
        xyz = np.column_stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th),
                               np.full(t.shape, z0)])
        lead = t < 0 if lead_in_s > 0 else np.zeros(t.shape, dtype=bool)  # take-off: straight up
        if lead.any():
            xyz[lead, 2] = z0 * (1 + t[lead] / lead_in_s)
        return xyz

    def quat_yaw(yaw: np.ndarray) -> np.ndarray:
        return np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2),
                                np.cos(yaw / 2)])

    ref = circle_xyz(t_ref)
    th_ref = omega * np.clip(t_ref, 0, None) + phase0
    th_m = omega * np.clip(t_meas, 0, None) + phase0
    e = error_at(t_meas)
    base = circle_xyz(t_meas)
    c, s = np.cos(th_m), np.sin(th_m)
    meas = base.copy()
    meas[:, 0] += c * e[:, 0] - s * e[:, 1]
    meas[:, 1] += s * e[:, 0] + c * e[:, 1]
    meas[:, 2] += e[:, 2]
    meas += rng.normal(0, noise_m, meas.shape)
    r = c * (p_bar + e[:, 3]) - s * e[:, 4]
    sp = s * (p_bar + e[:, 3]) + c * e[:, 4]
    L = 0.59
    pend = np.column_stack([r, sp, np.sqrt(L**2 - r**2 - sp**2)])
    pend[:, :2] += rng.normal(0, noise_m, (t_meas.size, 2))

    def ns(t: np.ndarray) -> np.ndarray:
        return T0_NS + np.round(t * 1e9).astype(np.int64)

    def values_for(msgtype: str, xyz: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        if msgtype == "geometry_msgs/msg/PointStamped":
            return xyz
        if msgtype == "crazyflie_interfaces/msg/FullState":
            # the circle's velocity, body rates (yaw rate omega) and acceleration
            rel = xyz[:, :2] - np.asarray(centre)
            vel = omega * np.column_stack([-rel[:, 1], rel[:, 0], np.zeros(len(xyz))])
            rates = np.column_stack([np.zeros((len(xyz), 2)), np.full(len(xyz), omega)])
            acc = -omega**2 * np.column_stack([rel, np.zeros(len(xyz))])
            return np.column_stack([xyz, quat_yaw(yaw), vel, rates, acc])
        return np.column_stack([xyz, quat_yaw(yaw)])

    topics = [
        TopicData(names["measured"], measured_type, ns(t_meas),
                  values_for(measured_type, meas, th_m + np.pi / 2)),
        TopicData(names["reference"], reference_type, ns(t_ref),
                  values_for(reference_type, ref, th_ref)),
    ]
    if with_pendulum:
        topics.append(TopicData(names["pendulum"], "geometry_msgs/msg/PointStamped",
                                ns(t_meas), pend))
    if with_iteration:
        topics.append(TopicData(names["iteration"], "std_msgs/msg/Int32", ns(t_ref),
                                iteration_at(t_ref).astype(np.float64)[:, None]))
    meta = {}
    if metadata:
        meta = {"ilctool.circle": as_metadata({"cx": centre[0], "cy": centre[1], "z0": z0,
                                               "radius": radius, "omega": omega})}
    return SyntheticLog(Recording(topics, meta), truths, omega, radius, centre, z0, period,
                        0.0, [tc for tc, _ in iteration_changes])


def write_any(path_stem: Path, recording: Recording, fmt: str) -> Path:
    """Write ``recording`` as ``fmt`` (tables via tabular.write_table, ROS via write_log)."""
    path = Path(str(path_stem) + LOG_SUFFIX[fmt])
    if fmt in TABLE_FORMATS:
        from ilctool.io.readers.tabular import write_table

        return write_table(path, recording, fmt)
    from ilctool.io.writers import write_log

    return write_log(path, recording, fmt)
