"""The HTML report in a real browser (headless Chromium through chromedriver): every kind of
report loads without a JavaScript error, every plot of its bokeh document renders (each Figure
view idle with a non-blank canvas; a batch's table has its rows), screenshots go to tmp_path;
and a page makes no network request (the performance log lists only its own file:// URL, with
a dead proxy set so anything else would fail).

Needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them) and selenium
(the ``test`` extra); skipped, saying so, when no browser is installed.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome"))
                 if p), None)
DRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or DRIVER is None,
    reason="no browser installed: apt-get install -y chromium chromium-driver (Debian)")

#: Longest wait for a page to be rendered, s (CI machines are shared and slow).
RENDER_TIMEOUT_S = 120.0

#: Per Figure view: idle, and its primary canvas with a share of non-white pixels (axes, grid
#: and glyphs). Walks the view tree from the document's roots.
RENDERED_JS = """
const out = {docs: Bokeh.documents.length, figures: 0, views: []};
if (!out.docs) { return JSON.stringify(out); }
const models = [...Bokeh.documents[0].all_models];
out.figures = models.filter(m => m.constructor.__name__ == 'Figure').length;
function inked(canvas) {
  const w = canvas.width, h = canvas.height;
  if (!w || !h) { return 0; }
  const px = canvas.getContext('2d').getImageData(0, 0, w, h).data;
  let n = 0;
  for (let i = 0; i < px.length; i += 4 * 7) {
    if (px[i + 3] > 0 && (px[i] < 240 || px[i + 1] < 240 || px[i + 2] < 240)) { n++; }
  }
  return n / (px.length / (4 * 7));
}
function walk(v) {
  if (v.model.constructor.__name__ == 'Figure') {
    const c = v.canvas_view && v.canvas_view.primary ? v.canvas_view.primary.canvas : null;
    out.views.push({title: v.model.title ? v.model.title.text : '', idle: v.is_idle,
                    w: c ? c.width : 0, h: c ? c.height : 0, ink: c ? inked(c) : 0});
  }
  for (const c of (v.child_views || [])) { walk(c); }
}
for (const id in Bokeh.index) { walk(Bokeh.index[id]); }
function rows(root) {
  let n = root.querySelectorAll('.slick-row').length;
  for (const el of root.querySelectorAll('*')) { if (el.shadowRoot) { n += rows(el.shadowRoot); } }
  return n;
}
out.table_rows = rows(document);
return JSON.stringify(out);
"""


def _driver(proxy_dead: bool = False) -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1000", "--no-first-run", "--disable-extensions"):
        opts.add_argument(arg)
    if proxy_dead:  # any request that leaves the machine fails (port 9: discard, closed)
        opts.add_argument("--proxy-server=http://127.0.0.1:9")
        opts.add_argument("--proxy-bypass-list=<-loopback>")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    # the system chromedriver, never a download (selenium manager is not consulted)
    return webdriver.Chrome(service=Service(str(DRIVER)), options=opts)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    d = _driver()
    try:
        yield d
    finally:
        d.quit()


def render(driver: Any, page: Path) -> tuple[dict[str, Any], float]:
    """Open ``page`` and wait until every Figure view is idle; the state and the seconds the
    load took (navigation start to every view idle)."""
    t0 = time.perf_counter()
    driver.get(page.as_uri())
    state: dict[str, Any] = {}
    while time.perf_counter() - t0 < RENDER_TIMEOUT_S:
        state = json.loads(driver.execute_script(
            "return window.Bokeh ? (" + "(() => {" + RENDERED_JS + "})()" + ") : '{}'"))
        views = state.get("views", [])
        if state.get("docs") and views and len(views) >= state["figures"] and all(
                v["idle"] for v in views):
            return state, time.perf_counter() - t0
        time.sleep(0.1)
    raise AssertionError(f"{page.name}: not rendered within {RENDER_TIMEOUT_S:g} s: {state}")


def screenshot(driver: Any, path: Path) -> None:
    height = int(driver.execute_script("return document.documentElement.scrollHeight"))
    driver.set_window_size(1400, min(height + 40, 16000))
    time.sleep(0.3)
    driver.save_screenshot(str(path))
    driver.set_window_size(1400, 1000)


@pytest.mark.parametrize("kind", ["learn", "quad", "fits", "fit", "batch"])
def test_page_renders_every_view_without_errors(kind: str, pages: dict[str, Path],
                                                browser: Any, tmp_path: Path) -> None:
    page = pages[kind]
    browser.get_log("browser")  # drop what earlier pages left
    state, _ = render(browser, page)
    severe = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not severe, severe
    views = state["views"]
    assert len(views) == state["figures"] > 0
    for v in views:
        assert v["w"] >= 100 and v["h"] >= 100, v
        assert v["ink"] > 0.01, f"{page.name}: blank plot {v['title']!r}"
    if kind == "batch":
        assert state["table_rows"] >= 3  # the fleet's table shows its logs
        # selecting a log (a row or a point: one selection) shows its fitted error
        browser.execute_script("""
            const models = [...Bokeh.documents[0].all_models];
            const src = models.find(m => m.constructor.__name__ == 'ColumnDataSource'
                                         && 'message' in m.data);
            src.selected.indices = [src.data['log'].indexOf('flight1.mcap')];""")
        title = ""
        for _ in range(100):  # the callback runs asynchronously
            title = browser.execute_script("""
                return [...Bokeh.documents[0].all_models].find(
                    m => m.constructor.__name__ == 'Figure'
                         && m.title.text.startsWith('Fitted error')).title.text;""")
            if title.endswith("flight1.mcap"):
                break
            time.sleep(0.05)
        assert title == "Fitted error over one lap of flight1.mcap"
    screenshot(browser, tmp_path / f"{kind}.png")
    assert (tmp_path / f"{kind}.png").stat().st_size > 20_000


def test_page_makes_no_network_request(pages: dict[str, Path]) -> None:
    driver = _driver(proxy_dead=True)
    try:
        for kind in ("learn",):
            driver.get_log("performance")
            render(driver, pages[kind])
            events = [json.loads(e["message"])["message"] for e in driver.get_log("performance")]
            urls = [e["params"]["request"]["url"] for e in events
                    if e.get("method") == "Network.requestWillBeSent"]
            failed = [e["params"] for e in events if e.get("method") == "Network.loadingFailed"]
            assert urls and urls[0] == pages[kind].as_uri()
            assert all(u.startswith(("file:", "data:", "blob:", "about:")) for u in urls), urls
            assert not failed, failed
            severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
            assert not severe, severe
    finally:
        driver.quit()
