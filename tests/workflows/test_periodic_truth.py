"""Simulator truth for every path type: the bundled quad flies a circle, a figure-eight (x-y
and x-z) and a Lissajous 3:2; ``fit --path periodic --frame inertial`` of its log, with the
phase aligned to the flown path (``nominal``), gives the steady error of the linear closed loop
``(G(j k w) - 1) c_k`` on the path's harmonics ``c_k`` (:mod:`ilctool.sim.quad.linear`), in
every log format; ``--order auto`` picks the highest harmonic of the error.

The paths are small (0.2 m scale, flown with the period of the 1 m path at 1 m/s: 2.4 to
4.4 cm of error) so that the linear truth holds to 0.1 mm (the tilt geometry is second order in
the tilt); ``noise-only`` adds the mocap and estimator noise that the standard errors measure.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.paths.nominal import NominalPath
from ilctool.io.writers import write_log
from ilctool.sim.paths import CirclePath, Figure8Path, LissajousPath
from ilctool.sim.paths import Path as SimPath
from ilctool.sim.quad.linear import steady_error
from ilctool.sim.quad.recording import quad_recording
from ilctool.sim.quad.schedule import PathSource
from ilctool.workflows.fit import fit_log
from ilctool.workflows.quad import fly_quad, quad_config

FORMATS = ("mcap", "rosbag2", "rosbag2-mcap", "rosbag1")
SUFFIX = {"mcap": ".mcap", "rosbag2": "", "rosbag2-mcap": "_mcap", "rosbag1": ".bag"}

#: name -> (path flown, the 1 m path whose period at 1 m/s it is flown with, highest harmonic)
PATHS: dict[str, tuple[SimPath, SimPath, int]] = {
    "circle": (CirclePath(0.2), CirclePath(1.0), 1),
    "figure8": (Figure8Path(0.2), Figure8Path(), 2),
    "figure8-xz": (Figure8Path(0.2, plane="xz"), Figure8Path(plane="xz"), 2),
    "lissajous": (LissajousPath(0.12, 0.12), LissajousPath(), 3),
}
LAPS, SETTLE = 6.0, 1
#: 99.9 % quantile of Student's t with 3 degrees of freedom (4 or more laps: the lap-spread SE).
T3_999 = 12.9


def _nominal(name: str) -> NominalPath:
    path, big, _ = PATHS[name]
    return NominalPath.from_function(path.position, big.period_for_speed(1.0))


def _truth(name: str, scenario: str) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) of the linear loop's steady error, (N, 3) each, m."""
    n = PATHS[name][2]
    err = steady_error(_nominal(name), scenario=scenario)
    a, b = np.zeros((n, 3)), np.zeros((n, 3))
    m = min(n, err.order)
    a[:m], b[:m] = err.a[:m], err.b[:m]
    return a, b


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """(path, scenario) -> directory of its logs: ``none`` as mcap, ``noise-only`` in every
    format (one flight, written four times)."""
    out: dict[tuple[str, str], Path] = {}
    for name, (path, big, _) in PATHS.items():
        src = PathSource(path, big.period_for_speed(1.0))
        for scenario in ("none", "noise-only"):
            d = tmp_path_factory.mktemp(f"{name}-{scenario}")
            flight = fly_quad(quad_config(src, laps=LAPS, scenario=scenario, seed=1))
            rec = quad_recording(flight.result, "crazyswarm2")
            for fmt in FORMATS if scenario == "noise-only" else ("mcap",):
                write_log(d / f"flight{SUFFIX[fmt]}", rec, fmt)
            out[name, scenario] = d
    return out


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    return int(exc.value.code or 0), out, err


def _fit(log: Path, name: str, **kw: object):  # noqa: ANN202
    return fit_log(log, path_kind="periodic", frame="inertial", circles="all", settle=SETTLE,
                   nominal=_nominal(name), **{"order": PATHS[name][2], **kw})


