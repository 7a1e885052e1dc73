"""The viewer page in headless Chromium: it loads without console errors, draws the mesh, and its
slider changes the frame.

Needs Debian's ``chromium`` (at /usr/bin/chromium, or $KINSKEL_CHROMIUM) and Playwright for Python
(``pip install playwright``; its own browser download is not used). Skipped when either is missing.
"""

from __future__ import annotations

import io
import os
import shutil
import warnings

import numpy as np
import pytest

import kinskel
from kinskel import synth
from kinskel.render.viewer import write_viewer

CHROMIUM = os.environ.get("KINSKEL_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]

sync_api = pytest.importorskip("playwright.sync_api",
                               reason="Playwright for Python is not installed (pip install playwright)")
if not os.path.exists(CHROMIUM):
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)", allow_module_level=True)


@pytest.fixture(scope="module")
def page_file(tmp_path_factory):
    example = synth.generate("snake", faces=3000, frames=6, seed=0)
    animation = example.animation()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = kinskel.extract(animation)
    path = tmp_path_factory.mktemp("viewer") / "viewer.html"
    return write_viewer(path, animation, result.deviation, result.segments, result.skeleton,
                        title="snake")


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as playwright:
        try:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        except Exception as exc:  # a Chromium that cannot start here is an environment problem
            pytest.skip(f"Chromium at {CHROMIUM} does not start: {exc}")
        yield browser
        browser.close()


def canvas_pixels(page) -> np.ndarray:
    from matplotlib.image import imread

    image = imread(io.BytesIO(page.locator("#view").screenshot()), format="png")
    return np.round(image[..., :3] * 255).astype(np.uint8)


def test_viewer_loads_draws_and_steps_frames(browser, page_file):
    page = browser.new_page(viewport={"width": 900, "height": 700})
    messages = []
    page.on("console", lambda m: messages.append((m.type, m.text)))
    page.on("pageerror", lambda e: messages.append(("pageerror", str(e))))
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(page_file.as_uri())
    page.wait_for_function("window.kinskelViewer && window.kinskelViewer.ready", timeout=30000)
    assert page.inner_text("#message") == "", page.inner_text("#message")
    errors = [m for m in messages if m[0] in ("error", "pageerror")]
    assert not errors, errors
    assert all(url.startswith("file:") for url in requests), requests  # nothing from the network

    first = canvas_pixels(page)
    background = np.array([244, 244, 244])
    drawn = np.any(np.abs(first.astype(int) - background) > 12, axis=-1)
    assert drawn.mean() > 0.01, f"only {drawn.mean():.1%} of the canvas is drawn"
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 100
    assert page.inner_text("#frame-label").startswith("frame 0 ")
    legend = page.inner_text("#legend")
    assert "fitted joint centre" in legend and "contour barycenter" in legend

    page.locator("#frame").fill("3")
    page.wait_for_function("window.kinskelViewer.state.frame === 3")
    assert page.inner_text("#frame-label").startswith("frame 3 ")
    third = canvas_pixels(page)
    assert np.any(third != first, axis=-1).mean() > 0.002, "moving the slider did not change the picture"

    # The colour toggle and the layer toggles redraw without errors.
    page.select_option("#color", "segments")
    page.uncheck("#show-skeleton")
    page.wait_for_timeout(100)
    segments = canvas_pixels(page)
    assert np.any(segments != third, axis=-1).mean() > 0.01
    page.uncheck("#show-mesh")
    page.wait_for_timeout(100)
    empty = canvas_pixels(page)
    assert np.any(np.abs(empty.astype(int) - background) > 12, axis=-1).mean() < 0.001
    errors = [m for m in messages if m[0] in ("error", "pageerror")]
    assert not errors, errors
    page.close()
