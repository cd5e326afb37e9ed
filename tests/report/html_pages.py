"""Report targets of every kind, made small and fast, and their HTML pages (for the browser and
page tests): a rig ``learn`` run, a quad ``learn --vehicle quad`` run, a folder of fits with
their corrections, one fit file, and a ``batch`` output directory with a bad log."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

KINDS = ("learn", "quad", "fits", "fit", "batch")


def make_targets(root: Path) -> dict[str, Path]:
    """One target of each kind under ``root`` (seeded simulator flights)."""
    from ilctool.cli.main import main
    from ilctool.workflows.learn import LearnConfig, run_learning
    from ilctool.workflows.learn_quad import learn_quad

    run1 = root / "run1"
    run_learning(LearnConfig(iterations=2, seed=0, hard_limits={"a": 6.0, "mu_dot": 6.0,
                                                            "nu_dot": 6.0, "alpha_dot": 6.0}),
                 run1)
    runq = root / "runq"
    learn_quad("circle", runq, iterations=1, gamma=0.3, laps=4.0)
    fits = root / "fits"
    fits.mkdir()
    for name in ("fit00.json", "fit01.json", "fit02.json", "iter00.mcap", "iter01.mcap",
                 "iter02.mcap", "corr01.json", "corr02.json", "model.json"):
        shutil.copy(run1 / name, fits / name)
    logs = root / "logs"
    logs.mkdir()
    for i in range(3):
        shutil.copy(run1 / f"iter0{i}.mcap", logs / f"flight{i}.mcap")
    (logs / "broken.mcap").write_bytes(b"not a log")
    with pytest.raises(SystemExit) as done:
        main(["batch", "fit", str(logs / "*.mcap"), "--out", str(root / "batch"),
              "--workers", "0"])
    assert done.value.code in (0, 1, None)  # a bad log is a row, not a failed batch
    return {"learn": run1, "quad": runq, "fits": fits, "fit": fits / "fit01.json",
            "batch": root / "batch"}


def make_pages(root: Path, targets: dict[str, Path]) -> dict[str, Path]:
    """The HTML page of each target of :func:`make_targets`."""
    from ilctool.report.gather_kinds import gather
    from ilctool.report.html import write_page

    return {kind: write_page(gather(target), root / f"{kind}.html")
            for kind, target in targets.items()}
