"""Evidence for identification on the simulator, through real logs.

1. Where the physics model is right (``noise-only``: the plant is the controller's model apart
   from the 20 ms rate lag, the command hold and the compensated latency), the J_k identified
   from the excitation set agree with the physics model's and with the simulator's own noise-free
   response.
2. Where it is wrong (``miscalibrated``: pendulum 0.75 m where the model assumes 0.59 m, 20 %
   less thrust than commanded, a 30 ms rate loop where 20 ms are expected, plus the paper
   scenario's wind, frame tilt and noise), learning with the identified model (or with the
   physics model refined from its own learning history by recursive least squares) reaches a
   lower error than learning with the physics model; the robust convergence radii say why.

``run_evidence`` returns every number; ``python -m tests.workflows.test_identify_evidence`` prints
them (used for the notes).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.identification.estimation import Experiment, estimate_jacobians
from ilctool.core.identification.refinement import refine_jacobians
from ilctool.core.learning.convergence import (
    convergence_radii,
    full_convergence_radius,
    relative_difference,
)
from ilctool.core.learning.pinv import update_from_jacobians
from ilctool.core.types import Corrections, FourierFit
from ilctool.rig.lqr import rig_model
from ilctool.workflows.identify import experiments_from_logs, load_corrections_files

MISCALIBRATED = """\
name = "miscalibrated"
description = "paper disturbances on a rig unlike the model: long pendulum, weak thrust, slow rates"
[thrust]
gain = 0.8
[wind]
velocity_m_s = [2.5, 0.0, 0.0]
drag_horizontal_1_s = 0.4
drag_vertical_1_s = 0.1
[mocap]
tilt_deg = [0.0, 0.5]
[pendulum]
length_m = 0.75
[rate_lag]
time_constant_s = 0.03
[noise]
position_m = 0.0003
attitude_deg = 0.1
pendulum_m = 0.0005
[turbulence]
std_m_s2 = 0.05
vertical_ratio = 0.5
correlation_time_s = 0.3
"""

SETTLE, MEASURE = 2, 3          # learning flights: the paper's 2 + 3 circles
ID_SETTLE, ID_MEASURE = 2, 24   # identification flights: longer, for a low noise per flight
ITERATIONS = 8


def _norm(fit: FourierFit) -> float:
    return float(np.linalg.norm(np.concatenate([fit.a0, np.ravel(fit.a), np.ravel(fit.b)])))


def identify(directory: Path, scenario: str, *, seed: int, amplitudes: dict[str, float] | None,
             cross: bool, measure: int = ID_MEASURE) -> Any:
    """Fly the excitation set to logs and identify J_0, J_1 from the logs."""
    from ilctool.workflows.simulate import fly_excitation

    amps = dict(amplitudes or {})
    amps["alpha_dot"] = 0.0                       # yaw rate: no effect on u, v, w
    flights = fly_excitation(directory, scenario=scenario, circles=ID_SETTLE + measure,
                             seed=seed, amplitudes=amps)
    exps, _ = experiments_from_logs(
        [f.log for f in flights], circles=measure, settle=ID_SETTLE,
        corrections=load_corrections_files([f.corrections for f in flights]))
    return estimate_jacobians(exps, no_effect=["alpha_dot"], cross_harmonics=cross)


def learn(directory: Path, scenario: str, jacobians: list[np.ndarray] | None, gamma: float,
          *, seed: int, refine: bool = False) -> list[float]:
    """Fly ITERATIONS learning iterations (logs, fits, pinv updates); the |e| per iteration.

    ``jacobians=None`` learns with the physics model; ``refine`` refines the physics model by
    recursive least squares on the pairs of the iterations flown so far. A crash (pendulum
    fallen, vehicle diverged) ends the run with ``inf``.
    """
    from ilctool.errors import CrashError
    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate
    from ilctool.workflows.fit import fit_log

    model = rig_model()
    prior = harmonic_matrices(model, 1)
    Js = prior if jacobians is None else jacobians
    directory.mkdir(parents=True, exist_ok=True)
    corr = Corrections.zero(1, model.omega, model.inputs)
    history: list[Experiment] = []
    norms = []
    for i in range(ITERATIONS + 1):
        try:
            res = simulate(SimConfig(scenario=scenario, circles=SETTLE + MEASURE,
                                     corrections=corr, seed=seed + i))
        except CrashError:
            norms.append(float("inf"))
            break
        path = directory / f"iter{i:02d}.mcap"
        write_log(path, to_recording(res), "mcap", force=True)
        fit = fit_log(path, circles=MEASURE, settle=SETTLE)
        norms.append(_norm(fit))
        history.append(Experiment(corr, fit, path.name))
        if refine and len(history) >= 2:
            Js = list(refine_jacobians(prior, history, method="rls").jacobians)
        corr = update_from_jacobians(fit, Js, inputs=model.inputs, omega=model.omega,
                                     previous=corr, gamma=gamma).corrections
    return norms


def run_evidence(directory: Path, seed: int = 0) -> dict[str, Any]:
    """Every number of the module docstring's two claims."""
    physics = harmonic_matrices(rig_model(), 1)
    out: dict[str, Any] = {"seed": seed}

    # 1. physics model right: identified ~ physics ~ simulator's noise-free response
    est = identify(directory / "noise-only", "noise-only", seed=seed, amplitudes=None,
                   cross=False)
    quiet = identify(directory / "none", "none", seed=seed,
                     amplitudes={"a": 0.5, "mu_dot": 0.15, "nu_dot": 0.15}, cross=False,
                     measure=3)
    out["noise_only"] = {
        "identified_vs_physics": [relative_difference(J, P)
                                  for J, P in zip(est.jacobians(), physics, strict=True)],
        "noise_free_vs_physics": [relative_difference(J, P)
                                  for J, P in zip(quiet.jacobians(), physics, strict=True)],
        "identified_vs_noise_free": [relative_difference(J, P) for J, P in
                                     zip(est.jacobians(), quiet.jacobians(), strict=True)],
        "relative_se": [h.relative_se for h in est.harmonics],
        "rho_physics_on_identified": convergence_radii(est.jacobians(), physics, 0.3),
        "rho_identified_on_physics": convergence_radii(physics, est.jacobians(), 0.3),
    }

    # 2. physics model wrong
    scen = directory / "miscalibrated.toml"
    scen.write_text(MISCALIBRATED)
    mis = identify(directory / "miscalibrated", str(scen), seed=seed,
                   amplitudes={"a": 1.05, "mu_dot": 0.28, "nu_dot": 0.28}, cross=True)
    # the simulator's truth: the same rig without noise, small perturbations
    scen_quiet = directory / "miscalibrated-quiet.toml"
    scen_quiet.write_text(MISCALIBRATED.split("[noise]")[0])
    truth = identify(directory / "miscalibrated-quiet", str(scen_quiet), seed=seed,
                     amplitudes={"a": 0.3, "mu_dot": 0.08, "nu_dot": 0.08}, cross=True,
                     measure=3)
    Jid, Jt = mis.jacobians(), truth.jacobians()
    m: dict[str, Any] = {
        "physics_vs_truth": [relative_difference(P, J) for J, P in zip(Jt, physics, strict=True)],
        "identified_vs_truth": [relative_difference(J, T) for J, T in zip(Jid, Jt, strict=True)],
        "relative_se": [h.relative_se for h in mis.harmonics],
        "cross_coupling": [h.cross_coupling for h in mis.harmonics],
        "cross_coupling_truth": [h.cross_coupling for h in truth.harmonics],
    }
    for gamma in (0.3, 1.0):
        g = f"gamma_{gamma:g}"
        m[g] = {
            "rho_physics_per_harmonic": convergence_radii(Jt, physics, gamma),
            "rho_identified_per_harmonic": convergence_radii(Jt, Jid, gamma),
            "rho_physics_with_coupling": full_convergence_radius(truth.full, physics, gamma),
            "rho_identified_with_coupling": full_convergence_radius(truth.full, Jid, gamma),
            "rho_identified_by_itself": full_convergence_radius(mis.full, Jid, gamma),
            "physics": learn(directory / f"learn_phys_{gamma:g}", str(scen), None, gamma,
                             seed=100 + seed),
            "identified": learn(directory / f"learn_id_{gamma:g}", str(scen), Jid, gamma,
                                seed=100 + seed),
        }
        if gamma == 1.0:
            m[g]["rls"] = learn(directory / "learn_rls", str(scen), None, gamma,
                                seed=100 + seed, refine=True)
    out["miscalibrated"] = m
    return out


