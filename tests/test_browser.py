"""Both explorers in a real browser: `ridechaos explore` served locally and report/explorer.html, driven by
Playwright in headless Chromium (Debian's package, which .ci/run installs: Playwright's own browser download is
not reachable).  Every request that does not go to the explorer's own server (or, for the static page, that is
not the file itself) is refused and counted: the pages must work offline.

Marker ``browser`` (not in the default suite; .ci/run runs them).  ``RIDECHAOS_SCREENSHOTS=DIR`` keeps the
screenshots (docs/howto/explore.md shows the ones of a run); ``RIDECHAOS_REQUIRE_BROWSER=1`` (set by .ci/run)
makes a missing Chromium a failure instead of a skip.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.browser


def _chromium() -> str:
    path = os.environ.get("RIDECHAOS_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("RIDECHAOS_REQUIRE_BROWSER") == "1":
            pytest.fail("no chromium on PATH (RIDECHAOS_REQUIRE_BROWSER=1): apt-get install chromium")
        pytest.skip("no chromium on PATH")
    return path


def _shots(tmp_path_factory) -> Path:
    d = os.environ.get("RIDECHAOS_SCREENSHOTS")
    p = Path(d) if d else tmp_path_factory.mktemp("screenshots")
    p.mkdir(parents=True, exist_ok=True)
    return p


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    exe = _chromium()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, headless=True, args=["--no-sandbox", "--disable-gpu"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """`ridechaos explore --no-browser` on a free port, the overview over 3.6-4.6 Hz; its URL."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = tmp_path_factory.mktemp("explore") / "server.log"
    fh = open(log, "w")
    code = "from ridechaos.cli import main; raise SystemExit(main())"
    proc = subprocess.Popen([sys.executable, "-c", code, "explore", "--no-browser", "--port", str(port),
                             "--start", "3.6", "--stop", "4.6", "--points", "81"], stdout=fh,
                            stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}/"
    t0 = time.time()
    while time.time() - t0 < 900:  # a cold start compiles the kernels first
        if proc.poll() is not None:
            fh.close()
            pytest.fail(f"explore exited {proc.returncode}: {log.read_text()[-2000:]}")
        if url in log.read_text():
            break
        time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail(f"explore did not start: {log.read_text()[-2000:]}")
    yield url
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
    fh.close()


class Guard:
    """Refuses and records every request that is not local."""

    def __init__(self, allowed):
        self.allowed = allowed
        self.refused = []

    def __call__(self, route):
        url = route.request.url
        if any(url.startswith(a) for a in self.allowed):
            route.continue_()
        else:
            self.refused.append(url)
            route.abort()


@pytest.fixture
def page(browser, server):
    ctx = browser.new_context(viewport={"width": 1400, "height": 1050}, accept_downloads=True)
    guard = Guard([server, "data:", "blob:", f"ws://{server.split('//')[1]}"])
    ctx.route("**/*", guard)
    pg = ctx.new_page()
    pg.goto(server, wait_until="networkidle")
    pg.wait_for_selector("text=computed in", timeout=120_000)
    yield pg
    ctx.close()
    assert not guard.refused, f"requests left 127.0.0.1: {guard.refused[:5]}"


def _text(pg, cls: str) -> str:
    """The text of the panel pane with CSS class ``cls`` (its content lives in the pane's shadow root)."""
    return pg.locator(f".{cls}").first.evaluate(
        "e => Array.from((e.shadowRoot || e).querySelectorAll('h1,h2,h3,p,li,div.alert'))"
        ".map(x => x.textContent).join(' ')").strip()


def _title(pg) -> str:
    return _text(pg, "rc-title")


def _wait_title(pg, pattern, timeout=60.0) -> str:
    t0 = time.time()
    while time.time() - t0 < timeout:
        t = _title(pg)
        if re.search(pattern, t):
            return t
        time.sleep(0.1)
    raise AssertionError(f"title {t!r} never matched {pattern!r}")


def _frequency(title: str) -> float:
    return float(re.search(r"f = ([0-9.]+) Hz", title).group(1))


def _click_overview(pg, f: float):
    """A real mouse click on the overview at frequency f (the plot's own scale maps it to a pixel)."""
    xy = pg.evaluate("""(f) => {
        const m = Bokeh.documents[0].get_model_by_name('rc-overview');
        const v = Bokeh.index.find_one(m);
        const r = v.canvas_view.el.getBoundingClientRect();
        const fr = v.frame;
        return [r.left + fr.x_scale.compute(f), r.top + fr.bbox.top + fr.bbox.height / 2];
    }""", f)
    pg.mouse.click(xy[0], xy[1])


def test_page_loads_offline_and_is_drawn(page, tmp_path_factory):
    """The page loads with every script from its own server, shows a detail, and its screenshot is not blank."""
    from PIL import Image

    shots = _shots(tmp_path_factory)
    page.screenshot(path=str(shots / "explore.png"), full_page=True)
    img = np.asarray(Image.open(shots / "explore.png").convert("L"), dtype=float)
    assert img.std() > 20, img.std()  # a blank page has std ~0
    assert "passive" in _title(page)
    assert page.locator("text=reproduce:").count() == 1


def test_click_on_the_overview_updates_the_detail(page):
    """A click at 4.0 Hz on the orbit diagram sets the frequency: the detail's title shows it (within a pixel,
    ~0.01 Hz) and its regime."""
    _click_overview(page, 4.0)
    t = _wait_title(page, r"f = (3\.99|4\.0[01])")
    assert abs(_frequency(t) - 4.0) < 0.02 and "periodic-1" in t


