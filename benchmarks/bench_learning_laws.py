"""Learning laws on the bundled rig: every fixed gamma beside ``--gamma auto``.

Each run flies the paper's protocol in memory (``paper`` scenario, 2 settling + 3 measured
circles, order 1, iteration i flown with seed ``seed + i``), fits the measured error exactly as
``ilctool fit`` does (same :func:`~ilctool.core.fourier.fit_series` on the motion-capture
error; an equality the test checks) and updates with
:func:`ilctool.workflows.monitored.monitored_update`, the function ``ilctool update`` and
``ilctool learn`` call. Measured per iteration:

- ``repeatable``: norm of the fitted-harmonic coefficients (a0, a1, b1) of the *true* error,
  seen in the motion-capture frame (its tilt is a repeatable disturbance learning acts on) but
  without the motion-capture noise; it holds the flight's turbulence response, as the oracle's
  does with the same seed;
- ``peak``: the peak horizontal error as measured (what ``ilctool learn`` prints).

The oracle: corrections learned without noise (the scenario minus noise and turbulence, 30
iterations at gamma = 1), flown with the noise and the same seeds; ratios are law / oracle,
averaged over iterations 3-10 and the seeds.

The same law table on the bundled quad (:mod:`ilctool.sim.quad`, scenario ``default``, a 1 m
circle at 1 rad/s; corrections are setpoint offsets, the error is measured against the nominal
path) with the linear closed loop of the ``default`` plant and of the ``none`` one.

Beside every fixed gamma, ``auto`` (the ``kalman`` law, which also learns the error of the
model's J_k from the flights) and ``auto, J as given`` (the same law with ``learn_model=False``:
the model's J_k as they are).

Three models on the rig: ``rig``, the 13-state model of the controller (what ``ilctool model``
gives; the paper scenario's wind drag, pendulum length and rate lag leave its slowest mode
contracting by 0.76 per iteration even at gamma = 1); ``matched``, J_k at the operating
point identified by central differences on noise-free flights about the oracle's corrections
(the best an identification can do), with which gamma = 1 is near the floor after three
iterations (the rig is nonlinear: J at zero corrections differs by about 25 %) and noise is
what is left; and ``identified``, what a user gets from ``ilctool identify`` (perturbation
flights with noise about the corrections of three iterations with the 13-state model; with
standard errors of its entries, which the Kalman law takes into account).

With the 13-state model the excess over the oracle is the transient of a model 25-75 % off a
nonlinear rig, not noise: ``bound`` flies the corrections of learners that see no noise at
all (gamma = 1; Broyden's exact secant update of the stacked map; Newton with J measured
about every iterate, which takes 24 extra flights an iteration) with the noise, so their
ratio is what no law learning from noisy flights can beat. Scenarios with the matched model:
a rig change (thrust gain x 0.9 from iteration 5) and a wrong model (J_1 turned by 70
degrees, so gamma = 1 diverges) learned with ``--on-divergence rollback``.

Usage::

    python benchmarks/bench_learning_laws.py [--seeds 0 100 200 300 400 500] [--iterations 10]

Prints tables and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit, HarmonicModel
from ilctool.rig.parameters import RigParameters
from ilctool.sim.disturbances import ThrustGain
from ilctool.sim.rig.run import controller_model
from ilctool.sim.scenarios import Scenario, load_scenario
from ilctool.workflows.law_study import (
    ORACLE_ITERATIONS,
    ORDER,
    SETTLE,
    Run,
    StudyFlight,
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

FIXED_GAMMAS = (0.3, 0.5, 1.0)
WRONG_PHASE_DEG = 70.0
Model = ClosedLoopModel | HarmonicModel


def standard_error_check(scenario: Scenario, corrections: Corrections, seeds: Sequence[int],
                         settle: Sequence[int] = (SETTLE, 2 * SETTLE)) -> dict[str, Any]:
    """Are a fit's standard errors the spread of its coefficients? Fixed ``corrections`` flown
    with every seed: the root-mean-square standard error of each coefficient (a0, a1, b1 over
    u, v, w) over the across-seed standard deviation of the coefficient itself, with ``SETTLE``
    settling circles and with twice as many (a start transient left in the measured circles
    would inflate the circle-to-circle spread and so the ratio). With n seeds the ratio is
    known to about 1 / sqrt(2 (n - 1)) (22 % for 12 seeds)."""
    out: dict[str, Any] = {}
    for n_settle in settle:
        ys, ses = [], []
        for seed in seeds:
            f = fly(scenario, corrections, seed, settle=n_settle).fit
            ys.append(np.r_[f.a0, f.a[0], f.b[0]])
            ses.append(np.r_[f.a0_se, f.a_se[0], f.b_se[0]])
        spread = np.std(ys, axis=0, ddof=1)
        rms_se = np.sqrt(np.mean(np.square(ses), axis=0))
        ratio = rms_se / spread
        out[f"settle {n_settle}"] = {"spread_m": spread.round(5).tolist(),
                                     "rms_se_m": rms_se.round(5).tolist(),
                                     "ratio": ratio.round(3).tolist(),
                                     "mean_ratio": float(np.mean(ratio))}
    return out


def law_table(model: Model, paper: Scenario, oracle: Corrections, seeds: Sequence[int],
              iterations: int) -> dict[str, Any]:
    """Repeatable and peak error of every law against the oracle's, iterations 3..end."""
    runs: dict[str, list[Run]] = {}
    for seed in seeds:
        runs.setdefault("oracle", []).append(
            Run([fly(paper, oracle, seed + i) for i in range(iterations + 1)], [], []))
        for g in FIXED_GAMMAS:
            runs.setdefault(f"gamma {g:g}", []).append(
                learn(model, lambda i: paper, seed, iterations, gamma=g))
        runs.setdefault("auto", []).append(
            learn(model, lambda i: paper, seed, iterations, law="kalman"))
        runs.setdefault("auto, J as given", []).append(
            learn(model, lambda i: paper, seed, iterations, law="kalman", learn_model=False))
    rep_o = np.mean([r.rep()[3:] for r in runs["oracle"]])
    peak_o = np.mean([r.peaks()[3:] for r in runs["oracle"]])
    out: dict[str, Any] = {}
    for name, rs in runs.items():
        rep = np.array([r.rep() for r in rs])
        peak = np.array([r.peaks() for r in rs])
        alarms = [(seed, i) for seed, r in zip(seeds, rs, strict=True)
                  for i, v in enumerate(r.verdicts) if v == "diverged"]
        out[name] = {"repeatable_ratio": float(rep[:, 3:].mean() / rep_o),
                     "peak_ratio": float(peak[:, 3:].mean() / peak_o),
                     "repeatable_m": rep.mean(axis=0).tolist(),
                     "peak_m": peak.mean(axis=0).tolist(),
                     "first_iteration_m": float(rep[:, 1].mean()),
                     "divergence_alarms": alarms}
    return out


