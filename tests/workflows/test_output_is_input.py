"""An output equal to one of the inputs is refused by the workflows themselves (library API), not
only by the CLI: one-line :class:`OutputError`, whatever ``force`` says, before anything is read
or flown, and the input is left as it was. The same through the CLI: one line, exit 1.

The inputs are a few bytes each: the refusal comes before any of them is parsed, so a refusal
that came later (after reading) would fail these tests with a parse error instead.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ilctool.cli.main import main
from ilctool.errors import OutputError, OutputExistsError

CONTENT = b"an input: must stay as it is\n"


def _file(path: Path) -> Path:
    path.write_bytes(CONTENT)
    return path


def _refused(error: pytest.ExceptionInfo[BaseException], path: Path) -> None:
    text = str(error.value)
    assert len(text.splitlines()) == 1
    assert text.startswith(f"{path}: is the input") and "even with --force" in text
    assert path.read_bytes() == CONTENT


# ------------------------------------------------------------------------------------------
# library API
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("force", [False, True])
def test_simulate_refuses_its_corrections_or_scenario_file(tmp_path, force):
    from ilctool import simulate

    corr = _file(tmp_path / "corr.json")
    with pytest.raises(OutputError) as err:
        simulate(corr, corrections=corr, circles=0.5, force=force)
    _refused(err, corr)
    scen = _file(tmp_path / "scen.toml")
    with pytest.raises(OutputError) as err:
        simulate(str(scen), scenario=str(scen), circles=0.5, force=force)
    _refused(err, scen)


def test_simulate_scenario_name_is_not_a_file(tmp_path, monkeypatch):
    # "paper" names the bundled scenario; an output called "paper" only has to be free
    from ilctool.workflows.simulate import source_files

    monkeypatch.chdir(tmp_path)
    _file(tmp_path / "paper")
    assert source_files("paper", "default", None, tmp_path / "missing.json") == []
    with pytest.raises(OutputExistsError, match="already exists"):
        from ilctool import simulate

        simulate("paper", scenario="paper", circles=0.5)


def test_fly_and_fly_quad_refuse_the_files_their_config_came_from(tmp_path):
    from ilctool.workflows.quad import fly_quad, path_source, quad_config
    from ilctool.workflows.simulate import flight_config, fly

    config = flight_config(scenario="none", circles=0.5)
    corr = _file(tmp_path / "corr.json")
    with pytest.raises(OutputError) as err:
        fly(config, corr, force=True, inputs=[corr])
    _refused(err, corr)
    table = _file(tmp_path / "path.csv")
    qconfig = quad_config(path_source("circle"), laps=0.5, scenario="none")
    with pytest.raises(OutputError) as err:
        fly_quad(qconfig, table, force=True, inputs=[table])
    _refused(err, table)


@pytest.mark.parametrize("role", ["model_path", "fit_path", "previous_path", "reference_path"])
def test_update_files_refuses_an_input_as_output(tmp_path, role):
    from ilctool.workflows.update import update_files

    files = {r: _file(tmp_path / f"{r}.json")
             for r in ("model_path", "fit_path", "previous_path", "reference_path")}
    with pytest.raises(OutputError) as err:
        update_files(files[role], force=True, **files)
    _refused(err, files[role])


def test_update_files_refuses_the_log_as_save_fit_or_an_export(tmp_path):
    from ilctool.workflows.update import update_files

    log, model = _file(tmp_path / "flight.mcap"), _file(tmp_path / "model.json")
    with pytest.raises(OutputError) as err:
        update_files(tmp_path / "corr.json", model_path=model, log_path=log, save_fit=log,
                     force=True)
    _refused(err, log)
    assert not (tmp_path / "corr.json").exists()
    # an export beside the output lands on an input: refused before anything is written
    from ilctool.io.export import export_path

    target = export_path("ros2-params", tmp_path / "corr.json")
    _file(target)
    with pytest.raises(OutputError) as err:
        update_files(tmp_path / "corr.json", model_path=model, fit_path=target,
                     exports=("ros2-params",), force=True)
    _refused(err, target)


@pytest.mark.parametrize("role", ["logs", "corrections", "prior_path", "reference_path",
                                  "flown"])
def test_identify_files_refuses_an_input_as_output(tmp_path, role):
    from ilctool.workflows.identify_files import identify_files

    log, corr = _file(tmp_path / "a.mcap"), _file(tmp_path / "c.json")
    prior, ref = _file(tmp_path / "prior.json"), _file(tmp_path / "ref.json")
    flown_corr = _file(tmp_path / "flown.json")
    target = {"logs": log, "corrections": corr, "prior_path": prior, "reference_path": ref,
              "flown": flown_corr}[role]
    with pytest.raises(OutputError) as err:
        identify_files(target, [log], corrections=[corr], prior_path=prior, method="rls",
                       reference_path=ref, flown={str(log): str(flown_corr)}, force=True)
    _refused(err, target)


def test_render_report_refuses_the_run_directory(tmp_path):
    from ilctool.io.files import write_fit
    from ilctool.report.figures import render_report
    from ilctool.report.history import format_table, load_run
    from tests.report.test_report import _fit

    run_dir = tmp_path / "run.png"
    run_dir.mkdir()
    write_fit(run_dir / "f0.json", _fit(0))
    run = load_run(run_dir)
    with pytest.raises(OutputError, match="is the input"):
        render_report(run, run_dir, format_table(run), force=True)
    assert sorted(p.name for p in run_dir.iterdir()) == ["f0.json"]


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------
def _cli(capfd, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out, err = capfd.readouterr()
    return int(exc.value.code or 0), out, err


def test_cli_refuses_an_input_as_output(capfd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("corr.json", "scen.toml", "path.csv", "model.json", "fit.json", "a.mcap"):
        _file(tmp_path / name)
    cases = [
        ("simulate", "-o", "corr.json", "--corrections", "corr.json", "--circles", "0.5"),
        ("simulate", "-o", "scen.toml", "--scenario", "scen.toml"),
        ("simulate", "--vehicle", "quad", "--path", "path.csv", "-o", "path.csv"),
        ("update", "--fit", "fit.json", "--model", "model.json", "-o", "model.json"),
        ("identify", "a.mcap", "-o", "a.mcap"),
    ]
    for args in cases:
        code, out, err = _cli(capfd, *args, "--force")
        target = args[args.index("-o") + 1]
        assert code == 1 and out == "", args
        assert err.splitlines() == [f"error: {target}: is the input {target}; refusing to "
                                    "write over an input (even with --force)"], args
        assert (tmp_path / target).read_bytes() == CONTENT


def test_cli_report_refuses_a_file_of_the_run(capfd, tmp_path, monkeypatch):
    # a learning run whose history names a log with a figure's suffix: -o on it is refused
    import json

    from ilctool.io.files import write_fit
    from tests.report.test_report import _fit

    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    write_fit(run / "f0.json", _fit(0))
    _file(run / "flight.png")
    (run / "history.json").write_text(json.dumps({
        "format": "ilctool.history/1", "settings": {},
        "iterations": [{"iteration": 0, "fit": "f0.json", "log": "flight.png"}]}))
    target = str(Path("run") / "flight.png")
    code, out, err = _cli(capfd, "report", "run", "-o", target, "--force")
    assert code == 1 and out == ""  # nothing printed, not even the table
    assert err.splitlines() == [f"error: {target}: is the input {target}; refusing to write "
                                "over an input (even with --force)"]
    assert (run / "flight.png").read_bytes() == CONTENT