@pytest.mark.parametrize("name", list(PATHS))
def test_without_noise_the_fit_is_the_linear_truth(logs: dict, name: str) -> None:
    fit = _fit(logs[name, "none"] / "flight.mcap", name)
    a, b = _truth(name, "none")
    assert fit.frame == "inertial" and fit.outputs == ("x", "y", "z")
    assert fit.phase is not None and fit.phase["aligned"] is True
    assert fit.phase["period_s"] == pytest.approx(_nominal(name).period_s, rel=1e-4)
    assert len(fit.circles) >= 4
    assert max(np.abs(a).max(), np.abs(b).max()) > 0.02  # 2.4 to 4.4 cm of error
    # measured 8e-6 (Lissajous) to 1e-4 m (circle): tilt geometry, second order in the tilt
    np.testing.assert_allclose(fit.a, a, atol=1.5e-4)
    np.testing.assert_allclose(fit.b, b, atol=1.5e-4)
    np.testing.assert_allclose(fit.a0, 0.0, atol=1e-4)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("name", list(PATHS))
def test_with_noise_the_truth_is_within_the_standard_errors(logs: dict, name: str,
                                                            fmt: str) -> None:
    fit = _fit(logs[name, "noise-only"] / f"flight{SUFFIX[fmt]}", name)
    a, b = _truth(name, "noise-only")
    z = np.concatenate([((fit.a - a) / fit.a_se).ravel(), ((fit.b - b) / fit.b_se).ravel(),
                        (fit.a0 / fit.a0_se).ravel()])
    z = z[np.isfinite(z)]  # a figure-eight in x-y has no z motion: its SE can be 0 / 0
    assert z.size >= 9
    # Each |z| below Student's t(3) 99.9 % (measured max 4.1), and together near 1 (rms
    # measured 0.73 to 1.53 over 5 laps: a lap-spread SE of n laps has n - 1 degrees of freedom)
    assert np.abs(z).max() < T3_999
    assert np.sqrt(np.mean(z**2)) < 3.0
    # the noise is much below the error it is measured against
    assert fit.a_se.max() < 0.1 * max(np.abs(a).max(), np.abs(b).max())


def test_unaligned_phase_starts_at_the_first_lap(logs: dict) -> None:
    """Without a nominal path t0 is the start of the first complete lap: the same harmonics
    turned by k times the phase offset (amplitudes unchanged)."""
    log = logs["figure8", "none"] / "flight.mcap"
    aligned = _fit(log, "figure8")
    plain = fit_log(log, path_kind="periodic", frame="inertial", circles="all", settle=SETTLE,
                    order=2)
    assert plain.phase is not None and plain.phase["aligned"] is False
    assert plain.phase["t0_s"] == pytest.approx(plain.phase["t_start_s"], abs=1e-9)
    # (the laps differ by a fraction of a lap: 2.5e-5 m of the slow integrator mode)
    np.testing.assert_allclose(np.hypot(plain.a, plain.b), np.hypot(aligned.a, aligned.b),
                               atol=1e-4)
    dt = aligned.phase["t0_s"] - plain.phase["t0_s"]  # type: ignore[index]
    phi = 2 * np.pi * dt / aligned.phase["period_s"]  # type: ignore[index]
    k = np.arange(1, 3)[:, None]
    # c_k e^{j k theta}: theta_plain = theta_aligned + phi -> c_plain = c_aligned e^{-j k phi}
    c_al = aligned.a - 1j * aligned.b
    c_pl = plain.a - 1j * plain.b
    np.testing.assert_allclose(c_pl, c_al * np.exp(-1j * k * phi), atol=1e-4)


