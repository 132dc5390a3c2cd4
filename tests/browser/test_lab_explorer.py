"""JupyterLab in a real browser, as a person works in it: open a notebook, Run All, edit a cell, save,
close; the repository afterwards shows only the edited source, the notebook check passes, and
nothing under reports/ changed.

Headless Chromium (Debian's, see conftest.py) drives the JupyterLab that `make lab` starts (with its
settings: a `.py` opens as a notebook). Notebook 00 first runs as opened (smoke: the procedural light
field), then its parameters cell is edited to the HCI scene (../shared/data/real/...) and it runs
again; every widget is moved and its image must change, with no browser console error. Notebook 04
runs as opened, gets an edited cell, is saved and closed the same way.

Screenshots go to runs/browser/NN_name/ (git-ignored) or, with LIFT_BROWSER_SHOTS=reports (`make
screenshots`), beside the notebook's report in reports/NN_name/; they are copied there only after the
repository checks, so the checks see what the person's session did and nothing else.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
HCI = REPO.parent / "shared" / "data" / "real" / "hci_4d_lf_benchmark" / "cotton"

# Skip before any fixture starts Chromium or JupyterLab when the scene is not there.
pytestmark = [pytest.mark.slow, pytest.mark.browser,
              pytest.mark.skipif(not HCI.is_dir(), reason=f"the HCI scene is not at {HCI}")]

# Console lines that are not errors of the page (Chromium's own, headless-only noise).
BENIGN = ("favicon.ico", "Failed to load resource: the server responded with a status of 404 (Not Found)")

JS_CELLS = """(path) => {
  const nb = Array.from(window.jupyterapp.shell.widgets('main')).find(w => w.context && w.context.path === path);
  if (!nb || !nb.content || !nb.content.widgets || !nb.sessionContext || !nb.sessionContext.session)
    return {ready: false};
  if (window.jupyterapp.shell.currentWidget !== nb) window.jupyterapp.shell.activateById(nb.id);
  const cells = nb.content.widgets.filter(c => c.model.type === 'code');
  const kernel = nb.sessionContext.session.kernel;
  const errors = [];
  for (const c of cells) for (const o of c.model.outputs.toJSON())
    if (o.output_type === 'error') errors.push(o.ename + ': ' + o.evalue);
  return {ready: true, status: kernel ? kernel.status : 'none', n: cells.length, path: nb.context.path,
          dirty: nb.context.model.dirty, current: window.jupyterapp.shell.currentWidget === nb,
          done: cells.filter(c => c.model.executionCount !== null).length, errors,
          first: Math.min(...cells.map(c => c.model.executionCount === null ? -1 : c.model.executionCount)),
          last: Math.max(...cells.map(c => c.model.executionCount === null ? -1 : c.model.executionCount))};
}"""

JS_CELL_SOURCE = """(args) => {
  const nb = window.jupyterapp.shell.currentWidget;
  const cell = nb.content.widgets.filter(c => c.model.type === args.type)[args.index];
  if (args.source !== null) cell.model.sharedModel.setSource(args.source);
  return cell.model.sharedModel.getSource();
}"""


def _wait(page, fn, timeout: float, what: str, interval: float = 0.25):
    print(f"[browser test] waiting for {what}", flush=True)
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = fn()
        if v:
            return v
        page.wait_for_timeout(int(interval * 1000))
    shot = REPO / "runs" / "browser" / "timed_out.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shot))
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what} (the page: {shot})")


def _git_changes() -> set[str]:
    out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=REPO, capture_output=True,
                         text=True, check=True).stdout
    return {ln[3:] for ln in out.splitlines() if ln.strip()}


def _tree_state(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


def _shots_dir(stem: str) -> Path:
    if os.environ.get("LIFT_BROWSER_SHOTS") == "reports":
        return REPO / "reports" / stem
    return REPO / "runs" / "browser" / stem


class Session:
    """One notebook in Lab: open, run all, edit a cell, save, close (each a method that waits)."""

    def __init__(self, page, lab_server, path: str):
        self.page, self.path = page, path
        # ?reset: a fresh workspace, so an earlier test's tabs are not restored around this one
        page.goto(f"{lab_server['url']}/lab/tree/{path}?reset&token={lab_server['token']}")
        _wait(page, lambda: page.evaluate("() => !!window.jupyterapp"), 60, "JupyterLab to load")
        self.state = _wait(page, lambda: (lambda s: s if s.get("ready") and s["status"] == "idle" and s["current"]
                                          else None)(self.cells()), 90, f"{path} to open as a notebook with its kernel")

    def cells(self) -> dict:
        """The notebook's state (JS_CELLS), found by its path and made the current tab."""
        return self.page.evaluate(JS_CELLS, self.path)

    def run_all(self, timeout: float) -> dict:
        """Run → Run All Cells (again in the same kernel when it ran before, as a person does after
        an edit); waits until every code cell has run in this round."""
        page, last = self.page, self.state["last"]
        page.evaluate("() => { window.jupyterapp.commands.execute('notebook:run-all-cells'); return true; }")
        state = _wait(page, lambda: (lambda s: s if s.get("ready") and ((s["first"] > last and s["status"] == "idle")
                                                                    or s["errors"]) else None)(self.cells()),
                      timeout, f"all cells of {self.path} to run")
        assert not state["errors"], f"cells of {self.path} failed: {state['errors']}"
        self.state = state
        return state

    def cell_source(self, index: int, cell_type: str = "code", source: str | None = None) -> str:
        assert self.cells()["current"]
        return self.page.evaluate(JS_CELL_SOURCE, {"type": cell_type, "index": index, "source": source})

    def save_and_close(self) -> None:
        page = self.page
        page.evaluate("() => { window.jupyterapp.commands.execute('docmanager:save'); return true; }")
        assert self.cells()["current"]
        _wait(page, lambda: not self.cells().get("dirty", True), 30, f"{self.path} to be saved")
        page.evaluate("() => window.jupyterapp.shell.currentWidget.close()")
        _dismiss_dialog(page)
        _wait(page, lambda: page.evaluate(
            "(p) => !Array.from(window.jupyterapp.shell.widgets('main')).some(w => w.context && w.context.path === p)",
            self.path), 30, f"{self.path} to close")


