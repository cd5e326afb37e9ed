"""Honest verdicts: each warning fires on a real or simulated flight that has the problem, and
a clean NanoBench circle raises none."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ilctool.cli.main import main
from ilctool.workflows.verdicts import (
    model_verdict,
    monitor_advice,
    previous_warning,
    reference_fit_reasons,
)
from tests.in_process import run

DATA = Path(__file__).resolve().parents[1] / "data" / "nanobench"
#: A clean circle: steady laps, closed reference, one speed (1 rad/s... 0.75 m/s here).
CLEAN = DATA / "B2_circle_medium_rep2.csv.gz"
FAST = DATA / "B2_circle_fast_rep3.csv.gz"
FIGURE8 = DATA / "B3_figure8_fast_rep2.csv.gz"




def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("warning: ")]


@pytest.fixture(scope="module")
def circle_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A setpoint-offset model from the two 30 s fast NanoBench circles (1 rad/s)."""
    d = tmp_path_factory.mktemp("model")
    model = d / "model.json"
    main_args = ["identify", "--method", "reference", str(DATA / "B2_circle_fast_rep2.csv.gz"),
                 str(FAST), "--preset", "nanobench", "-o", str(model)]
    try:
        main(main_args)
    except SystemExit as exc:
        assert not exc.code
    return model


def test_a_clean_circle_raises_no_warning(tmp_path, capsys, circle_model):
    code, out, err = run(["fit", CLEAN, "--preset", "nanobench", "-o", tmp_path / "f.json"],
                         capsys)
    assert code == 0 and _warnings(err) == [], err
    assert "warnings" not in json.loads((tmp_path / "f.json").read_text())
    # the identification explains its points
    doc = json.loads(circle_model.read_text())
    assert doc["parameters"]["verdict"] == {"verdict": "ok", "reasons": []}
    assert "warnings" not in doc
    code, out, err = run(["predict", "--model", circle_model, FAST, "--preset", "nanobench",
                          "-o", tmp_path / "p.json"], capsys)
    assert code == 0 and _warnings(err) == [], err
    assert json.loads((tmp_path / "p.json").read_text())["warnings"] == []


def test_the_issue_s_reference_fit_is_poor():
    # identify --method reference as reported: wn 418 rad/s, zeta 9.6, weighted rms 8.4
    fit = {"wn": 418.0, "zeta": 9.6, "delay_s": 0.1, "rms": 8.4, "points": 4, "fixed": [],
           "lead_s": 0.0}
    reasons = reference_fit_reasons(fit, [1.0, 2.0])
    assert reasons[0].startswith("weighted rms 8.4 (residuals 8.4x their standard errors, "
                                 "chi-square per dof 141.1)")
    assert any("wn 418 rad/s is 209x the highest measured frequency" in r for r in reasons)
    verdict, why = model_verdict({"reference_fit": {"x": {**fit, "pool": "each"}},
                                  "points": [{"axis": "x", "omega": 1.0},
                                             {"axis": "x", "omega": 2.0}]})
    assert verdict == "poor" and why[0].startswith("fit x: weighted rms 8.4")
    assert model_verdict({"reference_fit": {"x": {"wn": 2.3, "zeta": 0.6, "delay_s": 0.1,
                                                  "rms": 0.6, "points": 6}},
                          "points": [{"axis": "x", "omega": 1.0}]}) == ("ok", [])


def test_predict_and_update_say_a_poor_model_is_poor(tmp_path, capsys, circle_model):
    doc = json.loads(circle_model.read_text())
    for fit in doc["parameters"]["reference_fit"].values():
        fit.update(wn=418.0, zeta=9.6, rms=8.4)
    del doc["parameters"]["verdict"]  # judged from its fits all the same
    poor = tmp_path / "poor.json"
    poor.write_text(json.dumps(doc))
    code, out, err = run(["predict", "--model", poor, FAST, "--preset", "nanobench"], capsys)
    assert code == 0, err
    assert any("poor.json: verdict: poor (fit x: weighted rms 8.4" in w for w in _warnings(err))
    corr = tmp_path / "c.json"
    code, out, err = run(["update", FAST, "--model", poor, "--preset", "nanobench", "-o", corr],
                         capsys)
    assert code == 0, err
    assert any("verdict: poor" in w for w in _warnings(err))
    assert any("verdict: poor" in w for w in json.loads(corr.read_text())["warnings"])


