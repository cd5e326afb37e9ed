"""Real flights need no lap flags: ``--preset nanobench`` carries ``--settle 0 --circles all
--settle-time 2`` (its map's ``[defaults]``), an option on the command line still wins, and a
short log read without such a map says in one line how many laps it has and which flags work.

Every command is run twice, once with ``--preset`` alone and once with the flags the preset
stands for spelled out; the outputs must be the same file content (minus nothing: same
provenance, same numbers).
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
_CANDIDATES = [ROOT / ".." / "shared" / "data" / "nanobench",
               ROOT / ".." / ".." / "shared" / "data" / "nanobench"]
SHARED = next((p for p in _CANDIDATES if p.is_dir()), _CANDIDATES[0])
VENDORED = ROOT / "tests" / "data" / "nanobench"
MAP = ROOT / "ilctool" / "io" / "maps" / "nanobench.toml"
#: what --preset nanobench stands for
EXPLICIT = ["--settle", "0", "--circles", "all", "--settle-time", "2"]
EXPLICIT_STACK = EXPLICIT


def cli(argv: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``ilctool ARGV`` in process: (exit code, stdout, stderr)."""
    try:
        main([str(a) for a in argv])
    except SystemExit as exc:
        code = int(exc.code or 0)
    else:
        code = 0
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.fail(f"NanoBench data missing: {SHARED} (see the repository README)")
    return SHARED


@pytest.fixture()
def bare_map(tmp_path: Path) -> Path:
    """The shipped NanoBench map without its [defaults]: a log read with built-in defaults."""
    text = MAP.read_text()
    out = tmp_path / "bare.toml"
    out.write_text(text[:text.index("[defaults]")])
    from ilctool.io.topics import LapDefaults, load_topic_map

    assert load_topic_map(out).defaults == LapDefaults()
    return out


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.parametrize("flight, laps", [("B2_circle_fast_rep3", 4), ("B2_circle_slow_rep2", 2)])
def test_fit_with_the_preset_alone_leaves_out_the_entry_lap(shared, tmp_path, capsys, flight,
                                                            laps):
    """Every lap but the first, whose first 2 s are the step from the hover onto the circle
    (its peak error is the 1 m step); --settle-time 0 keeps it."""
    log = shared / f"{flight}.csv"
    a, b, c = tmp_path / "preset.json", tmp_path / "explicit.json", tmp_path / "all.json"
    code, out, err = cli(["fit", log, "--preset", "nanobench", "-o", a], capsys)
    assert code == 0, err
    assert f"circles {list(range(1, laps))}" in out
    assert cli(["fit", log, "--preset", "nanobench", *EXPLICIT, "-o", b], capsys)[0] == 0
    da, db = _json(a), _json(b)
    assert da["circles"] == {"count": laps - 1, "indices": list(range(1, laps))}
    assert da == db and da["source"]["settle_time_s"] == 2.0
    assert cli(["fit", log, "--preset", "nanobench", "--settle-time", "0", "-o", c],
               capsys)[0] == 0
    dc = _json(c)
    assert dc["circles"]["indices"] == list(range(laps))
    assert dc["peak_horizontal"] > 0.9 > da["peak_horizontal"]


def test_fit_periodic_figure_eight_with_the_preset_alone(shared, tmp_path, capsys):
    log = shared / "B3_figure8_fast_rep2.csv"
    a, b = tmp_path / "preset.json", tmp_path / "explicit.json"
    base = ["fit", log, "--preset", "nanobench", "--path", "periodic", "--frame", "inertial"]
    code, _, err = cli([*base, "-o", a], capsys)
    assert code == 0, err
    assert cli([*base, *EXPLICIT, "-o", b], capsys)[0] == 0
    assert _json(a)["circles"]["indices"] == [1, 2, 3]  # the 4 laps but the entry one
    assert _json(a) == _json(b)


def test_identify_predict_update_with_the_preset_alone(tmp_path, capsys):
    logs = [VENDORED / f"B2_circle_fast_rep{r}.csv.gz" for r in (1, 2)]
    held = VENDORED / "B2_circle_fast_rep3.csv.gz"
    read = ["--preset", "nanobench", "--frame", "inertial"]
    models = {}
    for label, extra in (("preset", []), ("explicit", EXPLICIT_STACK)):
        m = tmp_path / f"model_{label}.json"
        code, out, err = cli(["identify", "--method", "reference", *logs, *read, *extra,
                              "-o", m], capsys)
        assert code == 0, err
        models[label] = _json(m)
    assert models["preset"] == models["explicit"]
    # the entry transient is left out by default: --settle-time 0 identifies something else
    m0 = tmp_path / "model_t0.json"
    assert cli(["identify", "--method", "reference", *logs, *read, "--settle-time", "0",
                "-o", m0], capsys)[0] == 0
    assert _json(m0)["harmonic"]["J"] != models["preset"]["harmonic"]["J"]

    model = tmp_path / "model_preset.json"
    printed = {}
    for label, extra in (("preset", []), ("explicit", EXPLICIT_STACK)):
        code, out, err = cli(["predict", "--model", model, held, "--preset", "nanobench",
                              *extra], capsys)
        assert code == 0, err
        printed[label] = out
    assert printed["preset"] == printed["explicit"] and "measured" in printed["preset"]

    corr = {}
    for label, extra in (("preset", []), ("explicit", EXPLICIT_STACK)):
        c = tmp_path / f"corr_{label}.json"
        code, out, err = cli(["update", held, "--model", model, *read, *extra, "--gamma", "1",
                              "-o", c], capsys)
        assert code == 0, err
        assert "over laps [0, 1, 2, 3]" in out
        corr[label] = _json(c)
    assert corr["preset"] == corr["explicit"]


