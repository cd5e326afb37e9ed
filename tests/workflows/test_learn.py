"""``ilctool learn``: the paper's convergence shape on the simulator, files and history."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ilctool.errors import OutputExistsError
from ilctool.io.files import load_document, read_corrections, read_fit
from ilctool.workflows.learn import LearnConfig, run_learning


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("learn") / "run"
    return run_learning(LearnConfig(), out)


def test_paper_convergence_shape(paper_run):
    peaks = [r.peak_horizontal for r in paper_run.records]
    heights = [r.peak_height for r in paper_run.records]
    assert len(peaks) == 11
    assert peaks[0] > 0.3, "the paper scenario starts with several decimetres of error"
    assert peaks[0] / peaks[-1] >= 5.0, peaks
    # most of the reduction happens in the first three iterations
    assert (peaks[0] - peaks[3]) > 0.5 * (peaks[0] - peaks[-1])
    assert heights[0] > 0.2 and heights[-1] < 0.035, heights
    floor = paper_run.noise_floor
    assert floor is not None and floor.peak_horizontal < peaks[-1]
    assert peaks[-1] < 4 * floor.peak_horizontal  # ends within a few times the noise floor


def test_predictions_track_measurements(paper_run):
    # the linear model predicts each update's effect: early iterations within 20 %
    for rec in paper_run.records[1:4]:
        assert rec.predicted_norm == pytest.approx(rec.measured_norm, rel=0.2)


def test_directory_contents_and_history(paper_run):
    d = paper_run.directory
    doc = load_document(d / "history.json", "history")
    assert [e["iteration"] for e in doc["iterations"]] == list(range(11))
    for e in doc["iterations"]:
        assert (d / e["log"]).exists() and (d / e["fit"]).exists()
        if e["corrections_next"]:
            corr = read_corrections(d / e["corrections_next"])
            assert corr.iteration == e["iteration"] + 1
            fit_sha = corr.provenance["fit"]["sha256"]
            from ilctool.io.files import sha256_file
            assert fit_sha == sha256_file(d / e["fit"])
    assert doc["noise_floor"]["fit"].startswith("noise_floor/")
    assert read_fit(d / doc["noise_floor"]["fit"]).order == 1


def test_refuses_non_empty_directory(paper_run):
    with pytest.raises(OutputExistsError, match="not empty"):
        run_learning(LearnConfig(iterations=1), paper_run.directory)


def test_force_reuses_a_directory(tmp_path):
    cfg = LearnConfig(iterations=0, noise_floor=False)
    first = run_learning(cfg, tmp_path / "r")
    again = run_learning(cfg, tmp_path / "r", force=True)  # replaces the log and the fit
    assert again.records[0].measured_norm == pytest.approx(first.records[0].measured_norm)


def test_cvxpy_unconstrained_agrees_with_pinv(tmp_path):
    a = run_learning(LearnConfig(iterations=2, noise_floor=False), tmp_path / "a")
    b = run_learning(LearnConfig(iterations=2, noise_floor=False, method="cvxpy"), tmp_path / "b")
    ca = read_corrections(tmp_path / "a" / "corr02.json")
    cb = read_corrections(tmp_path / "b" / "corr02.json")
    # default lambda 1e-6 against singular values of J down to 0.02: a 0.3 % ridge bias
    for name in ("r0", "r", "s"):
        np.testing.assert_allclose(getattr(cb, name), getattr(ca, name), rtol=5e-3, atol=1e-3)
    assert [r.peak_horizontal for r in b.records] == pytest.approx(
        [r.peak_horizontal for r in a.records], rel=1e-2)


def test_learn_cli_prints_table_and_floor(tmp_path):
    res = subprocess.run([sys.executable, "-m", "ilctool", "learn", "--out",
                          str(tmp_path / "r"), "--iterations", "2", "--method", "cvxpy",
                          "--bound", "a=1.0"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "peak xy" in res.stdout and "noise floor" in res.stdout
    assert any(line.startswith("floor") for line in res.stdout.splitlines())
    corr = json.loads((tmp_path / "r" / "corr02.json").read_text())
    theta = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    c = read_corrections(tmp_path / "r" / "corr02.json")
    assert np.max(np.abs(c.evaluate(theta)[:, 0])) <= 1.0 + 1e-6
    assert corr["method"] == "cvxpy"
    bad = subprocess.run([sys.executable, "-m", "ilctool", "learn", "--out", str(tmp_path / "x"),
                          "--scenario", "nope"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and "paper" in bad.stderr and "Traceback" not in bad.stderr


def test_in_memory_run_matches_the_files_and_writes_nothing(tmp_path, monkeypatch):
    cfg = LearnConfig(iterations=1, noise_floor=False, seed=4)
    on_disk = run_learning(cfg, tmp_path / "run")
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    mem = run_learning(cfg, None)
    assert list(work.iterdir()) == [] and mem.directory is None
    assert [r.log for r in mem.records] == [None, None]
    assert len(mem.fits) == 2 and len(mem.corrections) == 1
    for i, fit in enumerate(mem.fits):
        ref = read_fit(tmp_path / "run" / f"fit{i:02d}.json")
        assert fit.circles == ref.circles and fit.omega == pytest.approx(ref.omega, rel=1e-9)
        for got, want in ((fit.a0, ref.a0), (fit.a, ref.a), (fit.b, ref.b)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    corr = read_corrections(tmp_path / "run" / "corr01.json")
    np.testing.assert_allclose(mem.corrections[0].r, corr.r, rtol=0, atol=1e-7)
    np.testing.assert_allclose(mem.corrections[0].r0, corr.r0, rtol=0, atol=1e-7)
    assert [r.measured_norm for r in mem.records] == pytest.approx(
        [r.measured_norm for r in on_disk.records], rel=1e-7)


def test_public_load_reads_the_run_files(paper_run):
    from ilctool import ClosedLoopModel, Corrections, FourierFit, load

    d = paper_run.directory
    history = load(d / "history.json")
    assert history["format"] == "ilctool.history/1" and len(history["iterations"]) == 11
    assert isinstance(load(d / "model.json"), ClosedLoopModel)
    assert isinstance(load(d / "fit00.json"), FourierFit)
    assert isinstance(load(d / "corr01.json"), Corrections)
