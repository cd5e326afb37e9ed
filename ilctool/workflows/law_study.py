"""Judging a learning law on the simulator: flights measured against the truth, the oracle, models.

What ``benchmarks/bench_learning_laws.py`` tabulates and the noise-aware tests check, from one
home:

- :func:`fly` flies the paper's protocol in memory (``paper`` scenario, :data:`SETTLE` settling +
  :data:`MEASURE` measured circles, order :data:`ORDER`) and fits the measured error exactly as
  ``ilctool fit`` does (:func:`~ilctool.core.fourier.fit_series` on the motion-capture error),
  beside ``repeatable``: the norm of the same coefficients of the *true* error seen in the
  motion-capture frame without its noise (its tilt is a repeatable disturbance learning acts
  on);
- :func:`learn` is the learning loop of ``ilctool learn`` (a
  :class:`~ilctool.workflows.learner.Learner`) over such flights;
- :func:`oracle_corrections`: corrections learned without noise (the scenario minus noise and
  turbulence, :data:`ORACLE_ITERATIONS` iterations at gamma = 1), the floor a law is judged
  against when flown with the noise and the same seeds;
- models: :func:`matched_model` (J_k at an operating point by central differences on noise-free
  flights), :func:`identified_model` (what ``ilctool identify --fly-excitation`` gives after a
  few iterations), :func:`phase_error` (a model turned by a wrong latency);
- the bundled quad: :func:`quad_nominal`, :func:`quad_model` (its linear closed loop),
  :func:`fly_quad_once` (setpoint offsets, error against the nominal path).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.fourier import fit_series
from ilctool.core.identification.estimation import Experiment, estimate_jacobians
from ilctool.core.learning.supervised import LawSettings
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import (
    ClosedLoopModel,
    Corrections,
    FourierFit,
    HarmonicModel,
    complex_to_harmonic,
    harmonic_to_complex,
)
from ilctool.errors import CrashError
from ilctool.sim.quad.linear import frequency_response
from ilctool.sim.quad.run import QuadConfig, simulate_quad
from ilctool.sim.rig.excitation import excitation_set
from ilctool.sim.rig.run import SimConfig, SimResult, simulate
from ilctool.sim.scenarios import Scenario
from ilctool.workflows.fit_build import build_fit
from ilctool.workflows.learner import Learner
from ilctool.workflows.monitored import monitored_update

__all__ = ["SETTLE", "MEASURE", "ORDER", "ORACLE_ITERATIONS", "IDENTIFY_AFTER", "IDENTIFY_SEED",
           "QUAD_RADIUS_M", "QUAD_PERIOD_S", "QUAD_AXES", "StudyFlight", "Run", "fly", "learn",
           "oracle_corrections", "matched_model", "phase_error", "identified_model",
           "truth_in_mocap_frame", "quad_nominal", "quad_model", "fly_quad_once"]

#: Settling and measured circles of a flight, and the order fitted (the paper's protocol).
SETTLE, MEASURE, ORDER = 2, 3, 1
#: Iterations of the noise-free learning that gives the oracle.
ORACLE_ITERATIONS = 30
Model = ClosedLoopModel | HarmonicModel


def _fit_error(res: SimResult, err: np.ndarray, outputs: Sequence[str],
               settle: int = SETTLE) -> FourierFit:
    per = res.params.period_s
    circle = np.floor(res.t_s / per + 1e-9).astype(int)
    sel = (circle >= settle) & (circle < settle + MEASURE)
    c = fit_series(res.theta[sel], err[sel], ORDER, groups=circle[sel])
    phase = {"kind": "circle", "definition": "theta = omega t (the simulated circle)",
             "omega": res.params.omega, "period_s": per}
    return build_fit(c, err[sel], outputs=outputs, omega=res.params.omega,
                     circles=range(settle, settle + MEASURE), frame="rotating", phase=phase,
                     source={})


def truth_in_mocap_frame(res: SimResult) -> np.ndarray:
    """Rotating-frame error ``(u~, v~, w~)`` of the true position seen through the motion
    capture's frame error (offset, tilt) without its noise, m."""
    mocap = res.scenario.mocap
    pos = res.state[:, :3] @ np.array(mocap.rotation()).T + np.asarray(mocap.offset_m)
    cx, cy = res.params.center_xy_m
    c, s = np.cos(res.theta), np.sin(res.theta)
    dx, dy = pos[:, 0] - cx, pos[:, 1] - cy
    return np.column_stack((c * dx + s * dy - res.params.radius_m, c * dy - s * dx,
                            pos[:, 2] - res.params.height_m))


