"""The HTML run report in a real browser: headless Chromium, driven by selenium, loads the page
from disk, logs no console error, and a screenshot shows the graph and every thumbnail.

Skips unless selenium (the ``test`` extra) and Chromium with its driver are installed
(Debian: ``apt-get install chromium chromium-driver``).  Set ``RENDERGRAPH_BROWSER_SHOT=FILE.png``
to keep the screenshot for a person to look at.
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph import BufferSpec, Graph, compile_graph
from rendergraph.cli.main import main

ROOT = Path(__file__).parent.parent

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install selenium)")


def _browser() -> tuple[str, str]:
    binary = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    driver = shutil.which("chromedriver")
    if binary is None or driver is None:
        pytest.skip("headless Chromium and chromedriver are not installed (apt-get install chromium chromium-driver)")
    return binary, driver


@pytest.fixture
def browser():
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    binary, driver = _browser()
    profile = tempfile.mkdtemp(prefix="rendergraph-chromium-")
    opts = Options()
    opts.binary_location = binary
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", "--window-size=1400,1800", "--hide-scrollbars",
                 f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    try:
        drv = webdriver.Chrome(service=Service(driver), options=opts)
    except WebDriverException as exc:
        shutil.rmtree(profile, ignore_errors=True)
        pytest.skip(f"Chromium did not start: {exc.msg}")
    drv.set_page_load_timeout(60)
    yield drv
    drv.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _region(shot: Image.Image, rect: dict, ratio: float) -> np.ndarray:
    box = tuple(round(v * ratio) for v in (rect["x"], rect["y"], rect["x"] + rect["width"],
                                           rect["y"] + rect["height"]))
    return np.asarray(shot.convert("RGB").crop(box)).astype(np.float64)


def test_report_renders_in_chromium(browser, tmp_path):
    g = Graph.load(ROOT / "graphs" / "deferred.json")
    plan = compile_graph(g)
    # every image output the run computes: gb's eight demanded ones, ao, ao_blur, sun, lit, tm
    n_images = sum(isinstance(n.output_specs[p], BufferSpec) for n in plan.order for p in n.demanded)
    assert n_images == 13
    report = tmp_path / "run.html"
    assert main(["run", str(ROOT / "graphs" / "deferred.json"), "-q", "--set", "scene.width=48",
                 "--set", "scene.height=48", "--set", "sun_map.resolution=256", "--report", str(report)]) == 0

    browser.get(report.resolve().as_uri())
    assert browser.execute_script("return document.readyState") == "complete"
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == [], errors

    from selenium.webdriver.common.by import By

    svg = browser.find_element(By.CSS_SELECTOR, "#graph svg")
    assert svg.is_displayed() and svg.size["width"] > 300 and svg.size["height"] > 100
    boxes = browser.find_elements(By.CSS_SELECTOR, "#graph g.rg-node")
    assert len(boxes) == len(g.nodes)
    thumbs = browser.find_elements(By.CSS_SELECTOR, "img.thumb")
    assert len(thumbs) == n_images
    for img in thumbs:
        assert browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img) > 0
        assert img.size["width"] > 0 and img.size["height"] > 0

    browser.execute_script("window.scrollTo(0, 0)")
    ratio = browser.execute_script("return window.devicePixelRatio") or 1.0
    # the whole page in one picture: make the window as tall as the document
    height = browser.execute_script("return document.documentElement.scrollHeight")
    browser.set_window_size(1400, min(int(height) + 40, 8000))
    shot = Image.open(io.BytesIO(browser.get_screenshot_as_png()))
    keep = os.environ.get("RENDERGRAPH_BROWSER_SHOT")
    if keep:
        shot.save(keep)
    pixels = np.asarray(shot.convert("RGB")).astype(np.float64)
    assert pixels.std() > 10  # not a blank page

    graph_region = _region(shot, svg.rect, ratio)
    assert graph_region.size and graph_region.std() > 10  # boxes and wires, not an empty panel
    tm = browser.find_element(By.CSS_SELECTOR, '[data-output="tm.image"] img')
    picture = _region(shot, tm.rect, ratio)
    assert picture.size and picture.std() > 10  # the teapot, not a flat square
