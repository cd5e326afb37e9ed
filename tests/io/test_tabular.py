"""CSV and Parquet logs: both layouts, round trips, bad input, fuzzing."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilctool.errors import IlcError, LogFormatError, TopicError
from ilctool.io.readers import open_log
from ilctool.io.readers.tabular import CsvReader, ParquetReader, write_table
from ilctool.io.signals import Recording, TopicData

T0 = 1_700_000_000_123_456_789  # > 2**53: stamps must not pass through float64


def recording(n=40, seed=0):
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n, dtype=np.int64) * 5_000_001
    return Recording(
        [
            TopicData("/vehicle/pose", "geometry_msgs/msg/PoseStamped", t, rng.normal(size=(n, 7)),
                      header_stamp_ns=t - 3),
            TopicData("/pendulum/position", "geometry_msgs/msg/PointStamped", t[::2],
                      rng.normal(size=(n // 2, 3))),
            TopicData("/ilc/iteration", "std_msgs/msg/Int32", t[::4],
                      (np.arange(t[::4].size) >= t[::4].size // 2).astype(float)[:, None]),
            TopicData("/vehicle/command", "std_msgs/msg/Float64MultiArray", t[::5],
                      rng.normal(size=(t[::5].size, 4)),
                      labels=("a", "mu_dot", "nu_dot", "alpha_dot")),
            TopicData("/ilc/metadata", "std_msgs/msg/String", t[:1],
                      strings=(json.dumps({"ilctool.circle": {"radius": "0.3"}}),)),
        ],
        {"ilctool.circle": {"radius": "0.3", "omega": "4.146"}},
    )


@pytest.mark.parametrize("fmt, cls", [("csv", CsvReader), ("parquet", ParquetReader)])
def test_round_trip(tmp_path, fmt, cls):
    rec = recording()
    p = write_table(tmp_path / f"log.{fmt}", rec, fmt)
    with open_log(p) as r:
        assert isinstance(r, cls) and r.format == fmt
        infos = {i.topic: i for i in r.topics()}
        assert set(infos) == {t.topic for t in rec.topics}
        for td in rec.topics:
            assert infos[td.topic].msgtype == td.msgtype
            assert infos[td.topic].count == len(td)
            if td.msgtype == "std_msgs/msg/String":
                assert r.read_strings(td.topic) == [(int(td.log_time_ns[0]), td.strings[0])]
                with pytest.raises(LogFormatError, match="String topic"):
                    r.read(td.topic)
                continue
            sig = r.read(td.topic)
            assert np.array_equal(sig.values, td.values)  # exact, full float precision
            hdr = td.header_stamp_ns if td.header_stamp_ns is not None else td.log_time_ns
            assert np.array_equal(sig.t_ns, hdr) and sig.t_ns.dtype == np.int64
            assert np.array_equal(r.read(td.topic, stamp="log").t_ns, td.log_time_ns)
        assert r.read("/vehicle/command").fields == ("a", "mu_dot", "nu_dot", "alpha_dot")
        assert r.read("/vehicle/pose").fields == ("x", "y", "z", "qx", "qy", "qz", "qw")
        win = r.read("/vehicle/pose", start_ns=T0 + 10 * 5_000_001, end_ns=T0 + 20 * 5_000_001)
        assert len(win) == 10
        meta = r.metadata()
        assert meta == ({"ilctool.circle": {"radius": "0.3", "omega": "4.146"}}
                        if fmt == "parquet" else {})
        with pytest.raises(TopicError, match="no topic '/nope'; topics present: /ilc/iteration"):
            r.read("/nope")


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_empty_recording_writes_a_table_that_reads_as_empty(tmp_path, fmt):
    path = write_table(tmp_path / f"empty.{fmt}", Recording([]), fmt)
    with pytest.raises(LogFormatError, match=f"empty.{fmt}: no rows"):
        open_log(path)


def test_long_layout_hand_written(tmp_path):
    p = tmp_path / "hand.csv"
    p.write_text(
        "topic,t_s,x,y,z,data\n"
        "/ref, 0.00, 1.0, 2.0, 3.0,\n"
        "/it,  0.00,    ,    ,    , 4\n"
        "/ref, 0.02, 1.5, 2.5, 3.5,\n"
        "/it,  0.02,    ,    ,    , 5\n"
    )
    with CsvReader(p) as r:
        ref = r.read("/ref")
        assert ref.msgtype == "geometry_msgs/msg/PointStamped"
        assert np.array_equal(ref.t_ns, [0, 20_000_000])
        assert np.array_equal(ref.values, [[1, 2, 3], [1.5, 2.5, 3.5]])
        it = r.read("/it")
        assert it.msgtype == "std_msgs/msg/Float64" and it.fields == ("data",)
        assert np.array_equal(it.values[:, 0], [4, 5])


def test_wide_layout(tmp_path):
    t = np.arange(6) * 0.005
    frame = pd.DataFrame({"t_s": t, "measured.x": t, "measured.y": 2 * t, "measured.z": 3 * t,
                          "reference.x": [0, np.nan, 1, np.nan, 2, np.nan],
                          "reference.y": [0, np.nan, 1, np.nan, 2, np.nan],
                          "reference.z": [0, np.nan, 1, np.nan, 2, np.nan],
                          "/vehicle/pose.x": 1.0, "/vehicle/pose.y": 1.0, "/vehicle/pose.z": 1.0,
                          "/vehicle/pose.qx": 0.0, "/vehicle/pose.qy": 0.0,
                          "/vehicle/pose.qz": 0.0, "/vehicle/pose.qw": 1.0})
    for fmt in ("csv", "parquet"):
        p = tmp_path / f"wide.{fmt}"
        frame.to_csv(p, index=False) if fmt == "csv" else frame.to_parquet(p, index=False)
        with open_log(p) as r:
            infos = {i.topic: i for i in r.topics()}
            assert infos["measured"].count == 6 and infos["reference"].count == 3
            assert infos["/vehicle/pose"].msgtype == "geometry_msgs/msg/PoseStamped"
            ref = r.read("reference")
            assert np.array_equal(ref.values[:, 0], [0, 1, 2])
            assert np.array_equal(ref.t_ns, [0, 10_000_000, 20_000_000])


def test_msgtype_column_enforces_fields(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("topic,msgtype,t_ns,x,y,z\n/p,geometry_msgs/msg/PoseStamped,1,0,0,0\n")
    with pytest.raises(LogFormatError, match="m.csv: topic /p .*lacks column.*qx, qy, qz, qw"):
        CsvReader(p)


@pytest.mark.parametrize("content, what", [
    ("", "empty file"),
    ("\n\n", "empty file"),
    ("topic,t_ns,x\n", "no rows"),
    ("a,b,c\n1,2,3\n", "no time column t_ns or t_s"),
    ("topic,t_ns,x\n/p,1,abc\n", "column 'x' holds a non-numeric value"),
    ("topic,t_ns,x\n/p,,1\n", "column t_ns has empty cells"),
    ("topic,t_ns,x\n/p,1.5,1\n", "integer nanoseconds"),
    ("topic,t_s,x\n/p,abc,1\n", "column t_s has empty, non-numeric"),
    ("t_s,x\n0,1\n", "column 'x' is neither <topic>.<field>"),
    ("topic,t_ns,x,x\n/p,1,2,3\n", "duplicate column"),
    ("topic,t_ns,x\n/p,1,2,3,4,5\n/p,2", "unreadable CSV log"),
])
def test_bad_csv(tmp_path, content, what):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(LogFormatError, match=f"bad.csv: .*{what}"):
        open_log(p)


def test_binary_and_foreign(tmp_path):
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" * 10)
    with pytest.raises(LogFormatError, match="bin.csv: not a CSV file"):
        CsvReader(p)
    q = tmp_path / "foreign.parquet"
    q.write_bytes(b"PAR1 this is not really parquet")
    with pytest.raises(LogFormatError, match="foreign.parquet: unreadable Parquet log"):
        open_log(q)
    e = tmp_path / "empty.parquet"
    e.write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty.parquet: empty file"):
        open_log(e)
    with pytest.raises(LogFormatError, match="nothere.csv: no such file"):
        CsvReader(tmp_path / "nothere.csv")


def test_parquet_bad_metadata(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({"topic": ["/p"], "t_ns": [1], "x": [0.0]})
    table = table.replace_schema_metadata({b"ilctool.metadata": b"{not json"})
    p = tmp_path / "meta.parquet"
    pq.write_table(table, p)
    with pytest.raises(LogFormatError, match="meta.parquet: metadata ilctool.metadata is not"):
        ParquetReader(p)


def _fuzz(data: bytes, cut: int, flips, path) -> None:
    buf = bytearray(data)
    for pos, val in flips:
        if buf:
            buf[pos % len(buf)] = val
    path.write_bytes(bytes(buf[:cut]))
    try:
        with open_log(path) as r:
            for info in r.topics():
                if info.msgtype == "std_msgs/msg/String":
                    r.read_strings(info.topic)
                else:
                    r.read(info.topic)
    except IlcError:
        pass


_FUZZ = settings(max_examples=60, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow,
                                        HealthCheck.function_scoped_fixture])
_FLIPS = st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)), max_size=10)


@pytest.fixture(scope="module")
def table_bytes(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzsrc")
    rec = recording(n=24)
    return {fmt: write_table(d / f"src.{fmt}", rec, fmt).read_bytes()
            for fmt in ("csv", "parquet")}


@_FUZZ
@given(data=st.data(), flips=_FLIPS)
def test_fuzz_csv(tmp_path, table_bytes, data, flips):
    src = table_bytes["csv"]
    cut = data.draw(st.integers(0, len(src)))
    _fuzz(src, cut, flips, tmp_path / "f.csv")


@_FUZZ
@given(data=st.data(), flips=_FLIPS)
def test_fuzz_parquet(tmp_path, table_bytes, data, flips):
    src = table_bytes["parquet"]
    cut = data.draw(st.integers(0, len(src)))
    _fuzz(src, cut, flips, tmp_path / "f.parquet")