@dataclass(frozen=True)
class StudyFlight:
    fit: FourierFit          # as measured
    repeatable: float        # |true fitted coefficients| (see the module docstring), m
    peak: float              # measured peak horizontal error, m


def fly(scenario: Scenario, corrections: Corrections | None, seed: int,
        settle: int = SETTLE) -> StudyFlight:
    res = simulate(SimConfig(scenario=scenario, circles=settle + MEASURE,
                             corrections=corrections, seed=seed))
    fit = _fit_error(res, res.measured_error(), ("u", "v", "w"), settle)
    truth = _fit_error(res, truth_in_mocap_frame(res), ("u", "v", "w"), settle)
    return StudyFlight(fit=fit, repeatable=truth.norm(), peak=float(fit.peak_horizontal or 0.0))


@dataclass
class Run:
    flights: list[StudyFlight]
    verdicts: list[str]
    actions: list[str]
    crashed_at: int | None = None

    def rep(self) -> np.ndarray:
        return np.array([f.repeatable for f in self.flights])

    def peaks(self) -> np.ndarray:
        return np.array([f.peak for f in self.flights])


def learn(model: Model, scenario_at: Callable[[int], Scenario], seed: int, iterations: int, *,
          law: str = "fixed", gamma: float = 1.0, on_divergence: str = "warn",
          learn_model: bool = True) -> Run:
    """The learning loop of ``ilctool learn`` (a :class:`~ilctool.workflows.learner.Learner`),
    in memory, flight ``i`` flown with seed ``seed + i``; a crash ends it."""
    learner = Learner(model, settings=LawSettings(law=law, gamma=gamma,
                                                  on_divergence=on_divergence,
                                                  learn_model=learn_model))
    run = Run([], [], [])
    for i in range(iterations + 1):
        try:
            flight = fly(scenario_at(i), learner.corrections, seed + i)
        except CrashError:  # a diverging law: the simulated vehicle left the circle
            run.crashed_at = i
            break
        run.flights.append(flight)
        if i == iterations:
            break
        ref = {"file": f"corr{i:02d}"}
        learner.step(flight.fit, provenance={"previous": ref}, reference=ref)
        run.verdicts.append(learner.history[-1].verdict)
        run.actions.append(learner.history[-1].action)
    return run


def oracle_corrections(model: Model, scenario: Scenario) -> Corrections:
    """Learned without noise: the scenario minus noise and turbulence, gamma = 1."""
    clean = scenario.without_noise()
    prev: Corrections | None = None
    for i in range(ORACLE_ITERATIONS):
        fit = fly(clean, prev, 0).fit
        prev = monitored_update(fit, model, prev, provenance={"previous": {"file": f"o{i}"}},
                                settings=LawSettings(gamma=1.0,
                                                     on_divergence="rollback")).corrections
    assert prev is not None
    return prev


def matched_model(rig: ClosedLoopModel, scenario: Scenario, at: Corrections,
                  step: float = 0.02) -> HarmonicModel:
    """J_0, J_1 of the simulated rig about ``at``: central differences, noise-free flights."""
    clean = scenario.without_noise()
    m = rig.n_inputs

    def vec(c: Corrections) -> np.ndarray:
        f = fly(clean, c, 0).fit
        return np.r_[f.a0, f.a[0], f.b[0]]

    J0 = np.zeros((3, m))
    J1 = np.zeros((6, 2 * m))
    for j in range(3 * m):
        out = []
        for sign in (1.0, -1.0):
            r0, r, s = np.array(at.r0), np.array(at.r), np.array(at.s)
            if j < m:
                r0[j] += sign * step
            elif j < 2 * m:
                s[0, j - m] += sign * step
            else:
                r[0, j - 2 * m] += sign * step
            out.append(vec(replace(at, r0=r0, r=r, s=s)))
        d = (out[0] - out[1]) / (2 * step)
        if j < m:
            J0[:, j] = d[:3]
        else:
            J1[:, j - m] = d[3:]
    return HarmonicModel(omega=rig.omega, inputs=rig.inputs, outputs=rig.outputs, J0=J0,
                         J=J1[None], method="central-differences")