#: Iteration from which the rig-change experiment flies the weaker thrust.
RIG_CHANGE_AT = 5


def rig_change(model: Model, paper: Scenario, seeds: Sequence[int], iterations: int,
               at: int = RIG_CHANGE_AT, gain: float = 0.9) -> dict[str, Any]:
    """Thrust gain x ``gain`` from iteration ``at``: caught, and iterations to re-converge
    (repeatable error within 1.5x the changed rig's oracle)."""
    changed = replace(paper, thrust=ThrustGain(gain=paper.thrust.gain * gain),
                      name="paper-weaker-thrust")
    oracle2 = oracle_corrections(model, changed)

    def scen(i: int) -> Scenario:
        return changed if i >= at else paper

    out: dict[str, Any] = {}
    for name, law, g in (("auto", "kalman", 1.0), ("gamma 0.3", "fixed", 0.3),
                         ("gamma 1", "fixed", 1.0)):
        caught, recon, ratios = [], [], []
        for seed in seeds:
            run = learn(model, scen, seed, iterations, law=law, gamma=g)
            ref = np.array([fly(changed, oracle2, seed + i).repeatable
                            for i in range(iterations + 1)])
            r = run.rep() / ref
            ratios.append(r.tolist())
            caught.append(run.verdicts[at] == "diverged")
            after = [i for i in range(at + 1, iterations + 1) if r[i] <= 1.5]
            recon.append(after[0] - at if after else None)
        out[name] = {"caught": caught, "iterations_to_reconverge": recon,
                     "ratio_to_changed_oracle": np.mean(ratios, axis=0).round(3).tolist()}
    return out


