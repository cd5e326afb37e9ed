"""The interface every log reader implements, plus helpers readers share.

A reader opens one log (file or bag directory) when constructed and answers four questions:
which topics it holds (:meth:`LogReader.topics`), which string metadata records it carries
(:meth:`LogReader.metadata`), the samples of one topic as a :class:`~ilctool.io.signals.Signal`
(:meth:`LogReader.read`), and the payloads of a String topic (:meth:`LogReader.read_strings`).

Contract shared by all readers
------------------------------
- Every failure is an :class:`~ilctool.errors.IlcError`: :class:`~ilctool.errors.LogFormatError`
  (message: file name and the problem, one line) for unreadable input, and
  :class:`~ilctool.errors.TopicError` listing the topics present for a missing topic.
- Samples come back in the order of their log (record) time, as recorded; duplicated or
  backwards header stamps are left for segmentation to judge.
- The time window ``start_ns <= log_time_ns < end_ns`` selects by log time, the clock the files
  are indexed by (so a reader can skip whole chunks); ``stamp`` chooses what ``Signal.t_ns``
  holds: ``"header"`` (header stamp where the message has one, else log time) or ``"log"``.
- Values are SI, in the z-up inertial frame of SPEC 2. NED sources (PX4) are converted with
  :mod:`ilctool.io.frames` (NED -> ENU, ``(x, y, z) = (y_ned, x_ned, -z_ned)``).
- Inputs are bounded by :mod:`ilctool.io.limits` (a :class:`~ilctool.errors.ResourceLimitError`
  names the limit). Only the parsers' own exceptions on bad input (:data:`PARSER_ERRORS`, the
  reader's ``corrupt_errors``) become a :class:`~ilctool.errors.LogFormatError`; anything else
  is a bug and propagates as it is.
"""

from __future__ import annotations

import abc
import contextlib
import functools
import sqlite3
import struct
import zlib
from collections.abc import Callable, Generator, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar, Literal, ParamSpec, Protocol, TypeVar

import numpy as np

from ilctool.errors import IlcError, LogFormatError, ResourceLimitError, TopicError
from ilctool.io.compression import DecompressError
from ilctool.io.ros.dispatch import decode_batch, decode_strings
from ilctool.io.ros.fallback import OBJECT_DECODABLE
from ilctool.io.ros.payloads import CdrError, FrameError, Payloads
from ilctool.io.signals import FIELDS, Signal, TopicInfo

__all__ = [
    "PARSER_ERRORS",
    "prefixed_limit",
    "Stamp",
    "Batch",
    "BatchedReader",
    "LogReader",
    "SignalBuffer",
    "check_stamp",
    "describe_error",
    "finish_signal",
    "guarded",
    "metadata_from_json",
    "missing_topic",
    "topic_connections",
    "split_records",
    "window_mask",
]

Stamp = Literal["header", "log"]

_P = ParamSpec("_P")
_R = TypeVar("_R")


class _Connection(Protocol):
    """What :func:`topic_connections` reads of a connection (MCAP channel, rosbag1 connection)."""

    @property
    def topic(self) -> str: ...

    @property
    def msgtype(self) -> str: ...


_C = TypeVar("_C", bound=_Connection)


def describe_error(err: BaseException) -> str:
    """One line describing an exception a third-party parser raised on bad input."""
    text = " ".join(str(err).split()) or "no detail"
    if len(text) > 200:
        text = text[:197] + "..."
    return f"corrupt or truncated data ({type(err).__name__}: {text})"


#: The exceptions parsers raise on bad input (corrupt bytes, short files, bad compressed data,
#: undecodable text, broken databases, values out of range): :func:`guarded` translates these
#: (and the reader's own ``corrupt_errors``) and nothing else, so a bug in ilctool's code
#: (``TypeError``, ``AttributeError``, ...) stays a traceback.
PARSER_ERRORS: tuple[type[Exception], ...] = (
    struct.error, UnicodeError, zlib.error, EOFError, OSError, OverflowError, sqlite3.Error,
    DecompressError, CdrError,
)


def _file_label(obj: object) -> str:
    path = getattr(obj, "path", None)
    return Path(path).name if path is not None else "log"


def prefixed_limit(err: ResourceLimitError, name: str) -> ResourceLimitError:
    """``err`` with ``"<name>: "`` in front of its message (unless it has it already)."""
    text = str(err)
    return err if text.startswith(f"{name}: ") else ResourceLimitError(f"{name}: {text}")


