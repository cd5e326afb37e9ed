"""Tables that declare or expand to more than the budgets, and tables read right.

Each generator writes a file of at most a few MB that decompresses (or declares) hundreds of
MiB to GiB; ``ilctool inspect`` runs under the caps of :mod:`tests.hostile.test_readers_hostile`
(1 GiB address space, 30 s) and must refuse it with one line naming the limit, or read it.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from tests.hostile.test_readers_hostile import assert_one_line_error, run_inspect

ROW = b"0.5,/vehicle/pose,1.0,2.0,3.0\n"
HEADER = b"t_s,topic,x,y,z\n"
MiB = 1 << 20


def _rows(n_bytes: int) -> bytes:
    return ROW * (n_bytes // len(ROW))


def csv_zst_rows(path: Path, *, declare: bool) -> Path:
    """A header, then 1 GiB of rows in 1024 zstd frames (with or without declared sizes)."""
    import zstandard

    comp = zstandard.ZstdCompressor(level=3, write_content_size=declare)
    frame = comp.compress(_rows(MiB))
    path.write_bytes(comp.compress(HEADER) + frame * 1024)
    return path


def csv_gz_rows(path: Path) -> Path:
    """A header, then 1 GiB of rows in 1024 gzip members."""
    member = gzip.compress(_rows(MiB), compresslevel=9)
    path.write_bytes(gzip.compress(HEADER) + member * 1024)
    return path


def csv_gz_endless_line(path: Path) -> Path:
    """A header, then one line of 1 GiB (no newline), in gzip members."""
    member = gzip.compress(b"1" * MiB, compresslevel=9)
    path.write_bytes(gzip.compress(HEADER) + member * 1024)
    return path


def csv_bz2_rows(path: Path) -> Path:
    """A header, then 1 GiB of rows in 1024 bz2 streams."""
    import bz2

    stream = bz2.compress(_rows(MiB), 9)
    path.write_bytes(bz2.compress(HEADER) + stream * 1024)
    return path


def csv_lz4_rows(path: Path) -> Path:
    """A header, then 1 GiB of rows in 1024 lz4 frames (no declared sizes)."""
    import lz4.frame

    frame = lz4.frame.compress(_rows(MiB), compression_level=9)
    path.write_bytes(lz4.frame.compress(HEADER) + frame * 1024)
    return path


def csv_many_columns(path: Path, n: int = 10**6) -> Path:
    header = ",".join(["t_s", *(f"c{i}" for i in range(n))]).encode()
    path.write_bytes(header + b"\n" + b"0" + b",1" * n + b"\n")
    return path


def parquet_constant_rows(path: Path, rows: int = 2 * 10**8) -> Path:
    """2e8 rows of one constant (null) value per column (t_s, x): under 1 MB of pages."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    group = 2 * 10**7
    table = pa.table({"t_s": pa.nulls(group, pa.float64()), "x": pa.nulls(group, pa.float64())})
    with pq.ParquetWriter(path, table.schema, compression="zstd",
                          write_statistics=False) as writer:
        for _ in range(rows // group):
            writer.write_table(table, row_group_size=group)
    return path


def csv_zst_truncated(path: Path) -> Path:
    import zstandard

    rows = HEADER + b"".join(b"%d.0,/vehicle/pose,1,2,3\n" % i for i in range(20000))
    data = zstandard.ZstdCompressor().compress(rows)
    path.write_bytes(data[: len(data) // 2])
    return path


CASES = {
    "csv_zst_rows_declared": (lambda d: csv_zst_rows(d / "a.csv.zst", declare=True),
                              r"table_text_bytes"),
    "csv_zst_rows_undeclared": (lambda d: csv_zst_rows(d / "a.csv.zst", declare=False),
                                r"table_text_bytes|table_cells"),
    "csv_gz_rows": (lambda d: csv_gz_rows(d / "a.csv.gz"), r"table_text_bytes|table_cells"),
    "csv_bz2_rows": (lambda d: csv_bz2_rows(d / "a.csv.bz2"), r"table_text_bytes|table_cells"),
    "csv_lz4_rows": (lambda d: csv_lz4_rows(d / "a.csv.lz4"), r"table_text_bytes|table_cells"),
    "csv_gz_endless_line": (lambda d: csv_gz_endless_line(d / "a.csv.gz"), r"line_bytes"),
    "csv_million_columns": (lambda d: csv_many_columns(d / "a.csv"), r"line_bytes"),
    "csv_20000_columns": (lambda d: csv_many_columns(d / "a.csv", 20000), r"table_columns"),
    "parquet_2e8_rows": (lambda d: parquet_constant_rows(d / "a.parquet"), r"table_cells"),
    "csv_zst_truncated": (lambda d: csv_zst_truncated(d / "a.csv.zst"), r"truncated zstd"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_table(name: str, tmp_path: Path) -> None:
    build, pattern = CASES[name]
    path = build(tmp_path)
    assert path.stat().st_size < 16 * MiB
    assert_one_line_error(run_inspect(path, "--json"), pattern)


# ------------------------------------------------------------------------------------------
# read right
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def table_text(tmp_path_factory) -> bytes:
    from ilctool.io.readers.tabular import write_table
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    path = tmp_path_factory.mktemp("t") / "log.csv"
    write_table(path, to_recording(simulate(SimConfig(scenario="none", circles=2.5))))
    return path.read_bytes()


def _described(path: Path) -> dict:
    proc = run_inspect(path, "--json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_a_header_longer_than_4096_bytes_and_a_bom_are_read(tmp_path, table_text):
    plain = tmp_path / "plain.csv"
    plain.write_bytes(table_text)
    header, _, body = table_text.partition(b"\n")
    extra = [f"unused_{'n' * 40}_{i}" for i in range(200)]  # about 9 KB of header
    long_header = header + b"," + ",".join(extra).encode()
    rows = b"\n".join(line + b"," * len(extra) for line in body.rstrip(b"\n").split(b"\n"))
    wide = tmp_path / "wide.csv"
    wide.write_bytes(b"\xef\xbb\xbf" + long_header + b"\n" + rows + b"\n")
    assert len(long_header) > 4096
    expected = _described(plain)
    got = _described(wide)
    assert got["circle"] == expected["circle"]
    assert {t["topic"]: t["count"] for t in got["topics"]} == \
        {t["topic"]: t["count"] for t in expected["topics"]}


def test_duplicate_columns_are_refused_wherever_they_stand(tmp_path, table_text):
    header, _, body = table_text.partition(b"\n")
    extra = [f"pad_{'p' * 40}_{i}" for i in range(200)] + ["x"]  # a second x past 4096 bytes
    rows = b"\n".join(line + b"," * len(extra) for line in body.rstrip(b"\n").split(b"\n"))
    path = tmp_path / "dup.csv"
    path.write_bytes(header + b"," + ",".join(extra).encode() + b"\n" + rows + b"\n")
    assert_one_line_error(run_inspect(path), r"duplicate column names x")

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_arrays([pa.array([0.0, 1.0]), pa.array([1.0, 2.0]),
                                  pa.array([1.0, 2.0])], names=["t_s", "x", "x"])
    pq.write_table(table, tmp_path / "dup.parquet")
    assert_one_line_error(run_inspect(tmp_path / "dup.parquet"), r"duplicate column names x")


def test_a_cut_file_mode_bag_is_an_error_not_a_shorter_bag(tmp_path):
    import zstandard

    from tests.hostile.test_readers_hostile import pose_table, rosbag2_dir, sqlite_bag

    sqlite_bag(tmp_path / "b_0.db3", pose_table(300))
    data = zstandard.ZstdCompressor().compress((tmp_path / "b_0.db3").read_bytes())
    bag = rosbag2_dir(tmp_path / "cut", files=["b_0.db3.zstd"], compression_mode="file")
    (bag / "b_0.db3.zstd").write_bytes(data[: len(data) * 2 // 3])
    assert_one_line_error(run_inspect(bag), r"truncated zstd frame")


def test_compressed_logs_read_as_the_plain_one(tmp_path, table_text):
    import bz2

    import lz4.frame
    import zstandard

    plain = tmp_path / "plain.csv"
    plain.write_bytes(table_text)
    half = len(table_text) // 2  # two members / frames / streams in a row
    codecs = {".csv.gz": gzip.compress, ".csv.bz2": bz2.compress,
              ".csv.lz4": lz4.frame.compress,
              ".csv.zst": zstandard.ZstdCompressor(write_content_size=False).compress}
    expected = _described(plain)
    for suffix, compress in codecs.items():
        path = tmp_path / f"log{suffix}"
        path.write_bytes(compress(table_text[:half]) + compress(table_text[half:]))
        got = _described(path)
        assert got["circle"] == expected["circle"], suffix
        assert got["topics"] == expected["topics"], suffix
