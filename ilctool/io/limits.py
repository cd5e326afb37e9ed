"""Resource budgets the readers check before they allocate, decompress or loop.

A log is untrusted input: sizes, counts and offsets it declares are checked against what the
file can hold and against these budgets *before* memory is allocated or a Python loop runs over
them. All budgets derive from one number, the memory budget ``M`` (bytes), read from the
environment variable ``ILCTOOL_MAX_MEMORY`` (``2G``, ``512M``, ``3000000000``; binary suffixes
K, M, G, T, optionally followed by ``B`` or ``iB``) at every check, default 2 GiB:

- ``unit_bytes`` (M / 16, 128 MiB): one decompressed chunk, compressed frame or message, one
  payload batch matrix (``n x`` the longest payload);
- ``inflight_bytes`` (M / 8, 256 MiB): chunks decompressed ahead of the decoding (read-ahead);
- ``index_entries`` (M / 64, 32 Mi): message-index entries / messages held for one file;
- ``loop_items`` (M / 16 KiB, 128 Ki): elements a declared count makes a Python loop walk
  (TF transforms, joint names, array dimensions);
- ``table_rows`` (M / 4 KiB, 512 Ki): rows of small tables (topics, definitions, connections,
  chunks) and fields a ULog format flattens to;
- ``text_bytes`` (M / 128, 16 MiB): metadata.yaml, the ULog definitions section;
- ``parsed_bytes`` (M / 4, 512 MiB): the part of a log a reader must parse whole in memory
  (the ULog data section pyulog loads: it holds about 1.75 x the bytes it loads);
- ``scan_records`` (M / 512, 4 Mi; at least 128 Ki): records of a summary-less MCAP walked
  one by one (a Python loop; an indexed file's messages are read vectorised, under
  ``index_entries``);
- ``table_text_bytes`` (M / 8, 256 MiB): the decompressed text of a CSV table, counted while
  it streams;
- ``line_bytes`` (M / 2048, 1 MiB): one line of a CSV table (its header included);
- ``table_columns`` (M / 256 KiB, 8192): columns of a table;
- ``table_cells`` (M / 64, 32 Mi): rows x columns of a table read whole (CSV, Parquet: the
  row counts its footer declares, before any page is read);
- ``file_count`` (M / 1 MiB, 2048): storage files a rosbag2 ``metadata.yaml`` may list;
- ``series_order`` (M / 8 MiB, 256): harmonics of a fit or corrections file read;
- ``export_rows`` (M / 512, 4 Mi): rows a setpoint export may hold (period x rate), checked
  before the table is allocated;
- ``expansion_bytes`` (4 M, 8 GiB): a ``compression_mode: file`` storage file once expanded
  (also at most :data:`EXPANSION_RATIO` x its compressed size, and at least ``unit_bytes``);
- readers also bound an MCAP summary section by M / 8 (a summary-less MCAP is scanned record
  by record: its size is not bounded).

A real 10 GB log (chunks of a few MiB, messages of at most a few MiB) stays far inside them.
Going over one raises :class:`~ilctool.errors.ResourceLimitError` with a one-line message that
names the limit and how to raise it.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from ilctool.errors import ResourceLimitError

__all__ = [
    "DEFAULT_MAX_MEMORY",
    "ENV",
    "EXPANSION_RATIO",
    "Limits",
    "check",
    "current",
    "exceeded",
    "parse_size",
]

#: The environment variable holding the memory budget in bytes.
ENV = "ILCTOOL_MAX_MEMORY"
#: Default memory budget, bytes (2 GiB).
DEFAULT_MAX_MEMORY = 2 << 30
#: Largest accepted ratio of expanded to compressed size of a whole storage file.
EXPANSION_RATIO = 100

_SUFFIX = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
_SIZE_RE = re.compile(r"^\s*([0-9]+(?:\.[0-9]+)?)\s*([KMGT]?)(?:I?B)?\s*$", re.IGNORECASE)


def parse_size(text: str) -> int:
    """Bytes of a size such as ``"2G"``, ``"512MiB"``, ``"1.5g"`` or ``"3000000000"``.

    Raises
    ------
    ResourceLimitError
        ``text`` is not a size, or is below 1 MiB.
    """
    m = _SIZE_RE.match(text)
    if m is None or len(text) > 40:
        raise ResourceLimitError(f"{ENV}={text[:40]!r} is not a size (e.g. 4G, 512M, 3000000000)")
    value = int(float(m[1]) * _SUFFIX[m[2].upper()])
    if value < 1 << 20:
        raise ResourceLimitError(f"{ENV}={text!r} is below the minimum of 1M")
    return value


@dataclass(frozen=True)
class Limits:
    """The budgets derived from the memory budget ``max_memory`` (bytes); see the module doc."""

    max_memory: int

    @property
    def unit_bytes(self) -> int:
        """Largest decompressed chunk / frame / message / payload matrix, bytes (M / 16)."""
        return self.max_memory // 16

    @property
    def inflight_bytes(self) -> int:
        """Decompressed bytes held ahead of the decoding (M / 8)."""
        return self.max_memory // 8

    @property
    def index_entries(self) -> int:
        """Message-index entries (messages) held for one file (M / 64)."""
        return self.max_memory // 64

    @property
    def loop_items(self) -> int:
        """Elements a declared count may make a per-element Python loop walk (M / 16 KiB)."""
        return self.max_memory // (16 << 10)

    @property
    def table_rows(self) -> int:
        """Rows of small tables: topics, connections, chunks, ULog fields (M / 4 KiB)."""
        return self.max_memory // (4 << 10)

    @property
    def text_bytes(self) -> int:
        """Largest metadata / definition text, bytes (M / 128)."""
        return self.max_memory // 128

    @property
    def parsed_bytes(self) -> int:
        """Largest log data a reader parses whole in memory (the ULog data section), bytes
        (M / 4)."""
        return self.max_memory // 4

    @property
    def scan_records(self) -> int:
        """Records of a summary-less MCAP walked one at a time (M / 512, at least 128 Ki:
        16 bytes of index each, about 1.5 us of Python each)."""
        return max(self.max_memory // 512, 1 << 17)

    @property
    def table_text_bytes(self) -> int:
        """Largest decompressed CSV text, bytes (M / 8)."""
        return self.max_memory // 8

    @property
    def line_bytes(self) -> int:
        """Longest line of a CSV table, bytes (M / 2048)."""
        return self.max_memory // 2048

    @property
    def table_columns(self) -> int:
        """Most columns of a table (M / 256 KiB)."""
        return self.max_memory // (256 << 10)

    @property
    def table_cells(self) -> int:
        """Most rows x columns of a table read whole (M / 64)."""
        return self.max_memory // 64

    @property
    def file_count(self) -> int:
        """Most storage files of one rosbag2 bag (M / 1 MiB)."""
        return self.max_memory // (1 << 20)

    @property
    def series_order(self) -> int:
        """Highest harmonic order of a fit or corrections file read (M / 8 MiB)."""
        return self.max_memory // (8 << 20)

    @property
    def export_rows(self) -> int:
        """Most rows of a setpoint export (M / 512)."""
        return self.max_memory // 512

    @property
    def expansion_bytes(self) -> int:
        """Largest expanded ``compression_mode: file`` storage file, bytes (4 M)."""
        return self.max_memory * 4

    def expansion_for(self, compressed: int) -> int:
        """Largest expansion of a file of ``compressed`` bytes (ratio- and size-bounded)."""
        return min(self.expansion_bytes, max(self.unit_bytes, EXPANSION_RATIO * compressed))


def current() -> Limits:
    """The budgets in force: ``ILCTOOL_MAX_MEMORY`` if set, else :data:`DEFAULT_MAX_MEMORY`."""
    text = os.environ.get(ENV, "").strip()
    return Limits(parse_size(text) if text else DEFAULT_MAX_MEMORY)


def _human(n: int) -> str:
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.4g} {unit}"
    return f"{n} B"


def exceeded(what: str, need: int | None, limit: int, name: str, *, nbytes: bool = True) -> (
        ResourceLimitError):
    """The error for ``what`` needing ``need`` (``None``: unknown, more) against the limit
    ``name`` of ``limit``.

    ``nbytes`` formats both as sizes (else as counts). The message says how to raise it.
    """
    fmt = _human if nbytes else (lambda x: f"{x:,}")
    mem = _human(current().max_memory)
    amount = "more" if need is None else fmt(need)
    return ResourceLimitError(
        f"{what}: {amount} exceeds the {name} limit of {fmt(limit)} (set {ENV} above "
        f"{mem} to raise it)"
    )


def check(what: str, need: int, limit: int, name: str, *, nbytes: bool = True) -> None:
    """Raise :func:`exceeded` unless ``need <= limit``."""
    if need > limit:
        raise exceeded(what, need, limit, name, nbytes=nbytes)
