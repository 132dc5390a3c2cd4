"""Glue for the notebooks: interactive or headless, and where figures go.

Open3D-tutorial style: every notebook calls `setup(out_dir)` once. Under CI, papermill or any
non-interactive run (`CI` set, or `interactive=False`), widgets and 3D views fall back to saved PNGs.
"""

from __future__ import annotations

import os
from pathlib import Path

_STATE = {"out_dir": Path("reports/_scratch"), "interactive": False}


def setup(out_dir: str | Path, interactive: bool | None = None, seed: int = 0) -> Path:
    """Create out_dir, choose interactive mode (default: off when CI is set), seed numpy and torch.

    Returns:
        The output folder as a Path.
    """
    import numpy as np

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if interactive is None:
        interactive = "CI" not in os.environ and "PAPERMILL_EXECUTION" not in os.environ
    _STATE.update(out_dir=out, interactive=bool(interactive))
    np.random.seed(seed)
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:
        pass
    if not interactive:
        import matplotlib

        matplotlib.use("Agg")
    return out


def is_interactive() -> bool:
    return bool(_STATE["interactive"])


def out_dir() -> Path:
    return Path(_STATE["out_dir"])


def savefig(fig, name: str, dpi: int = 110) -> Path:
    """Save a matplotlib figure as out_dir/name(.png) and return the path."""
    path = out_dir() / (name if name.endswith(".png") else name + ".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
