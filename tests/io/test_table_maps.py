"""Table maps: CSV/Parquet in their own column layout, compressed CSV, time units and ranges."""

from __future__ import annotations

import gzip

import numpy as np
import pandas as pd
import pytest
import zstandard

from ilctool.errors import LogFormatError, TopicError
from ilctool.io.readers import open_log
from ilctool.io.readers.tabular import open_table
from ilctool.io.topics import MAPS_DIR, TIME_UNITS, load_topic_map, preset

MAP = """
[table]
time = "{time}"
time_unit = "{unit}"
[measured]
fields = ["px", "py", "pz"]
[reference]
fields = ["rx", "ry", "rz"]
"""


def frame(n=50, unit="s", t0=1_772_681_267.5):
    t_s = t0 + 0.01 * np.arange(n)
    rng = np.random.default_rng(1)
    scale = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}[unit]
    t = np.round(t_s * scale).astype(np.int64) if unit != "s" else t_s
    df = pd.DataFrame({"t": t, "px": rng.normal(size=n), "py": rng.normal(size=n),
                       "pz": rng.normal(size=n), "rx": np.cos(t_s), "ry": np.sin(t_s),
                       "rz": np.ones(n), "other": np.zeros(n)})
    return df


def table_map(tmp_path, time="t", unit="s"):
    p = tmp_path / "map.toml"
    p.write_text(MAP.format(time=time, unit=unit))
    return load_topic_map(p)


@pytest.mark.parametrize("unit", list(TIME_UNITS))
def test_units_and_roles(tmp_path, unit):
    df = frame(unit=unit)
    p = tmp_path / "log.csv"
    df.to_csv(p, index=False)
    tmap = table_map(tmp_path, unit=unit)
    assert tmap.table is not None and tmap.reference.topics == ("reference",)
    with open_table(p, tmap.table) as r:
        assert sorted(i.topic for i in r.topics()) == ["measured", "reference"]
        ref = r.read("reference")
        assert ref.fields == ("rx", "ry", "rz")
        np.testing.assert_array_equal(ref.values[:, 0], df["rx"].to_numpy())
        step = np.diff(ref.t_ns)
        assert np.all(np.abs(step - 10_000_000) <= 1_000)  # 10 ms, float epoch s to the us
        assert abs(int(ref.t_ns[0]) - 1_772_681_267_500_000_000) <= 1_000


def test_epoch_seconds_keep_ns_resolution(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t,px,py,pz,rx,ry,rz\n1772681267.722829819,0,0,0,1,0,1\n"
                 "1772681267.732830763,0,0,0,1,0,1\n")
    with open_table(p, table_map(tmp_path).table) as r:
        t = r.read("measured").t_ns
    assert abs(int(t[1] - t[0]) - 10_000_944) < 500  # float64 of epoch s: sub-us


def test_rows_where_a_role_is_empty_are_not_its_samples(tmp_path):
    df = frame()
    df.loc[::2, ["rx", "ry", "rz"]] = np.nan
    p = tmp_path / "log.parquet"
    df.to_parquet(p)
    with open_table(p, table_map(tmp_path).table) as r:
        assert len(r.read("reference")) == 25 and len(r.read("measured")) == 50


@pytest.mark.parametrize("codec", ["gz", "zst"])
def test_compressed_csv(tmp_path, codec):
    df = frame()
    raw = df.to_csv(index=False).encode()
    p = tmp_path / f"log.csv.{codec}"
    p.write_bytes(gzip.compress(raw) if codec == "gz" else zstandard.ZstdCompressor().compress(raw))
    with open_table(p, table_map(tmp_path).table) as r:
        np.testing.assert_array_equal(r.read("measured").values[:, 1], df["py"].to_numpy())
    # the ordinary layouts read compressed too, detected by the double suffix
    long = tmp_path / f"long.csv.{codec}"
    text = b"topic,t_ns,x,y,z\n/p,1,0,0,0\n/p,2,1,1,1\n"
    long.write_bytes(gzip.compress(text) if codec == "gz" else
                     zstandard.ZstdCompressor().compress(text))
    with open_log(long) as r:
        assert r.read("/p").values.shape == (2, 3)


