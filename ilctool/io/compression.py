"""Bounded decompression (zstd, lz4, bz2) for the readers: never more than asked for.

A compressed block declares its size twice: in its container (MCAP chunk, ROS 1 chunk header)
and, for zstd and lz4, in its own frame header. Both are checked against each other and against
:mod:`ilctool.io.limits` *before* any output is allocated, and the output is read in bounded
steps, so a small block cannot expand into gigabytes. Corrupt input raises
:class:`DecompressError` (a ``ValueError``), over-budget input
:class:`~ilctool.errors.ResourceLimitError`; the libraries' own exceptions do not escape.
"""

from __future__ import annotations

import io
import struct
from typing import IO, Any

from ilctool.io import limits

__all__ = ["CODEC_MAGIC", "DecompressError", "DecompressedStream", "bz2_exact", "lz4_exact",
           "sniff_codec", "zstd_bounded", "zstd_check_frames", "zstd_exact", "zstd_to_file"]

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


def zstd_to_file(src: IO[bytes], dst: IO[bytes], compressed: int, what: str,
                 cap: int | None = None) -> int:
    """Stream-decompress zstd ``src`` into ``dst``; the output is bounded before it is written.

    The bound is ``cap`` (default :meth:`~ilctool.io.limits.Limits.expansion_for`
    ``compressed`` bytes); the first frame's declared size is checked before anything is
    written. Returns bytes written.
    """
    import zstandard

    if cap is None:
        cap = limits.current().expansion_for(compressed)
    zstd_check_frames(src, what, cap, "expansion_bytes")  # a cut file, declared sizes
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


# ------------------------------------------------------------------------------------------
# whole compressed files as bounded streams
# ------------------------------------------------------------------------------------------
#: Leading bytes of a compressed file -> codec.
CODEC_MAGIC: dict[bytes, str] = {b"\x1f\x8b": "gzip", b"\x28\xb5\x2f\xfd": "zstd",
                                 b"BZh": "bz2", b"\x04\x22\x4d\x18": "lz4"}
_ZSTD_MAGIC = 0xFD2FB528
_IN_STEP = 1 << 16


def sniff_codec(head: bytes) -> str | None:
    """The codec whose magic ``head`` starts with (``None``: not compressed)."""
    return next((c for m, c in CODEC_MAGIC.items() if head.startswith(m)), None)


def zstd_check_frames(fh: IO[bytes], what: str, cap: int,
                      limit_name: str = "table_text_bytes") -> int:
    """Walk the zstd frames of ``fh`` (from its start) by their headers, without decompressing.

    Refuses a truncated frame (a stream ending inside a frame header, block or checksum: what
    a cut download is) and frames that declare more than ``cap`` bytes in all; skippable
    frames are stepped over. ``fh`` is left at its start. Returns the declared content
    bytes (frames that declare none count 0).

    Raises
    ------
    DecompressError
        Truncated or malformed frames.
    ResourceLimitError
        The declared sizes add up to more than ``cap``.
    """
    declared = 0
    end = fh.seek(0, io.SEEK_END)
    fh.seek(0)
    while True:
        magic_bytes = fh.read(4)
        if not magic_bytes:
            break
        if len(magic_bytes) < 4:
            raise DecompressError("truncated zstd frame (a cut file)")
        magic = struct.unpack("<I", magic_bytes)[0]
        if magic & 0xFFFFFFF0 == 0x184D2A50:  # skippable frame
            size = fh.read(4)
            if len(size) < 4:
                raise DecompressError("truncated zstd frame (a cut file)")
            fh.seek(struct.unpack("<I", size)[0], io.SEEK_CUR)
            continue
        if magic != _ZSTD_MAGIC:
            raise DecompressError("not a zstd frame (bad magic after the previous frame)")
        fhd = fh.read(1)
        if not fhd:
            raise DecompressError("truncated zstd frame (a cut file)")
        d = fhd[0]
        fcs_flag, single, checksum, did_flag = d >> 6, (d >> 5) & 1, (d >> 2) & 1, d & 3
        fcs_len = (1 if single else 0, 2, 4, 8)[fcs_flag]
        head = fh.read((0 if single else 1) + (0, 1, 2, 4)[did_flag] + fcs_len)
        if len(head) < (0 if single else 1) + (0, 1, 2, 4)[did_flag] + fcs_len:
            raise DecompressError("truncated zstd frame (a cut file)")
        if fcs_len:
            value = int.from_bytes(head[len(head) - fcs_len:], "little")
            declared += value + (256 if fcs_len == 2 else 0)
            if declared > cap:
                raise limits.exceeded(what, declared, cap, limit_name)
        while True:
            bh = fh.read(3)
            if len(bh) < 3:
                raise DecompressError("truncated zstd frame (a cut file)")
            word = int.from_bytes(bh, "little")
            last, kind, block = word & 1, (word >> 1) & 3, word >> 3
            if kind == 3:
                raise DecompressError("corrupt zstd data (reserved block type)")
            skip = 1 if kind == 1 else block
            if fh.tell() + skip > end:
                raise DecompressError("truncated zstd frame (a cut file)")
            fh.seek(skip, io.SEEK_CUR)
            if last:
                break
        if checksum:
            if len(fh.read(4)) < 4:
                raise DecompressError("truncated zstd frame (a cut file)")
    fh.seek(0)
    return declared