def test_order_auto_picks_the_highest_harmonic(logs: dict, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A circle's error in the inertial frame is at k = 1 only; a Lissajous 3:2 at k = 2, 3."""
    out = tmp_path / "fit.json"
    log = logs["circle", "noise-only"] / "flight.mcap"
    code, printed, err = run(["fit", str(log), "--path", "periodic", "--frame", "inertial",
                              "--order", "auto", "--circles", "all", "--settle", "1",
                              "-o", str(out)], capsys)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["order"] == 1
    assert doc["order_choice"]["per_output"] == {"x": 1, "y": 1, "z": 0}
    assert "order: order 1: highest harmonic" in printed and "x: N=1" in printed
    fit = _fit(logs["lissajous", "noise-only"] / "flight.mcap", "lissajous", order="auto")
    assert fit.order == 3 and fit.order_choice is not None
    assert fit.order_choice["per_output"] == {"x": 3, "y": 2, "z": 0}


def test_cli_nominal_aligns_the_phase(logs: dict, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    """``fit --nominal TABLE.csv``: the phase of the setpoint table flown (row 0 = phase 0),
    the coefficients those of :func:`fit_log` with the nominal path."""
    from ilctool.io.files import read_fit
    from ilctool.io.setpoints import write_setpoints

    table = tmp_path / "figure8.csv"
    write_setpoints(table, _nominal("figure8"))
    log = logs["figure8", "none"] / "flight.mcap"
    out = tmp_path / "fit.json"
    code, printed, err = run(["fit", str(log), "--path", "periodic", "--frame", "inertial",
                              "--order", "2", "--circles", "all", "--settle", "1",
                              "--nominal", str(table), "-o", str(out)], capsys)
    assert code == 0, err
    assert "(aligned to the nominal path)" in printed
    fit = read_fit(out)
    a, b = _truth("figure8", "none")
    np.testing.assert_allclose(fit.a, a, atol=1.5e-4)
    np.testing.assert_allclose(fit.b, b, atol=1.5e-4)


@pytest.mark.parametrize("args, message", [
    (["--path", "periodic", "--circles", "40"], "only 5 complete lap(s) of iteration 0 "
                                                "after skipping 1 settling lap(s)"),
    (["--path", "periodic", "--frame", "rotating"], "rotating frame is the circle's"),
    (["--path", "auto", "--frame", "rotating"], "the reference is not a circle"),
    (["--path", "circle", "--nominal", "NOMINAL"], "use it with --path periodic"),
    (["--path", "periodic", "--nominal", "OTHER"], "is not the nominal path's"),
])
def test_cli_bad_periodic_options_are_one_line(logs: dict, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               args: list[str], message: str) -> None:
    from ilctool.io.setpoints import write_setpoints

    write_setpoints(tmp_path / "nominal.csv", _nominal("figure8"))
    other = _nominal("figure8")
    write_setpoints(tmp_path / "other.csv", NominalPath(other.period_s * 1.5, other.a0,
                                                        other.a, other.b))
    args = [str(tmp_path / "nominal.csv") if a == "NOMINAL" else
            str(tmp_path / "other.csv") if a == "OTHER" else a for a in args]
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", str(logs["figure8", "none"] / "flight.mcap"), "--settle", "1",
                        *args, "-o", str(out)], capsys)
    assert code == 1
    assert err.startswith("error: flight.mcap: ") and message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("args, option", [
    (["--path", "periodic", "--frame", "body"], "--frame"),
    (["--path", "spiral"], "--path"),
])
def test_cli_unknown_path_or_frame_is_a_usage_error(logs: dict, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str],
                                                    args: list[str], option: str) -> None:
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", str(logs["figure8", "none"] / "flight.mcap"), *args,
                        "-o", str(out)], capsys)
    assert code == 2 and f"Invalid value for '{option}'" in err and not out.exists()


def test_cli_refuses_a_climbing_helix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Not periodic: a helix climbing 0.31 m a lap is refused with the drift it measured."""
    import pandas as pd

    t = np.arange(0.0, 30.0, 0.01)
    th = 2 * np.pi * t / 5.0
    ref = np.column_stack([0.5 * np.sin(th), 0.25 * np.sin(2 * th), 1.0 + 0.31 * t / 5.0])
    log = tmp_path / "helix.csv"
    cols = {"t_s": t}
    for topic in ("/vehicle/pose", "/vehicle/reference"):
        for i, ax in enumerate("xyz"):
            cols[f"{topic}.{ax}"] = ref[:, i]
    pd.DataFrame(cols).to_csv(log, index=False)
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", str(log), "--path", "periodic", "-o", str(out)], capsys)
    assert code == 1 and not out.exists()
    assert re.search(r"drifts 0\.3\d* m per lap in z", err)  # measured 0.307
    assert len(err.strip().splitlines()) == 1