def _tail(norms: list[float]) -> float:
    """Mean |e| of iterations 4..8 (after the first steps); inf for a run that crashed."""
    return float(np.mean(norms[4:])) if len(norms) == ITERATIONS + 1 else float("inf")


@pytest.mark.slow
def test_identification_evidence(tmp_path):
    ev = run_evidence(tmp_path)
    n = ev["noise_only"]
    # the physics model is right up to the unmodelled rate lag and hold (about 4 % and 14 %):
    # identified from noisy flights, J_0 and J_1 agree with it within 25 %, and with the
    # simulator's own noise-free response within 3 relative standard errors
    assert n["noise_free_vs_physics"][0] < 0.08 and n["noise_free_vs_physics"][1] < 0.2
    assert max(n["identified_vs_physics"]) < 0.25
    for k in range(2):
        assert n["identified_vs_noise_free"][k] < 3 * n["relative_se"][k]
    assert max(n["rho_physics_on_identified"] + n["rho_identified_on_physics"]) < 0.8

    m = ev["miscalibrated"]
    # the physics model is far off the simulator's truth; the identified model much closer
    assert min(m["physics_vs_truth"]) > 0.4
    for k in range(2):
        assert m["identified_vs_truth"][k] < 0.6 * m["physics_vs_truth"][k]
    g1, g3 = m["gamma_1"], m["gamma_0.3"]
    # robust convergence on the true loop (coupling between harmonics included): at gamma = 1
    # the physics model does not converge, the identified one does; at 0.3 both do, the
    # identified one faster
    assert g1["rho_physics_with_coupling"] > 1.0 > g1["rho_identified_with_coupling"]
    assert g3["rho_identified_with_coupling"] < g3["rho_physics_with_coupling"] < 1.0
    # the flights agree: at gamma = 1 the identified model reaches a lower error (the noise
    # floor) where the physics model stalls; at the paper's gamma = 0.3 both converge alike
    # (the pseudo-inverse law at small gain tolerates this model error)
    assert _tail(g1["identified"]) < 0.6 * _tail(g1["physics"])
    assert _tail(g3["identified"]) < 1.1 * _tail(g3["physics"])
    assert _tail(g3["physics"]) < 0.25 * g3["physics"][0]
    # refining the physics model from its own learning history (no extra flights) helps too
    assert _tail(g1["rls"]) < 0.8 * _tail(g1["physics"])


if __name__ == "__main__":  # pragma: no cover - prints the numbers for the notes
    import tempfile

    seeds = [int(s) for s in sys.argv[1:]] or [0]
    for s in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(run_evidence(Path(tmp), seed=s), indent=1, default=float))
