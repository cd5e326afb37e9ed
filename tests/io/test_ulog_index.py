"""The bounded index of a ULog data section against pyulog's own whole load (the independent
reference) on the real PX4 sample, whole and cut short."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ilctool.io.readers import open_log
from ilctool.io.readers.ulog import check_definitions, ulog_msgtype
from ilctool.io.readers.ulog_index import index_data, struct_size
from ilctool.io.signals import TopicInfo

SAMPLE = Path(__file__).resolve().parent.parent / "data" / "px4" / "sample_px4_events.ulg"


def _indexed_topics(path: Path) -> tuple[list[TopicInfo], bool]:
    size = os.path.getsize(path)
    defs = check_definitions(path, size)
    index = index_data(path, defs.data_start, size, defs.formats)
    return sorted((TopicInfo(k, ulog_msgtype(t.name), t.count,
                             *((t.first_us * 1000, t.last_us * 1000) if t.count else ()))
                   for k, t in index.topics.items()), key=lambda i: i.topic), index.corrupt


@pytest.mark.parametrize("fraction", [1.0, 0.61, 0.25])
def test_index_lists_what_pyulog_loads(tmp_path: Path, fraction: float) -> None:
    data = SAMPLE.read_bytes()
    path = tmp_path / "cut.ulg"
    path.write_bytes(data[:int(len(data) * fraction)])
    indexed, corrupt = _indexed_topics(path)
    with open_log(path) as log:  # 1.5 MB: pyulog loads it whole
        assert log._index is None
        whole = log.topics()
    assert not corrupt and len(whole) >= 20
    assert indexed == whole  # names, types, counts (timestamp != 0), first and last stamps


def test_struct_size_of_nested_formats() -> None:
    formats = {"inner": [("float", 3, "v"), ("uint8_t", 0, "k")],
               "outer": [("uint64_t", 0, "timestamp"), ("inner", 2, "i"), ("double", 0, "d")]}
    assert struct_size(formats, "inner") == 13
    assert struct_size(formats, "outer") == 8 + 2 * 13 + 8