def test_a_model_outside_its_frequencies_and_an_order_too_low(tmp_path, capsys, circle_model):
    # the 1 rad/s circle model on the figure-eight: its second harmonic (1.7 rad/s) is where
    # the y error sits, above --order 1 and outside what the model measured
    code, out, err = run(["predict", "--model", circle_model, FIGURE8, "--preset", "nanobench"],
                         capsys)
    assert code == 0, err
    assert any("model.json was identified at 1 rad/s; this flight needs it at k=2 1.7" in w
               for w in _warnings(err)), err
    corr = tmp_path / "c8.json"
    code, out, err = run(["update", FIGURE8, "--model", circle_model, "--preset", "nanobench",
                          "--order", "1", "-o", corr], capsys)
    assert code == 0, err
    found = [w for w in _warnings(err) if "order 1 leaves significant error" in w]
    assert found and "k=2 (y a2 " in found[0] and "use --order auto" in found[0]
    assert any("order 1 leaves" in w for w in json.loads(corr.read_text())["warnings"])


def test_error_drifting_lap_to_lap(tmp_path, capsys):
    # the fast NanoBench circle: the height still settles after the entry (w +27, +5, +1 mm)
    out = tmp_path / "f.json"
    code, _, err = run(["fit", FAST, "--preset", "nanobench", "-o", out], capsys)
    assert code == 0
    drift = [w for w in _warnings(err) if "drifts circle to circle" in w]
    assert drift and drift[0].startswith("warning: mean w error drifts circle to circle: +27.0")
    assert "circles 2..3 look steady" in drift[0]
    assert json.loads(out.read_text())["warnings"] == [drift[0].removeprefix("warning: ")]
    # a simulated integrator winding up: the radial error shrinks by 2 cm a lap
    t = np.arange(0.0, 40.0, 0.01)
    th = 2 * np.pi * t / 5.0
    ref = np.column_stack([np.cos(th), np.sin(th), np.ones_like(t)])
    rng = np.random.default_rng(3)
    shrink = 0.1 * np.exp(-t / 15.0)
    meas = ref * (1 + np.column_stack([shrink, shrink, 0 * t]))
    meas = meas + rng.normal(0, 0.002, meas.shape)
    log = tmp_path / "wind.csv"
    cols = {"t_s": t}
    for topic, arr in (("/vehicle/pose", meas), ("/vehicle/reference", ref)):
        for i, ax in enumerate("xyz"):
            cols[f"{topic}.{ax}"] = arr[:, i]
    pd.DataFrame(cols).to_csv(log, index=False)
    code, _, err = run(["fit", log, "--settle", "0", "--circles", "all", "-o",
                        tmp_path / "w.json"], capsys)
    assert code == 0, err
    assert any("mean u error drifts circle to circle" in w for w in _warnings(err)), err


def test_a_helix_does_not_close(tmp_path, capsys):
    t = np.arange(0.0, 30.0, 0.01)
    th = 2 * np.pi * t / 5.0
    ref = np.column_stack([np.cos(th), np.sin(th), 1.0 + 0.05 * t / 5.0])  # 5 cm a lap
    cols = {"t_s": t}
    for topic in ("/vehicle/pose", "/vehicle/reference"):
        for i, ax in enumerate("xyz"):
            cols[f"{topic}.{ax}"] = ref[:, i]
    log = tmp_path / "helix.csv"
    pd.DataFrame(cols).to_csv(log, index=False)
    code, _, err = run(["fit", log, "-o", tmp_path / "h.json"], capsys)
    assert code == 0, err
    assert any("the reference does not close at the 5 s circle period: it moves z +0.050 m "
               "per circle (a helix?)" in w for w in _warnings(err)), err


