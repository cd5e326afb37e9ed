"""``ilctool.workflows.transfer`` over files: closed-form answers, warnings, refusals, and the
files ``export`` and ``update --previous`` read."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ilctool.core.paths.nominal import NominalPath
from ilctool.errors import MismatchError, ModelError, OutputExistsError
from ilctool.io import files
from ilctool.workflows.transfer import fleet_prior, path_speed, transfer
from tests.transfer_helpers import figure8, gains, learned_corrections, model_with

ORDER = 2
rng = np.random.default_rng(11)
D0 = (rng.normal(size=(ORDER + 1, 3)) + 1j * rng.normal(size=(ORDER + 1, 3))) * 0.02
D1 = (rng.normal(size=(ORDER + 1, 3)) + 1j * rng.normal(size=(ORDER + 1, 3))) * 0.01
D0[0] = D0[0].real
D1[0] = D1[0].real


def exact(nominal: NominalPath, D: np.ndarray) -> np.ndarray:
    G = gains(nominal.omega, ORDER)
    N = np.zeros((ORDER + 1, 3), dtype=complex)
    N[0] = nominal.a0
    N[1:] = nominal.a - 1j * nominal.b
    return -((G - 1.0) * N + D) / G


@pytest.fixture
def learned(tmp_path):
    slow, medium = figure8(12.0), figure8(8.0)
    a = learned_corrections(tmp_path / "slow.json", slow, D0 + D1 * slow.omega)
    b = learned_corrections(tmp_path / "medium.json", medium, D0 + D1 * medium.omega)
    files.write_model(tmp_path / "model.json", model_with([0.3, 2.0]))
    return tmp_path, a, b


def test_two_speeds_transfer_the_linear_disturbance_exactly(learned):
    d, a, b = learned
    target = figure8(6.0)
    out = transfer([a, b], d / "fast.json", model_path=d / "model.json",
                   speed_m_s=path_speed(target))
    assert math.isclose(out.period_s, 6.0, rel_tol=1e-9)
    corr = files.read_corrections(d / "fast.json")
    C = exact(target, D0 + D1 * target.omega)
    np.testing.assert_allclose(corr.r0, C[0].real, atol=1e-9)
    np.testing.assert_allclose(corr.r, C[1:].real, atol=1e-9)
    np.testing.assert_allclose(corr.s, -C[1:].imag, atol=1e-9)
    assert corr.iteration == 0 and corr.method == "transfer" and corr.order == ORDER
    assert NominalPath.from_dict(corr.nominal).period_s == pytest.approx(6.0)
    # the Kalman state carries the transfer's uncertainty, which the extrapolation widens
    assert corr.filter is not None
    np.testing.assert_allclose(corr.filter.covariance[1], out.result.covariance[1])
    assert np.all(np.diag(corr.filter.covariance[1]) > 1e-6)  # beyond the learned 1 mm
    doc = json.loads((d / "fast.json").read_text())
    block = doc["provenance"]["transfer"]
    assert block["disturbance"]["degree"] == 1
    assert [x["file"] for x in block["learned"]] == ["slow.json", "medium.json"]
    assert doc["provenance"]["model"]["sha256"] == files.sha256_file(d / "model.json")
    # the speed lies beyond the learned ones: said, in the file and in the outcome
    assert any("above the learned speeds" in w for w in doc["provenance"]["warnings"])
    assert out.warnings == tuple(doc["provenance"]["warnings"])


def test_timescale_and_one_speed(learned):
    d, a, _ = learned
    out = transfer([a], d / "half.json", model_path=d / "model.json", timescale=0.5)
    assert out.period_s == pytest.approx(6.0)
    corr = files.read_corrections(d / "half.json")
    slow = figure8(12.0)
    C = exact(figure8(6.0), D0 + D1 * slow.omega)  # one speed: D held where it was learned
    np.testing.assert_allclose(corr.r, C[1:].real, atol=1e-9)
    assert out.result.disturbance.degree == 0


def test_warnings_fire_outside_the_identified_range_only(learned, caplog):
    d, a, b = learned
    files.write_model(d / "narrow.json", model_with([0.5, 1.0]))
    # period 8: k = 1, 2 at 0.785 and 1.57 rad/s; 1.57 lies 57 % above 1.0
    out = transfer([a, b], d / "m.json", model_path=d / "narrow.json", timescale=8.0 / 12.0)
    texts = [w for w in out.warnings if "identified" in w]
    assert len(texts) == 1 and "harmonic 2" in texts[0] and "57 % above" in texts[0]
    assert not any("learned speeds" in w for w in out.warnings)  # 8 s was learned
    assert any(r.message.startswith("warning: harmonic 2") for r in caplog.records)
    inside = transfer([a, b], d / "i.json", model_path=d / "model.json", timescale=10.0 / 12.0)
    assert inside.warnings == ()
    # below the slowest identified frequency: said too
    slow = transfer([a, b], d / "s.json", model_path=d / "narrow.json", timescale=4.0)
    assert any("below the frequencies the model was identified at" in w for w in slow.warnings)


def test_large_residuals_are_a_warning(tmp_path):
    files.write_model(tmp_path / "model.json", model_with([0.1, 3.0]))
    paths = []
    for i, T in enumerate((16.0, 12.0, 9.0, 7.0)):
        nom = figure8(T)
        bump = 0.05 if i == 2 else 0.0  # one speed's disturbance off any quadratic
        paths.append(learned_corrections(tmp_path / f"c{i}.json", nom,
                                         D0 + D1 * nom.omega + bump))
    out = transfer(paths, tmp_path / "o.json", model_path=tmp_path / "model.json",
                   timescale=1.0)
    assert out.result.disturbance.degree == 2
    assert any("leaves residuals" in w for w in out.warnings)


def test_phase_shifted_nominal_is_aligned(learned, tmp_path):
    d, a, _ = learned
    # the same figure-eight, its phase 0 a quarter lap later, learned at 8 s
    medium = figure8(8.0)
    phi = 0.5 * math.pi
    k = np.arange(1, ORDER + 1)
    Nc = (medium.a - 1j * medium.b) * np.exp(1j * k * phi)[:, None]
    shifted = NominalPath(8.0, medium.a0, Nc.real, -Nc.imag)
    Dm = (D0 + D1 * medium.omega) * np.exp(1j * np.arange(ORDER + 1) * phi)[:, None]
    b = learned_corrections(tmp_path / "shifted.json", shifted, Dm)
    target = figure8(6.0)
    out = transfer([a, b], d / "fast.json", model_path=d / "model.json", timescale=0.5)
    C = exact(target, D0 + D1 * target.omega)
    np.testing.assert_allclose(out.result.correction, C, atol=1e-6)
    learned_block = out.corrections.provenance["transfer"]["learned"]
    assert learned_block[1]["phase_shift_rad"] == pytest.approx(phi, abs=1e-6)


def test_refusals_are_one_line_and_write_nothing(learned, tmp_path):
    d, a, _ = learned
    circle = NominalPath(8.0, np.zeros(3), np.array([[1.0, 0, 0], [0, 0, 0]]),
                         np.array([[0, 1.0, 0], [0, 0, 0]]))
    other = learned_corrections(tmp_path / "circle.json", circle, D0)
    with pytest.raises(MismatchError, match=r"circle\.json: its nominal path differs"):
        transfer([a, other], d / "x.json", model_path=d / "model.json", timescale=1.0)
    files.write_model(d / "bare.json", model_with([0.5], reference_fit=False))
    with pytest.raises(ModelError, match=r"bare\.json: no frequency response"):
        transfer([a], d / "x.json", model_path=d / "bare.json", timescale=1.0)
    with pytest.raises(MismatchError, match="exactly one"):
        transfer([a], d / "x.json", model_path=d / "model.json")
    assert not (d / "x.json").exists()
    (d / "keep.json").write_text("keep")
    with pytest.raises(OutputExistsError):
        transfer([a], d / "keep.json", model_path=d / "model.json", timescale=1.0)
    assert (d / "keep.json").read_text() == "keep"


def test_fleet_prior_pools_the_vehicles_and_carries_their_spread(tmp_path):
    files.write_model(tmp_path / "model.json", model_with([0.3, 2.0]))
    nom = figure8(8.0)
    r = np.random.default_rng(2)
    Ds = [D0 + 0.01 * (r.normal(size=D0.shape) + 1j * r.normal(size=D0.shape))
          for _ in range(5)]
    for D in Ds:
        D[0] = D[0].real
    paths = [learned_corrections(tmp_path / f"cf{i}.json", nom, D, kalman=False)
             for i, D in enumerate(Ds)]
    out = fleet_prior(paths, tmp_path / "prior.json", model_path=tmp_path / "model.json")
    corr = files.read_corrections(tmp_path / "prior.json")
    C = exact(nom, np.mean(Ds, axis=0))
    np.testing.assert_allclose(corr.r, C[1:].real, atol=1e-9)
    assert corr.filter is not None  # a prior, whatever law the vehicles learned with
    assert any("no uncertainty recorded" in w for w in out.warnings)
    vecs = np.array([np.r_[D[1].real, -D[1].imag] for D in Ds])
    np.testing.assert_allclose(corr.filter.covariance[1],
                               np.cov(vecs, rowvar=False) * 1.2, atol=1e-12)
    assert out.corrections.provenance["transfer"]["kind"] == "fleet"
    with pytest.raises(MismatchError, match="different periods"):
        fleet_prior([paths[0], learned_corrections(tmp_path / "fast.json", figure8(6.0), D0)],
                    tmp_path / "p2.json")


def test_the_next_kalman_update_weighs_the_flight_against_the_transfer(learned):
    """The filter's prior is the transfer's covariance P: the estimate of the first flight's
    error is the Kalman one, ``K e`` with ``K = P (P + R)^-1`` (the prediction being zero)."""
    from ilctool.core.types import FourierFit
    from ilctool.workflows.setpoint_model import model_at
    from ilctool.workflows.update import update

    d, a, b = learned
    out = transfer([a, b], d / "fast.json", model_path=d / "model.json", timescale=0.5)
    corr = out.corrections
    assert corr.filter is not None
    rng_ = np.random.default_rng(4)
    se = np.full((ORDER + 1, 3), 0.002)
    # a flight as the transfer expects it: error ~ N(0, P + R) per harmonic
    draws = [rng_.multivariate_normal(np.zeros(len(P)), P + np.diag(
        np.r_[se[k], se[k]][:len(P)] ** 2)) for k, P in enumerate(corr.filter.covariance)]
    a_ = np.array([v[:3] for v in draws[1:]])
    b_ = np.array([v[3:] for v in draws[1:]])
    fit = FourierFit(order=ORDER, omega=corr.omega, outputs=("x", "y", "z"), a0=draws[0],
                     a=a_, b=b_, a0_se=se[0], a_se=se[1:], b_se=se[1:],
                     circles=(1, 2, 3), rms=np.zeros(3), peak=np.zeros(3),
                     peak_horizontal=0.0, source={"file": "synthetic"})
    model = model_at(files.read_model(d / "model.json"), corr.omega, ORDER)
    step = update(fit, model, corr, gamma=1.0, law="kalman")
    assert step.corrections.monitor["verdict"] == "ok"
    estimate = step.corrections.monitor["estimate"]
    for k in range(1, ORDER + 1):
        P = corr.filter.covariance[k]
        R = np.diag(np.r_[se[k], se[k]] ** 2)
        y = np.r_[fit.a[k - 1], fit.b[k - 1]]
        expected = P @ np.linalg.solve(P + R, y)
        got = np.r_[estimate["a"][k - 1], estimate["b"][k - 1]]
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-9)


def test_a_trajectory_flown_once_keeps_its_pieces_at_the_new_timescale():
    """Offsets of one pass of a polynomial trajectory, learned at timescale 2, sent to a pass
    twice as fast: the same pieces, started with timescale 1 (what export --format crazyflie
    writes)."""
    from ilctool.core.types import Corrections
    from ilctool.workflows.transfer import _trajectory_at

    record = {"file": "figure8.csv", "sha256": "0" * 64, "timescale": 2.0, "relative": True,
              "durations_s": [1.0, 2.0], "coefficients": [[0.0] * 32, [0.0] * 32],
              "pieces": 2, "duration_s": 3.0}
    corr = Corrections(iteration=1, order=1, omega=2 * np.pi / 6.0, inputs=("x", "y", "z"),
                       r0=np.zeros(3), r=np.zeros((1, 3)), s=np.zeros((1, 3)),
                       nominal={"period_s": 6.0, "trajectory": record})
    out = _trajectory_at([corr], 3.0)
    assert out is not None and out["timescale"] == pytest.approx(1.0)
    assert out["durations_s"] == record["durations_s"] and out["sha256"] == record["sha256"]
    periodic = Corrections(iteration=1, order=1, omega=1.0, inputs=("x", "y", "z"),
                           r0=np.zeros(3), r=np.zeros((1, 3)), s=np.zeros((1, 3)),
                           nominal={"period_s": 6.0})
    assert _trajectory_at([periodic], 3.0) is None


def test_the_library_transfers_objects_in_memory(learned):
    """``ilctool.transfer_corrections``: the same transfer from Corrections in memory."""
    import ilctool

    d, a, b = learned
    target = figure8(6.0)
    pairs = [(files.read_corrections(p), p.name) for p in (a, b)]
    out = ilctool.transfer_corrections(pairs, files.read_model(d / "model.json"), period_s=6.0)
    C = exact(target, D0 + D1 * target.omega)
    got = np.vstack([out.corrections.r0, out.corrections.r - 1j * out.corrections.s])
    np.testing.assert_allclose(got, C[: got.shape[0]], atol=1e-9)
    assert isinstance(out, ilctool.TransferOutcome)


@pytest.mark.parametrize(("given", "match"), [
    ({"fleet": True, "speed_m_s": 1.0}, "--fleet pools vehicles at their own speed"),
    ({"fleet": True, "timescale": 0.5}, "--fleet pools vehicles at their own speed"),
    ({"speed_m_s": 1.0}, "--model is required"),
    ({"model_path": "m.json"}, "give one of --speed and --timescale"),
    ({"model_path": "m.json", "speed_m_s": 1.0, "timescale": 0.5},
     "give one of --speed and --timescale"),
])
def test_transfer_options_are_checked_when_made(given, match):
    from ilctool.workflows.transfer import TransferOptions

    with pytest.raises(MismatchError, match=match):
        TransferOptions(["a.json"], "out.json", **given)


def test_run_transfer_is_transfer_or_fleet_prior(learned):
    from ilctool.workflows.transfer import TransferOptions, run_transfer

    d, a, b = learned
    options = TransferOptions([a, b], d / "fast.json", model_path=d / "model.json",
                              timescale=0.5)
    assert options.corrections == (a, b)
    outcome = run_transfer(options)
    direct = transfer([a, b], d / "direct.json", model_path=d / "model.json", timescale=0.5)
    assert outcome.written == d / "fast.json" and outcome.period_s == direct.period_s
    np.testing.assert_array_equal(files.read_corrections(outcome.written).r,
                                  files.read_corrections(direct.written).r)
    pooled = run_transfer(TransferOptions([a, a], d / "prior.json", fleet=True))
    direct = fleet_prior([a, a], d / "prior2.json")
    assert pooled.written == d / "prior.json"
    np.testing.assert_array_equal(files.read_corrections(pooled.written).r,
                                  files.read_corrections(direct.written).r)
