"""Noise-aware learning end to end: ``--gamma auto``, the monitor, rollback, the floor.

The simulated part is a short version of ``benchmarks/bench_learning_laws.py`` (two seeds):
on the bundled rig with the model identified at its operating point, ``--gamma auto`` against
gamma = 1 and the oracle; a rig change; a wrong model. The command-line part checks the files.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import FourierFit
from ilctool.io import files
from ilctool.rig.parameters import RigParameters
from ilctool.sim.disturbances import ThrustGain
from ilctool.sim.rig.run import controller_model
from ilctool.sim.scenarios import load_scenario
from ilctool.workflows.law_study import (
    fly,
    fly_quad_once,
    identified_model,
    learn,
    matched_model,
    oracle_corrections,
    phase_error,
    quad_model,
)
from ilctool.workflows.monitored import monitored_update
from tests.core.conftest import random_model

SEEDS = (0, 100)


@pytest.fixture(scope="module")
def rig():
    paper = load_scenario("paper")
    model = controller_model(RigParameters())
    oracle = oracle_corrections(model, paper)
    return paper, model, oracle, matched_model(model, paper, oracle)


def test_in_memory_fit_is_the_fit_of_the_log(tmp_path):
    """The benchmark's fit equals ``ilctool fit`` of the same flight written as a log."""
    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate
    from ilctool.workflows.fit import fit_log

    res = simulate(SimConfig(scenario="paper", circles=5, seed=7))
    write_log(tmp_path / "a.mcap", to_recording(res), "mcap")
    logged = fit_log(tmp_path / "a.mcap", order=1, circles=3, settle=2)
    mem = fly(load_scenario("paper"), None, 7).fit
    for name in ("a0", "a", "b", "a0_se", "a_se", "b_se"):
        np.testing.assert_allclose(getattr(mem, name), getattr(logged, name), atol=1e-9)


def _ratios(model, paper, oracle, laws):
    """Per law (name -> ``learn`` keywords), over SEEDS and iterations 3-10: the repeatable
    and peak error as multiples of the oracle's, and the mean repeatable error of iteration 1
    (m)."""
    orc = [[fly(paper, oracle, s + i) for i in range(3, 11)] for s in SEEDS]
    rep_o = np.mean([[f.repeatable for f in row] for row in orc])
    peak_o = np.mean([[f.peak for f in row] for row in orc])
    rep, peak, first = {}, {}, {}
    for name, kw in laws.items():
        runs = [learn(model, lambda i: paper, s, 10, **kw) for s in SEEDS]
        assert all(r.crashed_at is None for r in runs), name
        rep[name] = np.mean([r.rep()[3:] for r in runs]) / rep_o
        peak[name] = np.mean([r.peaks()[3:] for r in runs]) / peak_o
        first[name] = np.mean([r.rep()[1] for r in runs])
    print(rep, peak)
    return rep, peak, first


def test_auto_beats_every_fixed_gamma_and_meets_the_peak_floor(rig):
    paper, _, oracle, matched = rig
    rep, peak, first = _ratios(matched, paper, oracle, {
        "auto": {"law": "kalman"}, "g1": {"gamma": 1.0}, "g0.5": {"gamma": 0.5}})
    # measured (6 seeds, benchmark): auto 1.12, gamma 1 1.28, gamma 0.5 1.49 of the oracle
    assert rep["auto"] < rep["g1"] < rep["g0.5"]
    assert rep["auto"] < 1.3
    assert peak["auto"] <= 1.1
    assert first["auto"] == pytest.approx(first["g1"], rel=1e-9)  # the first step is gamma 1's


def test_auto_learns_the_error_of_the_13_state_model(rig):
    """The model ``ilctool model`` gives is 25-50 % off the nonlinear rig's operating point;
    learning its error from the flights takes about a third of gamma = 1's excess away
    (benchmark, 6 seeds: auto 1.42x the oracle, the model as given 1.64x, gamma 1 1.95x)."""
    paper, model, oracle, _ = rig
    rep, peak, _ = _ratios(model, paper, oracle, {
        "auto": {"law": "kalman"}, "as given": {"law": "kalman", "learn_model": False},
        "g1": {"gamma": 1.0}})
    # seeds 0 and 100: auto 1.54x / 1.19x, as given 1.72x / 1.22x, gamma 1 2.22x / 1.41x
    assert rep["auto"] < 0.92 * rep["as given"] and rep["as given"] < rep["g1"]
    assert peak["auto"] < peak["as given"] < peak["g1"]
    assert rep["auto"] < 1.65
    assert peak["auto"] < 1.25


