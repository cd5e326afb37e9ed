"""Archives of simulated flight logs: every format, and the corrupt files real archives hold.

For trying ``ilctool batch`` (and measuring it: ``benchmarks/bench_batch.py``) on an archive
like a lab's. :func:`write_archive` flies short simulator flights (``ilctool.sim``, scenario
``paper``, one seed per log) and writes them in several formats, plus corrupt logs of the
kinds an archive holds: a truncated file, garbage bytes, a log without its reference topic, an
empty file and a flight too short to fit. :func:`write_fleet_log` writes one log holding two
vehicles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ilctool.io.signals import Recording, TopicData
from ilctool.io.writers import write_log
from ilctool.sim.rig.recording import to_recording
from ilctool.sim.rig.run import SimConfig, simulate

__all__ = ["ARCHIVE_FORMATS", "CORRUPT_KINDS", "flight", "write_archive", "write_fleet_log",
           "write_log_any"]

ARCHIVE_FORMATS = ("mcap", "rosbag1", "rosbag2", "csv", "parquet")
CORRUPT_KINDS = ("truncated", "garbage", "missing-topic", "empty", "too-short")
_SUFFIX = {"mcap": ".mcap", "rosbag1": ".bag", "rosbag2": "", "rosbag2-mcap": "",
           "csv": ".csv", "parquet": ".parquet"}


def flight(seed: int, circles: float = 6.0) -> Recording:
    """The recording of one simulated flight of the ``paper`` scenario."""
    return to_recording(simulate(SimConfig(scenario="paper", circles=circles, seed=seed)))


def write_log_any(stem: Path, recording: Recording, fmt: str) -> Path:
    """Write ``recording`` as ``fmt`` at ``stem`` + the format's suffix."""
    path = Path(str(stem) + _SUFFIX[fmt])
    if fmt in ("csv", "parquet"):
        from ilctool.io.readers.tabular import write_table

        return write_table(path, recording, fmt)
    return write_log(path, recording, fmt)


def write_archive(directory: Path, n: int, *, formats: Sequence[str] = ARCHIVE_FORMATS,
                  corrupt: Sequence[str] = CORRUPT_KINDS, circles: float = 6.0,
                  seed: int = 0) -> tuple[list[Path], list[Path]]:
    """``n`` good logs (formats in turn, seeds ``seed + i``) and one corrupt log per kind.

    Returns
    -------
    (good, corrupt) : lists of paths
    """
    directory.mkdir(parents=True, exist_ok=True)
    good = []
    for i in range(n):
        fmt = formats[i % len(formats)]
        good.append(write_log_any(directory / f"flight{i:03d}", flight(seed + i, circles), fmt))
    bad = []
    source = next((p for p in good if p.suffix == ".mcap"), None)
    for kind in corrupt:
        if kind == "truncated":
            assert source is not None, "a truncated log is cut from an MCAP of the archive"
            data = source.read_bytes()
            path = directory / "bad_truncated.mcap"
            path.write_bytes(data[: len(data) // 2])
        elif kind == "garbage":
            path = directory / "bad_garbage.bag"
            path.write_bytes(np.random.default_rng(seed).bytes(20_000))
        elif kind == "missing-topic":
            rec = flight(seed + 999, circles)
            rec = replace(rec, topics=[t for t in rec.topics if t.topic != "/vehicle/reference"])
            path = write_log_any(directory / "bad_no_reference", rec, "mcap")
        elif kind == "empty":
            path = directory / "bad_empty.mcap"
            path.write_bytes(b"")
        elif kind == "too-short":
            path = write_log_any(directory / "bad_short", flight(seed + 998, 1.5), "mcap")
        else:
            raise ValueError(f"unknown corrupt kind {kind!r}")
        bad.append(path)
    return good, bad


def _renamed(td: TopicData, topic: str, msgtype: str | None = None,
             values: np.ndarray | None = None) -> TopicData:
    return replace(td, topic=topic, msgtype=msgtype or td.msgtype,
                   values=td.values if values is None else values)


def write_fleet_log(stem: Path, seeds: Sequence[int], fmt: str = "mcap", *,
                    tf: bool = False, circles: float = 6.0) -> tuple[Path, list[Recording]]:
    """One log holding the flights of ``seeds`` as vehicles ``cf1``, ``cf2``, ...

    Crazyswarm2 layout: ``/cfK/pose`` (PoseStamped) and ``/cfK/cmd_full_state``
    (``crazyflie_interfaces/msg/FullState``: the reference pose, zero twist and acceleration).
    With ``tf``, the poses are the child frames ``cfK`` of one ``/tf`` tree instead.

    Returns
    -------
    (path, recordings) : the log and the single-vehicle recordings it was built from
    """
    recs = [flight(s, circles) for s in seeds]
    topics: list[TopicData] = []
    for k, rec in enumerate(recs, start=1):
        ref = rec.topic("/vehicle/reference")
        full = np.column_stack([np.asarray(ref.values), np.zeros((len(ref), 9))])
        topics.append(_renamed(ref, f"/cf{k}/cmd_full_state",
                               "crazyflie_interfaces/msg/FullState", full))
        if not tf:
            topics.append(_renamed(rec.topic("/vehicle/pose"), f"/cf{k}/pose"))
    if tf:
        poses = [rec.topic("/vehicle/pose") for rec in recs]
        values = np.column_stack([np.asarray(p.values) for p in poses])
        topics.append(TopicData("/tf", "tf2_msgs/msg/TFMessage", poses[0].log_time_ns, values,
                                header_stamp_ns=poses[0].header_stamp_ns,
                                labels=tuple(f"cf{k}" for k in range(1, len(recs) + 1))))
    rec = Recording(topics=topics, metadata={})
    return write_log_any(stem, rec, fmt), recs
