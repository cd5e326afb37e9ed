"""The report of every kind of target: what is gathered (recorded iterations, floors, settings
that belong to the fits, table logs through their preset), the HTML page (self-contained,
linked axes) and the static figure (no empty panel, no ``nan``, integer iteration ticks), and
the command (``-o report.html``, ``--format``)."""

from __future__ import annotations

import gzip
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.fourier import fit_series
from ilctool.io.files import read_fit, write_fit
from ilctool.report.gather_kinds import gather

REPO = Path(__file__).resolve().parents[2]
NANOBENCH = REPO / "tests" / "data" / "nanobench"


def _run(*args: str) -> int:
    with pytest.raises(SystemExit) as done:
        main(list(args))
    return int(done.value.code or 0)


# ------------------------------------------------------------------------------- gathering
def test_every_kind_is_gathered(targets: dict[str, Path]) -> None:
    kinds = {k: gather(t) for k, t in targets.items()}
    assert {k: d.kind for k, d in kinds.items()} == {
        "learn": "learn", "quad": "learn-quad", "fits": "fits", "fit": "fit", "batch": "batch"}
    learn, quad = kinds["learn"], kinds["quad"]
    assert [e.iteration for e in learn.entries] == [0, 1, 2]
    assert [e.iteration for e in quad.entries] == [0, 1]
    assert "rig" in learn.title and "quad" in quad.title
    # a noise floor for every series of the run that measured one
    assert learn.series and all(s.floor is not None for s in learn.series)
    for d in (learn, quad, kinds["fits"]):
        assert len(d.paths) == len(d.entries) == len(d.lap_errors)
        assert not d.warnings, d.warnings
        assert d.model_gains
    assert len(learn.corrections) == 2 and learn.limits["a"] == 6.0
    assert {r for r, _, _ in learn.provenance} >= {"history", "fit", "log", "corrections",
                                                   "model"}
    assert all(re.fullmatch(r"[0-9a-f]{64}", h) for _, _, h in learn.provenance)
    assert kinds["batch"].batch is not None and kinds["batch"].batch.n_ok == 3
    assert kinds["batch"].warnings and "broken.mcap" in kinds["batch"].warnings[0][0]


def test_rebuilt_error_is_the_fitted_error(targets: dict[str, Path]) -> None:
    """The measured error drawn over a lap, fitted again, gives the file's coefficients."""
    for kind in ("learn", "quad"):
        d = gather(targets[kind])
        for le, e in zip(d.lap_errors, d.entries, strict=True):
            coef = fit_series(np.radians(le.theta_deg), le.measured, e.fit.order)
            scale = float(np.linalg.norm(e.fit.a))
            np.testing.assert_allclose(coef.a0, e.fit.a0, atol=0.02 * scale + 1e-4)
            np.testing.assert_allclose(coef.a, e.fit.a, atol=0.05 * scale + 1e-4)


def test_fits_keep_their_recorded_iterations(targets: dict[str, Path], tmp_path: Path) -> None:
    """Two fits of iteration 0 stay at 0 (not renumbered 0 and 1); corrections of another run
    in the folder are not these fits' settings."""
    src = targets["fits"]
    for name in ("fit00.json", "iter00.mcap", "iter01.mcap"):
        shutil.copy(src / name, tmp_path / name)
    again = read_fit(src / "fit01.json")
    write_fit(tmp_path / "fit00b.json", type(again)(**{**again.__dict__,
                                                       "source": {**again.source,
                                                                  "iteration": 0}}))
    foreign = (src / "corr02.json").read_text().replace('"gamma": 0.3', '"gamma": 1.0')
    foreign = re.sub(r'"fit": \{[^}]*\}', '"fit": {"file": "elsewhere.json"}', foreign)
    (tmp_path / "other_run_corr.json").write_text(foreign)
    d = gather(tmp_path)
    assert [e.iteration for e in d.entries] == [0, 0]
    assert d.x_values == [0.0, 0.0]
    assert "gamma" not in d.subtitle and "settings not recorded" in d.subtitle


def test_table_log_reads_through_the_preset_its_fit_records(tmp_path: Path) -> None:
    """A NanoBench CSV fitted with --preset nanobench: the report reads it the same way (the
    path and error views are drawn, no warning)."""
    csv = tmp_path / "B2_circle_fast_rep1.csv"
    csv.write_bytes(gzip.decompress((NANOBENCH / "B2_circle_fast_rep1.csv.gz").read_bytes()))
    shutil.copy(NANOBENCH / "B2_circle_fast_rep1_metadata.yaml", tmp_path)
    assert _run("fit", str(csv), "--preset", "nanobench", "-o", str(tmp_path / "fit.json")) == 0
    d = gather(tmp_path / "fit.json")
    assert not d.warnings and len(d.paths) == 1 and d.lap_errors[0].measured.size
    assert d.iteration_axis.startswith("fit (")  # NanoBench logs record no iteration
    # a log the report cannot read is said, not silently left out
    doc = (tmp_path / "fit.json").read_text().replace('"preset": "nanobench"',
                                                      '"preset": "ilctool"')
    (tmp_path / "fit.json").write_text(doc)
    d = gather(tmp_path / "fit.json")
    assert not d.paths and d.warnings and "--topics" in d.warnings[0][1]


