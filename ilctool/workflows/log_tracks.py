"""A log's roles as tracks on one clock: what fitting, inspecting and the stack read.

Opening a log (a table map's tabular reader, else by format), choosing its topic map, reading
a role's signal and turning it into a :class:`~ilctool.core.paths.circles.Track`, its metadata, and
hashing it; used by :mod:`ilctool.workflows.fit` and :mod:`ilctool.workflows.setpoint_learning`.

Times
-----
Sample stamps are int nanoseconds in the log; here they become float seconds since the log's
start (the earliest record time of any topic, :func:`first_record_ns`).

Clocks
------
With ``stamp="header"`` the sample stamps may run on another clock than the record time: ROS 2
simulation time, or PX4 boot time when the uXRCE-DDS bridge does not synchronise clocks. The
clock of the reference decides: when its stamps differ from their record times by more than
:data:`READ_MARGIN_S` (median), times count from the log's start expressed in that clock
(:func:`stamp_clock_ns`), and the measurement is read over the record times that correspond to
the selected circles. Stamped signals must share the reference's clock (their record-time
offsets agree within :data:`READ_MARGIN_S`), else a :class:`~ilctool.errors.LogFormatError`
suggests ``stamp="log"`` (:func:`check_clock`); unstamped ones (an ``Int32`` iteration topic)
are moved onto it.

Topic maps
----------
``topic_map=None`` picks the first preset of :data:`~ilctool.io.topics.PRESETS` whose measured
and reference topics the log has (``ilctool`` first); if none fits, the error lists the topics
present (:func:`choose_topic_map`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.paths.circles import Track
from ilctool.errors import IlcError, LogFormatError, TopicError
from ilctool.io.files import sha256_file
from ilctool.io.readers import open_log
from ilctool.io.readers.base import LogReader
from ilctool.io.safe_load import loads_json
from ilctool.io.signals import METADATA_TOPIC, Signal, TopicInfo
from ilctool.io.topics import PRESETS, TopicMap, preset, resolve_topic_map

__all__ = ["READ_MARGIN_S", "RoleTracks", "check_clock", "choose_topic_map", "clock_offset_ns",
           "first_record_ns", "is_stamped", "last_record_ns", "log_metadata", "log_sha256",
           "meta_int", "meta_length", "open_reader", "prefixed", "read_signal", "role_track",
           "read_role_tracks", "sha256_in_background", "signal_track", "stamp_clock_ns"]

log = logging.getLogger(__name__)

#: Extra time read before and after the selected circles, s (covers header-stamp vs record-time
#: offsets such as motion-capture latency); also the largest stamp-clock offset taken as the
#: record clock.
READ_MARGIN_S = 2.0
_LENGTH_KEYS = ("pendulum_length_m", "pendulum_length", "L")


def open_reader(path: Path, fmt: str | None, topic_map: TopicMap | None = None) -> LogReader:
    """The log's reader: a table map's tabular reader (CSV and the like), else by format."""
    if topic_map is not None and topic_map.table is not None:
        from ilctool.io.readers.tabular import open_table

        return open_table(path, topic_map.table, fmt)
    return open_log(path, fmt)


def log_metadata(reader: LogReader) -> dict[str, dict[str, str]]:
    """Metadata records of a log, completed from the ``/ilc/metadata`` JSON String topic.

    Records the log carries natively win over those of the String topic. Unparseable JSON is
    ignored (the metadata is informative, never required).
    """
    meta = {k: dict(v) for k, v in reader.metadata().items()}
    if METADATA_TOPIC in {i.topic for i in reader.topics()}:
        try:
            payloads = reader.read_strings(METADATA_TOPIC)
        except IlcError:
            payloads = []
        for _, text in payloads[:1]:
            try:
                doc = loads_json(text, METADATA_TOPIC, "metadata record")
            except (IlcError, TypeError):
                continue
            if isinstance(doc, dict):
                for name, rec in doc.items():
                    if isinstance(rec, dict) and name not in meta:
                        meta[str(name)] = {str(k): str(v) for k, v in rec.items()}
    return meta


def choose_topic_map(topic_map: TopicMap | None, present: Sequence[str], source: str,
                     required: Sequence[str] = ("measured", "reference")
                     ) -> tuple[TopicMap, dict[str, str | None]]:
    """The topic map to use and its resolved topics (auto-detecting a preset if ``None``)."""
    if topic_map is not None:
        return topic_map, resolve_topic_map(topic_map, present, source, required=required)
    for name in PRESETS:
        tmap = preset(name)
        try:
            return tmap, resolve_topic_map(tmap, present, source, required=required)
        except TopicError:
            continue
    tmap = TopicMap()
    return tmap, resolve_topic_map(tmap, present, source, required=required)


def signal_track(sig: Signal, fields: Sequence[str], t0_ns: int, role: str,
           clock_ns: int = 0) -> Track:
    """The Track of ``sig`` in seconds since ``t0_ns`` (a record time).

    ``clock_ns`` is the offset (record time minus stamp) of the reference's stamp clock when it
    is not the record clock (see "Clocks" in the module docstring); stamped signals then count
    from ``t0_ns - clock_ns``, unstamped ones (stamps = record times) from ``t0_ns``.
    """
    cols = np.column_stack([sig.column(f) for f in fields]) if fields else sig.values
    t0 = t0_ns - clock_ns if clock_ns and is_stamped(sig) else t0_ns
    t_s = (sig.t_ns - np.int64(t0)).astype(np.float64) * 1e-9
    return Track(f"{role} topic {sig.topic}", t_s, cols)


def is_stamped(sig: Signal) -> bool:
    """Whether the stamps of ``sig`` are its own (a header), not its record times."""
    return not np.array_equal(sig.t_ns, sig.log_time_ns)


def clock_offset_ns(sig: Signal) -> int:
    """Median of record time minus stamp, ns (0 for an empty signal)."""
    if len(sig) == 0:
        return 0
    return int(np.median(sig.log_time_ns - sig.t_ns))


def stamp_clock_ns(sig: Signal, stamp: str) -> int:
    """The offset of the stamp clock of ``sig`` from the record clock, if it is another clock
    (offset beyond :data:`READ_MARGIN_S`), else 0."""
    if stamp != "header" or not is_stamped(sig):
        return 0
    off = clock_offset_ns(sig)
    return off if abs(off) > READ_MARGIN_S * 1e9 else 0


def check_clock(sig: Signal, reference: Signal, name: str, role: str) -> None:
    """Refuse a stamped signal whose stamps run on another clock than the reference's."""
    if not (is_stamped(sig) and is_stamped(reference) and len(sig) and len(reference)):
        return
    gap_s = (clock_offset_ns(sig) - clock_offset_ns(reference)) * 1e-9
    if abs(gap_s) > READ_MARGIN_S:
        raise LogFormatError(
            f"{name}: the header stamps of {role} topic {sig.topic} and reference topic "
            f"{reference.topic} run on different clocks ({gap_s:+.3f} s apart relative to the "
            "record times); use the record times (stamp='log', --stamp log)"
        )