class _Incremental:
    """One codec's streaming decompressor with an output bound per call."""

    def __init__(self, codec: str) -> None:
        self.codec = codec
        self.unused = b""
        self._new()

    def _new(self) -> None:
        if self.codec == "gzip":
            import zlib

            self.dec: Any = zlib.decompressobj(wbits=31)
        elif self.codec == "bz2":
            import bz2

            self.dec = bz2.BZ2Decompressor()
        else:
            import lz4.frame

            self.dec = lz4.frame.LZ4FrameDecompressor()
        self.started = False
        self.pending = b""

    @property
    def eof(self) -> bool:
        return bool(self.dec.eof)

    def feed(self, data: bytes, n: int) -> bytes:
        """Up to ``n`` bytes of output from ``pending + data``."""
        self.started = self.started or bool(data)
        if self.codec == "gzip":
            out = self.dec.decompress(self.pending + data, n)
            self.pending = self.dec.unconsumed_tail
            if self.dec.eof:
                self.unused = self.dec.unused_data
            return bytes(out)
        out = self.dec.decompress(data, max_length=n)
        if self.dec.eof:
            self.unused = self.dec.unused_data
        return bytes(out)

    def wants_input(self) -> bool:
        if self.codec == "gzip":
            return not self.pending
        return bool(self.dec.needs_input)


class DecompressedStream(io.RawIOBase):
    """A compressed file (gzip, zstd, bz2 or lz4; several members or frames in a row allowed)
    read as a stream of at most ``cap`` decompressed bytes.

    Going over ``cap`` raises :func:`~ilctool.io.limits.exceeded` (``limit_name``) at once, so a
    small file that expands to gigabytes (or to one endless line) costs at most ``cap`` bytes
    of work and none of memory; a stream that ends inside a member or frame raises
    :class:`DecompressError` ``truncated <codec> data``, never a shorter valid file.
    """

    def __init__(self, raw: IO[bytes], codec: str, what: str, cap: int,
                 limit_name: str = "table_text_bytes") -> None:
        self._raw, self._codec, self._what = raw, codec, what
        self._cap, self._name, self._total = cap, limit_name, 0
        if codec == "zstd":
            import zstandard

            zstd_check_frames(raw, what, cap, limit_name)
            self._zstd: Any = zstandard.ZstdDecompressor().stream_reader(
                raw, read_across_frames=True)
            self._inc: _Incremental | None = None
        else:
            self._zstd = None
            self._inc = _Incremental(codec)

    def readable(self) -> bool:
        return True

    def _next(self, n: int) -> bytes:
        if self._zstd is not None:
            import zstandard

            try:
                return bytes(self._zstd.read(n))
            except zstandard.ZstdError as err:
                raise DecompressError(f"corrupt zstd data ({err})") from None
        inc = self._inc
        assert inc is not None
        while True:
            if inc.eof:
                rest = inc.unused
                if not rest:
                    rest = self._raw.read(_IN_STEP)
                if not rest:
                    return b""
                inc._new()  # the next member / stream
                inc.unused = b""
                out = self._feed(inc, rest, n)
            elif inc.wants_input():
                data = self._raw.read(_IN_STEP)
                if not data:
                    if inc.started:
                        raise DecompressError(f"truncated {self._codec} data (a cut file)")
                    return b""
                out = self._feed(inc, data, n)
            else:
                out = self._feed(inc, b"", n)
            if out:
                return out

    def _feed(self, inc: _Incremental, data: bytes, n: int) -> bytes:
        try:
            return inc.feed(data, n)
        except (OSError, EOFError, ValueError, RuntimeError) as err:
            raise DecompressError(f"corrupt {self._codec} data ({err})") from None

    def readinto(self, buf: Any) -> int:
        out = self._next(len(buf))
        self._total += len(out)
        if self._total > self._cap:
            raise limits.exceeded(self._what, None, self._cap, self._name)
        buf[: len(out)] = out
        return len(out)

    def close(self) -> None:
        if self._zstd is not None:
            self._zstd.close()
        super().close()
