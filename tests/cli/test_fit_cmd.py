"""``ilctool fit``: success, the printed table, and every bad input as one line + exit 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.io.files import read_fit
from ilctool.io.signals import Recording, TopicData
from tests.ingest_helpers import synthetic_log, write_any

PX4_SAMPLE = Path(__file__).resolve().parent.parent / "data" / "px4" / "sample_px4_events.ulg"


def run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.fixture(scope="module")
def log():
    return synthetic_log(n_circles=8.3, lead_in_s=1.0, seed=21, noise_m=0.002)


@pytest.fixture(scope="module")
def logs(log, tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    return {fmt: write_any(d / "flight", log.recording, fmt) for fmt in ("mcap", "csv")}


def test_help_has_examples(capsys):
    code, out, _ = run(["fit", "--help"], capsys)
    assert code == 0 and "Examples:" in out and "ilctool fit flight.mcap -o fit.json" in out
    for opt in ("--order", "--circles", "--settle", "--window", "--iteration", "--preset",
                "--topics", "--outputs", "--max-gap", "--force"):
        assert opt in out


def test_fit_writes_file_and_prints_table(logs, log, tmp_path, capsys):
    out_path = tmp_path / "fit.json"
    code, out, err = run(["fit", str(logs["mcap"]), "-o", str(out_path), "--order", "2",
                          "--outputs", "u,v,w,q"], capsys)
    assert code == 0, err
    fit = read_fit(out_path)
    assert fit.order == 2 and fit.outputs == ("u", "v", "w", "q")
    assert fit.circles == (5, 6, 7) and fit.omega == pytest.approx(log.omega)
    assert "||C a_k||" in out and "||C a0||" in out and "peak horizontal error [m]" in out
    line0 = next(ln for ln in out.splitlines() if "(||C a0||)" in ln)
    assert float(line0.split()[1]) == pytest.approx(np.linalg.norm(fit.a0[:3]), abs=1e-6)
    line1 = next(ln for ln in out.splitlines() if ln.strip().startswith("k=1"))
    assert float(line1.split()[1]) == pytest.approx(np.linalg.norm(fit.a[0, :3]), abs=1e-6)
    assert float(line1.split()[2]) == pytest.approx(np.linalg.norm(fit.b[0, :3]), abs=1e-6)
    assert f"{fit.peak_horizontal:.4f}" in out
    assert err == ""
    # existing output: refused without --force, replaced with it
    code, _, err = run(["fit", str(logs["csv"]), "-o", str(out_path)], capsys)
    assert code == 1 and "already exists" in err and "--force" in err
    code, _, err = run(["-vv", "fit", str(logs["csv"]), "-o", str(out_path), "--force"], capsys)
    assert code == 0 and read_fit(out_path).order == 1
    assert "reading measured topic /vehicle/pose" in err  # the reading steps at -vv


def test_fit_window_iteration_and_topics_file(logs, log, tmp_path, capsys):
    P = log.period_s
    out_path = tmp_path / "w.json"
    code, _, err = run(["fit", str(logs["csv"]), "-o", str(out_path), "--window",
                        f"{1.0 + 1.9 * P}:{1.0 + 5.1 * P}"], capsys)
    assert code == 0, err
    assert read_fit(out_path).circles == (2, 3, 4)
    toml = tmp_path / "map.toml"
    toml.write_text('iteration = false\n[measured]\ntopic = "/vehicle/pose"\n'
                    'fields = ["x", "y", "z"]\n')
    out2 = tmp_path / "t.json"
    code, _, err = run(["fit", str(logs["csv"]), "-o", str(out2), "--topics", str(toml)],
                       capsys)
    assert code == 0, err
    assert "iteration" not in read_fit(out2).source["topics"]
    code, _, err = run(["fit", str(logs["csv"]), "-o", str(out2), "--topics", str(toml),
                        "--iteration", "0", "--force"], capsys)
    assert code == 1 and "flight.csv: iteration 0 is not in the log: it records no iteration" \
        in err


def _bad_logs(log, d: Path) -> dict[str, Path]:
    rec = log.recording
    pose = rec.topic("/vehicle/pose")

    def with_pose(**kw):
        topics = [TopicData(t.topic, t.msgtype, kw.get("log", t.log_time_ns),
                            kw.get("values", t.values), header_stamp_ns=kw.get("hdr"))
                  if t.topic == "/vehicle/pose" else t for t in rec.topics]
        return Recording(topics, rec.metadata)

    vals = pose.values.copy()
    vals[-100, 2] = np.nan
    hdr_dup = pose.log_time_ns.copy()
    hdr_dup[-300] = hdr_dup[-301]
    hdr_back = pose.log_time_ns.copy()
    hdr_back[-300] -= 40_000_000
    t = pose.log_time_ns
    keep = (t < t[-1] - 2 * 10**9) | (t > t[-1] - 1_500_000_000)
    out = {
        "nan": write_any(d / "nan", with_pose(values=vals), "csv"),
        "dup": write_any(d / "dup", with_pose(hdr=hdr_dup), "mcap"),
        "back": write_any(d / "back", with_pose(hdr=hdr_back), "mcap"),
        "gap": write_any(d / "gap", with_pose(log=t[keep], values=pose.values[keep]), "csv"),
    }
    good = write_any(d / "good", rec, "mcap")
    data = good.read_bytes()
    (d / "trunc.mcap").write_bytes(data[: len(data) // 3])
    out["trunc"] = d / "trunc.mcap"
    (d / "empty.mcap").write_bytes(b"")
    out["empty"] = d / "empty.mcap"
    (d / "foreign.mcap").write_bytes(b"PK\x03\x04 a zip file, not a log" * 20)
    out["foreign"] = d / "foreign.mcap"
    (d / "nobag").mkdir()
    out["nobag"] = d / "nobag"
    out["good"] = good
    return out


@pytest.fixture(scope="module")
def bad(log, tmp_path_factory):
    return _bad_logs(log, tmp_path_factory.mktemp("bad"))


@pytest.mark.parametrize("case, extra, message", [
    ("nan", [], "nan.csv: measured topic /vehicle/pose: 1 sample(s) with NaN"),
    ("dup", [], "dup.mcap: measured topic /vehicle/pose: 1 duplicated stamp(s)"),
    ("back", [], "back.mcap: measured topic /vehicle/pose: 1 backwards stamp(s)"),
    ("gap", [], "gap.csv: measured topic /vehicle/pose: gap of 0.50"),
    ("trunc", [], "trunc.mcap"),
    ("empty", [], "empty.mcap: empty file"),
    ("foreign", [], "foreign.mcap: not a"),
    ("nobag", [], "nobag: a directory without metadata.yaml is not a rosbag2 bag"),
    ("good", ["--circles", "20"], "good.mcap: only 6 complete circle(s) of iteration 0 after "
                                    "skipping 2 settling circle(s) (8 complete of iteration 0); "
                                    "asked for 20"),
    ("good", ["--preset", "mavros"], "good.mcap: no measured topic '/mavros/local_position/pose'"
                                     " (preset mavros); topics present: /ilc/iteration"),
    ("good", ["--iteration", "9"], "good.mcap: iteration 9 is not in the log; iterations "
                                   "present: 0"),
    ("good", ["--window", "5"], "--window must be T0:T1 in seconds, got '5'"),
    ("good", ["--window", "9:3"], "--window T0:T1 needs finite T1 > T0"),
    ("good", ["--window", "0:0.5"], "good.mcap: no complete circle inside the window"),
    ("good", ["--outputs", "u,x"], "--outputs must be distinct names from u,v,w,p,q"),
    ("good", ["--max-gap", "-1"], "--max-gap must be a positive number"),
    ("good", ["--order", "200"], "good.mcap: circle 5: 303 samples cannot determine 401"),
    ("good", ["--max-gap", "0.001"], "good.mcap: "),
])
def test_bad_input_one_line_exit_1_no_output(bad, tmp_path, capsys, case, extra, message):
    out_path = tmp_path / "fit.json"
    code, out, err = run(["-q", "fit", str(bad[case]), "-o", str(out_path), *extra], capsys)
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and message in lines[0], lines[0]
    assert "Traceback" not in err and out == ""
    assert not out_path.exists()
    assert not list(tmp_path.iterdir())  # no temporary leftovers either


def test_px4_hover_refused(tmp_path, capsys):
    out_path = tmp_path / "fit.json"
    code, _, err = run(["fit", str(PX4_SAMPLE), "-o", str(out_path)], capsys)
    assert code == 1 and not out_path.exists()
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    # --path auto (the default): neither a circle nor a periodic path, both reasons given
    assert len(errors) == 1
    assert errors[0].startswith("error: sample_px4_events.ulg: no circular reference: reference "
                                "topic trajectory_setpoint: circle radius 0.02 m is below 0.05 m "
                                "(hover?); no periodic reference: ")
    assert "Traceback" not in err


def test_bad_topics_file(logs, tmp_path, capsys):
    toml = tmp_path / "bad.toml"
    toml.write_text("[measured\n")
    code, _, err = run(["-q", "fit", str(logs["csv"]), "-o", str(tmp_path / "f.json"),
                        "--topics", str(toml)], capsys)
    assert code == 1 and err.startswith("error: bad.toml: not valid TOML")
    assert not (tmp_path / "f.json").exists()