def meta_int(meta: Mapping[str, Mapping[str, str]], record: str, key: str) -> int | None:
    """``meta[record][key]`` as an int, or None."""
    try:
        return int(meta[record][key])
    except (KeyError, TypeError, ValueError):
        return None


def meta_length(meta: Mapping[str, Mapping[str, str]]) -> float | None:
    """The pendulum length a log's metadata records, m, or None."""
    for rec in ("ilctool.run", "ilctool.circle", "ilctool.rig"):
        for key in _LENGTH_KEYS:
            try:
                value = float(meta[rec][key])
            except (KeyError, TypeError, ValueError):
                continue
            if np.isfinite(value) and value > 0:
                return value
    return None


def first_record_ns(infos: Sequence[TopicInfo]) -> int:
    """The log's start: the earliest record time of any topic, ns (0 without any)."""
    starts = [i.start_ns for i in infos if i.start_ns is not None]
    return int(min(starts)) if starts else 0


def last_record_ns(infos: Sequence[TopicInfo]) -> int:
    """The latest record time of any topic, ns (0 without any)."""
    ends = [i.end_ns for i in infos if i.end_ns is not None]
    return int(max(ends)) if ends else 0


def prefixed(err: IlcError, name: str) -> IlcError:
    """The error with its message starting ``name:`` (once)."""
    text = str(err)
    if text.startswith(f"{name}:"):
        return err
    return type(err)(f"{name}: {text}")