def _dismiss_dialog(page) -> None:
    """Accept a Lab dialog (restart the kernel?) when one is up."""
    button = page.locator(".jp-Dialog .jp-mod-accept")
    if button.count():
        button.first.click()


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
    "browser_3d_before_drag.png": "Browser test: the WebGL 3D view of the centre view's points as it opens",
    "browser_3d_drag.png": "Browser test: the WebGL 3D view after a mouse drag (orbited)",
    "browser_04_3d_drag.png": "Browser test: notebook 04's Gaussians in the WebGL 3D view after a mouse drag",
    "browser_tracking_frame.png": "Browser test: the tracking viewer after moving the frame slider",
    "browser_04_after_run_all.png": "JupyterLab in headless Chromium after running notebook 04 as opened "
                                    "(browser test)",
}


def _publish_shots(tmp: Path, stem: str) -> None:
    """Copy the screenshots into their folder and give them lines in its captions.json."""
    import json

    dst = _shots_dir(stem)
    dst.mkdir(parents=True, exist_ok=True)
    for shot in sorted(tmp.glob("*.png")):
        shutil.copy2(shot, dst / shot.name)
    path = dst / "captions.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    data.update({k: v for k, v in CAPTIONS.items() if (dst / k).is_file()})
    path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def _browser(pw, chromium):
    return pw.chromium.launch(executable_path=chromium, headless=True,
                              args=["--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"])


