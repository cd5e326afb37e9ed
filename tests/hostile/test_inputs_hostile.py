"""Hostile input files: each class of the adversarial review becomes one line on stderr, exit 1.

Every case builds its file with a small generator here, runs the real command line in a child
process under a 1 GiB address-space cap and a 30 s bound (:func:`tests.hostile._run.run_capped`),
and checks that nothing was written.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.hostile._run import assert_one_line_error, run_capped

DEPTH = 100_000


def nested_json(depth: int = DEPTH) -> str:
    return "[" * depth + "]" * depth


def with_value(path: Path, key: str, literal: str) -> str:
    """The JSON text of ``path`` with the value of top-level ``key`` replaced by ``literal``."""
    doc = json.loads(path.read_text())
    doc[key] = "@@@"
    return json.dumps(doc).replace('"@@@"', literal)


def listing(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


@pytest.fixture
def work(tmp_path, valid_dir) -> Path:
    for name in ("model.json", "fit.json", "corr.json"):
        shutil.copy(valid_dir / name, tmp_path / name)
    return tmp_path


# ------------------------------------------------------------------------------------ JSON

@pytest.mark.parametrize("role", ["--fit", "--model", "--previous"])
def test_json_nested_1e5_deep(work, role):
    (work / "deep.json").write_text('{"format": "ilctool.fit/1", "x": ' + nested_json() + "}")
    args = {"--fit": "fit.json", "--model": "model.json", "--previous": None}
    args[role] = "deep.json"
    argv = ["update", "-o", "out.json"]
    for opt, value in args.items():
        if value is not None:
            argv += [opt, value]
    before = listing(work)
    proc = run_capped(argv, work)
    assert_one_line_error(proc, "deep.json", "nested")
    assert listing(work) == before


@pytest.mark.parametrize("literal, needle", [
    ("1" + "0" * 4000, "4001 digits"),      # int -> float overflow
    ("1" + "0" * 5000, "5001 digits"),      # beyond the int/str conversion limit
    ("1e400", "out of the range"),          # parses to inf
    ("-Infinity", "not allowed"),
])
@pytest.mark.parametrize("kind", ["fit", "model"])
def test_huge_numbers_as_omega(work, kind, literal, needle):
    (work / "bad.json").write_text(with_value(work / f"{kind}.json", "omega", literal))
    argv = ["update", "-o", "out.json", "--fit", "fit.json", "--model", "model.json"]
    argv[argv.index(f"{kind}.json")] = "bad.json"
    proc = run_capped(argv, work)
    assert_one_line_error(proc, "bad.json", needle)
    assert not (work / "out.json").exists()


def test_model_of_2000_states_is_refused_before_validation(work):
    n = 2000
    zeros = "[" + ",".join(["0"] * n) + "]"
    matrix = "[" + ",".join([zeros] * n) + "]"
    doc = json.loads((work / "model.json").read_text())
    for key in ("A", "K"):
        doc.pop(key, None)
    doc.update(states=[f"x{i}" for i in range(n)], A_cl="@A@",
               B=[[0.0] * len(doc["inputs"])] * n, C=[[0.0] * n] * len(doc["outputs"]))
    (work / "big.json").write_text(json.dumps(doc).replace('"@A@"', matrix))
    proc = run_capped(["update", "-o", "out.json", "--fit", "fit.json", "--model", "big.json"],
                      work)
    assert_one_line_error(proc, "big.json", "2000 states", "256")
    assert not (work / "out.json").exists()


def test_json_file_beyond_the_size_cap(work):
    from ilctool.io.safe_load import MAX_JSON_BYTES

    doc = json.loads((work / "fit.json").read_text())
    doc["source"]["pad"] = "x" * (MAX_JSON_BYTES + 10)
    (work / "huge.json").write_text(json.dumps(doc))
    proc = run_capped(["update", "-o", "out.json", "--fit", "huge.json", "--model",
                       "model.json"], work)
    assert_one_line_error(proc, "huge.json", "bytes")
    assert not (work / "out.json").exists()


# ------------------------------------------------------------------------------------ TOML

DEEP_TOML = {
    "array": "[measured]\ntopic = " + nested_json() + "\n",
    "inline-table": "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n",
    "dotted-key": "a" + ".a" * 20_000 + " = 1\n",
}


@pytest.mark.parametrize("shape", list(DEEP_TOML))
def test_topic_map_nested_deep(work, sim_log, shape):
    (work / "map.toml").write_text(DEEP_TOML[shape])
    proc = run_capped(["fit", sim_log, "--topics", "map.toml", "-o", "fit2.json"], work)
    assert_one_line_error(proc, "map.toml", "nested")
    assert not (work / "fit2.json").exists()


@pytest.mark.parametrize("shape", list(DEEP_TOML))
def test_scenario_nested_deep(work, shape):
    (work / "scen.toml").write_text(DEEP_TOML[shape])
    proc = run_capped(["simulate", "-o", "x.mcap", "--circles", "1", "--scenario", "scen.toml"],
                      work)
    assert_one_line_error(proc, "scen.toml", "nested")
    assert not (work / "x.mcap").exists()


@pytest.mark.parametrize("text, needle", [
    ("[pendulum]\nlength_m = 1e-300\n", "pendulum.length_m must be within"),
    ("[pendulum]\nlength_m = 1e300\n", "pendulum.length_m must be within"),
    ("[pendulum]\nlength_m = 1" + "0" * 4000 + "\n", "64-bit range"),
    ("[pendulum]\nlength_m = 1" + "0" * 5000 + "\n", "64-bit range"),
    ("[thrust]\ngain = 1e-300\n", "thrust.gain must be within"),
    ("[thrust]\ngain = inf\n", "must be finite"),
    ("[wind]\nvelocity_m_s = [1e308, 0, 0]\n", "wind.velocity_m_s must be within"),
    ("[wind]\ndrag_horizontal_1_s = 1e300\n", "wind.drag_horizontal_1_s must be within"),
    ("[mocap]\noffset_m = [0, 0, 1e300]\n", "mocap.offset_m must be within"),
    ("[rate_lag]\ntime_constant_s = 1e-300\n", "rate_lag.time_constant_s must be within"),
    ("[turbulence]\nstd_m_s2 = 1.0\ncorrelation_time_s = 1e-300\n",
     "turbulence.correlation_time_s must be within"),
    ("[noise]\nposition_m = nan\n", "must be finite"),
])
def test_degenerate_scenario_values(work, text, needle):
    (work / "scen.toml").write_text(text)
    proc = run_capped(["simulate", "-o", "x.mcap", "--circles", "1", "--scenario", "scen.toml"],
                      work)
    assert_one_line_error(proc, "scen.toml", needle)
    assert not (work / "x.mcap").exists()


def test_topic_version_suffix_of_5000_digits(work):
    from ilctool.io.signals import Recording, TopicData
    from ilctool.io.writers import write_log

    t = np.arange(50, dtype=np.int64) * 10_000_000 + 1_700_000_000_000_000_000
    pts = np.zeros((50, 3))
    huge = "/pos_v" + "9" * 5000
    write_log(work / "v.mcap", Recording([
        TopicData("/pos_v1", "geometry_msgs/msg/PointStamped", t, pts),
        TopicData(huge, "geometry_msgs/msg/PointStamped", t, pts),
        TopicData("/ref", "geometry_msgs/msg/PointStamped", t, pts),
    ]))
    (work / "map.toml").write_text("pendulum = false\niteration = false\n"
                                   '[measured]\ntopic = "/pos_v[0-9]*"\n'
                                   '[reference]\ntopic = "/ref"\n')
    proc = run_capped(["fit", "v.mcap", "--topics", "map.toml", "-o", "f.json"], work)
    assert_one_line_error(proc, "matches several topics")
    assert not (work / "f.json").exists()


# ------------------------------------------------------------------------------ file system

def test_learn_out_under_a_file(work):
    (work / "plain").write_text("keep")
    proc = run_capped(["learn", "--out", "plain/run", "--iterations", "0", "--no-noise-floor"],
                      work)
    assert_one_line_error(proc, "plain/run", "Not a directory")
    assert (work / "plain").read_text() == "keep"


def _read_only_dir(work: Path) -> Path | None:
    """A directory this process cannot create entries in, or None."""
    if os.geteuid() != 0:
        ro = work / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        return ro
    sysfs = Path("/sys")  # read-only for directory creation even for root in containers
    probe = sysfs / "ilctool-probe"
    try:
        probe.mkdir()
    except OSError:
        return sysfs
    probe.rmdir()
    return None


def test_learn_out_on_a_read_only_file_system(work):
    ro = _read_only_dir(work)
    if ro is None:
        pytest.skip("no read-only directory available")
    try:
        proc = run_capped(["learn", "--out", ro / "run", "--iterations", "0",
                           "--no-noise-floor"], work)
        assert_one_line_error(proc, "run", "cannot create the directory")
        assert not (ro / "run").exists()
    finally:
        if ro.parent == work:
            ro.chmod(0o755)


def test_full_disk_leaves_no_partial_output(work):
    proc = run_capped(["model", "-o", "m2.json"], work, fsize_bytes=1024)
    assert_one_line_error(proc, "m2.json", "cannot write")
    assert listing(work) == ["corr.json", "fit.json", "model.json"]  # no output, no scratch
