"""Learning on a simulator no one here wrote: rotorpy's Crazyflie with wind flies the exports.

Per path (``circle``, ``figure8``, ``lissajous`` at 1 m/s): flight 0 flies the nominal path's
``setpoints`` table on rotorpy (:func:`ilctool.sim.rotorpy_bridge.fly_rotorpy`: its SE(3)
controller with feed-forward, rotor dynamics, drag, constant 1.17 m/s wind), then
``identify --method reference`` from that flight, and ``--iterations`` times ``update`` ->
``export --format setpoints`` -> rotorpy flies the table; every log goes back through
:mod:`ilctool.workflows.setpoint_learning` (a CSV log read with a ``[table]`` topic map).

Done when: RMS error against the nominal path falls >= 10x in 3 iterations. Needs the optional
extra: ``pip install 'ilctool[rotorpy]'`` (it runs at about 2x real time here).

Usage::

    python benchmarks/bench_rotorpy.py [--paths circle,figure8] [--iterations 3] [--gamma 1]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.path_runs
from benchmarks.path_runs import main_over_paths, rms_curve  # noqa: E402


def run(path: str, work: Path, iterations: int, gamma: float, laps: float) -> dict[str, object]:
    import numpy as np

    from ilctool.core.paths.nominal import NominalPath
    from ilctool.io.files import read_corrections, write_model
    from ilctool.io.setpoints import read_setpoints, setpoint_table
    from ilctool.io.topics import load_topic_map
    from ilctool.sim.rotorpy_bridge import fly_rotorpy, write_topic_map
    from ilctool.workflows import setpoint_learning as stack
    from ilctool.workflows import setpoint_model as stack_model
    from ilctool.workflows.learn_quad import path_order
    from ilctool.workflows.quad import path_source

    t0 = time.perf_counter()
    d = work / path
    d.mkdir(parents=True)
    src = path_source(path)
    table = setpoint_table(NominalPath.from_function(src.path.position, src.period_s))
    fly_rotorpy(table.position, table.period_s, d / "flight0.csv", laps=laps)
    read = {"topic_map": load_topic_map(write_topic_map(d / "rotorpy.toml")), "settle": 1}
    flight0 = stack.read_flight(d / "flight0.csv", **read)
    model, points, _ = stack_model.identify_reference([flight0])
    write_model(d / "model.json", model)
    order = path_order(points)
    rms = [float(np.sqrt(np.sum(stack.error_fit(flight0, stack.nominal_of(flight0),
                                                order).rms ** 2)))]
    prev = None
    for i in range(1, iterations + 1):
        corr = d / f"corr{i}.json"
        stack.update_setpoints(corr, log_path=d / f"flight{i - 1}.csv",
                               model_path=d / "model.json", previous_path=prev, order=order,
                               read_options=read, gamma=gamma)
        stack.export_corrections(corr, "setpoints", d / f"path{i}.csv")
        t = read_setpoints(d / f"path{i}.csv")
        fly_rotorpy(t.position, t.period_s, d / f"flight{i}.csv", laps=laps)
        c = read_corrections(corr)
        nominal = stack._nominal_from(c, corr.name)
        fit = stack.error_fit(stack.read_flight(d / f"flight{i}.csv", **read), nominal, order,
                              flown=nominal.shaped(c.r0, c.r, c.s))
        rms.append(float(np.sqrt(np.sum(fit.rms ** 2))))
        prev = corr
    return {"path": path, "order": order, "rms_m": rms, "drop": rms[0] / rms[-1],
            "ok": bool(rms[0] / min(rms[1:4]) >= 10), "wall_s": time.perf_counter() - t0}


def _describe(r: dict[str, Any]) -> str:
    return f"rms [cm] {rms_curve(r['rms_m'], 3)}; drop {r['drop']:.0f}x"


def main() -> None:
    main_over_paths("rotorpy", __doc__ or "", run, iterations=3, describe=_describe)


if __name__ == "__main__":
    main()