def _check_repository(edited: str, before_changes: set[str], before_reports: dict) -> None:
    """Only the edited source changed, the notebook check passes, reports/ is untouched."""
    assert _git_changes() - before_changes == {edited}, (
        f"after the session git status shows {sorted(_git_changes() - before_changes)}, expected only {edited}")
    check = subprocess.run([sys.executable, "tools/build_notebooks.py", "--check"], cwd=REPO, capture_output=True,
                           text=True)
    assert check.returncode == 0, check.stderr
    assert _tree_state(REPO / "reports") == before_reports, "the Lab session changed files under reports/"


def test_explorer_open_run_edit_save_close(chromium, lab_server, tmp_path):
    from playwright.sync_api import sync_playwright

    source = REPO / "notebooks" / "00_lightfield_explorer.py"
    original = source.read_text()
    before_changes, before_reports = _git_changes(), _tree_state(REPO / "reports")
    console_errors: list[str] = []
    t_start = time.time()
    try:
        with sync_playwright() as pw:
            browser = _browser(pw, chromium)
            page = browser.new_page(viewport={"width": 1400, "height": 1500})
            page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: console_errors.append(f"page error: {e}"))
            lab = Session(page, lab_server, "notebooks/00_lightfield_explorer.py")
            assert lab.state["n"] > 10, lab.state  # the source opened as a notebook, not as text
            lab.run_all(120)  # as opened: smoke, the procedural light field
            params = lab.cell_source(0)
            assert "smoke = True" in params
            edited = params.replace("smoke = True", "smoke = False").replace(
                'path = "data/real/hci/cotton"', f'path = "{os.path.relpath(HCI, REPO)}"')
            lab.cell_source(0, source=edited)
            lab.run_all(180)  # the HCI scene
            page.wait_for_selector(".lift-subview-image", timeout=20000)
            page.locator(".lift-subview-image").first.scroll_into_view_if_needed()
            page.screenshot(path=str(tmp_path / "browser_after_run_all.png"))
            changed = _move_every_widget(page, tmp_path)
            drag = _drag_3d_view(page, tmp_path, "browser_3d_before_drag", "browser_3d_drag")
            lab.save_and_close()
            browser.close()
        assert source.read_text() != original
        saved_params = source.read_text().split('# %% tags=["parameters"]\n', 1)[1].split("\n# %%", 1)[0]
        assert saved_params.strip() == edited.strip(), "the saved source is not the edit made in Lab"
        _check_repository("notebooks/00_lightfield_explorer.py", before_changes, before_reports)
    finally:
        source.write_text(original)
    _publish_shots(tmp_path, "00_lightfield_explorer")
    errors = [e for e in console_errors if not any(b in e for b in BENIGN)]
    assert all(changed.values()), f"image did not change after moving: {[k for k, v in changed.items() if not v]}"
    assert drag["camera_moved"] and drag["pixels_changed"] > 0.01, f"the 3D view did not turn: {drag}"
    assert not errors, f"browser console errors: {errors}"
    print(f"browser test 00: {time.time() - t_start:.0f} s after the server was up")


def _move_every_widget(page, shots: Path) -> dict:
    moves = [  # (slider, image it must change, screenshot name)
        ("subview-t", "subview-image", "browser_subview_t"),
        ("subview-s", "subview-image", "browser_subview_s"),
        ("epi-y", "epi-image", "browser_epi_row"),
        ("epi-x", "epi-image", "browser_epi_column"),
        ("refocus-d", "refocus-image", "browser_refocus_disparity"),
        ("refocus-aperture", "refocus-image", "browser_refocus_aperture"),
        ("track-frame", "track-image", "browser_tracking_frame"),
    ]
    changed = {}
    for slider, image, shot in moves:
        sel = f".lift-{image} img, img.lift-{image}"
        before = _image_bytes(page, sel)
        src0 = page.locator(sel).first.get_attribute("src")
        key = "ArrowLeft" if slider in ("refocus-aperture",) else "ArrowRight"
        _move_slider(page, slider, presses=8 if slider.startswith(("epi", "refocus-d")) else 2, key=key)
        _wait(page, lambda: page.locator(sel).first.get_attribute("src") != src0, 30,
              f"the image of {slider} to update")
        page.wait_for_timeout(300)
        changed[slider] = _image_bytes(page, sel) != before
        _widget_box(page, slider).screenshot(path=str(shots / f"{shot}.png"))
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
        _widget_box(page, "epi-x").screenshot(path=str(shots / "browser_epi_click.png"))
    return changed


