"""JupyterLab in a real browser: notebook 00 runs on the HCI scene, its widgets move the images.

Headless Chromium (Debian's, see conftest.py) opens notebooks/00_lightfield_explorer.ipynb in the
JupyterLab that `make lab` starts, runs all cells (on ../shared/data/real/hci_4d_lf_benchmark/cotton,
the notebook's default), then moves each widget: the displayed image must change, and the browser
console must show no error. A screenshot of the explorer after each move is saved into
reports/00_lightfield_explorer/browser_*.png. The notebook itself is never saved (autosave is off).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

NOTEBOOK = "notebooks/00_lightfield_explorer.ipynb"
SHOTS = REPO / "reports" / "00_lightfield_explorer"
HCI = REPO.parent / "shared" / "data" / "real" / "hci_4d_lf_benchmark" / "cotton"

# Skip before any fixture starts Chromium or JupyterLab when the scene is not there.
pytestmark = [pytest.mark.slow, pytest.mark.browser,
              pytest.mark.skipif(not HCI.is_dir(), reason=f"the HCI scene is not at {HCI}")]

# Console lines that are not errors of the page (Chromium's own, headless-only noise).
BENIGN = ("favicon.ico", "Failed to load resource: the server responded with a status of 404 (Not Found)")

JS_CELLS = """() => {
  const nb = window.jupyterapp.shell.currentWidget;
  if (!nb || !nb.content || !nb.sessionContext.session) return {ready: false};
  const cells = nb.content.widgets.filter(c => c.model.type === 'code');
  const kernel = nb.sessionContext.session.kernel;
  const errors = [];
  for (const c of cells) for (const o of c.model.outputs.toJSON())
    if (o.output_type === 'error') errors.push(o.ename + ': ' + o.evalue);
  return {ready: true, status: kernel ? kernel.status : 'none', n: cells.length,
          done: cells.filter(c => c.model.executionCount !== null).length, errors};
}"""


def _wait(page, fn, timeout: float, what: str, interval: float = 0.25):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = fn()
        if v:
            return v
        page.wait_for_timeout(int(interval * 1000))
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def _image_bytes(page, selector: str) -> bytes:
    el = page.locator(selector).first
    el.scroll_into_view_if_needed()
    return el.screenshot()


def _move_slider(page, name: str, presses: int = 2, key: str = "ArrowRight") -> None:
    handle = page.locator(f".lift-{name} .noUi-handle").first
    handle.scroll_into_view_if_needed()
    handle.focus()
    for _ in range(presses):
        handle.press(key)


def _widget_box(page, name: str):
    """The notebook output that holds widget `name` (for its screenshot)."""
    return page.locator(".jp-OutputArea-output", has=page.locator(f".lift-{name}")).first


CAPTIONS = {
    "browser_after_run_all.png": "JupyterLab in headless Chromium after running notebook 00 on the HCI scene "
                                 "(browser test)",
    "browser_subview_t.png": "Browser test: the subview explorer after moving the view-column slider",
    "browser_subview_s.png": "Browser test: the subview explorer after moving the view-row slider",
    "browser_epi_row.png": "Browser test: the EPI explorer after moving the row slider",
    "browser_epi_column.png": "Browser test: the EPI explorer after moving the column slider",
    "browser_epi_click.png": "Browser test: the EPI explorer after clicking a point in the centre view",
    "browser_refocus_disparity.png": "Browser test: synthetic refocus after moving the focus-disparity slider",
    "browser_refocus_aperture.png": "Browser test: synthetic refocus after narrowing the aperture",
    "browser_3d_azimuth.png": "Browser test: the 3D view after moving the azimuth slider",
    "browser_tracking_frame.png": "Browser test: the tracking viewer after moving the frame slider",
}


def _record_captions() -> None:
    """Give the screenshots their lines in the folder's captions.json (the reports index)."""
    import json

    path = SHOTS / "captions.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    data.update({k: v for k, v in CAPTIONS.items() if (SHOTS / k).is_file()})
    path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def test_explorer_in_jupyterlab(chromium, lab_server):
    from playwright.sync_api import sync_playwright

    SHOTS.mkdir(parents=True, exist_ok=True)
    console_errors: list[str] = []
    t_start = time.time()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, headless=True,
                                     args=["--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"])
        page = browser.new_page(viewport={"width": 1400, "height": 1500})
        page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: console_errors.append(f"page error: {e}"))
        page.goto(f"{lab_server['url']}/lab/tree/{NOTEBOOK}?token={lab_server['token']}")
        _wait(page, lambda: page.evaluate("() => !!window.jupyterapp"), 60, "JupyterLab to load")
        _wait(page, lambda: (lambda s: s.get("ready") and s["status"] == "idle")(page.evaluate(JS_CELLS)), 60,
              "the notebook and its kernel")
        page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
        state = _wait(page, lambda: (lambda s: s if (s["done"] == s["n"] and s["status"] == "idle") or s["errors"]
                                     else None)(page.evaluate(JS_CELLS)), 120, "all cells to run")
        assert not state["errors"], f"cells failed: {state['errors']}"
        page.wait_for_selector(".lift-subview-image", timeout=20000)
        page.locator(".lift-subview-image").first.scroll_into_view_if_needed()
        page.screenshot(path=str(SHOTS / "browser_after_run_all.png"))

        moves = [  # (slider, image it must change, screenshot name)
            ("subview-t", "subview-image", "browser_subview_t"),
            ("subview-s", "subview-image", "browser_subview_s"),
            ("epi-y", "epi-image", "browser_epi_row"),
            ("epi-x", "epi-image", "browser_epi_column"),
            ("refocus-d", "refocus-image", "browser_refocus_disparity"),
            ("refocus-aperture", "refocus-image", "browser_refocus_aperture"),
            ("cloud-azimuth", "cloud-image", "browser_3d_azimuth"),
            ("track-frame", "track-image", "browser_tracking_frame"),
        ]
        changed = {}
        for slider, image, shot in moves:
            sel = f".lift-{image} img, img.lift-{image}"
            before = _image_bytes(page, sel)
            src0 = page.locator(sel).first.get_attribute("src")
            key = "ArrowLeft" if slider in ("refocus-aperture",) else "ArrowRight"
            _move_slider(page, slider, presses=8 if slider.startswith(("epi", "cloud", "refocus-d")) else 2, key=key)
            _wait(page, lambda: page.locator(sel).first.get_attribute("src") != src0, 30,
                  f"the image of {slider} to update")
            page.wait_for_timeout(300)
            after = _image_bytes(page, sel)
            changed[slider] = after != before
            _widget_box(page, slider).screenshot(path=str(SHOTS / f"{shot}.png"))
        # a click in the small centre view picks the EPI point (ipympl's canvas)
        picker = page.locator(".lift-epi-picker canvas").last
        if picker.count():
            sel = ".lift-epi-image img, img.lift-epi-image"
            src0 = page.locator(sel).first.get_attribute("src")
            x0 = page.locator(".lift-epi-x .widget-readout").first.inner_text().strip()
            picker.scroll_into_view_if_needed()
            box = picker.bounding_box()
            picker.click(position={"x": box["width"] * 0.3, "y": box["height"] * 0.4})
            _wait(page, lambda: page.locator(sel).first.get_attribute("src") != src0, 30, "the click to pick a point")
            x1 = page.locator(".lift-epi-x .widget-readout").first.inner_text().strip()
            y1 = page.locator(".lift-epi-y .widget-readout").first.inner_text().strip()
            changed["click"] = x1 != x0
            _wait(page, lambda: f"point ({x1}, {y1})" in page.locator(".lift-epi-readout").first.inner_text(), 30,
                  "the EPIs of the clicked point")
            page.wait_for_timeout(300)
            _widget_box(page, "epi-x").screenshot(path=str(SHOTS / "browser_epi_click.png"))
        browser.close()
    _record_captions()
    errors = [e for e in console_errors if not any(b in e for b in BENIGN)]
    assert all(changed.values()), f"image did not change after moving: {[k for k, v in changed.items() if not v]}"
    assert not errors, f"browser console errors: {errors}"
    print(f"browser test: {time.time() - t_start:.0f} s after the server was up")