@pytest.mark.parametrize("content, what", [
    ("t,px,py,pz,rx,ry\n1,0,0,0,0,0\n", r"no column\(s\) 'rz' \(the table has 6 column\(s\): "
                                        r"t, px, py, pz, rx, ry\)"),
    ("time,px,py,pz,rx,ry,rz\n1,0,0,0,0,0,0\n", r"no column\(s\) 't'"),
    ("t,px,py,pz,rx,ry,rz\n", "no rows"),
    ("t,px,py,pz,rx,ry,rz\n2,0,0,0,0,0,0\n1,0,0,0,0,0,0\n", "time column 't' is not monotonic"),
    ("t,px,py,pz,rx,ry,rz\n1,0,0,0,0,0,0\nabc,0,0,0,0,0,0\n", "non-numeric"),
    ("t,px,py,pz,rx,ry,rz\n1e30,0,0,0,0,0,0\n", "outside the range of int64 nanoseconds"),
    ("t,px,py,pz,rx,ry,rz\n1,0,0,0,,,\n", "columns of role reference .* are all empty"),
])
def test_bad_tables_one_line(tmp_path, content, what):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(LogFormatError, match=f"^bad.csv: .*{what}") as info:
        open_table(p, table_map(tmp_path).table)
    assert "\n" not in str(info.value)


def test_many_missing_columns_say_how_many_are_left_out(tmp_path):
    cols = [f"c{i}" for i in range(100)]
    p = tmp_path / "wide.csv"
    p.write_text(",".join(["t"] + cols) + "\n" + ",".join(["1"] * 101) + "\n")
    with pytest.raises(LogFormatError, match=r"the table has 101 column\(s\): t, c0, .*"
                                             r"c58, \.\.\. \(41 more\)"):
        open_table(p, table_map(tmp_path).table)


@pytest.mark.parametrize("value", ["9223372036854775808", "18446744073709551615",
                                   "-9223372036854775809"])
def test_t_ns_beyond_int64_is_an_error_not_a_wrap(tmp_path, value):
    p = tmp_path / "big.csv"
    p.write_text(f"topic,t_ns,x\n/p,1,0\n/p,{value},1\n")
    with pytest.raises(LogFormatError, match="big.csv: .*outside the range of int64"):
        open_log(p)
    tmap = table_map(tmp_path, unit="ns")
    q = tmp_path / "bigt.csv"
    q.write_text(f"t,px,py,pz,rx,ry,rz\n1,0,0,0,0,0,0\n{value},0,0,0,0,0,0\n")
    with pytest.raises(LogFormatError, match="bigt.csv: .*outside the range of int64"):
        open_table(q, tmap.table)


def test_seconds_that_overflow_ns_are_an_error(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("t,px,py,pz,rx,ry,rz\n1e10,0,0,0,0,0,0\n")  # 1e19 ns > 2**63
    with pytest.raises(LogFormatError, match="outside the range"):
        open_table(p, table_map(tmp_path).table)


@pytest.mark.parametrize("doc, what", [
    ('[table]\ntime = "t"\ntime_unit = "min"\n[measured]\nfields=["a","b","c"]\n'
     '[reference]\nfields=["d","e","f"]\n', "time_unit 'min' is not one of s, ms, us, ns"),
    ('[table]\n[measured]\nfields=["a","b","c"]\n[reference]\nfields=["d","e","f"]\n',
     "needs time"),
    ('[table]\ntime = "t"\n[measured]\nfields=["a","b","c"]\n', r"needs \[reference\]"),
    ('[table]\ntime = "t"\n[measured]\ntopic="x"\nfields=["a","b","c"]\n[reference]\n'
     'fields=["d","e","f"]\n', "unknown key"),
    ('[table]\ntime = "t"\n[measured]\nfields=["a","b"]\n[reference]\nfields=["d","e","f"]\n',
     "needs 3 field"),
    ('[table]\ntime = "t"\nsep = ";"\n[measured]\nfields=["a","b","c"]\n', "unknown key"),
])
def test_bad_table_maps(tmp_path, doc, what):
    p = tmp_path / "m.toml"
    p.write_text(doc)
    with pytest.raises(TopicError, match=f"m.toml: .*{what}"):
        load_topic_map(p)


def test_a_table_map_needs_a_table(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    with pytest.raises(LogFormatError, match="x.mcap: a topic map with a \\[table\\] section "
                                             "reads CSV or Parquet tables, not mcap"):
        open_table(p, table_map(tmp_path).table)


def test_shipped_nanobench_map():
    assert (MAPS_DIR / "nanobench.toml").is_file()
    tmap = preset("nanobench")
    assert tmap.name == "nanobench" and tmap.table is not None
    assert tmap.table.time == "t" and tmap.table.time_unit == "s"
    assert tmap.measured.fields == ("px", "py", "pz")
    assert tmap.reference.fields == ("sp_ctrltarget_x", "sp_ctrltarget_y", "sp_ctrltarget_z")
    assert tmap.pendulum is None and tmap.iteration is None
