"""Transfer of learned corrections to a faster speed and to the next vehicle of a fleet.

Bundled quad, scenario ``default`` (tilt lag, delay, thrust mismatch, wind and drag,
turbulence, motion-capture noise), through the user's files (``identify --method reference``,
``update``, ``transfer``, ``export``):

* **Speed.** The model comes only from flights at the learned speeds: flight 0 (the nominal
  path) of the circle and of the figure-eight at 0.5 m/s (one-speed model) and also at
  0.75 m/s (two-speed model), pooled as ``identify --method reference LOG...`` pools them (a
  circle excites one frequency). Per path, ``--gamma auto`` learns 5 iterations at 0.5 and at
  0.75 m/s; ``transfer`` carries the last corrections to 1.0 m/s, from 0.5 alone and from
  both. Targets: the first flight at 1.0 m/s has <= 0.25x (one speed) and <= 0.15x (two
  speeds) the RMS error against the nominal path of the uncorrected path at 1.0 m/s; learning
  at 1.0 m/s from the transferred start (two speeds) reaches 1.5x the floor at least two
  iterations sooner than from zero (every law of ``--gammas``, same model, same seeds).
* **Fleet.** ``--fleet-size`` quads of one type with ``--spread`` parameter spread
  (:func:`ilctool.sim.quad.fleet.fleet_member`: mass, thrust, drag, tilt lag, delay) each learn
  ``--fleet-iterations`` updates (``--gamma auto``) at 1.0 m/s with the type's model (flight 0
  of the nominal vehicle); ``transfer --fleet`` pools them. A new vehicle (not among them)
  flies the prior: target <= 0.3x the RMS of its uncorrected flight, and ``--gamma auto`` from
  the prior reaches 1.5x its floor in <= 2 updates.

The floor of a vehicle at a speed is :func:`~ilctool.workflows.learn_quad.noise_floor`:
corrections learned on noise-free flights of that vehicle, flown with the noise.

Usage::

    python benchmarks/bench_transfer.py [--paths circle,figure8] [--gammas 0.3,auto]
        [--iterations 8] [--fleet-paths circle] [--fleet-size 10] [--spread 0.1] [--seed 0]

Prints one line per measurement and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.path_runs
from benchmarks.path_runs import rms_curve  # noqa: E402

ORDERS = {"circle": 1, "figure8": 2, "lissajous": 3}
LAPS = 5.0
READ: dict[str, Any] = {"settle": 1}


def fly_nominal(path: str, speed: float, log: Path, seed: int, scenario: Any = "default"
                ) -> Path:
    from ilctool.workflows.quad import fly_quad, path_source, quad_config

    fly_quad(quad_config(path_source(path, speed_m_s=speed), laps=LAPS, scenario=scenario,
                         seed=seed), log, force=True)
    return log


def uncorrected_rms(log: Path, order: int) -> float:
    from ilctool.workflows.learn_quad import _rms
    from ilctool.workflows.setpoint_learning import error_fit, nominal_of, read_flight

    flight = read_flight(log, **READ)
    return _rms(error_fit(flight, nominal_of(flight), order))


def fly_corrections(corr: Path, log: Path, seed: int, order: int,
                    scenario: Any = "default") -> float:
    """Fly a corrections file's shaped path; its RMS against the nominal path, m."""
    from ilctool.workflows.learn_quad import _flight_rms
    from ilctool.workflows.quad import fly_quad, load_setpoints, quad_config
    from ilctool.workflows.setpoint_learning import export_corrections

    table_path = export_corrections(corr, "setpoints", log.with_suffix(".csv"), force=True)
    table, sha = load_setpoints(table_path)
    fly_quad(quad_config(table, laps=LAPS, scenario=scenario, seed=seed,
                         setpoints_sha256=sha), log, force=True)
    return _flight_rms(log, corr, order, READ)


def model_from(logs: list[Path], out: Path) -> Path:
    from ilctool.io.files import write_model
    from ilctool.workflows.setpoint_learning import read_flight
    from ilctool.workflows.setpoint_model import identify_reference

    model, _, _ = identify_reference([read_flight(log, **READ) for log in logs])
    write_model(out, model, force=True)
    return out