def test_auto_with_an_identified_model_and_its_standard_errors(rig):
    """The user's way out of the 13-state model's transient: a model identified about the
    corrections of three iterations (``ilctool identify``'s perturbation flights, with noise),
    whose entries carry standard errors that the Kalman law counts. Benchmark, 6 seeds: auto
    1.14x the oracle (peak 1.01x), gamma 1 1.22x."""
    paper, model, oracle, _ = rig
    identified = identified_model(model, paper)
    assert identified.J_se is not None and identified.J0_se is not None
    assert float(np.max(identified.J_se)) > 0.0
    rep, peak, first = _ratios(identified, paper, oracle, {
        "auto": {"law": "kalman"}, "g1": {"gamma": 1.0}})
    # seeds 0 and 100: auto 1.20x / 1.04x, gamma 1 1.33x / 1.04x
    assert rep["auto"] < rep["g1"]
    assert rep["auto"] < 1.25
    assert peak["auto"] <= 1.1
    assert first["auto"] == pytest.approx(first["g1"], rel=1e-9)


def test_rig_change_is_caught_and_followed(rig):
    paper, _, _, matched = rig
    changed = replace(paper, thrust=ThrustGain(gain=paper.thrust.gain * 0.9))
    oracle2 = oracle_corrections(matched, changed)
    for seed in SEEDS[:1]:
        run = learn(matched, lambda i: changed if i >= 5 else paper, seed, 8, law="kalman")
        assert run.verdicts[5] == "diverged"
        ref = np.array([fly(changed, oracle2, seed + i).repeatable for i in range(9)])
        assert min(run.rep()[6:9] / ref[6:9]) <= 1.5      # re-converged within 3 iterations


def test_wrong_model_is_rolled_back_and_never_worse_than_the_best(rig):
    paper, _, _, matched = rig
    wrong = phase_error(matched, 70.0)
    for seed in SEEDS:
        run = learn(wrong, lambda i: paper, seed, 6, law="kalman", on_divergence="rollback")
        assert run.crashed_at is None
        rep = run.rep()
        rollbacks = [i for i, a in enumerate(run.actions) if a == "rollback"]
        assert rollbacks, run.verdicts
        for i in rollbacks:   # what a rollback writes flies no worse than the best so far
            assert rep[i + 1] <= 1.2 * rep[: i + 1].min()
        assert rep[-1] <= rep[: rollbacks[0] + 1].min()


def test_quad_auto_beats_gamma_one():
    """The bundled quad (default scenario, its linear model): --gamma auto ends nearer the
    oracle than gamma = 1 (benchmark, 6 seeds: 1.11x against 1.49x; peak 1.02x)."""
    from ilctool.sim.quad.scenarios import load_quad_scenario

    scen = load_quad_scenario("default")
    clean = replace(scen, noise=type(scen.noise)(), turbulence=type(scen.turbulence)())
    model = quad_model(scen)
    oracle = None
    for _ in range(6):
        oracle = monitored_update(fly_quad_once(clean, oracle, 0).fit, model, oracle,
                                  settings=LawSettings(gamma=1.0)).corrections
    ref = [fly_quad_once(scen, oracle, i) for i in range(3, 11)]
    rep, peak = {}, {}
    for law in ("kalman", "fixed"):
        corr, flights = None, []
        for i in range(11):
            f = fly_quad_once(scen, corr, i)
            flights.append(f)
            corr = monitored_update(f.fit, model, corr, settings=LawSettings(law=law,
                                                                             gamma=1.0)).corrections
        rep[law] = np.mean([f.repeatable for f in flights[3:]])
        peak[law] = np.mean([f.peak for f in flights[3:]])
    ref_rep, ref_peak = np.mean([f.repeatable for f in ref]), np.mean([f.peak for f in ref])
    print({k: v / ref_rep for k, v in rep.items()}, {k: v / ref_peak for k, v in peak.items()})
    assert rep["kalman"] < rep["fixed"]
    assert rep["kalman"] < 1.35 * ref_rep
    assert peak["kalman"] <= 1.15 * ref_peak   # one seed here; 6 seeds: 1.02


# ------------------------------------------------------------------------ command line, files

@pytest.fixture
def run_cli(capsys):
    """``ilctool ARGS`` in this process (the console script's entry point, exit code kept)."""
    from ilctool.cli.main import main

    def run(*args: str) -> SimpleNamespace:
        capsys.readouterr()
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = int(exc.code or 0)
        out = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)

    return run