def test_explicit_options_win_over_the_preset(shared, tmp_path, capsys):
    log = shared / "B2_circle_fast_rep3.csv"
    out = tmp_path / "fit.json"
    code, _, err = cli(["fit", log, "--preset", "nanobench", "--settle", "1", "--circles", "1",
                        "-o", out], capsys)
    assert code == 0, err
    assert _json(out)["circles"] == {"count": 1, "indices": [3]}
    out2 = tmp_path / "fit2.json"
    code, _, err = cli(["fit", log, "--preset", "nanobench", "--settle", "2", "-o", out2],
                       capsys)
    assert code == 0, err
    assert _json(out2)["circles"]["indices"] == [2, 3]  # settle given, circles the preset's
    # a laps count the flight cannot give is refused, not silently shortened
    code, _, err = cli(["fit", log, "--preset", "nanobench", "--circles", "5", "-o",
                        tmp_path / "x.json"], capsys)
    assert code == 1 and "the flight has 4 complete circle(s)" in err


def test_a_topics_map_carries_its_own_defaults(shared, tmp_path, capsys):
    mine = tmp_path / "mine.toml"
    text = MAP.read_text()
    mine.write_text(text[:text.index("[defaults]")] + "[defaults]\nsettle = 1\n")
    assert "circles" not in mine.read_text().split("[defaults]")[1]
    out = tmp_path / "fit.json"
    code, _, err = cli(["fit", shared / "B2_circle_fast_rep3.csv", "--topics", mine,
                        "-o", out], capsys)
    # settle from the map (1), circles the built-in 3: laps 1, 2, 3
    assert code == 0, err
    assert _json(out)["circles"]["indices"] == [1, 2, 3]


def test_short_log_without_a_preset_names_its_laps_and_working_flags(tmp_path, capsys,
                                                                     bare_map):
    log = tmp_path / "slow.csv"
    with gzip.open(VENDORED / "B2_circle_slow_rep2.csv.gz", "rb") as src, open(log, "wb") as dst:
        shutil.copyfileobj(src, dst)
    out = tmp_path / "fit.json"
    code, _, err = cli(["fit", log, "--topics", bare_map, "-o", out], capsys)
    assert code == 1 and not out.exists()
    assert err.count("\n") == 1
    assert err.startswith("error: slow.csv: only 0 complete circle(s) after skipping 2")
    assert "the flight has 2 complete circle(s): use --settle 0 --circles 2, or --settle 1 " \
           "--circles 1, or --settle 0 --circles all" in err
    # every way the message names works
    for flags in (["--settle", "0", "--circles", "2"], ["--settle", "1", "--circles", "1"],
                  EXPLICIT):
        code, _, err = cli(["fit", log, "--topics", bare_map, *flags, "-o", out, "--force"],
                           capsys)
        assert code == 0, (flags, err)
    model = tmp_path / "model.json"
    code, _, err = cli(["identify", "--method", "reference", log, "--topics", bare_map,
                        "-o", model], capsys)
    assert code == 1 and not model.exists() and err.count("\n") == 1
    assert err.startswith("error: slow.csv: only 0 complete lap(s) of the 12.56 s path after "
                          "skipping 2 settling lap(s); asked for 3; the flight has 2 complete "
                          "lap(s): use --settle 0 --circles 2")
    assert "--settle 0 --circles all" in err
    code, _, err = cli(["identify", "--method", "reference", log, "--topics", bare_map,
                        *EXPLICIT, "-o", model], capsys)
    assert code == 0, err
    # three laps asked of a two-lap flight: refused, not silently two
    code, _, err = cli(["identify", "--method", "reference", log, "--topics", bare_map,
                        "--settle", "0", "--circles", "3", "-o", tmp_path / "m3.json"], capsys)
    assert code == 1 and "asked for 3; the flight has 2 complete lap(s)" in err


@pytest.mark.parametrize("command, option, shown", [
    ("fit", "--settle", "2, or 0 with --preset nanobench"),
    ("fit", "--settle-time", "0, or 2 with --preset nanobench"),
    ("fit", "--circles", "3, or all with --preset nanobench"),
    ("identify", "--settle-time", "0, or 2 with --preset nanobench"),
    ("predict", "--settle", "2, or 0 with --preset nanobench"),
    ("update", "--settle-time", "0, or 2 with --preset nanobench"),
])
def test_help_says_the_default_and_where_it_comes_from(capsys, command, option, shown):
    code, out, _ = cli([command, "--help"], capsys)
    assert code == 0
    lines = out.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith(f"  {option} "))
    end = next((i for i in range(first + 1, len(lines)) if lines[i].startswith("  -")),
               len(lines))
    block = " ".join(" ".join(lines[first:end]).split())
    assert shown in block and "a --topics map's [defaults]" in block


def test_the_shipped_map_and_its_defaults_agree_with_the_data_readme():
    from ilctool.io.topics import preset

    d = preset("nanobench").defaults
    assert (d.settle, d.circles, d.settle_time_s) == (0, "all", 2.0)
    assert d.describe() == "--settle 0 --circles all --settle-time 2"
    assert np.isclose(d.settle_time_s, 2.0)
