"""Decode a batch of one topic: vectorised, from the log's layout (px4_msgs), or per message.

:func:`decode_batch` is what the readers call; :func:`decode_strings` reads String payloads.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ilctool.io.ros.decode import Decoded, decode
from ilctool.io.ros.definitions import normalize_msgtype
from ilctool.io.ros.fallback import OBJECT_DECODABLE, decode_objects
from ilctool.io.ros.layouts import PX4_DECODABLE, decode_px4
from ilctool.io.ros.payloads import CdrError, InconsistentError, Payloads

__all__ = ["decode_batch", "decode_strings"]


def decode_batch(
    msgtype: str,
    payloads: Payloads,
    *,
    ros1: bool,
    topic: str,
    child_frame: str | None = None,
    deserialize: Callable[[bytes], Any] | None = None,
    definition: str | None = None,
) -> Decoded:
    """:func:`decode`, falling back to per-message ``deserialize`` + :func:`decode_objects`.

    The fallback runs when the vectorised walker cannot handle the batch (a type it does not
    know, mixed or big-endian encapsulations it refuses, a payload off its layout). Payloads no
    decoder accepts raise :class:`CdrError` naming the topic and the message.

    :data:`PX4_DECODABLE` types are decoded by :func:`decode_px4` from the log's message
    definition: ``definition``, else a ``definition`` attribute of ``deserialize`` (the
    readers' deserialisers carry the schema text they would build their type store from).
    Without one, or when the definition has no fixed layout, they take the fallback.
    """
    name = normalize_msgtype(msgtype)
    if definition is None:
        definition = getattr(deserialize, "definition", None)
    try:
        if name in PX4_DECODABLE and not ros1:
            if not definition:
                raise CdrError(f"no message definition for {name}")
            return decode_px4(name, payloads, definition)
        return decode(name, payloads, ros1=ros1, topic=topic, child_frame=child_frame)
    except InconsistentError:
        raise
    except (CdrError, KeyError) as err:
        if deserialize is None or name not in OBJECT_DECODABLE:
            if isinstance(err, KeyError):
                raise CdrError(
                    f"topic {topic}: cannot read message type {name} (readable: "
                    + ", ".join(OBJECT_DECODABLE) + ")"
                ) from None
            raise CdrError(f"topic {topic}: {err}") from None
        first_error = err
    objs = []
    for i in range(len(payloads)):
        try:
            objs.append(deserialize(payloads.row(i)))
        except Exception as err:  # rosbags raises assorted errors on garbage
            raise CdrError(
                f"topic {topic}: message {i} of the batch does not decode as {name} "
                f"({first_error}; {type(err).__name__}: {err})"
            ) from None
    try:
        return decode_objects(name, objs, topic=topic, child_frame=child_frame)
    except InconsistentError:
        raise
    except Exception as err:
        raise CdrError(f"topic {topic}: messages do not decode as {name} ({err})") from None


def decode_strings(payloads: Payloads, *, ros1: bool, topic: str = "") -> list[str]:
    """The texts of a batch of ``std_msgs/msg/String`` payloads (UTF-8)."""
    out = []
    for i in range(len(payloads)):
        raw = payloads.row(i)
        if ros1:
            body, order = raw, "<"
        else:
            if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
                raise CdrError(f"topic {topic}: message {i} has no CDR encapsulation header")
            body, order = raw[4:], ("<" if raw[1] == 1 else ">")
        if len(body) < 4:
            raise CdrError(f"topic {topic}: message {i} is too short for a String")
        length = int(np.frombuffer(body[:4], dtype=order + "u4")[0])
        if 4 + length > len(body):
            raise CdrError(f"topic {topic}: message {i} is too short for its string")
        text = body[4 : 4 + length]
        if not ros1 and text.endswith(b"\x00"):
            text = text[:-1]
        try:
            out.append(text.decode("utf-8"))
        except UnicodeDecodeError:
            raise CdrError(f"topic {topic}: message {i} is not valid UTF-8") from None
    return out