JS_CAMERA = """() => { const gd = document.querySelector('.js-plotly-plot');
  const cam = gd && gd._fullLayout && gd._fullLayout.scene && gd._fullLayout.scene._scene &&
              gd._fullLayout.scene._scene.getCamera();
  return cam ? JSON.stringify(cam.eye) : null; }"""


def _drag_3d_view(page, shots: Path, before_name: str | None, after_name: str) -> dict:
    """Drag across the notebook's WebGL 3D view (lift_nb.view3d, a plotly scene): the canvas must
    change and the scene's camera must have moved."""
    plot = page.locator(".js-plotly-plot").first
    _wait(page, lambda: plot.count() and plot.locator("canvas").count(), 30, "the WebGL 3D view to render")
    plot.scroll_into_view_if_needed()
    page.wait_for_timeout(800)  # the first WebGL frame
    assert not page.locator(".js-plotly-plot .no-webgl").count(), "the browser has no WebGL for the 3D view"
    before, eye0 = plot.screenshot(), page.evaluate(JS_CAMERA)
    if before_name:
        plot.screenshot(path=str(shots / f"{before_name}.png"))
    box = plot.bounding_box()
    x, y = box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.55
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 140, y + 40, steps=14)
    page.mouse.up()
    page.wait_for_timeout(800)
    after, eye1 = plot.screenshot(), page.evaluate(JS_CAMERA)
    plot.screenshot(path=str(shots / f"{after_name}.png"))
    a = np.asarray(_png_pixels(before), np.int16)
    b = np.asarray(_png_pixels(after), np.int16)
    share = float((np.abs(a - b).max(-1) > 24).mean()) if a.shape == b.shape else 1.0
    return {"pixels_changed": share, "camera_moved": eye0 is not None and eye1 != eye0}


def _png_pixels(png: bytes) -> np.ndarray:
    import cv2

    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)


def test_training_notebook_open_run_edit_save_close(chromium, lab_server, tmp_path):
    from playwright.sync_api import sync_playwright

    source = REPO / "notebooks" / "04_gaussian_training.py"
    original = source.read_text()
    before_changes, before_reports = _git_changes(), _tree_state(REPO / "reports")
    note = "What to try: train twice as long and compare the held-out PSNR."
    try:
        with sync_playwright() as pw:
            browser = _browser(pw, chromium)
            page = browser.new_page(viewport={"width": 1400, "height": 1500})
            lab = Session(page, lab_server, "notebooks/04_gaussian_training.py")
            lab.run_all(240)
            page.screenshot(path=str(tmp_path / "browser_04_after_run_all.png"))
            drag = _drag_3d_view(page, tmp_path, None, "browser_04_3d_drag")
            text = lab.cell_source(0, cell_type="markdown")
            lab.cell_source(0, cell_type="markdown", source=text + "\n\n" + note)
            lab.save_and_close()
            browser.close()
        saved = source.read_text()
        assert note in saved and saved.replace("#\n# " + note + "\n", "", 1) == original
        _check_repository("notebooks/04_gaussian_training.py", before_changes, before_reports)
    finally:
        source.write_text(original)
    _publish_shots(tmp_path, "04_gaussian_training")
    assert drag["camera_moved"] and drag["pixels_changed"] > 0.01, f"the 3D view did not turn: {drag}"