def wrong_model(model: HarmonicModel, paper: Scenario, seeds: Sequence[int],
                iterations: int) -> dict[str, Any]:
    """J_1 with a 70 degree phase error: gamma = 1 diverges (|1 - exp(-j 70 deg)| = 1.15); with
    rollback the divergence is caught, the best corrections re-flown and the step halved
    (|1 - 0.5 exp(-j 70 deg)| = 0.95)."""
    wrong = phase_error(model, WRONG_PHASE_DEG)
    out: dict[str, Any] = {}
    for name, law, g, od in (("gamma 1", "fixed", 1.0, "warn"),
                             ("gamma 1 + rollback", "fixed", 1.0, "rollback"),
                             ("auto + rollback", "kalman", 1.0, "rollback")):
        rows = []
        for seed in seeds:
            run = learn(wrong, lambda i: paper, seed, iterations, law=law, gamma=g,
                        on_divergence=od)
            rep = run.rep()
            flagged = [i for i, v in enumerate(run.verdicts) if v == "diverged"]
            # flight i+1 flies what the update after flight i wrote: after a rollback it must
            # not be worse than the best flight before it
            worse = []
            for i, a in enumerate(run.actions):
                if a == "rollback":
                    worse.append(float(rep[i + 1] / rep[: i + 1].min()))
            rows.append({"repeatable_m": rep.round(4).tolist(), "flagged": flagged,
                         "crashed_at": run.crashed_at,
                         "rollbacks": [i for i, a in enumerate(run.actions) if a == "rollback"],
                         "rolled_back_vs_best": worse,
                         "final_vs_best": float(rep[-1] / rep.min())})
        out[name] = rows
    return out


def _unstacked(v: np.ndarray, like: Corrections) -> Corrections:
    m = like.n_inputs
    return replace(like, r0=v[:m], s=v[m:2 * m][None], r=v[2 * m:3 * m][None])


def _error(fit: FourierFit) -> np.ndarray:
    return np.concatenate([fit.harmonic_error(k) for k in range(ORDER + 1)])


def noise_free_learners(model: ClosedLoopModel, scenario: Scenario, iterations: int,
                        step: float = 0.02) -> dict[str, list[Corrections]]:
    r"""Corrections of learners that see no noise at all, iteration by iteration, on the
    stacked map c -> e (every harmonic; J the model's, block-diagonal, to start):

    - ``gamma 1``: the model as given;
    - ``exact secants``: Broyden's update of the stacked J (the coupling between harmonics
      learned too) from each pair of consecutive flights, exact since the fits are noise-free;
    - ``exact secants, per harmonic``: the same per harmonic block (no coupling);
    - ``exact multi-secant``: the least change of the model's J that explains every pair of
      flights so far, :math:`J = J_m + (\Delta E - J_m \Delta C) \Delta C^+`;
    - ``exact local J``: Newton's step with J measured about every iterate by central
      differences (24 extra flights per iteration: information a learning run does not have).

    The secant learners are what a learner can take from the flights alone, without noise.
    """
    from scipy.linalg import block_diag

    from ilctool.core.learning.pinv import model_jacobians

    clean = scenario.without_noise()
    zero = Corrections.zero(ORDER, model.omega, model.inputs)
    Js = model_jacobians(model, ORDER)
    J_model = block_diag(*Js)
    rows = np.cumsum([0] + [len(J) for J in Js])
    cols = np.cumsum([0] + [J.shape[1] for J in Js])

    def err(v: np.ndarray) -> np.ndarray:
        return _error(fly(clean, _unstacked(v, zero), 0).fit)

    def local(v: np.ndarray) -> np.ndarray:
        out = []
        for j in range(v.size):
            d = np.zeros(v.size)
            d[j] = step
            out.append((err(v + d) - err(v - d)) / (2 * step))
        return np.column_stack(out)

    def broyden(J: np.ndarray, dv: np.ndarray, de: np.ndarray, blocks: bool) -> np.ndarray:
        J = J.copy()
        if not blocks:
            return J + np.outer(de - J @ dv, dv) / float(dv @ dv)
        for r0, r1, c0, c1 in zip(rows[:-1], rows[1:], cols[:-1], cols[1:], strict=True):
            d = dv[c0:c1]
            if float(d @ d) > 0.0:
                J[r0:r1, c0:c1] += np.outer(de[r0:r1] - J[r0:r1] @ dv, d) / float(d @ d)
        return J

    learners: dict[str, list[Corrections]] = {}
    for name in ("gamma 1", "exact secants", "exact secants, per harmonic",
                 "exact multi-secant", "exact local J"):
        v = np.zeros(J_model.shape[1])
        J = J_model.copy()
        seq = [zero]
        dvs: list[np.ndarray] = []
        des: list[np.ndarray] = []
        e = err(v)
        for _ in range(iterations):
            if name == "exact local J":
                J = local(v)
            dv = -np.linalg.pinv(J) @ e
            v = v + dv
            e_new = err(v)
            dvs.append(dv)
            des.append(e_new - e)
            if name == "exact secants":
                J = broyden(J, dv, e_new - e, blocks=False)
            elif name == "exact secants, per harmonic":
                J = broyden(J, dv, e_new - e, blocks=True)
            elif name == "exact multi-secant":
                C, E = np.column_stack(dvs), np.column_stack(des)
                J = J_model + (E - J_model @ C) @ np.linalg.pinv(C)
            e = e_new
            seq.append(replace(_unstacked(v, zero), iteration=len(seq)))
        learners[name] = seq
    return learners


