"""``ilctool inspect --path periodic|auto``: the periodic path of a log (period, on-path
interval, laps, what was excluded) or why there is none."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ilctool.cli.main import main

_REPO = Path(__file__).resolve().parents[2]
DATA = next((d for d in (_REPO / ".." / "shared" / "data" / "nanobench",
                         _REPO / ".." / ".." / "shared" / "data" / "nanobench") if d.is_dir()),
            _REPO / ".." / "shared" / "data" / "nanobench")


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    return int(exc.value.code or 0), out, err


def test_the_nanobench_figure_eight(capsys: pytest.CaptureFixture[str]) -> None:
    log = str(DATA / "B3_figure8_fast_rep2.csv")
    code, out, err = run(["inspect", log, "--preset", "nanobench", "--path", "periodic"], capsys)
    assert code == 0, err
    # the period of tests/test_nanobench_periodic.py (7.38139 s independently), 4 laps
    assert "periodic:  T 7.38" in out
    assert "laps:      4 complete (0: 5.43..12.81" in out
    assert "excluded:  0.000..5.430 s before the path (take-off, approach)" in out
    assert "of an incomplete last lap" in out and "after it (exit, landing)" in out
    assert "(a periodic path: ilctool fit fits it)" in out
    code, out, _ = run(["inspect", log, "--preset", "nanobench", "--path", "auto", "--json"],
                       capsys)
    doc = json.loads(out)
    per = doc["periodic"]
    assert per["laps"] == 4 and per["period_s"] == pytest.approx(7.3814, rel=2e-3)
    assert len(per["laps_s"]) == 4 and per["excluded_s"][0][0] == 0.0
    # the default (auto) describes it too; --path circle does not look for it
    code, out, _ = run(["inspect", log, "--preset", "nanobench"], capsys)
    assert code == 0 and "periodic:  T 7.38" in out
    code, out, _ = run(["inspect", log, "--preset", "nanobench", "--path", "circle"], capsys)
    assert code == 0 and "periodic:" not in out


def test_a_climbing_helix_says_why(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(0.0, 30.0, 0.01)
    th = 2 * np.pi * t / 5.0
    ref = np.column_stack([0.5 * np.sin(th), 0.25 * np.sin(2 * th), 1.0 + 0.31 * t / 5.0])
    cols: dict[str, np.ndarray] = {"t_s": t}
    for topic in ("/vehicle/pose", "/vehicle/reference"):
        for i, ax in enumerate("xyz"):
            cols[f"{topic}.{ax}"] = ref[:, i]
    log = tmp_path / "helix.csv"
    pd.DataFrame(cols).to_csv(log, index=False)
    code, out, err = run(["inspect", str(log), "--path", "periodic"], capsys)
    assert code == 0, err
    line = next(x for x in out.splitlines() if x.startswith("periodic:"))
    assert "no periodic reference:" in line and "drifts 0.3" in line and "per lap in z" in line
    code, _, err = run(["inspect", str(log), "--path", "spiral"], capsys)
    assert code == 2 and "Invalid value for '--path': 'spiral' is not one of 'auto', 'circle', " \
                         "'periodic'" in err


def test_iterations_count_laps_of_the_periodic_path(capsys: pytest.CaptureFixture[str]) -> None:
    # the NanoBench figure-eight: its one iteration holds the 4 complete laps, named as laps
    log = str(DATA / "B3_figure8_fast_rep2.csv")
    code, out, err = run(["inspect", log, "--preset", "nanobench", "--path", "periodic"], capsys)
    assert code == 0, err
    lines = out.splitlines()
    tail = lines[lines.index("iterations:"):]
    assert tail == ["iterations:", "       none: 0.000..42.259 s, laps 0..3 (4)",
                    "           (none: the log records no iteration number)"]
    assert "None" not in out and "unknown" not in out
    code, out, _ = run(["inspect", log, "--preset", "nanobench", "--path", "periodic", "--json"],
                       capsys)
    its = json.loads(out)["periodic"]["iterations"]
    assert its == [{"iteration": None, "start_s": None, "end_s": None, "laps": [0, 1, 2, 3]}]


@pytest.mark.parametrize("path", ["figure8", "lissajous"])
def test_a_simulated_periodic_flight_lists_laps_not_circles(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], path: str) -> None:
    from ilctool.workflows.quad import fly_quad, path_source, quad_config

    log = tmp_path / f"{path}.mcap"
    src = path_source(path)
    fly_quad(quad_config(src, laps=3.5, scenario="none", iteration=2), log)
    code, out, err = run(["inspect", str(log), "--path", "auto"], capsys)
    assert code == 0, err
    lines = out.splitlines()
    tail = lines[lines.index("iterations:"):]
    assert len(tail) == 2 and tail[1].startswith("          2: 0.000..")
    assert "circle" not in tail[1]
    # laps the periodic path counts: those of its "laps:" line
    laps_line = next(x for x in lines if x.startswith("laps:") and "complete (" in x)
    n = int(laps_line.split()[1])
    assert n >= 2 and tail[1].endswith(f"laps 0..{n - 1} ({n})")
    code, out, _ = run(["inspect", str(log), "--path", "auto", "--json"], capsys)
    doc = json.loads(out)["periodic"]
    assert [it["laps"] for it in doc["iterations"]] == [list(range(n))]
    assert doc["iterations"][0]["iteration"] == 2
    # --path circle does not take the periodic path for a circle (a figure-eight's lobe
    # is near one for half a round): no iterations of circles, a refusal that names the path
    code, out, _ = run(["inspect", str(log), "--path", "circle"], capsys)
    lines = out.splitlines()
    assert "iterations:" not in lines
    assert "no circular reference" in out
    if path == "figure8":  # the lobe's arc: refused for the path it travels off it
        assert re.search(r"near a circle \(R [0-9.]+ m\) for only 0\.\d+ round\(s\) .*"
                         r"travels [0-9.]+ m off it", out), out
