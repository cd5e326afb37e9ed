"""Valid files the hostile tests start from (generated here, once per session)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.core.types import Corrections, FourierFit
from ilctool.io import files


@pytest.fixture(scope="session")
def valid_dir(tmp_path_factory) -> Path:
    """A directory with a model (13 states), a matching fit and zero corrections."""
    from ilctool.rig.parameters import RigParameters
    from ilctool.sim.rig.run import controller_model

    d = tmp_path_factory.mktemp("valid")
    model = controller_model(RigParameters())
    files.write_model(d / "model.json", model)
    rng = np.random.default_rng(0)
    p = model.n_outputs
    fit = FourierFit(order=1, omega=model.omega, outputs=model.outputs,
                     a0=rng.normal(scale=0.05, size=p), a=rng.normal(scale=0.05, size=(1, p)),
                     b=rng.normal(scale=0.05, size=(1, p)), a0_se=np.full(p, 1e-3),
                     a_se=np.full((1, p), 1e-3), b_se=np.full((1, p), 1e-3), circles=(2, 3, 4),
                     source={"file": "x.mcap", "sha256": "0" * 64})
    files.write_fit(d / "fit.json", fit)
    m = model.n_inputs
    files.write_corrections(d / "corr.json", Corrections(
        iteration=0, order=1, omega=model.omega, inputs=model.inputs, r0=np.zeros(m),
        r=np.zeros((1, m)), s=np.zeros((1, m)), gamma=0.3, method="pinv"))
    return d


@pytest.fixture(scope="session")
def sim_log(tmp_path_factory) -> Path:
    """A short simulated flight (2.5 circles, scenario none) as MCAP."""
    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    path = tmp_path_factory.mktemp("log") / "log.mcap"
    write_log(path, to_recording(simulate(SimConfig(scenario="none", circles=2.5))), "mcap")
    return path
