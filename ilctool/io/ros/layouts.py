"""Fixed CDR layouts from a log's own message definition, and the px4_msgs decoder using them.

Types whose field order varies between releases (``px4_msgs``) are laid out from the ``.msg``
text the log stores (parsed by ``rosbags.typesys.get_types_from_msg``) when it has no
variable-length part, and read with one numpy slice per field (:func:`decode_px4`). NED values
are converted with :mod:`ilctool.io.frames`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.io.frames import ned_to_zup, ned_yaw_to_zup
from ilctool.io.ros.decode import Decoded
from ilctool.io.ros.definitions import normalize_msgtype
from ilctool.io.ros.payloads import CdrError, Payloads, encapsulation
from ilctool.io.signals import FIELDS

__all__ = ["PX4_DECODABLE", "FixedLayout", "decode_px4", "fixed_layout"]


#: ``.msg`` primitive -> its size in CDR (bytes, also its alignment).
_PRIMITIVE_SIZES: dict[str, int] = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8,
}

#: Numeric primitives -> numpy kind without byte order (``bool`` / ``byte`` / ``char`` are
#: left out on purpose: their Python values are not plain integers).
_NUMPY_KINDS: dict[str, str] = {
    "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
    "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8",
}

_MAX_DEPTH = 16
#: Most primitives a layout may have (px4_msgs types have about 50).
_MAX_FIELDS = 4096
#: The member rosbags (like rosidl) adds to a ROS 2 message without fields.
_PLACEHOLDER = "structure_needs_at_least_one_member"


class _NoLayout(Exception):
    """The definition has a part :func:`fixed_layout` does not lay out (strings, sequences…)."""


@dataclass(frozen=True, eq=False)
class FixedLayout:
    """The CDR layout of a message type without variable-length parts.

    Offsets are relative to the end of the 4-byte encapsulation header (CDR aligns every
    primitive to its size relative to that point, fixed arrays to their element size, nested
    messages contribute their primitives in order, with no padding of their own).

    Attributes
    ----------
    size : int
        Bytes of a serialised message after the header, without trailing padding.
    fields : dict
        Dotted field path of every primitive (``"position"``, ``"pose.position.x"``, elements
        of arrays of messages as ``"points.0.x"``) -> ``(offset, primitive, shape)`` with
        ``primitive`` the ``.msg`` type (``"float32"``) and ``shape`` ``()`` for a scalar,
        ``(N,)`` for ``type[N]``.
    """

    size: int
    fields: dict[str, tuple[int, str, tuple[int, ...]]]


def _lay_out(
    types: dict[str, Any], name: str, prefix: str, off: int,
    fields: dict[str, tuple[int, str, tuple[int, ...]]], depth: int,
) -> int:
    """Add the primitives of ``name`` (from rosbags' parsed ``types``) at ``off``; new offset."""
    from rosbags.interfaces import Nodetype

    if depth > _MAX_DEPTH:
        raise _NoLayout("message types nested too deeply (recursive definition?)")
    if name not in types:
        raise _NoLayout(f"no definition of {name}")
    members = types[name][1]
    if not members or (len(members) == 1 and members[0][0] == _PLACEHOLDER):
        raise _NoLayout(f"{name} has no fields")
    for member, desc in members:
        field = prefix + member
        kind, detail = desc
        count: int | None = None
        if kind == Nodetype.ARRAY:
            (kind, detail), count = detail
        elif kind == Nodetype.SEQUENCE:
            raise _NoLayout(f"{name}: sequence {field}")
        if kind == Nodetype.BASE:
            typ, bound = detail
            size = _PRIMITIVE_SIZES.get(typ)
            if size is None or bound:
                raise _NoLayout(f"{name}: {typ} field {field}")  # strings
            off += -off % size
            fields[field] = (off, typ, () if count is None else (int(count),))
            off += size * (1 if count is None else int(count))
        elif kind == Nodetype.NAME:
            for j in range(1 if count is None else int(count)):
                sub = f"{field}.{j}." if count is not None else f"{field}."
                off = _lay_out(types, str(detail), sub, off, fields, depth + 1)
        else:
            raise _NoLayout(f"{name}: field {field}")
        if len(fields) > _MAX_FIELDS:
            raise _NoLayout(f"{name}: more than {_MAX_FIELDS} fields")
    return off


@functools.lru_cache(maxsize=64)
def fixed_layout(msgtype: str, definition: str) -> FixedLayout | None:
    """The :class:`FixedLayout` of ``msgtype`` from its ``.msg`` definition text, if it has one.

    ``definition`` is the text a log stores (MCAP ``ros2msg`` schema, rosbag2 message
    definition): the type's fields, then each nested type after a line of ``=`` and
    ``MSG: pkg/Type``. Returns ``None`` for anything without a fixed layout or not understood
    here (strings, sequences, bounded types, nested types the text does not define).
    """
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.base import TypesysError

    name = normalize_msgtype(msgtype)
    try:
        types = get_types_from_msg(definition, name)
        if name not in types:
            return None
        fields: dict[str, tuple[int, str, tuple[int, ...]]] = {}
        size = _lay_out(dict(types), name, "", 0, fields, 0)
    except (_NoLayout, TypesysError, RecursionError):
        return None
    return FixedLayout(size, fields)


#: px4_msgs types decoded from their layout: message type -> (stamp field (microseconds),
#: position parts, velocity parts, heading field); parts are 3 scalars or one ``[3]`` array.
_PX4_SPEC: dict[str, tuple[str, tuple[str, ...], tuple[str, ...], str]] = {
    "px4_msgs/msg/VehicleLocalPosition": ("timestamp", ("x", "y", "z"), ("vx", "vy", "vz"),
                                          "heading"),
    "px4_msgs/msg/TrajectorySetpoint": ("timestamp", ("position",), ("velocity",), "yaw"),
}

#: Types :func:`decode_px4` reads (given the log's definition).
PX4_DECODABLE: tuple[str, ...] = tuple(_PX4_SPEC)

_INT64_MAX = np.iinfo(np.int64).max
_INT64_MIN = np.iinfo(np.int64).min


def decode_px4(msgtype: str, payloads: Payloads, definition: str) -> Decoded:
    """Decode ``px4_msgs`` ``VehicleLocalPosition`` / ``TrajectorySetpoint`` vectorised.

    The CDR layout comes from ``definition`` (:func:`fixed_layout`), so every release's field
    order works. Values as :func:`decode_objects` gives them: positions and velocities NED ->
    z-up (:func:`~ilctool.io.frames.ned_to_zup`), heading / yaw with
    :func:`~ilctool.io.frames.ned_yaw_to_zup`, ``t = timestamp * 1000`` ns.

    Raises
    ------
    CdrError
        No fixed layout, fields of unexpected types, an encapsulation other than plain CDR
        (one byte order for the whole batch), a payload whose length is not what the
        per-message decoder accepts (the layout's size plus 0-3 padding bytes), a stamp out of
        the int64 nanosecond range. Callers fall back to the per-message path, which then
        decides (and reports a corrupt payload).
    """
    msgtype = normalize_msgtype(msgtype)
    if msgtype not in _PX4_SPEC:
        raise CdrError(f"no layout decoder for {msgtype}")
    layout = fixed_layout(msgtype, definition)
    if layout is None:
        raise CdrError(f"the definition of {msgtype} has no fixed layout")
    stamp_name, pos_names, vel_names, yaw_name = _PX4_SPEC[msgtype]
    big = encapsulation(payloads, False)
    lens = payloads.lens
    base = 4
    if len(payloads) and (int(lens.min()) < base + layout.size
                          or int(lens.max()) > base + layout.size + 3):
        raise CdrError(f"payload size off the {layout.size + base}-byte layout of {msgtype}")
    order = ">" if big else "<"
    mat = payloads.mat
    n = len(payloads)

    def column(name: str, kinds: str, shape: tuple[int, ...]) -> np.ndarray:
        """Field ``name`` of every row as ``(n, max(1, *shape))``, of a numpy kind in kinds."""
        if name not in layout.fields:
            raise CdrError(f"{msgtype} definition lacks field {name}")
        off, typ, got = layout.fields[name]
        kind = _NUMPY_KINDS.get(typ, "?")
        if kind[0] not in kinds or got != shape:
            raise CdrError(f"{msgtype}.{name} is {typ}{list(got) if got else ''}")
        count = shape[0] if shape else 1
        width = int(kind[1:]) * count
        raw = np.ascontiguousarray(mat[:, base + off : base + off + width])
        return raw.view(order + kind).reshape(n, count)

    def vector(names: tuple[str, ...]) -> np.ndarray:
        shape = () if len(names) == 3 else (3,)  # three scalars, or one float[3]
        return np.concatenate([column(x, "f", shape).astype(np.float64) for x in names],
                              axis=1)

    stamp_us = column(stamp_name, "iu", ())[:, 0]
    if n and (int(stamp_us.max()) > _INT64_MAX // 1000
              or int(stamp_us.min()) < -(-_INT64_MIN // 1000)):
        raise CdrError(f"{msgtype}.{stamp_name} out of range")
    t_ns = stamp_us.astype(np.int64) * 1000
    yaw = column(yaw_name, "f", ())[:, 0].astype(np.float64)
    values = np.empty((n, 7), dtype=np.float64)
    values[:, 0:3] = ned_to_zup(vector(pos_names))
    values[:, 3:6] = ned_to_zup(vector(vel_names))
    values[:, 6] = ned_yaw_to_zup(yaw)
    return Decoded(t_ns, values, FIELDS[msgtype])

