"""Hostile trajectory CSVs (``--nominal TRAJ.csv``): one line on stderr, exit 1, nothing written.

Each file is built here and the real command line runs in a child process under the address
space cap of :func:`tests.hostile._run.run_capped`.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ilctool.io.trajectory_csv import COLUMNS
from tests.hostile._run import assert_one_line_error, run_capped

LOG = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "log201"
HEADER = ",".join(COLUMNS) + "\n"
ROW = ",".join(["0.5"] + ["0.0"] * 32) + "\n"

pytestmark = pytest.mark.skipif(not LOG.exists(), reason="crazyswarm2 data absent")


@pytest.mark.parametrize("body, needle", [
    (HEADER + ROW.replace("0.0,", "0.0" + "," * 2_000_000, 1), "more than 33 columns"),
    (HEADER + ROW.replace("0.0", "1" + "0" * 5000, 1), "non-finite"),
    (HEADER + ROW.replace("0.0", "1e400", 1), "non-finite"),
    (HEADER + ROW.replace("0.5", "-0.5", 1), "Duration must be positive"),
    (HEADER + ROW.replace("0.5", "nan", 1), "non-finite"),
    (HEADER, "no trajectory pieces"),
    (HEADER.replace("x^3", "x^9") + ROW, "header must be"),
])
def test_bad_trajectory_csv(tmp_path: Path, body: str, needle: str) -> None:
    bad = tmp_path / "traj.csv"
    bad.write_text(body)
    proc = run_capped(["fit", str(LOG), "--preset", "crazyflie", "--nominal", str(bad),
                       "-o", "fit.json"], tmp_path)
    assert_one_line_error(proc, "traj.csv", needle)
    assert not (tmp_path / "fit.json").exists()


def test_trajectory_csv_not_utf8(tmp_path: Path) -> None:
    bad = tmp_path / "traj.csv"
    bad.write_bytes(HEADER.encode() + b"\xff\xfe" + ROW.encode())
    proc = run_capped(["fit", str(LOG), "--preset", "crazyflie", "--nominal", str(bad),
                       "-o", "fit.json"], tmp_path)
    assert proc.returncode == 1 and not (tmp_path / "fit.json").exists()
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