def test_previous_for_a_log_without_an_iteration_and_the_monitor_s_advice():
    assert previous_warning({"file": "f.csv", "iteration": None}, "corr1.json").startswith(
        "--previous corr1.json: f.csv records no iteration, so nothing shows it flew")
    assert previous_warning({"iteration": 2}, "corr1.json") is None
    assert monitor_advice("ok", "step") is None
    assert "next: a smaller --gamma" in monitor_advice("inconsistent", "step")
    assert "fly the previous corrections again" in monitor_advice("diverged", "step")
    assert "fly those next" in monitor_advice("diverged", "rollback")


def test_previous_for_a_simulated_flight_without_an_iteration(tmp_path, capsys):
    """The rig's flight, fitted, as a log without an iteration topic would be: --previous is
    taken on trust, with a warning."""
    log, rig = tmp_path / "f0.mcap", tmp_path / "rig.json"
    assert run(["simulate", "-o", log, "--circles", "6", "--scenario", "noise-only"],
               capsys)[0] == 0
    assert run(["model", "-o", rig], capsys)[0] == 0
    fit = tmp_path / "fit.json"
    code, _, err = run(["fit", log, "-o", fit], capsys)
    assert code == 0, err
    code, _, err = run(["update", "--fit", fit, "--model", rig, "-o", tmp_path / "c1.json"],
                       capsys)
    assert code == 0 and not any("--previous" in w for w in _warnings(err)), err
    doc = json.loads(fit.read_text())
    doc["source"]["iteration"] = None  # what a log without an iteration topic records
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(doc))
    code, _, err = run(["update", "--fit", bare, "--model", rig, "--previous",
                        tmp_path / "c1.json", "-o", tmp_path / "c2.json"], capsys)
    assert code == 0, err
    assert "warning: --previous c1.json: f0.mcap records no iteration, so nothing shows it " \
           "flew those corrections" in err
    assert any(w.startswith("--previous c1.json") for w in
               json.loads((tmp_path / "c2.json").read_text())["warnings"])


def test_drift_test_judges_laps_by_the_noise_inside_them_not_by_their_own_spread():
    """Noise alone (AR(1), three laps of a periodic error): a monotone order of three lap
    means happens a third of the time, and judged by their own spread (whose standard error
    any monotone three always exceed 3x) every one of those would warn. Judged by the noise
    inside each lap, few do; a real settling drift of 5 standard errors is found."""
    from ilctool.workflows.verdicts import drift_from_samples

    rng = np.random.default_rng(7)
    n_lap, laps = 400, 3
    theta = np.tile(np.linspace(0, 2 * np.pi, n_lap, endpoint=False), laps)
    groups = np.repeat(np.arange(laps), n_lap)
    periodic = 0.05 * np.cos(theta)
    warned = 0
    trials = 300
    for _ in range(trials):
        e = np.empty(theta.size)
        e[0] = rng.normal()
        for i in range(1, e.size):  # correlation time 10 samples
            e[i] = 0.9 * e[i - 1] + rng.normal() * np.sqrt(1 - 0.81)
        values = (periodic + 0.004 * e)[:, None]
        residuals = values - periodic[:, None]
        warned += bool(drift_from_samples(values, residuals, groups, ("w",), "circle"))
    assert warned / trials < 0.05
    # a settling error: +6 mm, +1 mm, 0 mm over the laps (noise of a lap mean ~0.9 mm)
    step = np.array([0.006, 0.001, 0.0])[groups]
    values = (periodic + step + 0.004 * e)[:, None]
    found = drift_from_samples(values, values - (periodic + 0.001)[:, None], groups, ("w",),
                               "circle")
    assert found and found[0].startswith("mean w error drifts circle to circle")
