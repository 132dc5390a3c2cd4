"""Glue for the notebooks: interactive or headless, where the repository is, and where figures go.

Open3D-tutorial style: every notebook calls `setup(out_dir)` once. It decides, once, how figures
show (see :func:`decide_interactive`):

* **interactive** — a person at JupyterLab (or any frontend that can answer `input()`): matplotlib's
  inline backend, so figures render in the notebook, and widgets / 3D views are displayed.
* **headless** — papermill, nbclient, `lift reports`, CI, a plain `python` run: matplotlib's Agg
  backend (no display needed); widgets and 3D windows are replaced by the PNGs the notebook saves.

`setup` also moves the kernel to the repository root (:func:`repo_root`), wherever the kernel was
started (JupyterLab starts it in `notebooks/`), so the notebooks' relative paths (`runs/notebooks/...`,
`data/real/...`) mean the same in Lab, under papermill and in CI. Interactive runs write into
`runs/notebooks/NN_name/` (git-ignored); only `lift reports` passes `out_dir=reports/NN_name`. It also
quiets the libraries' logging once (:func:`quiet_libraries`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

_STATE = {"out_dir": Path("runs/notebooks/_scratch"), "interactive": False, "backend": None}


class SavedPath(type(Path())):
    """The path of a file a notebook saved: a Path that displays nothing when it ends a cell (a
    notebook's outputs show the figure, not `PosixPath('/abs/path.png')`)."""

    def _ipython_display_(self) -> None:
        pass


def quiet_libraries() -> None:
    """Silence the libraries' chatter once per kernel: Open3D's INFO lines, numba's and papermill's
    loggers below WARNING. (Open3D's "Enabling Open3D WebVisualizer" is turned off in lift_nb/__init__,
    before Open3D can be imported.)"""
    import logging

    for name in ("numba", "papermill", "traitlets", "matplotlib", "PIL", "distributed", "jupytext"):
        logging.getLogger(name).setLevel(logging.WARNING)
    try:
        import open3d as o3d

        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    except ImportError:
        pass


def _looks_like_repo(p: Path) -> bool:
    return (p / "lift_nb" / "__init__.py").is_file() and (p / "notebooks").is_dir()


def repo_root(start: str | Path | None = None) -> Path:
    """The lift_nb checkout: the first of `start` (default: the working directory) and its parents
    that holds lift_nb/ and notebooks/, else the folder above the imported package (an editable
    install), else the working directory (an installed package outside a checkout)."""
    here = Path(start or os.getcwd()).resolve()
    for p in (here, *here.parents):
        if _looks_like_repo(p):
            return p
    pkg = Path(__file__).resolve().parents[1]
    return pkg if _looks_like_repo(pkg) else here


def decide_interactive(interactive: bool | None = None) -> bool:
    """Whether figures and widgets are for a person (True) or saved headless (False).

    In order: the argument when not None; the environment variable LIFT_INTERACTIVE (1/0); False
    outside an IPython kernel; False when the kernel's frontend cannot take input — nbclient and
    papermill (so `lift reports` and the notebook tests) execute with stdin disabled, while
    JupyterLab, Notebook and VS Code enable it; True otherwise.
    """
    if interactive is not None:
        return bool(interactive)
    env = os.environ.get("LIFT_INTERACTIVE", "").strip().lower()
    if env in ("1", "true", "yes", "on"):
        return True
    if env in ("0", "false", "no", "off"):
        return False
    kernel = _kernel()
    if kernel is None:
        return False
    return bool(getattr(kernel, "_allow_stdin", False))


def _kernel():
    """The running ipykernel, or None (plain Python, a terminal IPython)."""
    if "IPython" not in sys.modules:
        return None
    try:
        from IPython import get_ipython

        ip = get_ipython()
    except Exception:  # noqa: BLE001 (IPython missing or broken: not a kernel)
        return None
    return getattr(ip, "kernel", None) if ip is not None else None


def _use_backend(interactive: bool) -> str:
    """Select matplotlib's backend: inline under a kernel with a person at it, Agg otherwise."""
    import matplotlib

    if interactive and _kernel() is not None:
        from IPython import get_ipython

        get_ipython().run_line_magic("matplotlib", "inline")
    else:
        matplotlib.use("Agg", force=True)
    return matplotlib.get_backend()


def setup(out_dir: str | Path, interactive: bool | None = None, seed: int = 0) -> Path:
    """Move to the repository root, create out_dir (relative paths are from the root), choose
    interactive or headless once (:func:`decide_interactive`), seed numpy and torch.

    Returns:
        The output folder as an absolute Path.
    """
    import numpy as np

    root = repo_root()
    os.chdir(root)
    out = Path(out_dir)
    out = (out if out.is_absolute() else root / out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    interactive = decide_interactive(interactive)
    backend = _use_backend(interactive)
    quiet_libraries()
    _STATE.update(out_dir=out, interactive=interactive, backend=backend)
    np.random.seed(seed)
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:
        pass
    return out


def is_interactive() -> bool:
    return bool(_STATE["interactive"])


def out_dir() -> Path:
    return Path(_STATE["out_dir"])


def progress(iterable=None, **kwargs):
    """A tqdm.auto progress bar (a widget in Lab, text on stderr headless; ETA included)."""
    from tqdm.auto import tqdm

    return tqdm(iterable, **kwargs)


def run_progress(label: str):
    """A progress callback for the package's long calls (`track_sequence(..., progress=...)`,
    `run_bench`, `generate_sequence`): an ipywidgets bar with a label in Lab, nothing headless (the
    events are kept: its `last` is the latest)."""
    from .progress import WidgetProgress

    return WidgetProgress(label, display_widget=is_interactive())


def show(widget_or_figure) -> None:
    """Display a widget (or figure) when interactive; headless runs only save figures."""
    if widget_or_figure is not None and is_interactive():
        from IPython.display import display

        display(widget_or_figure)


def show3d(view, name: str, caption: str | None = None, azimuth: float = 20.0, elevation: float = 18.0) -> SavedPath:
    """A :class:`lift_nb.view3d.View3D`: its still saved as out_dir/name.png (with `caption` for the
    reports index) in every mode; then, in JupyterLab, the WebGL view you turn with the mouse, and
    headless (papermill, `lift reports`) the still itself, so the executed notebook shows it too."""
    import cv2
    import numpy as np

    img, how = view.still(azimuth=azimuth, elevation=elevation)
    path = out_dir() / (name if name.endswith(".png") else name + ".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(img[..., ::-1])):
        from .errors import LiftDataError

        raise LiftDataError("could not write the 3D view's still", path)
    _record_caption(path.name, caption and f"{caption} (3D, rendered by {how})")
    if _kernel() is not None:
        from IPython.display import Image, display

        if is_interactive():
            import plotly.io

            plotly.io.show(view.figure(), renderer="plotly_mimetype")
        else:
            display(Image(filename=str(path)))
    return SavedPath(path)


def _record_caption(filename: str, caption: str | None) -> None:
    """Keep out_dir/captions.json ({file: one-line description}) for the reports index."""
    import json

    if not caption:
        return
    path = out_dir() / "captions.json"
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[filename] = caption
    path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def caption(filename: str, text: str) -> None:
    """Give a file written into out_dir by other means (e.g. a pyvista screenshot) its index line."""
    _record_caption(Path(filename).name, text)


def savefig(fig, name: str, caption: str | None = None, dpi: int = 110) -> SavedPath:
    """Save a matplotlib figure as out_dir/name(.png); `caption` (one line) goes to the reports index."""
    path = out_dir() / (name if name.endswith(".png") else name + ".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    _record_caption(path.name, caption)
    return SavedPath(path)


def save_table(rows: list[dict], name: str, caption: str | None = None, floatfmt: str = ".4g") -> SavedPath:
    """Write rows (dicts) as out_dir/name.md (markdown) and name.csv; returns the .md.

    The columns are every key of any row, in first-seen order; a row without a key leaves its cell empty."""
    import csv

    if not rows:
        raise ValueError("save_table needs at least one row")
    keys = list(dict.fromkeys(k for r in rows for k in r))

    def fmt(v):
        return format(v, floatfmt) if isinstance(v, float) else ("" if v is None else str(v))

    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += ["| " + " | ".join(fmt(r.get(k)) for k in keys) + " |" for r in rows]
    path = out_dir() / f"{name}.md"
    path.write_text((f"{caption}\n\n" if caption else "") + "\n".join(md) + "\n")
    with open(out_dir() / f"{name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    _record_caption(path.name, caption)
    return SavedPath(path)