def phase_error(model: HarmonicModel, degrees: float) -> HarmonicModel:
    """The model with every harmonic response ``G(jkw)`` turned by ``degrees`` (a wrong
    latency, say): ``I - J pinv(J_wrong)`` has eigenvalues ``1 - exp(-j phi)``, of modulus
    ``2 sin(phi / 2)``, > 1 beyond 60 degrees."""
    turn = np.exp(1j * np.radians(degrees))
    J = np.array([complex_to_harmonic(harmonic_to_complex(Jk) * turn) for Jk in model.J])
    return replace(model, J=J, method="wrong-phase")


IDENTIFY_AFTER = 3
IDENTIFY_SEED = 5000


def identified_model(rig: ClosedLoopModel, scenario: Scenario, seed: int = IDENTIFY_SEED,
                     after: int = IDENTIFY_AFTER) -> HarmonicModel:
    """What a user does when the 13-state model converges slowly: learn ``after`` iterations
    with it (gamma = 1, noisy flights), then identify J_0, J_1 about those corrections from
    the perturbation flights of ``ilctool identify --fly-excitation`` (the ``separate``
    design at its default amplitudes, ``alpha_dot`` declared without effect), every flight
    with noise and turbulence; the model carries the standard errors of its entries."""
    prev: Corrections | None = None
    for i in range(after):
        fit = fly(scenario, prev, seed + 100 + i).fit
        prev = monitored_update(fit, rig, prev, provenance={"previous": {"file": f"q{i}"}},
                                settings=LawSettings(gamma=1.0)).corrections
    corrs = excitation_set(ORDER, {"alpha_dot": 0.0}, base=prev)
    experiments = [Experiment(c, fly(scenario, c, seed + i).fit, f"excite_{i:02d}")
                   for i, c in enumerate(corrs)]
    return estimate_jacobians(experiments, ORDER, no_effect=("alpha_dot",)).to_model()


QUAD_RADIUS_M = 1.0
QUAD_PERIOD_S = 2 * np.pi
QUAD_AXES = ("x", "y", "z")


def quad_nominal() -> Any:
    """A circle of 1 m at 1 m height, one lap per 2 pi s (omega = 1 rad/s)."""
    a, b = np.zeros((1, 3)), np.zeros((1, 3))
    a[0, 0] = b[0, 1] = QUAD_RADIUS_M
    return NominalPath(QUAD_PERIOD_S, np.array([0.0, 0.0, 1.0]), a, b)


def quad_model(scenario: Any) -> HarmonicModel:
    """J_0, J_1 from setpoint offset to position of the quad's linear closed loop
    (:func:`ilctool.sim.quad.linear.frequency_response`) on ``scenario``'s plant."""
    w = 2 * np.pi / QUAD_PERIOD_S
    g0, g1 = frequency_response(np.array([0.0, w]), scenario=scenario)
    return HarmonicModel(omega=w, inputs=QUAD_AXES, outputs=QUAD_AXES, J0=np.diag(g0.real),
                         J=complex_to_harmonic(np.diag(g1))[None], method="linear")


def fly_quad_once(scenario: Any, corrections: Corrections | None, seed: int) -> StudyFlight:
    """One quad flight: the setpoints are the nominal circle shaped by the corrections; the
    error is measured against the nominal path, in its phase (inertial frame)."""
    nominal = quad_nominal()
    source = (nominal if corrections is None else
              nominal.shaped(corrections.r0, corrections.r, corrections.s))
    res = simulate_quad(QuadConfig(source, laps=SETTLE + MEASURE, scenario=scenario, seed=seed))
    sched = res.schedule
    lap = np.floor((res.t_s - sched.approach_s) / sched.period_s + 1e-9).astype(int)
    sel = (lap >= SETTLE) & (lap < SETTLE + MEASURE)
    theta = nominal.phase_at(sched.tau_s[sel])
    target = nominal.evaluate(theta)

    def fit_of(pos: np.ndarray) -> FourierFit:
        err = pos[sel] - target
        c = fit_series(theta, err, ORDER, groups=lap[sel])
        return build_fit(c, err, outputs=QUAD_AXES, omega=nominal.omega,
                         circles=range(SETTLE, SETTLE + MEASURE), frame="inertial",
                         phase={"kind": "periodic", "period_s": nominal.period_s,
                                "definition": "the nominal path's phase at the "
                                              "schedule's time"},
                         source={})

    fit = fit_of(res.position_measured)
    return StudyFlight(fit=fit, repeatable=fit_of(res.position).norm(),
                  peak=float(fit.peak_horizontal or 0.0))


__getattr__ = deprecated_names(__name__, globals(), {"Flight": "StudyFlight"})