# ------------------------------------------------------------------------------------ page
def _external_refs(text: str) -> list[tuple[str, str]]:
    """Tags of an HTML page that load something (script src, link href, img/iframe src)."""
    from html.parser import HTMLParser

    found: list[tuple[str, str]] = []

    class Refs(HTMLParser):
        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            for name, value in attrs:
                if (tag, name) in {("script", "src"), ("link", "href"), ("img", "src"),
                                   ("iframe", "src")} and value:
                    found.append((tag, value))

    Refs().feed(text)
    return found


def test_page_is_self_contained_and_linked(targets: dict[str, Path], pages: dict[str, Path]
                                           ) -> None:
    from bokeh.models import Range1d

    from ilctool.report.html import build_page

    for page in pages.values():
        text = page.read_text(encoding="utf-8")
        assert not _external_refs(text), page.name  # BokehJS inlined
        assert 'Bokeh.set_log_level("info");' in text and "3.9.2" in text
        assert page.stat().st_size < 5_000_000
    layout = build_page(gather(targets["learn"]))
    figs = [m for m in layout.references() if type(m).__name__ == "figure"]
    by_title = {f.title.text: f for f in figs}
    conv = [by_title["Error coefficient norms per harmonic"], by_title["Peak errors"]]
    assert conv[0].x_range is conv[1].x_range and isinstance(conv[0].x_range, Range1d)
    lap = [f for t, f in by_title.items() if t.startswith(("Error u", "Correction"))]
    assert len(lap) == 5 and len({id(f.x_range) for f in lap}) == 1
    # the path's hover says phase, lap and error
    hover = [t for f in figs for t in f.tools if type(t).__name__ == "HoverTool"
             and any(n == "phase" for n, _ in t.tooltips)]
    assert hover and {n for n, _ in hover[0].tooltips} >= {"phase", "lap", "error"}


def test_cli_html_and_formats(targets: dict[str, Path], tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "q.html"
    assert _run("report", str(targets["quad"]), "-o", str(out)) == 0
    text = capsys.readouterr().out
    assert out.read_bytes().startswith(b"<!DOCTYPE html>") and f"wrote {out}" in text
    assert "nan" not in text
    assert _run("report", str(targets["quad"]), "-o", str(out)) == 1  # no clobber
    assert "already exists" in capsys.readouterr().err
    assert _run("report", str(targets["fit"]), "-o", str(tmp_path / "f.png"),
                "--format", "pdf") == 1
    assert "--format pdf needs a .pdf" in capsys.readouterr().err
    assert _run("report", str(targets["batch"]), "-o", str(tmp_path / "b.pdf")) == 0
    assert (tmp_path / "b.pdf").read_bytes()[:5] == b"%PDF-"


# ---------------------------------------------------------------------------------- figure
def test_figure_has_no_empty_panel_and_no_nan(targets: dict[str, Path]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ilctool.report.figures import report_figure

    for kind in ("learn", "fit", "batch"):
        data = gather(targets[kind])
        fig = report_figure(data)
        try:
            fig.canvas.draw()
            for ax in fig.axes:
                assert ax.get_lines() or ax.collections, ax.get_title()
                texts = [ax.get_title(), ax.get_xlabel(), ax.get_ylabel(),
                         *(t.get_text() for t in ax.get_xticklabels())]
                assert not any("nan" in t.lower() for t in texts), texts
                if ax.get_xlabel() in ("iteration", "phase within the lap [deg]") or \
                        ax.get_xlabel().startswith("fit ("):
                    assert "[" in ax.get_ylabel(), ax.get_title()  # a unit
            if kind == "fit":  # one fit: one tick, its point marked
                conv = fig.axes[0]
                ticks = [t for t in conv.get_xticks()
                         if conv.get_xlim()[0] <= t <= conv.get_xlim()[1]]
                assert ticks == [1.0] == [data.entries[0].iteration]  # as fit01.json records
                assert all(li.get_marker() not in (None, "None", "") and li.get_markersize() >= 5
                           for li in conv.get_lines() if not li.get_label().startswith("noise"))
            assert "nan" not in fig.texts[0].get_text() if fig.texts else True
        finally:
            plt.close(fig)
