"""`make lab` / `python -m lift_nb.lab`: JupyterLab on the repository, for root and non-root users.

It picks a free loopback port (from 8888 up, or `--port`), adds `--allow-root` only when running as
root, serves the whole checkout (so `notebooks/`, `reports/` and `docs/` are all reachable), opens on
notebook 00, and prints the URL (with its token) before Lab starts. The notebooks themselves move
to the repository root and pick their matplotlib backend (lift_nb.notebook.setup).

Lab gets this project's defaults (LAB_OVERRIDES, written to build/lab/settings/overrides.json and
passed as its app settings folder; a user's own settings still win): a `.py` opens as a notebook
(jupytext's "Jupytext Notebook" viewer; the notebooks are percent sources, environment.md#notebooks;
right-click → Open With → Editor shows the text), and no news or update prompt (no network here).
"""

from __future__ import annotations

import argparse
import os
import secrets
import shutil
import socket
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIRST_NOTEBOOK = "notebooks/00_lightfield_explorer.py"
LAB_OVERRIDES = {
    "@jupyterlab/docmanager-extension:plugin": {"defaultViewers": {"python": "Jupytext Notebook"}},
    "@jupyterlab/apputils-extension:notification": {"fetchNews": "false", "checkForUpdates": False},
}


def write_lab_settings(folder: Path | None = None) -> Path:
    """Write LAB_OVERRIDES as `folder`/overrides.json (default build/lab/settings); returns the folder."""
    import json

    folder = Path(folder or ROOT / "build" / "lab" / "settings")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "overrides.json").write_text(json.dumps(LAB_OVERRIDES, indent=1) + "\n")
    return folder


def port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(start: int = 8888, host: str = "127.0.0.1", tries: int = 100) -> int:
    """The first free TCP port from `start` on (an OS-chosen one after `tries` busy ports)."""
    for port in range(start, start + tries):
        if port_is_free(port, host):
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def lab_command(port: int, token: str, root: Path = ROOT, host: str = "127.0.0.1", open_browser: bool = False,
                extra: list[str] | None = None) -> list[str]:
    """The `jupyter lab` command line (the jupyter next to this Python, else the one on PATH)."""
    jupyter = Path(sys.executable).with_name("jupyter")
    exe = str(jupyter) if jupyter.is_file() else (shutil.which("jupyter") or "jupyter")
    cmd = [exe, "lab", f"--ip={host}", f"--port={port}", "--port-retries=0", f"--ServerApp.root_dir={root}",
           f"--IdentityProvider.token={token}", f"--LabApp.default_url=/lab/tree/{FIRST_NOTEBOOK}",
           f"--LabApp.app_settings_dir={write_lab_settings()}"]
    if not open_browser:
        cmd.append("--no-browser")
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # Jupyter refuses to run as root without it
    return cmd + list(extra or [])


def lab_url(port: int, token: str, host: str = "127.0.0.1", path: str = FIRST_NOTEBOOK) -> str:
    return f"http://{host}:{port}/lab/tree/{path}?token={token}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lift_nb.lab", description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=None, help="port (default: the first free one from 8888)")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback only)")
    ap.add_argument("--token", default=None, help="access token (default: a random one)")
    ap.add_argument("--open", action="store_true", help="also open a browser on this machine")
    args, extra = ap.parse_known_args(argv)
    port = args.port if args.port is not None else free_port(host=args.host)
    if args.port is not None and not port_is_free(port, args.host):
        print(f"lift lab: port {port} is in use; leave --port out to take a free one", file=sys.stderr)
        return 2
    token = args.token or secrets.token_hex(16)
    cmd = lab_command(port, token, host=args.host, open_browser=args.open, extra=extra)
    print(f"JupyterLab for lift_nb{' (as root: --allow-root)' if '--allow-root' in cmd else ''}; open\n\n"
          f"    {lab_url(port, token, args.host)}\n\n(Ctrl-C stops it)", flush=True)
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)  # lift_nb.notebook.setup picks the backend; a forced Agg hides every figure
    try:
        os.execvpe(cmd[0], cmd, env)
    except OSError as exc:
        print(f"lift lab: cannot start {cmd[0]} ({exc.strerror}); is JupyterLab installed (make lab)?",
              file=sys.stderr)
        return 2
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
