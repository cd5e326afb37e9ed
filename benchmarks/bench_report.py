"""Size and load time of the HTML report: a 10-iteration run with 5 flights per iteration, and a
200-log batch.

- The run: ``--flights`` rig learning runs (seeds 0, 100, 200, ...) of ``--iterations``
  iterations each (``learn --no-noise-floor``), their fits, logs and corrections gathered in one
  folder (names prefixed by the seed; the fits' ``source.file`` and the corrections'
  ``provenance.fit`` renamed with them): ``--iterations`` iterations x ``--flights`` flights.
- The batch: ``ilctool batch fit --workers 0`` on ``--logs`` copies of the two sample logs.

For each page: its size (targets: < 5 MB for the run, < 10 MB for the batch) and the time
headless Chromium (Debian's ``chromium`` + ``chromedriver``, through selenium) takes from
navigation to every Figure view idle, best of ``--repeat``; beside it, in the same browser,
the same time for a baseline page (one empty bokeh figure, the same inlined BokehJS): the ratio
says what the report adds to loading BokehJS itself on this machine (target: under 2 s
absolute). Without a browser only the sizes are measured.

Usage::

    python benchmarks/bench_report.py [--iterations 10] [--flights 5]
        [--logs 200] [--repeat 3] [--keep DIR]

Prints one line per measurement and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

WAIT_JS = """
if (!window.Bokeh || !Bokeh.documents.length) { return -1; }
let figs = 0, idle = 0;
function walk(v) {
  if (v.model.constructor.__name__ == 'Figure') { figs++; if (v.is_idle) { idle++; } }
  for (const c of (v.child_views || [])) { walk(c); }
}
for (const id in Bokeh.index) { walk(Bokeh.index[id]); }
const want = [...Bokeh.documents[0].all_models].filter(
    m => m.constructor.__name__ == 'Figure').length;
return (figs == want && idle == want) ? want : -1;
"""


def run_folder(root: Path, iterations: int, flights: int) -> Path:
    """One folder of ``iterations`` x ``flights`` fits (module docstring)."""
    from ilctool.workflows.learn import LearnConfig, run_learning

    folder = root / "run"
    folder.mkdir()
    for f in range(flights):
        seed = 100 * f
        d = root / f"seed{seed}"
        run_learning(LearnConfig(iterations=iterations - 1, seed=seed, noise_floor=False,
                                 hard_limits={"a": 6.0, "mu_dot": 6.0, "nu_dot": 6.0,
                                              "alpha_dot": 6.0}), d)
        for path in sorted(d.iterdir()):
            if path.suffix == ".mcap":
                shutil.copy(path, folder / f"s{seed}_{path.name}")
            elif re.fullmatch(r"(fit|corr)\d+\.json", path.name):
                text = path.read_text()
                text = re.sub(r'"file": "(iter\d+\.mcap|fit\d+\.json)"',
                              rf'"file": "s{seed}_\1"', text)
                (folder / f"s{seed}_{path.name}").write_text(text)
        if f == 0:
            shutil.copy(d / "model.json", folder / "model.json")
    return folder


def batch_folder(root: Path, logs: int) -> Path:
    """A batch output directory of ``logs`` fitted copies of the sample logs."""
    from ilctool.cli.main import main

    src = root / "logs"
    src.mkdir()
    samples = [REPO / "sample_logs" / n for n in ("noise_only_4c.mcap",
                                                  "paper_before_learning.mcap")]
    for i in range(logs):
        shutil.copy(samples[i % 2], src / f"log{i:03d}.mcap")
    out = root / "batch"
    try:
        main(["batch", "fit", str(src / "*.mcap"), "--out", str(out), "--workers", "0",
              "--settle", "1"])
    except SystemExit as done:
        if done.code not in (0, None):
            raise
    return out


def baseline_page(path: Path) -> Path:
    """One empty bokeh figure with the same inlined BokehJS."""
    from bokeh.embed import file_html
    from bokeh.plotting import figure
    from bokeh.resources import INLINE

    fig = figure(width=300, height=200, title="baseline")
    fig.line([0, 1], [0, 1])
    path.write_text(file_html(fig, INLINE, title="baseline"), encoding="utf-8")
    return path


def browser() -> Any:
    chromium = next((p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None)
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        return None
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1000"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(driver), options=opts)


def load_time(driver: Any, page: Path, repeat: int) -> float:
    """Best of ``repeat``: navigation to every Figure view idle, s."""
    best = float("inf")
    for _ in range(repeat):
        driver.get("about:blank")
        t0 = time.perf_counter()
        driver.get(page.as_uri())
        while driver.execute_script(WAIT_JS) < 0:
            if time.perf_counter() - t0 > 300:
                raise RuntimeError(f"{page}: not rendered in 300 s")
            time.sleep(0.02)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--flights", type=int, default=5)
    ap.add_argument("--logs", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep the targets and pages here (and reuse targets found there)")
    args = ap.parse_args()

    from ilctool.report.gather_kinds import gather
    from ilctool.report.html import write_page

    root = Path(tempfile.mkdtemp(prefix="bench_report_")) if args.keep is None else args.keep
    root.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"iterations": args.iterations, "flights": args.flights,
                              "logs": args.logs}
    t0 = time.perf_counter()
    # --keep DIR: targets made by an earlier run with the same sizes are reused
    run = root / "run" if (root / "run").is_dir() else run_folder(root, args.iterations,
                                                                  args.flights)
    batch = root / "batch" if (root / "batch").is_dir() else batch_folder(root, args.logs)
    print(f"targets made in {time.perf_counter() - t0:.1f} s in {root}")
    pages = {}
    for name, target, limit in (("run", run, 5e6), ("batch", batch, 10e6)):
        t1 = time.perf_counter()
        data = gather(target)
        page = write_page(data, root / f"{name}.html", force=True)
        size = page.stat().st_size
        pages[name] = page
        result[f"{name}_bytes"] = size
        result[f"{name}_write_s"] = round(time.perf_counter() - t1, 2)
        result[f"{name}_entries"] = len(data.entries) if name == "run" else len(
            data.batch.rows if data.batch else [])
        print(f"{name}: {size / 1e6:.2f} MB (target < {limit / 1e6:g} MB: "
              f"{'ok' if size < limit else 'OVER'}), gathered and written in "
              f"{result[f'{name}_write_s']} s, {result[f'{name}_entries']} fits/logs")
    driver = browser()
    if driver is None:
        print("no chromium/chromedriver: load times not measured")
    else:
        try:
            base = load_time(driver, baseline_page(root / "baseline.html"), args.repeat)
            result["baseline_load_s"] = round(base, 3)
            print(f"baseline (empty figure, same BokehJS): {base:.2f} s")
            for name, page in pages.items():
                t = load_time(driver, page, args.repeat)
                result[f"{name}_load_s"] = round(t, 3)
                result[f"{name}_load_ratio"] = round(t / base, 2)
                print(f"{name}: loads in {t:.2f} s (target < 2 s: "
                      f"{'ok' if t < 2 else 'OVER'}), {t / base:.2f}x the baseline")
        finally:
            driver.quit()
    if args.keep is None:
        shutil.rmtree(root, ignore_errors=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