def read_signal(reader: LogReader, tmap: TopicMap, topic: str, role: str, stamp: str,
                 start_ns: int | None = None, end_ns: int | None = None) -> Signal:
    """The signal of ``role`` on ``topic`` (the map's child frame), record times in
    ``[start_ns, end_ns]``."""
    spec = tmap.roles()[role]
    log.debug("reading %s topic %s", role, topic)
    return reader.read(topic, stamp=stamp, child_frame=spec.child_frame,  # type: ignore[arg-type]
                       start_ns=start_ns, end_ns=end_ns)


def role_track(reader: LogReader, tmap: TopicMap, sig: Signal, role: str, t0_ns: int,
                clock_ns: int = 0) -> Track:
    """The Track of a role's signal (:func:`signal_track` of its fields), errors naming the
    log."""
    spec = tmap.roles()[role]
    n = {"iteration": 1, "pendulum": 2}.get(role, 3)
    try:
        track = signal_track(sig, spec.fields[:n], t0_ns, role, clock_ns)
    except (TopicError, LogFormatError) as err:
        raise prefixed(err, reader.path.name) from None
    if role == "iteration" and track.values.size:
        from ilctool.io.numbers import MAX_ITERATION

        v = track.values[:, 0]
        bad = ~(np.isfinite(v) & (np.abs(v) <= MAX_ITERATION))
        if bad.any():
            raise LogFormatError(f"{reader.path.name}: {track.name}: iteration "
                                 f"{float(v[bad][0]):.6g} is not an iteration number "
                                 f"(0..{MAX_ITERATION:,})")
    return track




@dataclass(frozen=True)
class RoleTracks:
    """A log's reference and measured tracks on one clock (s since its first record)."""

    name: str
    reference: Track
    measured: Track
    topic_map: TopicMap
    topics: dict[str, str | None]
    format: str
    t0_ns: int


def read_role_tracks(path: Path, fmt: str | None, topic_map: TopicMap | None,
                     stamp: str) -> RoleTracks:
    """The reference and the measured pose of a log, whole, on the reference's clock (its
    ``stamp``: header or log times), errors naming the log."""
    name = path.name
    with open_reader(path, fmt, topic_map) as reader:
        infos = reader.topics()
        tmap, topics = choose_topic_map(topic_map, [i.topic for i in infos], name)
        t0_ns = first_record_ns(infos)
        ref_topic, meas_topic = topics["reference"], topics["measured"]
        assert ref_topic is not None and meas_topic is not None  # required roles
        ref_sig = read_signal(reader, tmap, ref_topic, "reference", stamp)
        clock_ns = stamp_clock_ns(ref_sig, stamp)
        reference = role_track(reader, tmap, ref_sig, "reference", t0_ns, clock_ns)
        meas_sig = read_signal(reader, tmap, meas_topic, "measured", stamp)
        check_clock(meas_sig, ref_sig, name, "measured")
        measured = role_track(reader, tmap, meas_sig, "measured", t0_ns, clock_ns)
        return RoleTracks(name=name, reference=reference, measured=measured, topic_map=tmap,
                          topics=dict(topics), format=reader.format, t0_ns=t0_ns)


def sha256_in_background(path: Path) -> Callable[[], str]:
    """Start :func:`_sha256` of ``path`` in a daemon thread; the returned call waits for it
    (and raises its error)."""
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["digest"] = log_sha256(path)
        except BaseException as err:  # handed to the caller  # noqa: BLE001
            box["error"] = err

    thread = threading.Thread(target=work, name="ilctool-sha256", daemon=True)
    thread.start()

    def result() -> str:
        thread.join()
        if "error" in box:
            raise box["error"]
        return str(box["digest"])

    return result


def log_sha256(path: Path) -> str:
    """sha256 of a log file (a one-line LogFormatError if it cannot be read)."""
    try:
        return sha256_file(path)
    except OSError as err:
        raise LogFormatError(f"{path.name}: cannot read to hash it ({err.strerror})") from None
