"""Bounded loaders for the small text files ilctool reads: JSON documents and TOML files.

Every file a user hands to ilctool is untrusted. The standard parsers fail on hostile text with
exceptions that are not about the file (``RecursionError`` for brackets nested ``1e5`` deep,
``ValueError``/``OverflowError`` for an integer of thousands of digits, ``inf`` for ``1e400``)
or allocate without a bound. The loaders here check, in this order, before anything else looks at
the content:

1. the size of the file (:data:`MAX_JSON_BYTES`, :data:`MAX_TOML_BYTES`), read with a bounded
   read so a growing or special file cannot exceed it either;
2. UTF-8;
3. the parse itself, with integers limited to :data:`MAX_INT_DIGITS` digits and floats required
   to be finite (JSON), and a recursion failure reported as nesting too deep;
4. for TOML, a dotted key of more than :data:`MAX_DEPTH` parts is refused before parsing
   (``tomllib``'s memory grows with the square of the parts: 20 000 parts, 40 KB, > 1 GB);
5. the nesting depth of the parsed value, at most :data:`MAX_DEPTH` containers (an iterative
   walk), so no later recursive consumer (schema validation, ``dict`` copies) can overflow.

Every failure raises the error class the caller names (a subclass of
:class:`~ilctool.errors.IlcError`) with one line ``<file>: <problem>``.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from typing import Any, NoReturn

from ilctool.errors import FileFormatError, IlcError
from ilctool.io.inputs import check_input

__all__ = [
    "MAX_JSON_BYTES",
    "MAX_TOML_BYTES",
    "MAX_DEPTH",
    "MAX_INT_DIGITS",
    "read_bounded",
    "loads_json",
    "load_json",
    "loads_toml",
    "check_depth",
]

#: Largest JSON document (model, fit, corrections, history) read, bytes. A 256-state model is
#: about 3 MB; the cap bounds the parsed size to a few hundred MB even for ``[[],[],...]``.
MAX_JSON_BYTES = 16 << 20
#: Largest TOML file (topic map, scenario) read, bytes.
MAX_TOML_BYTES = 1 << 20
#: Deepest nesting of arrays/objects (tables) accepted; ilctool's own files need at most 5.
MAX_DEPTH = 64
#: Most digits of an integer literal; 64-bit nanosecond stamps have 19.
MAX_INT_DIGITS = 64

ErrorClass = Callable[[str], IlcError]

#: One dotted-key part and its dot (bare or quoted key), matched without backtracking and only
#: at the start of a bare key, so a scan of the whole text is linear.
_KEY_DOT = re.compile(r"""(?<![A-Za-z0-9_-])(?:[A-Za-z0-9_-]++|"[^"\n]*+"|'[^'\n]*+')"""
                      r"[ \t]*+\.[ \t]*+")


def _longest_dotted_key(text: str) -> int:
    """The most consecutive ``part.`` of any dotted key in ``text`` (over-counts in strings)."""
    longest = run = 0
    end = -1
    for m in _KEY_DOT.finditer(text):
        run = run + 1 if m.start() == end else 1
        end = m.end()
        longest = max(longest, run)
    return longest


def _fail(error: ErrorClass, message: str) -> NoReturn:
    raise error(message) from None