def learn_from(start: Path, out: Path, *, model: Path, order: int, iterations: int,
               gamma: float, law: str, seed: int, scenario: Any = "default") -> list[float]:
    """The loop of :func:`~ilctool.workflows.learn_quad.learn_quad` started from the
    corrections ``start`` (flight 0 flies them; flight i seed ``seed + i``); RMS per flight."""
    from ilctool.workflows.learn_quad import _flight_rms, _rms
    from ilctool.workflows.setpoint_learning import update_setpoints

    out.mkdir(parents=True, exist_ok=True)
    log = out / "flight0.mcap"
    fly_corrections(start, log, seed, order, scenario)
    previous, rms = start, []
    for i in range(iterations + 1):
        if i == iterations:
            rms.append(_flight_rms(log, previous, order, READ))
            break
        corr = out / f"corr{i + 1}.json"
        _, fit, _ = update_setpoints(corr, log_path=log, model_path=model, previous_path=previous,
                                     order=order, read_options=READ, gamma=gamma, law=law,
                                     force=True)
        rms.append(_rms(fit))
        log = out / f"flight{i + 1}.mcap"
        fly_corrections(corr, log, seed + i + 1, order, scenario)
        previous = corr
    return rms


def reached(rms: list[float], target: float) -> int | None:
    """First flight index whose RMS is within ``target``."""
    return next((i for i, v in enumerate(rms) if v <= target), None)


def law_of(gamma: str) -> tuple[str, float]:
    return ("kalman", 1.0) if gamma == "auto" else ("fixed", float(gamma))


def speed_part(paths: list[str], gammas: list[str], iterations: int, work: Path, seed: int
               ) -> list[dict[str, Any]]:
    from ilctool.workflows.learn_quad import learn_quad, noise_floor
    from ilctool.workflows.transfer import transfer

    logs = {v: [fly_nominal(p, v, work / f"id_{p}_{v}.mcap", seed) for p in ("circle", "figure8")]
            for v in (0.5, 0.75)}
    m_one = model_from(logs[0.5], work / "model_05.json")
    m_two = model_from(logs[0.5] + logs[0.75], work / "model_05_075.json")
    results = []
    for path in paths:
        t0 = time.perf_counter()
        order = ORDERS[path]
        learned = {}
        for v, m in ((0.5, m_one), (0.75, m_two)):
            run = learn_quad(path, work / f"learn_{path}_{v}", iterations=5, gamma=1.0,
                             law="kalman", order=order, model_path=m, speed_m_s=v, seed=seed,
                             force=True)
            learned[v] = run.iterations[-1].corrections
            print(f"{path:>8} learned at {v} m/s: rms [cm] {rms_curve(run.rms, 2)}", flush=True)
        base = uncorrected_rms(fly_nominal(path, 1.0, work / f"base_{path}.mcap", seed + 50),
                               order)
        firsts = {}
        for label, corrs, m in (("one", [learned[0.5]], m_one),
                                ("two", [learned[0.5], learned[0.75]], m_two)):
            out = work / f"transfer_{path}_{label}.json"
            outcome = transfer(corrs, out, model_path=m, speed_m_s=1.0, force=True)
            first = fly_corrections(out, work / f"first_{path}_{label}.mcap", seed + 50, order)
            firsts[label] = {"rms_m": first, "ratio": first / base,
                             "warnings": list(outcome.warnings),
                             "predicted_sd_mm": outcome.corrections.provenance["transfer"][
                                 "disturbance"]["sd_mm"]}
            print(f"{path:>8} transfer from {label} speed(s) to 1.0 m/s: first flight "
                  f"{first * 100:.2f} cm against {base * 100:.2f} cm uncorrected = "
                  f"{first / base:.3f}x (target {0.25 if label == 'one' else 0.15}x); "
                  f"{len(outcome.warnings)} warning(s)", flush=True)
        floor, _ = noise_floor(path, work / f"floor_{path}", model_path=m_two, order=order,
                               iterations=4, laps=LAPS)
        curves = {}
        for gamma in gammas:
            law, g = law_of(gamma)
            zero = learn_quad(path, work / f"zero_{path}_{gamma}", iterations=iterations,
                              gamma=g, law=law, order=order, model_path=m_two, speed_m_s=1.0,
                              seed=seed + 50, force=True).rms
            warm = learn_from(work / f"transfer_{path}_two.json", work / f"warm_{path}_{gamma}",
                              model=m_two, order=order, iterations=iterations, gamma=g, law=law,
                              seed=seed + 50)
            z, w = reached(zero, 1.5 * floor), reached(warm, 1.5 * floor)
            # not reached from zero within the run: at least one flight after its last
            sooner = None if w is None else (iterations + 1 if z is None else z) - w
            curves[gamma] = {"from_zero_m": zero, "from_transfer_m": warm, "reached_zero": z,
                             "reached_transfer": w, "sooner": sooner,
                             "sooner_is_lower_bound": z is None}
            print(f"{path:>8} gamma {gamma:>4} at 1.0 m/s, floor {floor * 100:.2f} cm: from zero "
                  f"[cm] {rms_curve(zero, 2)} (1.5x floor at flight "
                  f"{'> ' + str(iterations) if z is None else z}); from the transfer "
                  f"{rms_curve(warm, 2)} (at flight {w}): {'>= ' if z is None else ''}{sooner} "
                  "sooner (target >= 2)", flush=True)
        results.append({"path": path, "order": order, "uncorrected_m": base, "floor_m": floor,
                        "transfer": firsts, "learning": curves,
                        "ok": bool(firsts["one"]["ratio"] <= 0.25
                                   and firsts["two"]["ratio"] <= 0.15
                                   and all((c["sooner"] or -1) >= 2 for c in curves.values())),
                        "wall_s": time.perf_counter() - t0})
    return results


