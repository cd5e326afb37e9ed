"""``ilctool.workflows.export``: one call checks the output, reads the corrections and writes
what the io renderers make of them; refusals write nothing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError, MismatchError, OutputError, OutputExistsError
from ilctool.io.export import EXPORTS, PATH_EXPORTS, render_path_export, ros2_params_yaml
from ilctool.io.files import read_corrections, write_corrections
from ilctool.io.trajectory_export import nominal_trajectory, render_trajectory_export
from ilctool.workflows.export import FORMATS, FRAMES, ExportOptions, run_export
from ilctool.workflows.fit_nominal import load_trajectory
from ilctool.workflows.update_nominal import nominal_record
from tests.transfer_helpers import figure8, learned_corrections

FIGURE8 = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "figure8.csv"


@pytest.fixture
def periodic(tmp_path: Path) -> Path:
    """Setpoint offsets of a periodic figure-eight (a nominal path, no trajectory)."""
    D = np.zeros((3, 3), dtype=complex)
    D[1, 0] = 0.01 - 0.02j
    return learned_corrections(tmp_path / "periodic.json", figure8(10.0), D)


@pytest.fixture
def one_pass(tmp_path: Path) -> Path:
    """Setpoint offsets of one pass of figure8.csv at timescale 2 (a nominal trajectory)."""
    nominal = load_trajectory(FIGURE8, timescale=2.0)
    rng = np.random.default_rng(3)
    corr = Corrections(iteration=1, order=3, omega=2 * math.pi / nominal.period_s,
                       inputs=("x", "y", "z"), r0=rng.normal(0, 0.01, 3),
                       r=rng.normal(0, 0.01, (3, 3)), s=rng.normal(0, 0.01, (3, 3)),
                       nominal=nominal_record(nominal), frame="inertial")
    return write_corrections(tmp_path / "once.json", corr)


def test_formats_are_the_io_exports() -> None:
    assert FORMATS == (*PATH_EXPORTS, *EXPORTS)
    assert FRAMES == ("enu", "ned")


@pytest.mark.parametrize(("changes", "match"), [
    ({"kind": "png"}, "unknown export 'png'"),
    ({"frame": "up"}, "unknown frame 'up'"),
    ({"rate_hz": "fast"}, "rate_hz must be a number"),
    ({"rate_hz": math.nan}, "rate_hz must be a number"),
])
def test_options_are_checked_when_made(tmp_path: Path, changes: dict[str, object],
                                       match: str) -> None:
    given: dict[str, object] = {"corrections_path": tmp_path / "c.json", "kind": "setpoints",
                                "output": tmp_path / "o.csv", **changes}
    with pytest.raises(CorrectionsError, match=match):
        ExportOptions(**given)  # type: ignore[arg-type]


@pytest.mark.parametrize(("kind", "frame", "nominal_only"), [
    ("setpoints", "enu", False), ("setpoints", "ned", False), ("setpoints", "enu", True),
    ("crazyflie", "enu", False)])
def test_a_periodic_path_is_written_as_its_renderer_makes_it(
        periodic: Path, tmp_path: Path, kind: str, frame: str, nominal_only: bool) -> None:
    out = tmp_path / "out.csv"
    outcome = run_export(ExportOptions(periodic, kind, out, nominal_only=nominal_only,
                                       rate_hz=40.0, frame=frame))
    assert outcome.written == out and outcome.trajectory is None
    corr = read_corrections(periodic)
    expected = render_path_export(kind, NominalPath.from_dict(corr.nominal), corr,
                                  nominal_only=nominal_only, rate_hz=40.0, frame=frame)
    assert out.read_text(encoding="utf-8") == expected


def test_one_pass_corrections_give_the_shaped_trajectory(one_pass: Path,
                                                         tmp_path: Path) -> None:
    outcome = run_export(ExportOptions(one_pass, "crazyflie", tmp_path / "shaped.csv"))
    corr = read_corrections(one_pass)
    expected = render_trajectory_export("crazyflie", nominal_trajectory(corr, one_pass.name),
                                        corr)
    assert outcome.trajectory == expected
    assert outcome.written.read_text(encoding="utf-8") == expected.text
    # the coefficients of the same file go the periodic way
    params = run_export(ExportOptions(one_pass, "ros2-params", tmp_path / "p.yaml"))
    assert params.trajectory is None
    assert params.written.read_text(encoding="utf-8") == ros2_params_yaml(corr)


def test_refusals_write_nothing(periodic: Path, one_pass: Path, tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    with pytest.raises(MismatchError, match="its own frame"):
        run_export(ExportOptions(one_pass, "crazyflie", out, frame="ned"))
    with pytest.raises(CorrectionsError, match="--nominal applies to"):
        run_export(ExportOptions(periodic, "ros2-params", out, nominal_only=True))
    assert not out.exists()
    with pytest.raises(OutputError, match="refusing to write over an input"):
        run_export(ExportOptions(periodic, "setpoints", periodic, force=True))
    out.write_text("keep", encoding="utf-8")
    with pytest.raises(OutputExistsError):
        run_export(ExportOptions(periodic, "setpoints", out))
    assert out.read_text(encoding="utf-8") == "keep"
    run_export(ExportOptions(periodic, "setpoints", out, force=True))
    assert out.read_text(encoding="utf-8").startswith("t,x,y,z")


def test_the_old_name_warns_and_writes_the_same(one_pass: Path, tmp_path: Path) -> None:
    from ilctool.workflows import one_pass as module

    with pytest.warns(DeprecationWarning, match="export_shaped moved"):
        export_shaped = module.export_shaped
    path, trajectory = export_shaped(one_pass, "crazyflie", tmp_path / "old.csv")
    new = run_export(ExportOptions(one_pass, "crazyflie", tmp_path / "new.csv"))
    assert path.read_bytes() == new.written.read_bytes() and trajectory == new.trajectory
    with pytest.raises(AttributeError):
        module.no_such_name  # noqa: B018