def _fit(model, a0, a, b, se=0.002) -> FourierFit:
    p = model.n_outputs
    return FourierFit(order=1, omega=model.omega, outputs=model.outputs, a0=a0, a=[a], b=[b],
                      a0_se=np.full(p, se), a_se=np.full((1, p), se), b_se=np.full((1, p), se),
                      peak_horizontal=0.1)


def _predicted_fit(model, corr_path: Path) -> FourierFit:
    pred = files.read_corrections(corr_path).predicted
    return _fit(model, np.asarray(pred["a0"]) + 1e-4, np.asarray(pred["a"][0]),
                np.asarray(pred["b"][0]))


@pytest.fixture
def chain(tmp_path, run_cli):
    """corr1 from fit0; corr2 from a flight as predicted; fit2: the error grew 3x."""
    d = tmp_path
    model = random_model(np.random.default_rng(5), 5, 2, 3, omega=4.1)
    files.write_model(d / "model.json", model)
    rng = np.random.default_rng(1)
    e = [rng.normal(size=3) * 0.1 for _ in range(3)]
    files.write_fit(d / "fit0.json", _fit(model, *e))
    common = ("--model", str(d / "model.json"), "--gamma", "auto")
    res = run_cli("update", "--fit", str(d / "fit0.json"), *common, "-o", str(d / "corr1.json"))
    assert res.returncode == 0, res.stderr
    files.write_fit(d / "fit1.json", _predicted_fit(model, d / "corr1.json"))
    res = run_cli("update", "--fit", str(d / "fit1.json"), *common, "--previous",
                  str(d / "corr1.json"), "-o", str(d / "corr2.json"))
    assert res.returncode == 0, res.stderr
    assert "monitor: ok" in res.stdout
    files.write_fit(d / "fit2.json", _fit(model, *(3 * v for v in e)))
    return d, model, common


def test_cli_auto_writes_a_filter_state_that_old_files_lack(chain, run_cli):
    d, model, common = chain
    doc = json.loads((d / "corr2.json").read_text())
    assert doc["constraints"]["law"] == "kalman" and doc["gamma"] == 1.0
    assert [np.shape(c) for c in doc["filter"]["covariance"]] == [(3, 3), (6, 6)]
    assert doc["monitor"]["verdict"] == "ok" and doc["monitor"]["action"] == "step"
    # the learned correction of the model: 3 x 2 entries of J_0, 2 x 3 x 2 of the response G_1
    assert [len(t) for t in doc["filter"]["parameters"]] == [6, 12]
    assert [np.shape(c) for c in doc["filter"]["joint_covariance"]] == [(9, 9), (18, 18)]
    np.testing.assert_allclose(np.asarray(doc["filter"]["joint_covariance"][1])[:6, :6],
                               doc["filter"]["covariance"][1])
    # a file written before the noise-aware laws is still valid and works as --previous
    old = {k: v for k, v in json.loads((d / "corr1.json").read_text()).items()
           if k not in ("filter", "monitor")}
    (d / "old.json").write_text(json.dumps(old))
    assert files.read_corrections(d / "old.json").filter is None
    res = run_cli("update", "--fit", str(d / "fit1.json"), *common, "--previous",
                  str(d / "old.json"), "-o", str(d / "from_old.json"))
    assert res.returncode == 0, res.stderr
    assert files.read_corrections(d / "from_old.json").filter is not None


def test_cli_a_new_model_restarts_the_learned_correction(chain, run_cli):
    """Switching to another model in a chain (a model identified after a few iterations):
    the learned correction of the old model's J is not applied to the new one."""
    d, model, common = chain
    other = random_model(np.random.default_rng(6), 5, 2, 3, omega=4.1)
    files.write_model(d / "other.json", other)
    res = run_cli("update", "--fit", str(d / "fit1.json"), "--model", str(d / "other.json"),
                  "--gamma", "auto", "--previous", str(d / "corr2.json"), "-o",
                  str(d / "new.json"))
    assert res.returncode == 0, res.stderr
    assert "note: the model differs from the one the Kalman law learned" in res.stderr
    assert files.read_corrections(d / "new.json").monitor["model_changed"] is True
    res = run_cli("update", "--fit", str(d / "fit1.json"), *common, "--previous",
                  str(d / "corr2.json"), "-o", str(d / "same.json"))
    assert res.returncode == 0 and "note:" not in res.stderr
    assert "model_changed" not in files.read_corrections(d / "same.json").monitor