def read_bounded(path: str | os.PathLike[str], what: str, max_bytes: int,
                 error: ErrorClass = FileFormatError) -> bytes:
    """The bytes of ``path``, refusing a file larger than ``max_bytes``.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file should be, for messages (``"model file"``, ``"topic map"``).
    max_bytes : int
        Largest size accepted, bytes. At most ``max_bytes + 1`` bytes are ever read.
    error : callable
        The :class:`~ilctool.errors.IlcError` subclass to raise.

    Raises
    ------
    IlcError
        Missing, a directory, unreadable, or too large: ``<path>: <problem>``.
    """
    p = check_input(path, what=what, error=error, directory_ok=False)
    try:
        with open(p, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > max_bytes:
                _fail(error, f"{p}: {size} bytes, more than the {max_bytes} bytes a {what} may "
                             "have")
            data = fh.read(max_bytes + 1)
    except FileNotFoundError:
        _fail(error, f"{p}: no such file")
    except IsADirectoryError:
        _fail(error, f"{p}: is a directory, expected a {what}")
    except OSError as exc:
        _fail(error, f"{p}: cannot read ({exc.strerror or exc})")
    if len(data) > max_bytes:  # a file that grew, or a device/FIFO with no size
        _fail(error, f"{p}: more than the {max_bytes} bytes a {what} may have")
    return data


def check_depth(value: Any, where: str, limit: int = MAX_DEPTH,
                error: ErrorClass = FileFormatError, int64: bool = False) -> None:
    """Refuse a parsed value nested deeper than ``limit`` lists/dicts (iterative, no recursion).

    With ``int64``, also refuse an integer outside the signed 64-bit range (TOML's integers).

    Raises
    ------
    IlcError
        ``<where>: nested more than <limit> levels deep`` (or an integer out of range).
    """
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if int64 and isinstance(item, int) and not -(1 << 63) <= item < (1 << 63):
            _fail(error, f"{where}: an integer of {item.bit_length()} bits is out of the "
                         "64-bit range")
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        if depth > limit:
            _fail(error, f"{where}: nested more than {limit} levels deep")
        stack.extend((c, depth + 1) for c in children
                     if isinstance(c, dict | list) or (int64 and isinstance(c, int)))


def _parse_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {digits} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    if len(text) > 1000:
        raise ValueError(f"a number of {len(text)} characters")
    value = float(text)
    if value in (float("inf"), float("-inf")):
        raise ValueError(f"number {text[:40]} is out of the range of a double")
    return value


#: Documents shorter than this (characters) are always parsed with the number hooks.
_HOOKS_BELOW = 1 << 16


def _suspicious_numbers(text: str) -> bool:
    """Whether ``text`` has a digit run longer than :data:`MAX_INT_DIGITS`, or an exponent of
    three or more digits (``e308``, ``E+400``): the only ways to write a JSON number beyond the
    bounds. Vectorised; false positives (digits inside strings) only select the slow path."""
    import numpy as np

    a = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    edges = _run_edges(np, (a >= 0x30) & (a <= 0x39))
    starts, lengths = edges[::2], edges[1::2] - edges[::2]
    if lengths.size == 0:
        return False
    if int(lengths.max()) > MAX_INT_DIGITS:
        return True
    before = starts[(lengths >= 3) & (starts >= 1)] - 1
    c = a[before]
    signed = ((c == 0x2B) | (c == 0x2D)) & (before >= 1)
    exp = (c == 0x45) | (c == 0x65)
    c2 = a[before[signed] - 1]
    return bool(exp.any() or ((c2 == 0x45) | (c2 == 0x65)).any())


def _run_edges(np: Any, mask: Any) -> Any:
    """Start, end, start, end, ... indices of the runs of True in a boolean array."""
    zero = np.zeros(1, np.int8)
    return np.flatnonzero(np.diff(np.concatenate((zero, mask.view(np.int8), zero))))


def _json_text_depth(text: str) -> int:
    """Deepest bracket nesting of *valid* JSON text, outside strings (vectorised, exact)."""
    import numpy as np

    a = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    quotes = np.flatnonzero(a == 0x22)
    edges = _run_edges(np, a == 0x5C)  # runs of backslashes: a quote after an odd run is escaped
    starts, ends = edges[::2], edges[1::2]
    k = np.searchsorted(ends, quotes)
    k_ok = k < ends.size
    run = np.zeros(quotes.size, dtype=np.int64)
    hit = k_ok.copy()
    hit[k_ok] = ends[k[k_ok]] == quotes[k_ok]
    run[hit] = ends[k[hit]] - starts[k[hit]]
    real = quotes[run % 2 == 0]
    inside = np.zeros(a.size + 1, dtype=np.int8)
    np.add.at(inside, real, 1)
    outside = (np.cumsum(inside[:-1]) % 2 == 0)  # an opening quote itself counts as inside
    step = (((a == 0x5B) | (a == 0x7B)).astype(np.int8)
            - ((a == 0x5D) | (a == 0x7D)).astype(np.int8)) * outside
    return int(np.cumsum(step, dtype=np.int64).max(initial=0))


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed")


def _decode(data: bytes, where: str, what: str, error: ErrorClass) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        _fail(error, f"{where}: not UTF-8 text at byte {exc.start}, expected a {what}")


def loads_json(text: str | bytes, where: str, what: str = "JSON file",
               error: ErrorClass = FileFormatError) -> Any:
    """Parse JSON text with bounded integers, finite numbers and bounded nesting.

    Parameters
    ----------
    text : str or bytes
        The document (bytes must be UTF-8).
    where : str
        The file (or other origin) for messages.
    what : str
        What the document should be, for messages.
    error : callable
        The :class:`~ilctool.errors.IlcError` subclass to raise.

    Raises
    ------
    IlcError
        Not UTF-8, not JSON, NaN/Infinity, a number out of range, nesting deeper than
        :data:`MAX_DEPTH`: ``<where>: <problem>``.
    """
    if isinstance(text, bytes):
        text = _decode(text, where, what, error)
    # the number hooks cost a Python call per number (4 s for 4e6 numbers): large documents
    # without a long digit run or a 3-digit exponent, which cannot hold an out-of-range
    # number, are parsed without them
    strict = len(text) < _HOOKS_BELOW or _suspicious_numbers(text)
    try:
        if strict:
            value = json.loads(text, parse_int=_parse_int, parse_float=_parse_float,
                               parse_constant=_reject_constant)
        else:
            value = json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        _fail(error, f"{where}: nested more than {MAX_DEPTH} levels deep")
    except ValueError as exc:  # JSONDecodeError and the hooks above
        message = str(exc)
        if len(message) > 200:
            message = message[:197] + "..."
        _fail(error, f"{where}: not valid JSON ({message})")
    if strict:
        check_depth(value, where, error=error)
    elif _json_text_depth(text) > MAX_DEPTH:  # the walk costs 0.4 s per million values
        _fail(error, f"{where}: nested more than {MAX_DEPTH} levels deep")
    return value


def load_json(path: str | os.PathLike[str], what: str = "JSON file",
              error: ErrorClass = FileFormatError, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Read and parse a JSON file: :func:`read_bounded` then :func:`loads_json`."""
    data = read_bounded(path, what, max_bytes, error)
    if not data.strip():
        _fail(error, f"{path}: empty file, expected a {what}")
    return loads_json(data, str(path), what, error)


def loads_toml(text: str | bytes, where: str, what: str = "TOML file",
               error: ErrorClass = FileFormatError) -> dict[str, Any]:
    """Parse TOML text with bounded nesting (``tomllib``; no recursion failure escapes).

    Raises
    ------
    IlcError
        Not UTF-8, not TOML, or nesting deeper than :data:`MAX_DEPTH`.
    """
    import tomllib

    if isinstance(text, bytes):
        text = _decode(text, where, what, error)
    if _longest_dotted_key(text) >= MAX_DEPTH:  # tomllib's work grows with its square
        _fail(error, f"{where}: a dotted key of more than {MAX_DEPTH} parts (nested too deep)")
    try:
        value = tomllib.loads(text)
    except RecursionError:
        _fail(error, f"{where}: nested more than {MAX_DEPTH} levels deep")
    except tomllib.TOMLDecodeError as exc:
        _fail(error, f"{where}: not valid TOML ({exc})")
    except ValueError:  # an integer beyond Python's int/str conversion limit (4300 digits)
        _fail(error, f"{where}: an integer literal is out of the 64-bit range")
    check_depth(value, where, error=error, int64=True)
    return value
