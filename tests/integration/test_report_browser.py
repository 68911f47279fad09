"""The HTML report in a real browser (Debian's chromium driven by Playwright): every image loads,
the summary has one row per comparison, hovering the test image shows the reference."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import skip_optional
from shadecheck.validation.cli.main import main
from shadecheck.validation.engines import ENGINES, EngineUnavailable, engine_names

pytestmark = pytest.mark.browser

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A report with passing, failing and unavailable rows (spheres at 96×72)."""
    tmp = tmp_path_factory.mktemp("report")
    mp = pytest.MonkeyPatch()

    def no_egl(scene, **kwargs):
        raise EngineUnavailable("no EGL display")

    engines = ["raytrace", "gl"]
    try:
        import shadecheck.raster.software as raster_software  # noqa: F401

        engines.insert(0, "raster")
    except ModuleNotFoundError:
        pass
    engine_names()  # register the optional engines first, so the stand-in below is not overwritten
    mp.setitem(ENGINES, "gl", no_egl)
    try:
        code = main(["validate", "spheres", "cornell", "--engines", ",".join(engines), "--shading", "gouraud,phong",
                     "--width", "96", "--height", "72", "--report", str(tmp / "report"),
                     "--store", str(tmp / "store"), "--workers", "1"])
    finally:
        mp.undo()
    assert code in (0, 1)
    return tmp / "report"


def test_report_files_are_local_and_complete(report):
    page = (report / "index.html").read_text()
    data = json.loads((report / "summary.json").read_text())
    assert not re.search(r"(src|href)=\"(https?:)?//", page)  # nothing fetched from the network
    sources = re.findall(r'<img [^>]*src="([^"]+)"', page)
    assert sources and all((report / s).is_file() for s in sources)
    assert page.count("<tr class=") == len(data["results"]) + len(data["crosschecks"])
    statuses = {r["status"] for r in data["results"]}
    assert "unavailable" in statuses and "pass" in statuses
    # one note per reference rendered, folded under the summary table with their count in its header
    folded = re.search(r"<details id='notes'><summary>[^<]*\((\d+)\)</summary><ul[^>]*>(.*?)</ul></details>",
                       page, re.S)
    assert folded and int(folded.group(1)) == folded.group(2).count("<li>") >= 4
    assert page.index('id="summary"') < folded.start()


def launch(playwright):
    path = shutil.which("chromium")
    if path is None:
        skip_optional("Debian's chromium is not installed (apt-get install chromium)")
    try:
        return playwright.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
    except Exception as exc:  # a chromium that cannot start here
        skip_optional(f"chromium at {path} does not start headless: {exc}")


def test_report_in_headless_chromium(report, tmp_path):
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        skip_optional(f"playwright is not installed: {exc}")
    data = json.loads((report / "summary.json").read_text())
    with sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto((report / "index.html").resolve().as_uri())
            page.wait_for_load_state("load")
            images = page.evaluate(
                "Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])")
            assert len(images) >= 5 * sum(r["comparison"] is not None for r in data["results"])
            broken = [src for src, complete, width in images if not complete or width == 0]
            assert broken == []
            assert all(width == 96 for _, _, width in images)  # 96×72 renders, shown enlarged
            rows = page.locator("#summary tbody tr")
            assert rows.count() == len(data["results"])
            texts = [rows.nth(i).inner_text() for i in range(rows.count())]
            for text, r in zip(texts, data["results"]):
                assert r["scene"] in text and r["engine"] in text and r["status"] in text.lower()

            # hovering the test image shows the reference in its place
            swap = page.locator(".swap").first
            ref = swap.locator("img.ref")
            assert ref.evaluate("e => getComputedStyle(e).opacity") == "0"
            swap.hover()
            page.wait_for_timeout(300)
            assert ref.evaluate("e => getComputedStyle(e).opacity") == "1"
            box_test = swap.locator("img.test").bounding_box()
            box_ref = ref.bounding_box()
            assert (box_ref["x"], box_ref["y"]) == (box_test["x"], box_test["y"])

            # the filter hides passing rows
            page.mouse.move(0, 0)
            page.check("#only-problems")
            visible = [rows.nth(i).is_visible() for i in range(rows.count())]
            assert visible == [r["status"] != "pass" for r in data["results"]]
            page.uncheck("#only-problems")

            # the first screen is the verdict and the summary table; the notes stay folded below the table
            notes = page.locator("#notes")
            assert notes.get_attribute("open") is None and not notes.locator("li").first.is_visible()
            verdict, table = page.locator(".verdict").bounding_box(), page.locator("#summary").bounding_box()
            assert verdict["y"] < table["y"] < 1000 - 200  # the table's head and first rows on the first screen
            assert notes.bounding_box()["y"] >= table["y"] + table["height"]
            notes.locator("summary").click()
            assert notes.locator("li").first.is_visible()
            notes.locator("summary").click()

            shot = tmp_path / "report.png"
            page.screenshot(path=str(shot), full_page=False)
            keep = os.environ.get("SHADECHECK_SCREENSHOT")
            if keep:
                shutil.copy(shot, keep)
        finally:
            browser.close()
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB"), np.float32)
    assert pixels.shape == (1000, 1400, 3) and pixels.std() > 10  # a rendered page, not a blank one