def guarded(method: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorate a reader method so that bad input ends as one :class:`IlcError`.

    :data:`PARSER_ERRORS` and the reader's ``corrupt_errors`` become a :class:`LogFormatError`
    naming the file (``self.path``) and the problem; a :class:`ResourceLimitError` gets the
    file name in front. Any other exception is a bug and propagates unchanged.
    """

    @functools.wraps(method)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        own: tuple[type[Exception], ...] = getattr(args[0], "corrupt_errors", ()) if args else ()
        try:
            return method(*args, **kwargs)
        except ResourceLimitError as err:
            raise prefixed_limit(err, _file_label(args[0] if args else None)) from None
        except IlcError:
            raise
        except PARSER_ERRORS + own as err:
            name = _file_label(args[0] if args else None)
            raise LogFormatError(f"{name}: {describe_error(err)}") from err

    return wrapper


def metadata_from_json(text: str) -> dict[str, dict[str, str]]:
    """Metadata records from the JSON text of a metadata String topic (``/ilc/metadata``).

    The text is a JSON object mapping record names to flat objects
    (``{"ilctool.circle": {"cx": "0.0", ...}, "ilctool.run": {...}}``); values become strings
    (numbers via ``repr``, others as JSON). Top-level scalars are gathered under
    ``"metadata"``. Text that is not a JSON object gives ``{}``.
    """
    import json

    try:
        doc = json.loads(text)
    except ValueError:
        return {}
    if not isinstance(doc, dict):
        return {}

    def as_text(v: object) -> str:
        if isinstance(v, str):
            return v
        if isinstance(v, float):
            return repr(v)
        return json.dumps(v)

    return split_records(doc, loose_name="metadata", as_text=as_text)


def split_records(
    doc: Mapping[Any, Any],
    *,
    loose_name: str,
    as_text: Callable[[Any], str],
    as_record: Callable[[Any], Any] = lambda value: value,
) -> dict[str, dict[str, str]]:
    """Metadata records from a mapping whose values are records (objects) or loose scalars.

    A value whose ``as_record(value)`` is a dict becomes the record ``str(key)`` (its values
    through ``as_text``); every other value is gathered, through ``as_text``, under
    ``loose_name`` (absent when there is none).
    """
    out: dict[str, dict[str, str]] = {}
    loose: dict[str, str] = {}
    for key, value in doc.items():
        record = as_record(value)
        if isinstance(record, dict):
            out[str(key)] = {str(k): as_text(v) for k, v in record.items()}
        else:
            loose[str(key)] = as_text(value)
    if loose:
        out[loose_name] = loose
    return out


def check_stamp(stamp: str) -> Stamp:
    """Validate the ``stamp`` argument of :meth:`LogReader.read`."""
    if stamp not in ("header", "log"):
        raise LogFormatError(f"stamp must be 'header' or 'log', not {stamp!r}")
    return stamp  # type: ignore[return-value]


def window_mask(log_time_ns: np.ndarray, start_ns: int | None, end_ns: int | None) -> np.ndarray:
    """Boolean mask of ``start_ns <= log_time_ns < end_ns`` (a ``None`` bound is open)."""
    t = np.asarray(log_time_ns)
    mask = np.ones(t.shape, dtype=bool)
    if start_ns is not None:
        mask &= t >= int(start_ns)
    if end_ns is not None:
        mask &= t < int(end_ns)
    return mask


def missing_topic(path: Path | str, topic: str, present: Sequence[str]) -> TopicError:
    """The :class:`TopicError` for a topic a log lacks, listing the topics it has."""
    listing = ", ".join(sorted(present)) if present else "(none)"
    return TopicError(f"{Path(path).name}: no topic {topic!r}; topics present: {listing}")


def topic_connections(path: Path | str, topic: str, connections: Iterable[_C]) -> list[_C]:
    """The connections of a log that carry ``topic``, all of one message type.

    Parameters
    ----------
    path : Path or str
        The log (named in messages).
    topic : str
    connections : iterable
        Every connection (channel) of the log, each with ``topic`` and ``msgtype``.

    Raises
    ------
    TopicError
        No connection carries ``topic`` (:func:`missing_topic`).
    LogFormatError
        Its connections declare different message types.
    """
    every = list(connections)
    found = [c for c in every if c.topic == topic]
    if not found:
        raise missing_topic(path, topic, sorted({c.topic for c in every}))
    types = {c.msgtype for c in found}
    if len(types) > 1:
        raise LogFormatError(f"{Path(path).name}: topic {topic} has several message types: "
                             + ", ".join(sorted(types)))
    return found


def finish_signal(
    topic: str,
    msgtype: str,
    fields: Sequence[str],
    log_time_ns: np.ndarray,
    header_ns: np.ndarray | None,
    values: np.ndarray,
    *,
    stamp: Stamp,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> Signal:
    """Build a :class:`Signal`: apply the log-time window, sort by log time, pick the stamp.

    Parameters
    ----------
    topic, msgtype, fields
        As in :class:`Signal`.
    log_time_ns : (n,) int array
        Record times.
    header_ns : (n,) int array or None
        Header stamps (``None`` for header-less types: ``t_ns`` is then the log time).
    values : (n, k) float array
    stamp : {"header", "log"}
    start_ns, end_ns : int or None
        Log-time window ``[start_ns, end_ns)``.
    """
    log_t = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
    vals = np.asarray(values, dtype=np.float64).reshape(log_t.shape[0], len(fields))
    hdr = None if header_ns is None else np.asarray(header_ns, dtype=np.int64).reshape(-1)
    mask = window_mask(log_t, start_ns, end_ns)
    if not mask.all():
        log_t, vals = log_t[mask], vals[mask]
        hdr = None if hdr is None else hdr[mask]
    if log_t.shape[0] > 1 and np.any(np.diff(log_t) < 0):
        order = np.argsort(log_t, kind="stable")
        log_t, vals = log_t[order], vals[order]
        hdr = None if hdr is None else hdr[order]
    t = hdr if (stamp == "header" and hdr is not None) else log_t
    return Signal(
        topic=topic,
        msgtype=msgtype,
        t_ns=np.ascontiguousarray(t),
        log_time_ns=np.ascontiguousarray(log_t),
        fields=tuple(fields),
        values=np.ascontiguousarray(vals),
    )


class SignalBuffer:
    """Collects decoded batches of one topic, then builds the :class:`Signal`.

    With ``capacity`` (an upper bound on the samples, e.g. from a message index) the arrays are
    allocated once and filled in place, so a read needs little more memory than its result;
    without it batches are concatenated at the end.
    """

    def __init__(self, topic: str, msgtype: str, capacity: int | None = None) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.capacity = capacity
        self.fields: tuple[str, ...] | None = None
        self.n = 0
        self._parts: list[tuple[np.ndarray, np.ndarray | None, np.ndarray]] = []
        self._log: np.ndarray | None = None
        self._hdr: np.ndarray | None = None
        self._val: np.ndarray | None = None
        self.has_header = True

    def add(self, log_time_ns: np.ndarray, header_ns: np.ndarray | None, values: np.ndarray,
            fields: tuple[str, ...]) -> None:
        """Append a batch; columns must not change between batches."""
        if self.fields is None:
            self.fields = tuple(fields)
            self.has_header = header_ns is not None
        elif tuple(fields) != self.fields:
            raise LogFormatError(
                f"topic {self.topic}: columns change within the log ({', '.join(self.fields)} "
                f"vs {', '.join(fields)})"
            )
        m = int(log_time_ns.shape[0])
        if self.capacity is not None and self.n + m <= self.capacity:
            if self._val is None:
                self._log = np.empty(self.capacity, dtype=np.int64)
                self._hdr = np.empty(self.capacity, dtype=np.int64) if self.has_header else None
                self._val = np.empty((self.capacity, len(self.fields)), dtype=np.float64)
            assert self._log is not None
            self._log[self.n : self.n + m] = log_time_ns
            if self._hdr is not None and header_ns is not None:
                self._hdr[self.n : self.n + m] = header_ns
            self._val[self.n : self.n + m] = values
        else:
            if self._val is not None:  # capacity was wrong: fall back to concatenation
                self._parts.append((self._log[: self.n], None if self._hdr is None  # type: ignore[index]
                                    else self._hdr[: self.n], self._val[: self.n]))
                self._log = self._hdr = self._val = None
                self.capacity = None
            self.capacity = None
            self._parts.append((log_time_ns, header_ns, values))
        self.n += m

    def build(self, *, stamp: Stamp, start_ns: int | None = None,
              end_ns: int | None = None) -> Signal:
        """The :class:`Signal` (window applied, sorted by log time, stamp chosen)."""
        fields = self.fields if self.fields is not None else FIELDS.get(self.msgtype, ())
        if self._val is not None:
            log_t, vals = self._log[: self.n], self._val[: self.n]  # type: ignore[index]
            hdr = None if self._hdr is None else self._hdr[: self.n]
        elif self._parts:
            log_t = np.concatenate([p[0] for p in self._parts])
            vals = np.concatenate([p[2] for p in self._parts])
            hdr = (np.concatenate([p[1] for p in self._parts if p[1] is not None])
                   if self.has_header else None)
        else:
            log_t, vals, hdr = np.zeros(0, np.int64), np.zeros((0, len(fields))), None
        return finish_signal(self.topic, self.msgtype, fields, log_t, hdr, vals, stamp=stamp,
                             start_ns=start_ns, end_ns=end_ns)


class LogReader(abc.ABC):
    """An open flight log; use as a context manager (``with open_log(p) as log: ...``).

    Subclasses open the log in ``__init__`` (raising :class:`LogFormatError` for unreadable
    input), set the class attribute :attr:`format`, and implement :meth:`topics`, :meth:`read`
    and :meth:`close`; :meth:`metadata` and :meth:`read_strings` have defaults.

    Attributes
    ----------
    path : Path
        The log file or bag directory.
    format : str
        Registry name of the format (``"mcap"``, ``"rosbag2"``, ...).
    """

    format: str = ""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> LogReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r})"

    # -- interface -------------------------------------------------------------------------
    @abc.abstractmethod
    def topics(self) -> list[TopicInfo]:
        """The topics of the log (name, type, message count, log-time span), sorted by name."""

    def metadata(self) -> dict[str, dict[str, str]]:
        """String metadata records (MCAP metadata, rosbag2 ``custom_data``); ``{}`` if none."""
        return {}

    @abc.abstractmethod
    def read(
        self,
        topic: str,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        stamp: Stamp = "header",
        child_frame: str | None = None,
    ) -> Signal:
        """Read one topic as a :class:`Signal` (columns per ``FIELDS`` of its message type).

        Parameters
        ----------
        topic : str
            Topic name; a missing one raises :class:`TopicError` listing the topics present.
        start_ns, end_ns : int, optional
            Log-time window ``[start_ns, end_ns)``, ns.
        stamp : {"header", "log"}
            What ``Signal.t_ns`` holds: header stamps (where the type has a header) or log time.
        child_frame : str, optional
            For ``tf2_msgs/msg/TFMessage``: the transform's child frame (required when the
            topic carries several).
        """

    def read_strings(self, topic: str) -> list[tuple[int, str]]:
        """The ``(log_time_ns, text)`` payloads of a ``std_msgs/msg/String`` topic."""
        raise LogFormatError(f"{self.path.name}: {self.format} logs carry no String topics")

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the file handles (idempotent)."""

    # -- helpers for subclasses --------------------------------------------------------------
    def topic_info(self, topic: str) -> TopicInfo:
        """The :class:`TopicInfo` of ``topic`` or the :class:`TopicError` listing what exists."""
        infos = self.topics()
        for info in infos:
            if info.topic == topic:
                return info
        raise missing_topic(self.path, topic, [i.topic for i in infos])


