"""``ilctool identify``: from simulated logs to a model file that ``ilctool update`` uses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.identify_cmd import parse_log_args
from ilctool.cli.main import main
from ilctool.core.identification.estimation import estimate_jacobians
from ilctool.errors import IdentificationError
from ilctool.io import files
from ilctool.rig.lqr import rig_model
from ilctool.workflows.identify import (
    experiments_from_logs,
    load_corrections_files,
    state_segments_from_logs,
)

CIRCLES = ["--circles", "3", "--settle", "1"]


def run(capsys, *args: str, quiet: bool = True) -> tuple[int, str, str]:
    """Run the CLI in-process; (exit code, stdout, stderr). ``quiet``: -q (no progress, no
    summaries)."""
    with pytest.raises(SystemExit) as info:
        main(["-q", *args] if quiet else list(args))
    out = capsys.readouterr()
    return int(info.value.code or 0), out.out, out.err


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """The excitation set flown once on the noise-only scenario (4 circles per flight)."""
    from ilctool.workflows.simulate import fly_excitation

    d = tmp_path_factory.mktemp("exc")
    out = fly_excitation(d, scenario="noise-only", circles=4.0, seed=3)
    files.write_model(d / "physics.json", rig_model())
    return d, out


def test_identify_from_logs_writes_a_model_update_accepts(capsys, flights, tmp_path):
    d, fl = flights
    logs = [str(f.log) for f in fl]
    corr = ["--corrections", str(fl[0].corrections)] + [str(f.corrections) for f in fl[1:]]
    code, out, err = run(capsys, "identify", *logs, *corr, *CIRCLES, "--reference-model",
                         str(d / "physics.json"), "-o", str(tmp_path / "id.json"), quiet=False)
    assert code == 0, err
    assert "rho(ref true)" in out and "robust convergence at gamma 0.3" in out
    model = files.read_model(tmp_path / "id.json")
    assert model.method == "correction-experiments" and model.J_se is not None
    doc = json.loads((tmp_path / "id.json").read_text())
    cmp = doc["parameters"]["comparison"]
    assert len(cmp["relative_difference"]) == 2
    assert all(r < 1 for r in cmp["rho_reference_true"] + cmp["rho_identified_true"])
    assert doc["parameters"]["identification"]["how"][0].startswith("sha256 matches")
    # the identified model drives ilctool update
    from ilctool.workflows.fit import fit_log

    files.write_fit(tmp_path / "fit.json", fit_log(fl[0].log, circles=3, settle=1))
    code, out, err = run(capsys, "update", "--fit", str(tmp_path / "fit.json"), "--model",
                         str(tmp_path / "id.json"), "-o", str(tmp_path / "corr.json"))
    assert code == 0, err
    assert files.read_corrections(tmp_path / "corr.json").iteration == 1
    # refuses to overwrite
    code, _, err = run(capsys, "identify", *logs, *CIRCLES, "-o", str(tmp_path / "id.json"))
    assert code == 1 and "already exists" in err


def test_corrections_from_the_log_topic_equal_the_files(flights):
    d, fl = flights
    logs = [f.log for f in fl]
    by_file, how_f = experiments_from_logs(logs, circles=3, settle=1,
                                           corrections=load_corrections_files(
                                               [f.corrections for f in fl]))
    by_topic, how_t = experiments_from_logs(logs, circles=3, settle=1)
    assert all(h.startswith("sha256") for h in how_f)
    assert all(h == "fitted from /ilc/correction" for h in how_t)
    for a, b in zip(by_file, by_topic, strict=True):
        for name in ("r0", "r", "s"):
            np.testing.assert_allclose(getattr(b.corrections, name),
                                       getattr(a.corrections, name), atol=1e-9)
    Ja = estimate_jacobians(by_file).jacobians()
    Jb = estimate_jacobians(by_topic).jacobians()
    for x, y in zip(Ja, Jb, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-7)


def test_explicit_assignments(flights, tmp_path):
    d, fl = flights
    logs, flown, jsons = parse_log_args([f"{fl[0].log}=zero",
                                         f"{fl[1].log}={fl[1].corrections}", str(fl[2].log),
                                         str(fl[3].corrections)])
    assert logs == [str(f.log) for f in fl[:3]] and len(flown) == 2
    assert jsons == [str(fl[3].corrections)]
    exps, how = experiments_from_logs(logs, circles=3, settle=1, flown=flown)
    assert how == ["given: zero", f"given: {fl[1].corrections.name}",
                   "fitted from /ilc/correction"]
    assert not np.any(exps[0].corrections.r0)


def test_state_space_method(capsys, flights, tmp_path):
    d, fl = flights
    logs = [str(f.log) for f in fl]
    code, out, err = run(capsys, "identify", *logs, *CIRCLES, "--method", "state-space",
                         "--reference-model",
                         str(d / "physics.json"), "-o", str(tmp_path / "ss.json"),
                         quiet=False)
    assert code == 0, err
    assert "one-step NRMSE" in out and "free-run NRMSE" in out
    assert "cross-check against the logs as correction experiments" in out
    doc = json.loads((tmp_path / "ss.json").read_text())
    assert "harmonic" in doc
    ss = files.read_model(tmp_path / "ss.json", form="state-space") if "A_cl" in doc else None
    harm = files.read_model(tmp_path / "ss.json", form="harmonic")
    assert harm.method == "state-space-id"
    if ss is not None:
        assert ss.states == rig_model().states
    data = state_segments_from_logs(logs[:2])
    assert data.sample_s == pytest.approx(0.02) and len(data.segments) == 2
    assert data.states == rig_model().states and data.inputs == rig_model().inputs


def test_state_space_refuses_logs_of_different_circles(capsys, flights, tmp_path):
    d, fl = flights
    other = tmp_path / "slow.mcap"
    code, _, err = run(capsys, "simulate", "-o", str(other), "--scenario", "none",
                       "--circles", "2", "--rate", "3.6")
    assert code == 0, err
    with pytest.raises(IdentificationError, match="different circle rates"):
        state_segments_from_logs([fl[0].log, other])


def test_refinement_of_a_prior(capsys, flights, tmp_path):
    d, fl = flights
    logs = [str(f.log) for f in fl]
    code, out, err = run(capsys, "identify", *logs, *CIRCLES, "--method", "rls", "--prior",
                         str(d / "physics.json"), "-o", str(tmp_path / "rls.json"))
    assert code == 0, err
    m = files.read_model(tmp_path / "rls.json")
    assert m.method == "rls" and m.J_se is not None
    code, _, err = run(capsys, "identify", *logs, *CIRCLES, "--method", "broyden",
                       "-o", str(tmp_path / "b.json"))
    assert code == 2 and "--prior" in err


def test_fly_excitation_mode(capsys, tmp_path):
    code, out, err = run(capsys, "identify", "--fly-excitation", str(tmp_path / "fly"),
                         "--scenario", "none", "--design", "combined", "--no-effect",
                         "alpha_dot", "--circles", "2", "--settle", "1", "--structured",
                         "-o", str(tmp_path / "m.json"))
    assert code == 0, err
    assert len(list((tmp_path / "fly").glob("excite_*.mcap"))) == 1 + 2 * 3
    model = files.read_model(tmp_path / "m.json")
    np.testing.assert_array_equal(model.J0[:, 3], 0.0)          # alpha_dot: no effect
    physics = rig_model()
    from ilctool.core.harmonic import harmonic_matrices

    J1 = harmonic_matrices(physics, 1)[1]
    rel = np.linalg.norm(model.J[0] - J1) / np.linalg.norm(J1)
    assert rel < 0.2                                  # noise-free; rate lag and hold remain
    code, _, err = run(capsys, "identify", "--amplitude", "a=1", "x.mcap", "-o",
                       str(tmp_path / "n.json"))
    assert code == 2 and "--fly-excitation" in err


def test_fly_excitation_refuses_bad_input_before_flying(capsys, tmp_path):
    fly = tmp_path / "fly"
    code, _, err = run(capsys, "identify", "--fly-excitation", str(fly), "--no-effect",
                       "alpha-dot", "-o", str(tmp_path / "m.json"))
    assert code == 2 and "unknown input(s) alpha-dot" in err
    code, _, err = run(capsys, "identify", "--fly-excitation", str(fly), "--scenario", "typo",
                       "-o", str(tmp_path / "m.json"))
    assert code == 1 and err.startswith("error: unknown scenario 'typo'")
    assert not fly.exists() or not any(fly.iterdir())       # nothing to clash with next time


def test_bad_identification_data_is_one_clear_line(capsys, flights, tmp_path):
    d, fl = flights
    code, _, err = run(capsys, "identify", str(fl[0].log), str(fl[1].log), *CIRCLES,
                       "-o", str(tmp_path / "x.json"))
    assert code == 1
    assert err.startswith("error: harmonic 0: 2 distinct experiment(s) (of 2), need at "
                          "least 5") and err.count("\n") == 1
    assert not (tmp_path / "x.json").exists()
    # the same experiments twice are not more experiments
    twice = [str(f.log) for f in fl[:5]] * 2
    code, _, err = run(capsys, "identify", *twice, *CIRCLES, "-o", str(tmp_path / "x.json"))
    assert code == 1 and "distinct" in err
    code, _, err = run(capsys, "identify", str(tmp_path / "missing.mcap"), "-o",
                       str(tmp_path / "x.json"))
    assert code == 1 and err.startswith("error:")
    code, _, err = run(capsys, "identify", "-o", str(tmp_path / "x.json"))
    assert code == 2 and "LOG" in err


def test_a_log_without_any_record_of_its_correction(flights, tmp_path):
    from ilctool.io.readers import open_log
    from ilctool.io.signals import Recording, TopicData
    from ilctool.io.writers import write_log

    d, fl = flights
    src = fl[5].log
    with open_log(src) as reader:
        meta = reader.metadata()
        topics = []
        for info in reader.topics():
            if info.topic in ("/ilc/correction", "/ilc/metadata"):
                continue
            sig = reader.read(info.topic, stamp="log")
            labels = sig.fields if info.msgtype.endswith("Float64MultiArray") else ()
            header = None
            if info.msgtype.startswith("geometry_msgs"):
                header = reader.read(info.topic).t_ns
            topics.append(TopicData(info.topic, info.msgtype, sig.t_ns, sig.values,
                                    header_stamp_ns=header, labels=labels))
    out = tmp_path / "stripped.mcap"
    write_log(out, Recording(topics=topics, metadata=meta), "mcap")
    with pytest.raises(IdentificationError, match="cannot tell which corrections it flew"):
        experiments_from_logs([out], circles=3, settle=1)
    exps, how = experiments_from_logs([out], circles=3, settle=1,
                                      corrections=load_corrections_files([fl[5].corrections]))
    assert how == [f"sha256 matches {fl[5].corrections.name}"]


def test_help_has_examples():
    res = subprocess.run([sys.executable, "-m", "ilctool", "identify", "--help"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "Examples:" in res.stdout and "--fly-excitation" in res.stdout
    assert Path(__file__).exists()


def test_one_log_with_several_iterations_gives_one_experiment_each(tmp_path):
    from ilctool.io.writers import write_log
    from ilctool.sim.rig.excitation import excitation_set
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    cs = excitation_set(1)
    schedule = [(0, cs[0]), (5, cs[1]), (10, cs[5])]
    res = simulate(SimConfig(scenario="noise-only", circles=15, corrections=schedule))
    write_log(tmp_path / "sched.mcap", to_recording(res), "mcap")
    exps, how = experiments_from_logs([tmp_path / "sched.mcap"], circles=3, settle=2)
    assert [e.label for e in exps] == [f"sched.mcap[iteration {i}]" for i in (0, 1, 5)]
    assert how == ["fitted from /ilc/correction"] * 3
    for e, (_, c) in zip(exps, schedule, strict=True):
        for name in ("r0", "r", "s"):
            np.testing.assert_allclose(getattr(e.corrections, name), getattr(c, name),
                                       atol=1e-9)


def test_fly_excitation_about_the_operating_point(capsys, tmp_path):
    """``--about CORR``: the excitation set is flown about given corrections, and the model is
    J there, which a nonlinear rig needs (the paper scenario without its noise; the corrections
    near the converged ones). Checked against central differences of in-memory flights about
    the same corrections (benchmarks/bench_learning_laws.py's ``matched_model``)."""
    import re
    from importlib import resources

    from ilctool.core.types import Corrections
    from ilctool.rig.parameters import INPUT_NAMES, RigParameters
    from ilctool.sim.rig.run import controller_model
    from ilctool.sim.scenarios import load_scenario
    from ilctool.workflows.law_study import matched_model

    paper = resources.files("ilctool.sim").joinpath("scenarios", "paper.toml").read_text()
    clean = tmp_path / "clean.toml"
    clean.write_text(re.sub(r"\n\[noise\].*", "\n", paper, flags=re.S))
    omega = RigParameters().omega
    base = Corrections(iteration=3, order=1, omega=omega, inputs=INPUT_NAMES,
                       r0=np.array([-0.33, 0.83, -1.06, 0.0]),
                       r=np.array([[3.29, -2.04, -0.73, 0.0]]),
                       s=np.array([[-0.25, 0.54, -2.32, 0.0]]), gamma=1.0, method="pinv")
    files.write_corrections(tmp_path / "base.json", base)
    code, _, err = run(capsys, "identify", "--fly-excitation", str(tmp_path / "exc"), "--about",
                       str(tmp_path / "base.json"), "--scenario", str(clean), "--circles", "2",
                       "--settle", "2", "-o", str(tmp_path / "at.json"))
    assert code == 0, err
    flown = [files.read_corrections(p) for p in sorted((tmp_path / "exc").glob("excite_*.json"))]
    assert len(flown) == 1 + 3 * 3                  # baseline + r0, r_1, s_1 of a, mu_dot, nu_dot
    for name in ("r0", "r", "s"):
        np.testing.assert_array_equal(getattr(flown[0], name), getattr(base, name))
    for c in flown[1:]:                             # one coefficient perturbed each
        d = np.concatenate([(getattr(c, n) - getattr(base, n)).ravel() for n in ("r0", "r", "s")])
        assert np.count_nonzero(np.abs(d) > 1e-12) == 1
    model = files.read_model(tmp_path / "at.json")
    scenario = load_scenario(clean)
    rig = controller_model(RigParameters())
    at_base = matched_model(rig, scenario, base)
    at_zero = matched_model(rig, scenario, Corrections.zero(1, omega, INPUT_NAMES))
    for mine, there, zero in ((model.J0, at_base.J0, at_zero.J0),
                              (model.J[0], at_base.J[0], at_zero.J[0])):
        off = np.linalg.norm(mine - there) / np.linalg.norm(there)
        # measured: 12 % and 7 % (the perturbations are 10-20x the central differences' steps)
        # where J about zero corrections is 27 % and 52 % away
        assert off < 0.2
        assert off < 0.6 * np.linalg.norm(zero - there) / np.linalg.norm(there)
    code, _, err = run(capsys, "identify", "--about", str(tmp_path / "base.json"), "x.mcap",
                       "-o", str(tmp_path / "n.json"))
    assert code == 2 and "--about needs --fly-excitation" in err


def test_reference_method_refuses_a_reference_model_of_another_kind(capsys, flights, tmp_path):
    """--method reference compares with a harmonic-form setpoint model: a state-space model is
    refused in one line naming the file, before the flights are read; nothing is written."""
    d, _ = flights
    log = Path(__file__).resolve().parents[1] / "data" / "nanobench" / \
        "B2_circle_fast_rep1.csv.gz"
    code, out, err = run(capsys, "identify", "--method", "reference", str(log), "--preset",
                         "nanobench", "--reference-model", str(d / "physics.json"), "-o",
                         str(tmp_path / "cf.json"))
    assert code == 1 and out == ""
    assert err == "error: physics.json: --reference-model needs a harmonic-form setpoint model\n"
    assert not (tmp_path / "cf.json").exists()
