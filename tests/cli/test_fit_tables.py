"""``ilctool fit`` / ``inspect`` / ``update`` on tables read through a table map; bad tables."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.io.files import read_fit

MAP = """
[table]
time = "time_ms"
time_unit = "{unit}"
[measured]
fields = ["mx", "my", "mz"]
[reference]
fields = ["rx", "ry", "rz"]
"""


def run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def write_flight(path, laps=5.3, rate_hz=100.0, omega=4.146, radius=0.3):
    """A circle flight at ``rate_hz`` with a known error: u = 0.02, v = -0.05 + 0.01 cos th."""
    t = np.arange(0.0, laps * 2 * np.pi / omega, 1.0 / rate_hz)
    th = omega * t
    u, v, w = 0.02, -0.05 + 0.01 * np.cos(th), 0.003
    c, s = np.cos(th), np.sin(th)
    lines = ["time_ms,mx,my,mz,rx,ry,rz,battery"]
    for k in range(t.size):
        rx, ry = radius * c[k], radius * s[k]
        mx = rx + u * c[k] - v[k] * s[k]
        my = ry + u * s[k] + v[k] * c[k]
        lines.append(f"{1e3 * t[k] + 1.7e12:.3f},{mx:.9f},{my:.9f},{1 + w:.9f},{rx:.9f},"
                     f"{ry:.9f},1.0,4.1")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def mapfile(tmp_path):
    p = tmp_path / "map.toml"
    p.write_text(MAP.format(unit="ms"))
    return p


def test_fit_inspect_update_through_a_table_map(tmp_path, mapfile, capsys):
    log = write_flight(tmp_path / "flight.csv")
    out = tmp_path / "fit.json"
    code, stdout, err = run(["fit", log, "--topics", mapfile, "--settle", "1", "--circles",
                             "all", "-o", out], capsys)
    assert code == 0, err
    fit = read_fit(out)
    assert fit.circles == (1, 2, 3, 4) and fit.se_method == "circle-spread"
    np.testing.assert_allclose(fit.a0, [0.02, -0.05, 0.003], atol=1e-6)
    np.testing.assert_allclose(fit.a[0], [0.0, 0.01, 0.0], atol=1e-6)
    code, stdout, _ = run(["inspect", log, "--topics", mapfile], capsys)
    assert code == 0 and "5 complete circles" in stdout and "laps:      5 complete" in stdout
    model = tmp_path / "model.json"
    assert run(["model", "-o", model], capsys)[0] == 0
    corr = tmp_path / "corr.json"
    code, _, err = run(["update", log, "--topics", mapfile, "--model", model, "--settle", "1",
                        "--circles", "all", "-o", corr], capsys)
    assert code == 0, err
    assert corr.exists()


def test_too_few_circles_say_which_flags_work(tmp_path, mapfile, capsys):
    log = write_flight(tmp_path / "short.csv", laps=2.5)
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", log, "--topics", mapfile, "-o", out], capsys)
    assert code == 1 and not out.exists()
    assert err.count("\n") == 1
    assert "the flight has 2 complete circle(s): use --settle 0 --circles 2" in err
    assert "--circles all" in err
    code, _, err = run(["fit", log, "--topics", mapfile, "--circles", "some", "-o", out], capsys)
    assert code == 2 and "neither a positive integer nor 'all'" in err


@pytest.mark.parametrize("table, what", [
    ("time_ms,mx,my,mz,rx,ry\n1,0,0,0,0,0\n",
     r"no column\(s\) 'rz' \(the table has 6 column\(s\): time_ms, mx, my, mz, rx, ry\)"),
    ("time_ms,mx,my,mz,rx,ry,rz\n2,0,0,0,1,0,1\n1,0,0,0,1,0,1\n",
     "time column 'time_ms' is not monotonic"),
    ("time_ms,mx,my,mz,rx,ry,rz\n", "no rows"),
    ("", "empty file"),
    ("time_ms,mx,my,mz,rx,ry,rz\n9223372036854775808,0,0,0,1,0,1\n",
     "outside the range of int64 nanoseconds"),
])
def test_bad_tables_one_line_exit_1_no_output(tmp_path, mapfile, capsys, table, what):
    import re

    log = tmp_path / "bad.csv"
    log.write_text(table)
    out = tmp_path / "fit.json"
    code, stdout, err = run(["fit", log, "--topics", mapfile, "-o", out], capsys)
    assert code == 1 and not out.exists() and stdout == ""
    assert err.count("\n") == 1 and err.startswith("error: bad.csv: ")
    assert re.search(what, err), err


def test_unknown_time_unit_is_one_line(tmp_path, capsys):
    log = write_flight(tmp_path / "flight.csv", laps=1.2)
    bad_map = tmp_path / "bad.toml"
    bad_map.write_text(MAP.format(unit="minutes"))
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", log, "--topics", bad_map, "-o", out], capsys)
    assert code == 1 and not out.exists() and err.count("\n") == 1
    assert "bad.toml: [table] time_unit 'minutes' is not one of s, ms, us, ns" in err