def bound_table(model: ClosedLoopModel, paper: Scenario, oracle: Corrections,
                seeds: Sequence[int], iterations: int) -> dict[str, Any]:
    """The noise-free learners' corrections flown with the noise (iteration i with seed
    ``seed + i``, as every law), against the oracle: what no learning law that sees noise can
    beat, in the issue's units."""
    learners = noise_free_learners(model, paper, iterations)
    orc = np.array([[fly(paper, oracle, s + i).repeatable for i in range(iterations + 1)]
                    for s in seeds])
    out: dict[str, Any] = {}
    for name, seq in learners.items():
        clean = np.array([fly(paper.without_noise(), c, 0).repeatable for c in seq])
        rep = np.array([[fly(paper, c, s + i).repeatable for i, c in enumerate(seq)]
                        for s in seeds])
        out[name] = {"repeatable_ratio": float(rep[:, 3:].mean() / orc[:, 3:].mean()),
                     "noise_free_over_floor": (clean / orc.mean()).round(2).tolist()}
    return out


# ----------------------------------------------------------------------------- the bundled quad

def quad_laws(seeds: Sequence[int], iterations: int) -> dict[str, Any]:
    """The law table on the quad (``default`` scenario), with the linear model of the
    ``none`` plant (no tilt lag, delay, thrust or drag error: a nominal model) and of the
    ``default`` one (the linear truth)."""
    from ilctool.sim.quad.scenarios import load_quad_scenario

    scen = load_quad_scenario("default")
    clean = replace(scen, noise=type(scen.noise)(), turbulence=type(scen.turbulence)(),
                    name="default-repeatable")
    out: dict[str, Any] = {}
    for label, model in (("nominal", quad_model("none")), ("matched", quad_model(scen))):
        prev: Corrections | None = None
        for i in range(ORACLE_ITERATIONS):
            fit = fly_quad_once(clean, prev, 0).fit
            prev = monitored_update(fit, model, prev, provenance={"previous": {"file": f"o{i}"}},
                                    settings=LawSettings(gamma=1.0,
                                                         on_divergence="rollback")).corrections
        oracle = prev
        runs: dict[str, list[list[StudyFlight]]] = {}
        for seed in seeds:
            runs.setdefault("oracle", []).append(
                [fly_quad_once(scen, oracle, seed + i) for i in range(iterations + 1)])
            for name, law, g, learn_j in [
                    *((f"gamma {g:g}", "fixed", g, False) for g in FIXED_GAMMAS),
                    ("auto", "kalman", 1.0, True), ("auto, J as given", "kalman", 1.0, False)]:
                flights: list[StudyFlight] = []
                p: Corrections | None = None
                for i in range(iterations + 1):
                    f = fly_quad_once(scen, p, seed + i)
                    flights.append(f)
                    p = monitored_update(f.fit, model, p,
                                         settings=LawSettings(law=law, gamma=g,
                                                              learn_model=learn_j)).corrections
                runs.setdefault(name, []).append(flights)
        rep_o = np.mean([[f.repeatable for f in r[3:]] for r in runs["oracle"]])
        peak_o = np.mean([[f.peak for f in r[3:]] for r in runs["oracle"]])
        out[label] = {name: {
            "repeatable_ratio": float(np.mean([[f.repeatable for f in r[3:]] for r in rs])
                                      / rep_o),
            "peak_ratio": float(np.mean([[f.peak for f in r[3:]] for r in rs]) / peak_o),
            "first_iteration_m": float(np.mean([r[1].repeatable for r in rs]))}
            for name, rs in runs.items()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 100, 200, 300, 400, 500])
    ap.add_argument("--iterations", type=int, default=10,
                    help=f"flights per run, at least {RIG_CHANGE_AT + 1} (the rig changes at "
                         f"iteration {RIG_CHANGE_AT})")
    args = ap.parse_args()
    if args.iterations <= RIG_CHANGE_AT:
        ap.error(f"--iterations must be at least {RIG_CHANGE_AT + 1}: the rig-change experiment "
                 f"changes the rig at iteration {RIG_CHANGE_AT}")
    t0 = time.perf_counter()
    paper = load_scenario("paper")
    rig = controller_model(RigParameters())
    oracle = oracle_corrections(rig, paper)
    matched = matched_model(rig, paper, oracle)
    result: dict[str, Any] = {"seeds": args.seeds, "iterations": args.iterations}
    se = standard_error_check(paper, oracle, [1000 + i for i in range(12)])
    result["standard_errors"] = se
    print("fit standard errors / across-seed spread of the coefficient, oracle corrections, "
          "12 seeds (a0 u v w, a1 u v w, b1 u v w):")
    for name, row in se.items():
        print(f"{name:>10}  mean {row['mean_ratio']:.2f}  {row['ratio']}")
    identified = identified_model(rig, paper)
    for label, model in (("rig", rig), ("matched", matched), ("identified", identified)):
        table = law_table(model, paper, oracle, args.seeds, args.iterations)
        result[f"laws_{label}_model"] = table
        print(f"\n{label} model: iterations 3-{args.iterations}, {len(args.seeds)} seeds, "
              "ratios to the oracle (learned without noise, flown with it)")
        print(f"{'law':>16}  {'repeatable':>10}  {'peak':>6}  {'it1 [m]':>8}  "
              "false divergence alarms (seed, iteration)")
        for name, row in table.items():
            print(f"{name:>16}  {row['repeatable_ratio']:>10.3f}  {row['peak_ratio']:>6.3f}  "
                  f"{row['first_iteration_m']:>8.4f}  {row['divergence_alarms']}")
        o = np.array(table["oracle"]["repeatable_m"])
        for name in ("gamma 1", "auto", "auto, J as given"):
            print(f"{name:>16}  per iteration / oracle: "
                  f"{(np.array(table[name]['repeatable_m']) / o).round(2).tolist()}")
    bound = bound_table(rig, paper, oracle, args.seeds, args.iterations)
    result["bound_rig_model"] = bound
    print("\nrig model, learners that see no noise (their corrections flown with the noise): "
          "ratio to the oracle, iterations 3-10, and the noise-free error over the floor")
    for name, row in bound.items():
        print(f"{name:>16}  {row['repeatable_ratio']:>10.3f}  {row['noise_free_over_floor']}")
    quad = quad_laws(args.seeds, args.iterations)
    result["quad"] = quad
    for label, table in quad.items():
        print(f"\nquad ({label} linear model), scenario default: iterations 3-{args.iterations}, "
              "ratios to the oracle")
        print(f"{'law':>16}  {'repeatable':>10}  {'peak':>6}  {'it1 [m]':>8}")
        for name, row in table.items():
            print(f"{name:>16}  {row['repeatable_ratio']:>10.3f}  {row['peak_ratio']:>6.3f}  "
                  f"{row['first_iteration_m']:>8.4f}")
    change = rig_change(matched, paper, args.seeds, args.iterations)
    result["rig_change"] = change
    print("\nrig change (thrust gain x 0.9 from iteration 5), matched model:")
    for name, row in change.items():
        print(f"{name:>10}  caught {sum(row['caught'])}/{len(row['caught'])}  re-converged "
              f"after {row['iterations_to_reconverge']}  ratio {row['ratio_to_changed_oracle']}")
    bad = wrong_model(matched, paper, args.seeds, args.iterations)
    result["wrong_model"] = bad
    print(f"\nwrong model (J_1 turned by {WRONG_PHASE_DEG:g} deg):")
    for name, rows in bad.items():
        for seed, row in zip(args.seeds, rows, strict=True):
            crash = (f" CRASHED at iteration {row['crashed_at']}"
                     if row["crashed_at"] is not None else "")
            print(f"{name:>18} seed {seed:>4}: flagged {row['flagged']} rollbacks "
                  f"{row['rollbacks']} rolled-back/best {np.round(row['rolled_back_vs_best'], 3)}"
                  f" |e| {row['repeatable_m']}{crash}")
    result["wall_time_s"] = time.perf_counter() - t0
    print(json.dumps(result))


if __name__ == "__main__":
    main()
