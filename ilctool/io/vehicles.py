"""Several vehicles in one log: find them from the topic names and build a topic map for each.

A swarm log records every vehicle under its own namespace, or as child frames of one tf tree.
:func:`vehicle_maps` finds the vehicles and returns one :class:`~ilctool.io.topics.TopicMap`
per vehicle, built from the presets of :data:`ilctool.io.topics.PRESETS` (tried in that order;
the first that fits a vehicle wins):

Namespace replaced
    A preset whose measured and reference topics share their first name component
    (``crazyswarm2``: ``/cf1/pose``, ``/cf1/cmd_full_state``; ``ilctool``: ``/vehicle/pose``,
    ``/vehicle/reference``) stands for any vehicle ``V`` with ``/V/pose`` and
    ``/V/cmd_full_state``.
Namespace prefixed
    Any preset's topics under ``/V`` (``/uav1/mavros/local_position/pose``,
    ``/px4_1/fmu/out/vehicle_local_position``, ``/cf2/vehicle/pose``).
tf tree
    A ``tf2_msgs/msg/TFMessage`` topic with child frames ``F`` is a vehicle per frame whose
    reference is found: a preset's reference topic under ``/F`` as above, or a child frame
    ``F_ref``, ``F_reference`` or ``F/reference`` of the same tree.

The optional roles follow the vehicle: its pendulum under its namespace (never another
vehicle's), the iteration topic under its namespace, else the log's shared one (one iteration
signal for the whole fleet). A vehicle is kept only if its measured and reference topics
resolve (:func:`~ilctool.io.topics.resolve_topic_map`).

>>> maps = vehicle_maps(["/cf1/pose", "/cf1/cmd_full_state", "/cf2/pose",
...                      "/cf2/cmd_full_state"])
>>> sorted(maps), maps["cf2"].measured.topics
(['cf1', 'cf2'], ('/cf2/pose',))
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ilctool.errors import TopicError
from ilctool.io.topics import PRESETS, RoleSpec, TopicMap, preset, resolve_topic_map

if TYPE_CHECKING:
    from ilctool.io.readers.base import LogReader

__all__ = ["TF_MSGTYPE", "TF_REFERENCE_SUFFIXES", "discover_vehicles", "tf_child_frames",
           "vehicle_maps"]

#: Message type of a tf tree.
TF_MSGTYPE = "tf2_msgs/msg/TFMessage"
#: Child frames ``F + suffix`` of a tf tree that hold the reference of vehicle frame ``F``.
TF_REFERENCE_SUFFIXES: tuple[str, ...] = ("_ref", "_reference", "/reference")
#: Longest stretch of a tf topic read to list its child frames, ns.
TF_SCAN_NS = 2_000_000_000
#: Most vehicles accepted in one log (a bound on untrusted input).
MAX_VEHICLES = 10_000

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_SENTINEL = "\x00ilctool:list-child-frames"
_FRAMES = re.compile(r"child frames: (?P<frames>.*)$")


def _first(topic: str) -> tuple[str, str] | None:
    """``"/a/b/c"`` -> ``("a", "/b/c")``; ``None`` for a topic without a namespace."""
    if not topic.startswith("/"):
        return None
    head, sep, rest = topic[1:].partition("/")
    return (head, "/" + rest) if sep and head and rest else None


def _shared_namespace(tmap: TopicMap) -> str | None:
    """The first name component of the measured and reference candidates, if all share one."""
    heads = {h[0] if (h := _first(t)) else None
             for t in tmap.measured.topics + tmap.reference.topics}
    return heads.pop() if len(heads) == 1 and None not in heads else None


def _moved(spec: RoleSpec, vehicle: str, ns: str | None) -> RoleSpec:
    """``spec`` for ``vehicle``: namespace ``ns`` replaced by the vehicle's, or prefixed."""
    topics = []
    for t in spec.topics:
        parts = _first(t)
        if ns is not None and parts is not None and parts[0] == ns:
            topics.append(f"/{vehicle}{parts[1]}")
        else:
            topics.append(f"/{vehicle}{t if t.startswith('/') else '/' + t}")
    return RoleSpec(tuple(topics), spec.fields, spec.child_frame)


def _vehicle_map(base: TopicMap, vehicle: str, replace_ns: bool) -> TopicMap:
    ns = _shared_namespace(base) if replace_ns else None
    pendulum = None if base.pendulum is None else _moved(base.pendulum, vehicle, ns)
    iteration = None
    if base.iteration is not None:
        own = _moved(base.iteration, vehicle, ns)
        iteration = RoleSpec(own.topics + base.iteration.topics, base.iteration.fields,
                             base.iteration.child_frame)
    mode = "" if replace_ns else "/"
    return TopicMap(measured=_moved(base.measured, vehicle, ns),
                    reference=_moved(base.reference, vehicle, ns), pendulum=pendulum,
                    iteration=iteration, name=f"{base.name}@{mode}{vehicle}")


def _resolves(tmap: TopicMap, present: Sequence[str]) -> bool:
    try:
        resolve_topic_map(tmap, present, "log")
    except TopicError:
        return False
    return True


