"""What a newcomer meets first: one convention for a missing input, refusals before
any output, help with the examples last, quiet runs, wording, and updates that refuse a fit of
another iteration than the corrections it names."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import COMMANDS, main
from ilctool.core.types import Corrections, FourierFit
from ilctool.errors import MismatchError
from ilctool.workflows.update import check_flown

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_logs" / "paper_before_learning.mcap"


def run(capfd, *args: str) -> tuple[int, str, str]:
    """``ilctool ARGS`` in this process, through the console script's error boundary."""
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out, err = capfd.readouterr()
    return int(exc.value.code or 0), out, err


@pytest.mark.parametrize("args", [
    ("fit", "missing.mcap", "-o", "fit.json"),
    ("inspect", "missing.mcap"),
    ("update", "missing.mcap", "--model", "model.json", "-o", "corr.json"),
    ("identify", "missing.mcap", "-o", "id.json"),
    ("identify", "x.mcap", "--method", "rls", "--prior", "missing.json", "-o", "id.json"),
])
def test_missing_input_is_one_line_exit_1(capfd, tmp_path, monkeypatch, args):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capfd, *args)
    missing = next(a for a in args if a.startswith("missing"))
    assert code == 1 and out == ""
    assert err.splitlines() == [f"error: {missing}: no such file or directory"]


def test_missing_fit_file_same_convention(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capfd, "update", "--fit", "missing.json", "--model", "m.json",
                       "-o", "c.json")
    assert code == 1 and len(err.splitlines()) == 1 and err.startswith("error: ")


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_shows_examples_after_options(capfd, name):
    code, out, _ = run(capfd, name, "--help")
    assert code == 0
    assert "Examples:" in out, f"{name} --help has no examples"
    assert out.index("Options:") < out.index("Examples:")
    assert "SPEC" not in out  # no reference to a document users do not have


def test_group_help_examples_after_commands(capfd):
    _, out, _ = run(capfd, "--help")
    assert out.index("Options:") < out.index("Commands:") < out.index("Examples:")


def test_learn_refuses_non_empty_directory_before_its_header(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("run1").mkdir()
    Path("run1/keep.txt").write_text("mine")
    code, out, err = run(capfd, "learn", "--out", "run1", "--iterations", "1")
    assert code == 1 and out == ""
    assert err.strip() == "error: run1: directory is not empty (use --force to reuse it)"
    assert sorted(p.name for p in Path("run1").iterdir()) == ["keep.txt"]


def test_quiet_silences_summaries_not_errors(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capfd, "-q", "model", "-o", "model.json")
    assert code == 0 and out == "" and err == "" and Path("model.json").exists()
    code, out, err = run(capfd, "-q", "model", "-o", "model.json")
    assert code == 1 and out == "" and "already exists" in err
    code, out, _ = run(capfd, "-q", "inspect", str(SAMPLE))  # the description asked for
    assert code == 0 and "circle:" in out


def test_simulate_says_what_it_flies_and_counts_right(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capfd, "simulate", "-o", "one.mcap", "--circles", "1",
                         "--scenario", "none")
    assert code == 0
    assert out.startswith("Flew 1 circle (") and "1 circles" not in out
    assert "flying 1 circle of scenario 'none' (seed 0) into one.mcap" in err


def test_lambda_shows_its_default(capfd):
    from ilctool.core.learning.regularized import DEFAULT_LAMBDA

    _, out, _ = run(capfd, "update", "--help")
    text = " ".join(out.split())
    assert f"--lambda FLOAT cvxpy: ridge weight on the change of the coefficients. " \
           f"[default: {DEFAULT_LAMBDA:g}]" in text


def _fit(iteration: int | None) -> FourierFit:
    z = np.zeros((1, 3))
    return FourierFit(order=1, omega=4.1, outputs=("u", "v", "w"), a0=np.zeros(3), a=z, b=z,
                      a0_se=np.zeros(3), a_se=z, b_se=z, circles=(2, 3, 4),
                      source={} if iteration is None else {"iteration": iteration})


def _corr(iteration: int) -> Corrections:
    return Corrections(iteration=iteration, order=1, omega=4.1, inputs=("a",), r0=np.zeros(1),
                       r=np.zeros((1, 1)), s=np.zeros((1, 1)))


def test_check_flown():
    check_flown(_fit(0), None)
    check_flown(_fit(1), _corr(1))
    check_flown(_fit(None), _corr(3))  # a log without an iteration topic: nothing to check
    with pytest.raises(MismatchError, match=r"fit0.json: fit of iteration 0 but --previous "
                                            r"corr1.json is iteration 1"):
        check_flown(_fit(0), _corr(1), fit_name="fit0.json", previous_name="corr1.json")
    with pytest.raises(MismatchError, match="fit of iteration 2 .* no --previous"):
        check_flown(_fit(2), None)


def test_update_refuses_fit_of_another_iteration(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(SAMPLE, "flight0.mcap")
    assert run(capfd, "model", "-o", "model.json")[0] == 0
    assert run(capfd, "fit", "flight0.mcap", "-o", "fit0.json")[0] == 0
    assert run(capfd, "update", "--fit", "fit0.json", "--model", "model.json",
               "-o", "corr1.json")[0] == 0
    code, out, err = run(capfd, "update", "--fit", "fit0.json", "--model", "model.json",
                         "--previous", "corr1.json", "-o", "corr2.json")
    assert code == 1 and out == "" and not Path("corr2.json").exists()
    assert err.splitlines() == [
        "error: fit0.json: fit of iteration 0 but --previous corr1.json is iteration 1 "
        "(flown in iteration 1); give the matching files, or --force-iteration to update "
        "anyway"]
    code, out, err = run(capfd, "update", "flight0.mcap", "--model", "model.json",
                         "--previous", "corr1.json", "-o", "corr2.json")
    assert code == 1 and "flight0.mcap: fit of iteration 0" in err
    code, out, _ = run(capfd, "update", "--fit", "fit0.json", "--model", "model.json",
                       "--previous", "corr1.json", "-o", "corr2.json", "--force-iteration")
    assert code == 0 and "wrote corr2.json (iteration 2" in out


def test_fly_excitation_default_puts_no_correction_on_alpha_dot(capfd, tmp_path, monkeypatch):
    """The README's first identify example, without --no-effect: alpha_dot is neither excited
    nor identified, so the update leaves it at zero."""
    from ilctool.io.files import read_corrections, read_model, write_fit
    from ilctool.workflows.fit import fit_log

    monkeypatch.chdir(tmp_path)
    code, out, err = run(capfd, "identify", "--fly-excitation", "exc", "--scenario",
                         "noise-only", "--circles", "1", "--settle", "1", "-o", "id.json")
    assert code == 0, err
    assert "not exciting alpha_dot" in err
    assert "10 log(s)" in out  # baseline + 3 inputs x (k = 0, cos 1, sin 1): not alpha_dot
    model = read_model("id.json")
    j = model.inputs.index("alpha_dot")
    assert np.all(model.J0[:, j] == 0) and np.all(model.J[0][:, [j, j + len(model.inputs)]] == 0)
    write_fit("fit0.json", fit_log(SAMPLE))
    code, out, err = run(capfd, "update", "--fit", "fit0.json", "--model", "id.json",
                         "-o", "corr1.json")
    assert code == 0, err
    corr = read_corrections("corr1.json")
    assert abs(corr.r0[j]) < 1e-12 and np.all(np.abs(corr.r[:, j]) < 1e-12)
    assert np.all(np.abs(corr.s[:, j]) < 1e-12) and abs(corr.r0[0]) > 1e-3