def fleet_part(paths: list[str], size: int, spread: float, iterations: int, work: Path,
               seed: int) -> list[dict[str, Any]]:
    from ilctool.sim.quad.fleet import fleet_member
    from ilctool.workflows.learn_quad import learn_quad, noise_floor
    from ilctool.workflows.transfer import fleet_prior

    logs = [fly_nominal(p, 1.0, work / f"fleet_id_{p}.mcap", seed) for p in ("circle", "figure8")]
    model = model_from(logs, work / "fleet_model.json")
    results = []
    for path in paths:
        t0 = time.perf_counter()
        order = ORDERS[path]
        corrs = []
        for j in range(size):
            run = learn_quad(path, work / f"fleet_{path}_{j}", iterations=iterations, gamma=1.0,
                             law="kalman", order=order, model_path=model,
                             scenario=fleet_member(j, spread), seed=seed + 100 * j, force=True)
            last = run.iterations[-1].corrections
            assert last is not None
            corrs.append(last)
        prior = work / f"fleet_{path}_prior.json"
        outcome = fleet_prior(corrs, prior, model_path=model, force=True)
        new = fleet_member(size, spread)  # a vehicle not among those pooled
        s_new = seed + 100 * size
        base = uncorrected_rms(fly_nominal(path, 1.0, work / f"fleet_{path}_new0.mcap", s_new,
                                           new), order)
        floor, _ = noise_floor(path, work / f"fleet_{path}_floor", model_path=model,
                               order=order, scenario=new, iterations=4, laps=LAPS)
        warm = learn_from(prior, work / f"fleet_{path}_warm", model=model, order=order,
                          iterations=3, gamma=1.0, law="kalman", seed=s_new, scenario=new)
        zero = learn_quad(path, work / f"fleet_{path}_zero", iterations=3, gamma=1.0,
                          law="kalman", order=order, model_path=model, scenario=new, seed=s_new,
                          force=True).rms
        w = reached(warm, 1.5 * floor)
        z = reached(zero, 1.5 * floor)
        print(f"{path:>8} fleet of {size} ({spread:g} spread, spread of the prior "
              f"{outcome.corrections.provenance['transfer']['spread_sd_mm']:.2f} mm): new "
              f"vehicle uncorrected {base * 100:.2f} cm, with the prior {warm[0] * 100:.2f} cm = "
              f"{warm[0] / base:.3f}x (target 0.3x); --gamma auto from the prior [cm] "
              f"{rms_curve(warm, 2)}, floor {floor * 100:.2f} cm: 1.5x floor after {w} "
              f"update(s) (target <= 2); from zero {rms_curve(zero, 2)} (after {z})",
              flush=True)
        results.append({"path": path, "size": size, "spread": spread, "uncorrected_m": base,
                        "floor_m": floor, "with_prior_m": warm, "from_zero_m": zero,
                        "ratio": warm[0] / base, "updates_to_floor": w,
                        "updates_to_floor_from_zero": z,
                        "ok": bool(warm[0] / base <= 0.3 and w is not None and w <= 2),
                        "wall_s": time.perf_counter() - t0})
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default="circle,figure8")
    ap.add_argument("--gammas", default="0.3,auto")
    ap.add_argument("--iterations", type=int, default=8,
                    help="updates at 1.0 m/s from zero and from the transfer")
    ap.add_argument("--fleet-paths", default="circle", help="'' skips the fleet")
    ap.add_argument("--fleet-size", type=int, default=10)
    ap.add_argument("--fleet-iterations", type=int, default=3)
    ap.add_argument("--spread", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        speed = (speed_part([p for p in args.paths.split(",") if p],
                            args.gammas.split(","), args.iterations, work, args.seed)
                 if args.paths else [])
        fleet = (fleet_part([p for p in args.fleet_paths.split(",") if p], args.fleet_size,
                            args.spread, args.fleet_iterations, work, args.seed)
                 if args.fleet_paths else [])
    print(json.dumps({"benchmark": "transfer", "speed": speed, "fleet": fleet}))


if __name__ == "__main__":
    main()