def _candidates(present: Sequence[str]) -> list[str]:
    """Names of possible vehicles: first components of the namespaced topics, in order."""
    seen: dict[str, None] = {}
    for t in present:
        parts = _first(t)
        if parts is not None and _NAME.match(parts[0]):
            seen.setdefault(parts[0], None)
    return list(seen)


def _matches_preset(rest: str, tmap: TopicMap, replace_ns: bool) -> bool:
    """Whether ``/V`` + ``rest`` can be the measured topic of ``tmap`` moved to a vehicle."""
    ns = _shared_namespace(tmap) if replace_ns else None
    for cand in tmap.measured.topics:
        parts = _first(cand)
        if replace_ns:
            if ns is None or parts is None:
                continue
            pattern = parts[1]
        else:
            pattern = cand if cand.startswith("/") else "/" + cand
        if fnmatch.fnmatchcase(rest, pattern):
            return True
    return False


def vehicle_maps(present: Sequence[str],
                 tf_frames: Mapping[str, Sequence[str]] | None = None) -> dict[str, TopicMap]:
    """The vehicles of a log and a topic map for each (module docstring).

    Parameters
    ----------
    present : sequence of str
        The topics of the log.
    tf_frames : mapping, optional
        tf topic -> its child frames (:func:`tf_child_frames`).

    Returns
    -------
    dict
        vehicle name -> TopicMap, in the order found (namespaces, then tf frames). Empty when
        no vehicle has both a measured and a reference topic.
    """
    maps: dict[str, TopicMap] = {}
    topics = list(present)
    by_vehicle: dict[str, list[str]] = {}
    for t in topics:
        parts = _first(t)
        if parts is not None:
            by_vehicle.setdefault(parts[0], []).append(parts[1])
    for vehicle in _candidates(topics):
        if len(maps) >= MAX_VEHICLES:
            break
        for name in PRESETS:
            base = preset(name)
            found = None
            for replace_ns in (True, False):
                rests = by_vehicle.get(vehicle, [])
                if not any(_matches_preset(r, base, replace_ns) for r in rests):
                    continue
                tmap = _vehicle_map(base, vehicle, replace_ns)
                if _resolves(tmap, topics):
                    found = tmap
                    break
            if found is not None:
                maps[vehicle] = found
                break
    for tf_topic, frames in (tf_frames or {}).items():
        frame_set = set(frames)
        refs = {f + s for f in frames for s in TF_REFERENCE_SUFFIXES}
        for frame in frames:
            if frame in refs or frame in maps or len(maps) >= MAX_VEHICLES:
                continue
            measured = RoleSpec((tf_topic,), child_frame=frame)
            reference = next((RoleSpec((tf_topic,), child_frame=frame + s)
                              for s in TF_REFERENCE_SUFFIXES if frame + s in frame_set), None)
            if reference is None and _NAME.match(frame):
                for name in PRESETS:
                    base = preset(name)
                    for replace_ns in (True, False):
                        ns = _shared_namespace(base) if replace_ns else None
                        if replace_ns and ns is None:
                            continue
                        spec = _moved(base.reference, frame, ns)
                        probe = TopicMap(measured=measured, reference=spec, pendulum=None,
                                         iteration=None)
                        if _resolves(probe, topics):
                            reference = spec
                            break
                    if reference is not None:
                        break
            if reference is None:
                continue
            maps[frame] = TopicMap(measured=measured, reference=reference, pendulum=None,
                                   iteration=None, name=f"tf@{frame}")
    return maps


def tf_child_frames(reader: LogReader, topic: str) -> list[str]:
    """Child frames of the tf topic ``topic`` seen in its first :data:`TF_SCAN_NS`.

    Raises
    ------
    LogFormatError
        The topic cannot be read.
    """
    info = reader.topic_info(topic)
    if not info.count:
        return []
    start = info.start_ns
    end = None if start is None else start + TF_SCAN_NS
    try:
        sig = reader.read(topic, child_frame=_SENTINEL, start_ns=start, end_ns=end)
    except TopicError as err:
        # the reader names the child frames it found when the requested one is absent
        m = _FRAMES.search(str(err))
        if m is None:
            raise
        text = m.group("frames")
        return [] if text == "(none)" else [f for f in text.split(", ") if f]
    return [] if len(sig) == 0 else [_SENTINEL]  # pragma: no cover - sentinel never matches


def discover_vehicles(reader: LogReader) -> dict[str, TopicMap]:
    """:func:`vehicle_maps` of an open log (its topics and the child frames of its tf trees).

    Raises
    ------
    LogFormatError
        A tf topic cannot be read.
    """
    infos = reader.topics()
    present = [i.topic for i in infos]
    tf: dict[str, list[str]] = {}
    for info in infos:
        if info.msgtype in (TF_MSGTYPE, "tf2_msgs/TFMessage"):
            try:
                tf[info.topic] = tf_child_frames(reader, info.topic)
            except TopicError:
                continue
    return vehicle_maps(present, tf)