def test_cli_a_filter_state_too_large_to_compute_with_is_one_line(chain, run_cli):
    """A hostile or corrupted filter state (finite, but overflowing): a one-line error, no
    numpy warning, no output file."""
    d, model, common = chain
    doc = json.loads((d / "corr2.json").read_text())
    doc["filter"]["parameters"][1] = [1e308] * len(doc["filter"]["parameters"][1])
    (d / "huge.json").write_text(json.dumps(doc))
    res = run_cli("update", "--fit", str(d / "fit2.json"), *common, "--previous",
                  str(d / "huge.json"), "-o", str(d / "out.json"))
    assert res.returncode == 1
    assert res.stderr.strip().splitlines() == [
        f"error: {d / 'huge.json'}: filter.parameters[1] holds 1e+308, beyond the +-1e+06 "
        "ilctool accepts"]  # refused where it is read (io.numbers), naming the field
    assert not (d / "out.json").exists()


@pytest.mark.parametrize("where", ["chain", "history"])
def test_cli_divergence_warns_and_rolls_back_to_the_best(chain, where, run_cli):
    d, model, common = chain
    base = ("update", "--fit", str(d / "fit2.json"), *common, "--previous", str(d / "corr2.json"))
    res = run_cli(*base, "-o", str(d / "warn.json"))
    assert res.returncode == 0, res.stderr
    assert "error grew" in res.stderr and "monitor: diverged" in res.stdout
    # the verdict says what to do next, on stderr and in the file
    advice = "monitor: diverged (the error grew against the prediction); next: fly the previous"
    assert f"warning: {advice}" in res.stderr
    assert any(w.startswith(advice) for w in files.read_corrections(d / "warn.json").warnings)
    assert files.read_corrections(d / "warn.json").method == "pinv"
    extra = ("--history", str(d)) if where == "history" else ()
    res = run_cli(*base, "--on-divergence", "rollback", *extra, "-o", str(d / "rb.json"))
    assert res.returncode == 0, res.stderr
    assert "rolled back to corr1.json" in res.stderr
    assert "fly those next" in res.stderr
    rb, best = files.read_corrections(d / "rb.json"), files.read_corrections(d / "corr1.json")
    np.testing.assert_array_equal(rb.r0, best.r0)
    np.testing.assert_array_equal(rb.r, best.r)
    assert rb.method == "rollback" and rb.iteration == 3
    assert rb.filter.step_scale == 0.5
    assert rb.monitor["rollback_to"]["file"] == "corr1.json"


def test_cli_rejects_auto_with_fixed_law(chain, run_cli):
    d, _, _ = chain
    res = run_cli("update", "--fit", str(d / "fit0.json"), "--model", str(d / "model.json"),
                  "--gamma", "auto", "--law", "fixed", "-o", str(d / "x.json"))
    assert res.returncode != 0 and "kalman" in res.stderr
    res = run_cli("update", "--fit", str(d / "fit0.json"), "--model", str(d / "model.json"),
                  "--gamma", "1.5", "-o", str(d / "x.json"))
    assert res.returncode != 0 and "0 < gamma <= 1" in res.stderr
    assert not (d / "x.json").exists()


def test_learn_marks_divergence_and_reports_the_floor(tmp_path, run_cli):
    """The rig change through ``ilctool learn``; the floor is learned without noise."""
    scen = tmp_path / "weak.toml"
    paper = load_scenario("paper").as_dict()
    paper["thrust"]["gain"] = 0.96 * 0.9
    paper["name"] = "weak"
    lines = []
    for key in ("name", "description"):
        lines.append(f"{key} = {json.dumps(paper.pop(key))}")
    for table, values in paper.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    scen.write_text("\n".join(lines) + "\n")
    out = tmp_path / "run"
    res = run_cli("learn", "--out", str(out), "--iterations", "7", "--gamma", "auto",
                  "--change-at", "5", "--change-scenario", str(scen))
    assert res.returncode == 0, res.stderr
    rows = {line.split()[0]: line for line in res.stdout.splitlines() if line.strip()}
    assert "DIVERGED" in rows["5"]
    assert "flagged iteration(s) 5" in res.stdout
    assert "corrections learned without noise, flown with it" in res.stdout
    doc = json.loads((out / "history.json").read_text())
    assert doc["iterations"][5]["verdict"] == "diverged"
    assert doc["noise_floor"]["corrections_flown"].startswith("noise_floor/corr")
    floor_corr = files.read_corrections(out / doc["noise_floor"]["corrections_flown"])
    assert floor_corr.iteration == 30
    res = run_cli("report", str(out))
    assert res.returncode == 0, res.stderr
    marked = [line for line in res.stdout.splitlines() if "DIVERGED" in line]
    assert marked and marked[0].split()[0] == "5"
