"""``ilctool model``: writes the rig's closed-loop model file; bad input gets one line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.io.files import read_model
from ilctool.rig.lqr import LqrWeights, rig_model
from ilctool.rig.parameters import RigParameters


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_writes_a_valid_model_file(tmp_path, capsys):
    path = tmp_path / "model.json"
    code, out, err = run_main(capsys, "model", "-o", str(path))
    assert code == 0, err
    assert "Omega = 4.1463 rad/s" in out and "mu_bar = -27.73 deg" in out
    assert "a_bar = 11.083" in out and "slowest pole real part" in out
    model = read_model(path)
    ref = rig_model()
    np.testing.assert_allclose(model.A_cl, ref.A_cl, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.K, ref.K, rtol=1e-12, atol=1e-12)
    assert model.omega == pytest.approx(RigParameters().omega, rel=1e-15)
    assert model.outputs == ("u", "v", "w")
    assert model.parameters["rig"]["pendulum_length_m"] == 0.59
    assert model.provenance["tool"] == "ilctool model"


def test_options_reach_the_model(tmp_path, capsys):
    path = tmp_path / "m.json"
    code, _, err = run_main(capsys, "model", "-o", str(path), "--radius", "0.4", "--rate",
                            "-3.5", "--pendulum-length", "0.7", "--height", "1.5",
                            "--q", "p=800", "--q", "u=50", "--r", "a=0.5",
                            "--outputs", "u,v,w,p,q")
    assert code == 0, err
    model = read_model(path)
    params = RigParameters(radius_m=0.4, omega_rad_s=-3.5, pendulum_length_m=0.7,
                           height_m=1.5)
    weights = LqrWeights().with_overrides(q={"p": 800, "u": 50}, r={"a": 0.5})
    ref = rig_model(params, weights, ("u", "v", "w", "p", "q"))
    np.testing.assert_allclose(model.A_cl, ref.A_cl, rtol=1e-12, atol=1e-12)
    assert model.omega == -3.5 and model.outputs == ("u", "v", "w", "p", "q")
    assert model.parameters["rig"]["height_m"] == 1.5
    assert model.parameters["lqr"]["q"]["p"] == 800


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    path = tmp_path / "model.json"
    path.write_text("keep")
    code, _, err = run_main(capsys, "model", "-o", str(path))
    assert code == 1 and err.startswith("error:") and "already exists" in err
    assert err.count("\n") == 1
    assert path.read_text() == "keep"
    code, _, err = run_main(capsys, "model", "-o", str(path), "--force")
    assert code == 0, err
    assert read_model(path).n_states == 13


@pytest.mark.parametrize(("args", "needle"), [
    (("--q", "beta=3"), "--q: unknown name 'beta'; valid: u, v, w, u_dot"),
    (("--r", "thrust=3"), "--r: unknown name 'thrust'; valid: a, mu_dot, nu_dot, alpha_dot"),
    (("--q", "u"), "--q expects NAME=W"),
    (("--q", "u=big"), "is not a number"),
    (("--q", "alpha=0"), "alpha"),
    (("--outputs", "u,zz"), "unknown output 'zz'"),
    (("--pendulum-length", "0.2"), "must exceed radius_m"),
    (("--radius", "0"), "radius_m must be positive"),
    (("--rate", "0"), "non-zero"),
    (("--rate", "40"), "thrust"),
])
def test_bad_input_gives_one_line(tmp_path, capsys, args, needle):
    path = tmp_path / "m.json"
    code, out, err = run_main(capsys, "model", "-o", str(path), *args)
    assert code == 1
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert needle in err
    assert not path.exists()


def test_console_entry_point(tmp_path):
    res = subprocess.run([sys.executable, "-m", "ilctool", "model", "-h"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and "Examples:" in res.stdout and "--pendulum-length" in res.stdout


def test_the_workflow_writes_what_rig_model_builds(tmp_path):
    """write_rig_model (what the command calls): the model file holds rig_model's model for the
    same rig and weights; the outcome carries what the summary prints."""
    from ilctool.workflows.rig_model import RigModelRequest, write_rig_model

    done = write_rig_model(RigModelRequest(output=tmp_path / "m.json", radius_m=0.4,
                                           rate_rad_s=4.5, q={"p": 800.0}, r={"a": 0.5},
                                           outputs=["u", "v", "w", "p"]))
    params = RigParameters(radius_m=0.4, omega_rad_s=4.5)
    ref = rig_model(params, LqrWeights().with_overrides(q={"p": 800.0}, r={"a": 0.5}),
                    ("u", "v", "w", "p"))
    model = read_model(done.path)
    np.testing.assert_allclose(model.A_cl, ref.A_cl, rtol=1e-12, atol=1e-12)
    assert model.outputs == ("u", "v", "w", "p") and done.params == params
    assert model.provenance["command"] == "ilctool model"
    assert done.nominal.a_bar == pytest.approx(np.hypot(params.g_m_s2, 4.5**2 * 0.4), rel=1e-12)
    with pytest.raises(ValueError, match="linearization must be one of analytic, numeric"):
        RigModelRequest(output=tmp_path / "x.json", linearization="exact")
    with pytest.raises(TypeError, match="q must be a mapping"):
        RigModelRequest(output=tmp_path / "x.json", q=[("p", 1.0)])
