"""One option set for every command that reads a log: the same names, types, defaults and
help text everywhere, carried as one :class:`~ilctool.cli.options.LogOptions`; global -v/-q
before or after the command's name; --path auto; batch update with every model kind."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner

from ilctool.cli.main import cli, main
from ilctool.cli.options import LOG_OPTION_NAMES, LogOptions
from ilctool.core.paths.circles import Track
from ilctool.errors import SegmentationError
from ilctool.workflows.fit_periodic import detect_path
from tests.in_process import run

DATA = Path(__file__).resolve().parents[1] / "data" / "nanobench"
CIRCLE = DATA / "B2_circle_fast_rep3.csv.gz"
FIGURE8 = DATA / "B3_figure8_fast_rep2.csv.gz"

#: Every command that reads a log.
LOG_COMMANDS: tuple[tuple[str, ...], ...] = (
    ("fit",), ("inspect",), ("update",), ("identify",), ("predict",),
    ("batch", "fit"), ("batch", "update"), ("batch", "inspect"))




def _command(path: tuple[str, ...]) -> click.Command:
    ctx = click.Context(cli)
    cmd: click.Command | None = cli
    for name in path:
        assert isinstance(cmd, click.Group)
        cmd = cmd.get_command(ctx, name)
        assert cmd is not None, path
    assert cmd is not None
    return cmd


def _signature(param: click.Parameter) -> tuple[object, ...]:
    """What a user sees of an option: its flags, type (with choices), default and help."""
    assert isinstance(param, click.Option)
    kind = param.type
    choices = tuple(getattr(kind, "choices", ()) or ())
    return (tuple(param.opts), type(kind).__name__, kind.name, choices, param.default,
            param.show_default, param.help, param.is_flag, param.multiple)


def _help_block(text: str, flag: str) -> str:
    """The lines of ``--help`` that describe ``flag``."""
    lines = text.splitlines()
    lines = lines[lines.index("Options:") + 1:]
    first = next(i for i, line in enumerate(lines) if line.startswith(f"  {flag} ")
                 or line.startswith(f"  {flag},") or line.strip() == flag)
    end = next((i for i in range(first + 1, len(lines))
                if lines[i].lstrip().startswith("-") or not lines[i].strip()), len(lines))
    return " ".join(" ".join(lines[first:end]).split())


def test_every_log_command_has_the_shared_options_the_same_way():
    signatures: dict[str, set[tuple[object, ...]]] = {n: set() for n in LOG_OPTION_NAMES}
    for path in LOG_COMMANDS:
        params = {p.name: p for p in _command(path).params}
        missing = [n for n in LOG_OPTION_NAMES if n not in params]
        assert not missing, (path, missing)
        for name in LOG_OPTION_NAMES:
            signatures[name].add(_signature(params[name]))
        # -o/--output on every one (batch keeps --out as an alias)
        out = next(p for p in params.values() if "--output" in getattr(p, "opts", []))
        assert out.opts[:2] == ["-o", "--output"], path
    differ = {n: s for n, s in signatures.items() if len(s) != 1}
    assert not differ, differ
    # the defaults say where they come from
    by_name = {p.name: p for p in _command(("fit",)).params}
    assert by_name["path_kind"].default == "auto"
    assert "circle when the reference is a circle" in str(by_name["path_kind"].show_default)
    assert "--preset nanobench" in str(by_name["settle"].show_default)
    # the presets offered are the declared ones (other presets appear without an edit here)
    from ilctool.io.topics import PRESET_NAMES

    assert tuple(by_name["preset_name"].type.choices) == PRESET_NAMES  # type: ignore[attr-defined]


def test_the_help_texts_agree():
    runner = CliRunner()
    texts = {path: runner.invoke(cli, [*path, "--help"], terminal_width=100).output
             for path in LOG_COMMANDS}
    flags = ["--path", "--settle", "--circles", "--settle-time", "--window", "--frame",
             "--order", "--preset", "--topics", "--stamp", "--format", "--nominal",
             "--timescale", "--relative"]
    for flag in flags:
        blocks = {path: _help_block(text, flag) for path, text in texts.items()}
        assert len(set(blocks.values())) == 1, (flag, blocks)
    assert "Trajectory given by file" in _help_block(texts[("fit",)], "--nominal")
    assert "[default: (auto: circle when the reference is a circle, else periodic)]" in \
        _help_block(texts[("predict",)], "--path")


def test_log_options_carry_the_reserved_trajectory_fields():
    names = {f.name: f for f in dataclasses.fields(LogOptions)}
    assert {"nominal_path", "timescale", "relative"} <= set(names)
    opts = LogOptions.from_params({"nominal_file": "path.csv", "timescale": 2.0,
                                   "relative": True, "window": "1:5", "frame": "auto"})
    assert opts.nominal_path == Path("path.csv") and opts.timescale == 2.0 and opts.relative
    assert opts.window == (1.0, 5.0) and opts.frame is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.timescale = 3.0  # type: ignore[misc]
    assert LogOptions().given() == {}
    assert set(opts.given()) == {"nominal_path", "timescale", "relative", "window"}


@pytest.mark.parametrize("argv, message", [
    # --nominal that is not a trajectory CSV: the commands that read it as one refuse it
    (["update", str(CIRCLE), "--model", "m.json", "--nominal", str(CIRCLE), "-o", "c.json"],
     "(the trajectory given by file) is not supported by ilctool"),
    (["inspect", str(CIRCLE), "--nominal", str(CIRCLE)],
     "(the trajectory given by file) is not supported by ilctool"),
    # --timescale and --relative say how a trajectory CSV was flown: not without one
    (["predict", "--model", "m.json", str(CIRCLE), "--relative"],
     "--relative says how a trajectory was flown"),
    (["batch", "fit", str(CIRCLE), "--timescale", "2", "-o", "out"],
     "--timescale says how a trajectory was flown"),
])
def test_the_trajectory_options_without_a_trajectory_are_refused(argv, message, tmp_path,
                                                                 capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.json").write_text("{}")
    code, out, err = run(argv, capsys)
    assert code == 2
    assert message in err
    assert not (tmp_path / "c.json").exists() and not (tmp_path / "out").exists()


def test_an_option_a_command_does_not_use_is_refused(tmp_path, capsys):
    code, _, err = run(["inspect", CIRCLE, "--preset", "nanobench", "--order", "2"], capsys)
    assert code == 2 and "--order is not used by ilctool inspect" in err


def test_verbose_and_quiet_before_or_after_the_command(tmp_path, capsys):
    args = ["fit", CIRCLE, "--preset", "nanobench", "-o", tmp_path / "a.json"]
    code, out, err = run(["-q", *args], capsys)
    assert code == 0 and out == "", err
    code, out, err = run([*args[:-2], "-o", tmp_path / "b.json", "-q"], capsys)
    assert code == 0 and out == "", err
    code, out, err = run([*args[:-2], "-o", tmp_path / "c.json", "-v"], capsys)
    assert code == 0 and "wrote" in out
    # -v after the command name gives the traceback of an error too
    with pytest.raises(SegmentationError):
        main(["fit", str(FIGURE8), "--preset", "nanobench", "--path", "circle",
              "-o", str(tmp_path / "d.json"), "-v"])
    # -q keeps what inspect was asked for, after its name as before it
    code, out, err = run(["inspect", CIRCLE, "--preset", "nanobench", "-q"], capsys)
    assert code == 0 and out.startswith("file:      B2_circle_fast_rep3.csv.gz"), err
    # batch subcommands too
    code, out, err = run(["batch", "inspect", CIRCLE, "--preset", "nanobench", "--workers", "0",
                          "-o", tmp_path / "info", "-q"], capsys)
    assert code == 0 and out == "", err


def test_path_auto_fits_a_figure_eight_and_circle_refuses_it(tmp_path, capsys):
    out = tmp_path / "f8.json"
    code, text, err = run(["fit", FIGURE8, "--preset", "nanobench", "-o", out], capsys)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert doc["phase"]["kind"] == "periodic" and doc["frame"] == "inertial"
    code, _, err = run(["fit", FIGURE8, "--preset", "nanobench", "--path", "circle",
                        "-o", tmp_path / "x.json"], capsys)
    assert code == 1 and err.startswith("error: B3_figure8_fast_rep2.csv.gz: no circular "
                                        "reference")
    code, _, err = run(["fit", CIRCLE, "--preset", "nanobench", "-o", tmp_path / "c.json"],
                       capsys)
    assert code == 0 and json.loads((tmp_path / "c.json").read_text())["phase"]["kind"] == \
        "circle"


def test_detect_path_gives_a_typed_reason():
    t = np.arange(0.0, 20.0, 0.01)
    th = 2 * np.pi * t / 5.0
    circle = np.column_stack([np.cos(th), np.sin(th), np.ones_like(t)])
    eight = np.column_stack([np.sin(th), 0.5 * np.sin(2 * th), np.ones_like(t)])
    line = np.column_stack([t, 0 * t, np.ones_like(t)])
    assert detect_path(Track("c", t, circle)).reason == "circle"
    assert detect_path(Track("c", t, circle), "periodic").reason == "asked-periodic"
    found = detect_path(Track("e", t, eight))
    assert found.kind == "periodic" and found.reason in ("not-a-circle", "no-complete-round")
    assert found.detail
    assert detect_path(Track("l", t, line)).reason == "not-a-circle"
    with pytest.raises(SegmentationError, match="no circular reference"):
        detect_path(Track("l", t, line), "circle")


def test_batch_update_with_a_setpoint_offset_model_writes_what_update_writes(tmp_path, capsys):
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("B2_circle_fast_rep2.csv.gz", "B2_circle_fast_rep3.csv.gz"):
        shutil.copy(DATA / name, logs / name)
    model = tmp_path / "model.json"
    code, _, err = run(["identify", "--method", "reference", *sorted(logs.iterdir()),
                        "--preset", "nanobench", "-o", model], capsys)
    assert code == 0, err
    log = logs / "B2_circle_fast_rep3.csv.gz"
    corr, fit = tmp_path / "corr.json", tmp_path / "fit.json"
    code, _, err = run(["update", log, "--model", model, "--preset", "nanobench",
                        "--save-fit", fit, "-o", corr], capsys)
    assert code == 0, err
    out = tmp_path / "batch"
    code, text, err = run(["batch", "update", log, "--model", model, "--preset", "nanobench",
                           "--workers", "0", "--out", out], capsys)
    assert code == 0, err
    assert "1 done" in text
    stem = "B2_circle_fast_rep3.csv.gz"
    assert (out / f"{stem}.corrections.json").read_bytes() == corr.read_bytes()
    assert (out / f"{stem}.fit.json").read_bytes() == fit.read_bytes()
    # a re-run finds them up to date
    code, text, err = run(["batch", "update", log, "--model", model, "--preset", "nanobench",
                           "--workers", "0", "--out", out], capsys)
    assert code == 0 and "1 up to date" in text, err


def test_batch_exits_1_when_a_row_is_an_error(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n")
    out = tmp_path / "out"
    code, text, err = run(["batch", "fit", bad, CIRCLE, "--preset", "nanobench",
                           "--workers", "0", "-o", out], capsys)
    assert code == 1
    assert "1 done" in text and "1 errors" in text and (out / "summary.csv").exists()