#: One batch of a topic's messages: log times ``(n,)`` ns, their raw payloads, and the
#: deserialiser (raw bytes -> message object) the decoder's object fallback uses for them.
#: A ``definition`` attribute on the deserialiser (the log's ``.msg`` text, or ``None``) lets
#: :func:`~ilctool.io.ros.dispatch.decode_batch` lay out px4_msgs payloads from it.
Batch = tuple[np.ndarray, Payloads, Callable[[bytes], Any]]


class BatchedReader(LogReader):
    """A ROS log read as batches of raw payloads decoded vectorised (MCAP, rosbag2, ROS 1).

    Implements :meth:`read` and :meth:`read_strings` once: check the type, collect the batches
    :meth:`_batches` yields, decode each with :func:`~ilctool.io.ros.dispatch.decode_batch`
    (:func:`~ilctool.io.ros.dispatch.decode_strings`), translate decoding errors, build. A
    subclass implements :meth:`_source` and :meth:`_batches` and sets the class attributes.

    Attributes
    ----------
    ros1 : bool
        Payloads are in the ROS 1 wire format (else CDR).
    corrupt_label : str
        Prefix of the message for :attr:`corrupt_errors` (``"corrupt MCAP file"``).
    corrupt_errors : tuple of exception types
        The reader's own errors for structural damage met while reading batches; they become
        a :class:`LogFormatError` ``"<file>: <corrupt_label>: <error>"``.
    unreadable_label : str
        The same for damage met on open (:meth:`_open_or_fail`): ``"<file>: <label>: <error>"``.
    untyped_label : str
        Shown instead of an empty message type in the "cannot read" error.
    """

    ros1: ClassVar[bool] = False
    corrupt_label: ClassVar[str] = "corrupt file"
    corrupt_errors: ClassVar[tuple[type[Exception], ...]] = ()
    unreadable_label: ClassVar[str] = "not a readable log"
    untyped_label: ClassVar[str] = ""

    @abc.abstractmethod
    def _open(self) -> None:
        """Read the index of the log (called once, by :meth:`_open_or_fail`)."""

    def _open_or_fail(self) -> None:
        """Run :meth:`_open`; on any failure close the reader and raise :class:`LogFormatError`."""
        try:
            self._open()
        except self.corrupt_errors as err:
            self.close()
            raise LogFormatError(f"{self.path.name}: {self.unreadable_label}: {err}") from None
        except ResourceLimitError as err:
            self.close()
            raise prefixed_limit(err, self.path.name) from None
        except IlcError:
            self.close()
            raise
        except PARSER_ERRORS as err:
            self.close()
            raise LogFormatError(f"{self.path.name}: {describe_error(err)}") from err
        except BaseException:
            self.close()
            raise

    @abc.abstractmethod
    def _source(self, topic: str) -> tuple[str, Any]:
        """``(message type, source)`` of ``topic``; the source is handed to :meth:`_batches`.

        Raises :class:`TopicError` (see :func:`missing_topic`) for a topic the log lacks.
        """

    @abc.abstractmethod
    def _batches(
        self, source: Any, start_ns: int | None, end_ns: int | None,
    ) -> tuple[int | None, Generator[Batch, None, None]]:
        """An upper bound on the messages (or ``None``) and the generator of their batches.

        Only messages with ``start_ns <= log time < end_ns`` are needed (more is harmless:
        the window is applied again). Errors raised here, before the first batch, are not
        translated by :attr:`corrupt_errors` in :meth:`read`.
        """

    @guarded
    def read(
        self,
        topic: str,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        stamp: Stamp = "header",
        child_frame: str | None = None,
    ) -> Signal:
        check_stamp(stamp)
        msgtype, source = self._source(topic)
        if msgtype not in OBJECT_DECODABLE:
            raise LogFormatError(
                f"{self.path.name}: topic {topic} has type {msgtype or self.untyped_label}, "
                "which ilctool cannot read; readable: " + ", ".join(OBJECT_DECODABLE)
            )
        capacity, batches = self._batches(source, start_ns, end_ns)
        out = SignalBuffer(topic, msgtype, capacity=capacity)
        try:
            with contextlib.closing(batches):
                for log_t, payloads, deserialize in batches:
                    dec = decode_batch(msgtype, payloads, ros1=self.ros1, topic=topic,
                                           child_frame=child_frame, deserialize=deserialize)
                    out.add(log_t if dec.rows is None else log_t[dec.rows], dec.header_ns,
                            dec.values, dec.fields)
        except FrameError as err:
            raise TopicError(f"{self.path.name}: {err}") from None
        except CdrError as err:
            raise LogFormatError(f"{self.path.name}: {err}") from None
        except self.corrupt_errors as err:
            raise LogFormatError(f"{self.path.name}: {self.corrupt_label}: {err}") from None
        return out.build(stamp=stamp, start_ns=start_ns, end_ns=end_ns)

    @guarded
    def read_strings(self, topic: str) -> list[tuple[int, str]]:
        msgtype, source = self._source(topic)
        self._require_string(topic, msgtype)
        out: list[tuple[int, str]] = []
        try:
            batches = self._batches(source, None, None)[1]
            with contextlib.closing(batches):
                for log_t, payloads, _ in batches:
                    texts = decode_strings(payloads, ros1=self.ros1, topic=topic)
                    out.extend(zip(log_t.tolist(), texts, strict=True))
        except CdrError as err:
            raise LogFormatError(f"{self.path.name}: {err}") from None
        except self.corrupt_errors as err:
            raise LogFormatError(f"{self.path.name}: {self.corrupt_label}: {err}") from None
        out.sort(key=lambda x: x[0])
        return out

    def _require_string(self, topic: str, msgtype: str) -> None:
        """Refuse a topic that is not ``std_msgs/msg/String``."""
        if msgtype != "std_msgs/msg/String":
            raise LogFormatError(f"{self.path.name}: topic {topic} is {msgtype}, not "
                                 "std_msgs/msg/String")
