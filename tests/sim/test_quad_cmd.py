"""``ilctool simulate --vehicle quad`` through the real entry point."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.paths.nominal import NominalPath
from ilctool.io.readers import open_log
from ilctool.io.setpoints import read_setpoints, write_setpoints


def run(capsys, *args: str) -> tuple[int, str, str]:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


@pytest.fixture
def table(tmp_path: Path) -> Path:
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0], b[1, 1] = 1.0, 0.3
    return write_setpoints(tmp_path / "fig8.csv", NominalPath(4.0, [0, 0, 1], a, b))


def test_quad_flies_a_table(tmp_path: Path, capsys, table: Path) -> None:  # noqa: ANN001
    out = tmp_path / "q.bag"
    code, text, err = run(capsys, "simulate", "--vehicle", "quad", "--setpoints",
                          str(table), "-o", str(out), "--circles", "2", "--scenario", "none")
    assert code == 0, err
    assert "2 laps of 4.000 s" in text and "rosbag1" in text and "scenario 'none'" in text
    with open_log(out) as log:
        ref = log.read("/cf1/cmd_full_state")
        assert log.metadata()["ilctool.run"]["scenario"] == "none"
    rows = read_setpoints(table)
    t = (ref.t_ns - ref.t_ns[0]) * 1e-9
    laps = t >= 2.0 - 1e-9  # approach max(2 s, T / 2)
    idx = np.arange(int(laps.sum())) % len(rows)
    np.testing.assert_allclose(ref.values[laps, :3], rows.position[idx], atol=1e-12)
    code, _, err = run(capsys, "simulate", "--vehicle", "quad", "--setpoints", str(table),
                       "-o", str(out))
    assert code == 1 and "exists" in err


@pytest.mark.parametrize(("args", "match"), [
    (["--vehicle", "quad"], "exactly one of --setpoints and --path"),
    (["--vehicle", "quad", "--setpoints", "t.csv", "--radius", "1"], "apply to the rig"),
    (["--setpoints", "t.csv"], "apply to --vehicle quad"),
])
def test_usage_errors(tmp_path: Path, capsys, args: list[str], match: str) -> None:  # noqa: ANN001
    code, _, err = run(capsys, "simulate", "-o", str(tmp_path / "x.mcap"), *args)
    assert code == 2 and match in err


def test_bad_table_and_scenario_are_one_line_errors(tmp_path: Path, capsys,  # noqa: ANN001
                                                    table: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n")
    code, _, err = run(capsys, "simulate", "--vehicle", "quad", "--setpoints", str(bad), "-o",
                       str(tmp_path / "x.mcap"))
    assert code == 1 and err.strip().startswith("error:") and "header" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = run(capsys, "simulate", "--vehicle", "quad", "--setpoints", str(table), "-o",
                       str(tmp_path / "x.mcap"), "--scenario", "paper")
    assert code == 1 and "unknown quad scenario" in err
    assert not (tmp_path / "x.mcap").exists()
    assert math.isfinite(read_setpoints(table).period_s)


@pytest.mark.parametrize("name", ["figure8", "lissajous", "csv"])
def test_quad_flies_a_named_or_csv_path(tmp_path: Path, capsys, name: str) -> None:  # noqa: ANN001
    from ilctool.sim.paths import make_path
    from ilctool.workflows.quad import path_source

    if name == "csv":
        th = 2 * math.pi * np.arange(40) / 40
        rows = np.column_stack((np.arange(40) * 0.1, 0.8 * np.cos(th), 0.5 * np.sin(th),
                                1.0 + 0.1 * np.sin(2 * th)))
        csv = tmp_path / "loop.csv"
        csv.write_text("t,x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in r)
                                                for r in rows) + "\n")
        name = str(csv)
    out = tmp_path / "p.mcap"
    code, text, err = run(capsys, "simulate", "--vehicle", "quad", "--path", name,
                          "-o", str(out), "--circles", "2")
    assert code == 0, err
    source = path_source(name)
    period = 4.0 if name.endswith(".csv") else make_path(name).period_for_speed(1.0)
    assert source.period_s == pytest.approx(period)
    assert f"2 laps of {period:.3f} s" in text
    with open_log(out) as log:
        ref = log.read("/cf1/cmd_full_state")
        meta = log.metadata()
    assert meta["ilctool.run"]["source"].startswith("path:")
    phase0 = float(meta["ilctool.path"]["phase0_s"])
    t = (ref.t_ns - ref.t_ns[0]) * 1e-9
    laps = t >= phase0 - 1e-9
    theta = 2 * math.pi * (t[laps] - phase0) / period
    p, v, a = source.path.state(theta, period)
    np.testing.assert_allclose(ref.values[laps, :3], p, atol=1e-9)
    np.testing.assert_allclose(ref.values[laps, 7:10], v, atol=1e-9)
    np.testing.assert_allclose(ref.values[laps, 13:16], a, atol=1e-9)


def test_unknown_path_is_a_one_line_error(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    code, _, err = run(capsys, "simulate", "--vehicle", "quad", "--path", "spiral", "-o",
                       str(tmp_path / "x.mcap"))
    assert code == 1 and "unknown path 'spiral'" in err and len(err.strip().splitlines()) == 1
