"""Fixtures of the real-browser tests: Debian's Chromium (installed with apt-get when root and
missing), driven by Playwright through `executable_path` (Playwright never downloads a browser
here), and a JupyterLab server on a free loopback port serving the checkout."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CANDIDATES = ("/usr/lib/chromium/chromium", "chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    for c in CANDIDATES:
        p = c if os.path.isabs(c) else shutil.which(c)
        if p and os.access(p, os.X_OK):
            return p
    return None


def ensure_chromium() -> tuple[str | None, str]:
    """(path to a Chromium binary or None, why not). As root with apt-get, a missing Chromium is
    installed (Debian's `chromium`, ~100 MB, ~30 s), as `make test`'s set-up also does."""
    found = find_chromium()
    if found:
        return found, ""
    if os.environ.get("LIFT_NO_BROWSER_INSTALL"):
        return None, "Chromium is not installed and LIFT_NO_BROWSER_INSTALL is set"
    if not (hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get")):
        return None, "Chromium is not installed and cannot be (not root, or no apt-get): apt-get install chromium"
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for cmd in (["apt-get", "install", "-y", "-qq", "--no-install-recommends", "chromium"],
                ["sh", "-c", "apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium"]):
        try:
            r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return None, f"installing Chromium failed: {exc}"
        if r.returncode == 0 and find_chromium():
            return find_chromium(), ""
    return None, f"apt-get install chromium failed: {(r.stderr or r.stdout).strip().splitlines()[-1:]}"


@pytest.fixture(scope="session")
def chromium() -> str:
    path, why = ensure_chromium()
    if path is None:
        pytest.skip(why)
    try:
        import playwright  # noqa: F401
    except ImportError:
        pytest.skip("the playwright package is not installed (requirements.txt, test-only section)")
    return path


def _get(url: str, timeout: float = 2.0) -> int:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status
    except Exception:  # noqa: BLE001 (not up yet)
        return 0


@pytest.fixture(scope="session")
def lab_server(tmp_path_factory):
    """JupyterLab as `make lab` starts it (lift_nb.lab), with a throwaway settings / workspace folder:
    autosave off (the test never writes the notebook), no news or update checks (no network).
    Yields {"url": base URL, "token", "log": path of the server log}."""
    from lift_nb.lab import free_port, lab_command

    tmp = tmp_path_factory.mktemp("lab")
    settings = tmp / "settings"
    for rel, data in {
        "@jupyterlab/docmanager-extension/plugin.jupyterlab-settings": {"autosave": False},
        "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {"fetchNews": "false",
                                                                               "checkForUpdates": False},
    }.items():
        p = settings / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(data))
    port = free_port(18888)
    token = "lifttest"
    cmd = lab_command(port, token, extra=[f"--LabApp.user_settings_dir={settings}",
                                          f"--LabApp.workspaces_dir={tmp / 'workspaces'}",
                                          "--LabApp.expose_app_in_browser=True",
                                          "--ServerApp.shutdown_no_activity_timeout=600"])
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "CI", "LIFT_INTERACTIVE")}
    env.update(JUPYTER_RUNTIME_DIR=str(tmp / "runtime"), PYTHONUNBUFFERED="1")
    log = tmp / "lab.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=fh, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    t0 = time.time()
    while _get(f"{base}/api/status?token={token}") != 200:
        if proc.poll() is not None or time.time() - t0 > 180:
            proc.kill()
            pytest.fail(f"JupyterLab did not start ({sys.executable}); its log:\n{log.read_text()[-3000:]}")
        time.sleep(0.3)
    try:
        yield {"url": base, "token": token, "log": log}
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