def test_slider_reruns_and_the_regime_changes_across_the_doubling(page, tmp_path_factory):
    """The frequency slider moved by the keyboard in steps of 0.005 Hz from 4.0 Hz (period 1) to 4.13 Hz: every
    step reruns the detail (a new one cancels the old), and the last shows period 2, past the doubling at 4.101
    Hz.  The warm update time (the page's 'computed in', and from the key to the new title) is printed."""
    _click_overview(page, 4.0)
    t = _wait_title(page, r"f = (3\.99|4\.0[01])")
    handle = page.locator(".noUi-handle").first
    handle.focus()
    f0 = _frequency(t)
    steps = round((4.13 - f0) / 0.005)
    for _ in range(abs(steps)):
        page.keyboard.press("ArrowRight" if steps > 0 else "ArrowLeft")
    t = _wait_title(page, r"f = 4\.130 Hz.*: ")
    assert "periodic-2" in t, t
    # one more step, timed from the key press to the new title
    before = _title(page)
    t0 = time.perf_counter()
    page.keyboard.press("ArrowRight")
    t1 = _wait_title(page, r"f = 4\.135 Hz")
    wall = time.perf_counter() - t0
    computed = re.search(r"computed in ([0-9.]+) s", _text(page, "rc-timing")).group(1)
    print(f"\nwarm update: {wall:.3f} s from the key to the new title; the run itself {computed} s")
    (_shots(tmp_path_factory) / "warm_update.json").write_text(json.dumps(
        {"key_to_title_s": wall, "computed_s": float(computed), "title_before": before, "title_after": t1}))
    page.screenshot(path=str(_shots(tmp_path_factory) / "explore_period2.png"), full_page=True)


def test_exported_toml_reproduces_the_detail(page, tmp_path):
    """The TOML and NetCDF downloads of the detail at 4.13 Hz: `ridechaos simulate` with the page's own reproduce
    command on that TOML writes the same data, bit for bit."""
    import xarray as xr

    from ridechaos.cli import main

    _click_overview(page, 4.13)
    _wait_title(page, r"f = 4\.1[234]")
    time.sleep(0.5)
    with page.expect_download() as dl:
        page.get_by_text("configuration (TOML)").click()
    dl.value.save_as(tmp_path / "explore.toml")
    with page.expect_download() as dl:
        page.get_by_text("detail (NetCDF)").click()
    dl.value.save_as(tmp_path / "explore.nc")
    cmd = _text(page, "rc-command")
    args = re.search(r"ridechaos (simulate .*)", cmd).group(1).split()
    args = [str(tmp_path / "explore.toml") if a == "explore.toml" else str(tmp_path / "run.nc") if a == "run.nc"
            else a for a in args]
    assert main(args + ["-q"]) == 0
    mine, ran = xr.load_dataset(tmp_path / "explore.nc"), xr.load_dataset(tmp_path / "run.nc")
    assert set(mine.data_vars) == set(ran.data_vars)
    for v in mine.data_vars:
        assert np.array_equal(mine[v].values, ran[v].values, equal_nan=True), v


def test_bad_input_shows_a_message_and_the_page_lives_on(page):
    """A negative mass in the settings box: a message naming the key, on the page; a valid value hides it and
    the detail runs again."""
    box = page.locator("textarea")
    box.fill("vehicle.mb = -5")
    box.press("Tab")
    t0 = time.time()
    while "vehicle.mb" not in _text(page, "rc-message") and time.time() - t0 < 30:
        time.sleep(0.1)
    assert "vehicle.mb" in _text(page, "rc-message") and page.locator(".rc-message").is_visible()
    box.fill("vehicle.mb = 1250")
    box.press("Tab")
    t0 = time.time()
    while page.locator(".rc-message").is_visible() and time.time() - t0 < 30:
        time.sleep(0.1)
    assert not page.locator(".rc-message").is_visible()
    _wait_title(page, r"passive")


def test_static_explorer_click_offline(browser, tmp_path, tmp_path_factory):
    """report/explorer.html opened from disk with every network request refused: a mouse click on the sweep at
    4.13 Hz switches the detail to that frequency and its regime (the swept frequency nearest the click)."""
    import ridechaos as rc
    from ridechaos.report.explorer import explorer_data, write_explorer

    f = [3.9, 4.0, 4.13, 4.15]
    data = explorer_data(rc.default_config(), f)
    data["sweep"] = {"key": "road.frequency", "quantity": "x_b [m]", "f": f,
                     "samples": [d.get("sx", [0.0])[-4:] for d in data["details"]]}
    data["map"] = {"xkey": "road.frequency", "ykey": "road.amplitude", "x": [3.9, 4.15], "y": [0.05, 0.08],
                   "regime": [[0, 1], [1, 2]], "labels": ["periodic-1", "periodic-2", "chaotic"]}
    page_path = tmp_path / "explorer.html"
    write_explorer(page_path, data)
    ctx = browser.new_context(viewport={"width": 1000, "height": 1100})
    guard = Guard([page_path.as_uri()])
    ctx.route("**/*", guard)
    pg = ctx.new_page()
    pg.goto(page_path.as_uri())
    assert "f = 3.900 Hz" in pg.locator("#rc-title").inner_text()
    box = pg.locator('#rc-sweep circle[data-i="2"]').first.bounding_box()
    pg.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)  # a real click at 4.13 Hz's samples
    t = pg.locator("#rc-title").inner_text()
    assert "f = 4.130 Hz" in t and "periodic-2" in t, t
    pg.screenshot(path=str(_shots(tmp_path_factory) / "explorer_static.png"), full_page=True)
    ctx.close()
    assert not guard.refused, guard.refused
