"""Bounded decompression (zstd, lz4, bz2) for the readers: never more than asked for.

A compressed block declares its size twice: in its container (MCAP chunk, ROS 1 chunk header)
and, for zstd and lz4, in its own frame header. Both are checked against each other and against
:mod:`ilctool.io.limits` *before* any output is allocated, and the output is read in bounded
steps, so a small block cannot expand into gigabytes. Corrupt input raises
:class:`DecompressError` (a ``ValueError``), over-budget input
:class:`~ilctool.errors.ResourceLimitError`; the libraries' own exceptions do not escape.
"""

from __future__ import annotations

from typing import IO

from ilctool.io import limits

__all__ = ["DecompressError", "bz2_exact", "lz4_exact", "zstd_bounded", "zstd_exact",
           "zstd_to_file"]

_STEP = 1 << 20


class DecompressError(ValueError):
    """Compressed data is corrupt or does not decompress to its declared size."""


def _zstd_frame_size(data: bytes | memoryview) -> int:
    """The content size a zstd frame header declares (-1: not declared)."""
    import zstandard

    try:
        return int(zstandard.frame_content_size(data))
    except zstandard.ZstdError as err:
        raise DecompressError(f"not a zstd frame ({err})") from None


def _zstd_read(data: bytes | memoryview, cap: int) -> bytes:
    """Decompress one zstd frame, reading at most ``cap + 1`` bytes of output."""
    import zstandard

    parts: list[bytes] = []
    total = 0
    try:
        with zstandard.ZstdDecompressor().stream_reader(data) as reader:
            while total <= cap:
                piece = reader.read(min(_STEP, cap + 1 - total))
                if not piece:
                    break
                parts.append(piece)
                total += len(piece)
    except zstandard.ZstdError as err:
        raise DecompressError(f"corrupt zstd data ({err})") from None
    return parts[0] if len(parts) == 1 else b"".join(parts)


def _check_size(got: int, size: int, *, more: bool) -> None:
    """Refuse an output of ``got`` bytes (``more``: and more were to come) where its container
    declared ``size`` bytes (:class:`DecompressError`)."""
    if got != size or more:
        raise DecompressError(f"decompressed to {'more than ' if more else ''}{got} bytes, "
                              f"expected {size}")


def zstd_exact(data: bytes | memoryview, size: int, what: str) -> bytes:
    """Decompress a zstd block its container says holds ``size`` bytes (checked, bounded)."""
    lim = limits.current()
    limits.check(what, size, lim.unit_bytes, "unit_bytes")
    declared = _zstd_frame_size(data)
    if declared >= 0 and declared != size:
        raise DecompressError(f"zstd frame declares {declared} bytes, its record {size}")
    if declared == size:  # one-shot: zstd allocates the declared size and stops there
        import zstandard

        try:
            out = zstandard.ZstdDecompressor().decompress(data)
        except zstandard.ZstdError as err:
            raise DecompressError(f"corrupt zstd data ({err})") from None
    else:
        out = _zstd_read(data, size)
    _check_size(min(len(out), size), size, more=len(out) > size)
    return out


def zstd_bounded(data: bytes | memoryview, what: str) -> bytes:
    """Decompress a zstd block of unknown size, at most ``unit_bytes`` of output."""
    cap = limits.current().unit_bytes
    declared = _zstd_frame_size(data)
    if declared > cap:
        raise limits.exceeded(what, declared, cap, "unit_bytes")
    out = _zstd_read(data, cap)
    if len(out) > cap:
        raise limits.exceeded(what, len(out), cap, "unit_bytes")
    return out


def zstd_to_file(src: IO[bytes], dst: IO[bytes], compressed: int, what: str) -> int:
    """Stream-decompress zstd ``src`` into ``dst``; the output is bounded before it is written.

    The bound is :meth:`~ilctool.io.limits.Limits.expansion_for` ``compressed`` bytes; the
    first frame's declared size is checked before anything is written. Returns bytes written.
    """
    import zstandard

    cap = limits.current().expansion_for(compressed)
    head = src.read(18)
    declared = _zstd_frame_size(head) if len(head) >= 4 else -1
    if declared > cap:
        raise limits.exceeded(what, declared, cap, "expansion_bytes")
    src.seek(0)
    total = 0
    try:
        with zstandard.ZstdDecompressor().stream_reader(src, read_across_frames=True) as rd:
            while True:
                piece = rd.read(_STEP)
                if not piece:
                    break
                total += len(piece)
                if total > cap:
                    raise limits.exceeded(what, total, cap, "expansion_bytes")
                dst.write(piece)
    except zstandard.ZstdError as err:
        raise DecompressError(f"corrupt zstd data ({err})") from None
    return total


def lz4_exact(data: bytes | memoryview, size: int, what: str) -> bytes:
    """Decompress an lz4 frame its container says holds ``size`` bytes (checked, bounded)."""
    import lz4.frame

    lim = limits.current()
    limits.check(what, size, lim.unit_bytes, "unit_bytes")
    try:
        info = lz4.frame.get_frame_info(data)
        declared = int(info.get("content_size") or 0)
        if declared and declared != size:
            raise DecompressError(f"lz4 frame declares {declared} bytes, its record {size}")
        dec = lz4.frame.LZ4FrameDecompressor()
        out = dec.decompress(data, max_length=size)
        more = not dec.eof and len(out) == size and bool(dec.decompress(b"", max_length=1))
    except RuntimeError as err:  # lz4 reports corrupt frames as RuntimeError
        raise DecompressError(f"corrupt lz4 data ({err})") from None
    _check_size(len(out), size, more=more)
    return bytes(out)


def bz2_exact(data: bytes | memoryview, size: int, what: str) -> bytes:
    """Decompress a bz2 stream its container says holds ``size`` bytes (bounded)."""
    import bz2

    lim = limits.current()
    limits.check(what, size, lim.unit_bytes, "unit_bytes")
    dec = bz2.BZ2Decompressor()
    try:
        out = dec.decompress(data, max_length=size)
        more = (not dec.eof and len(out) == size
                and bool(dec.decompress(b"", max_length=1)))
    except (OSError, EOFError) as err:
        raise DecompressError(f"corrupt bz2 data ({err})") from None
    _check_size(len(out), size, more=more)
    return out
