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


def savefig(fig, name: str, caption: str | None = None, dpi: int = 110) -> Path:
    """Save a matplotlib figure as out_dir/name(.png); `caption` (one line) goes to the reports index."""
    path = out_dir() / (name if name.endswith(".png") else name + ".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    _record_caption(path.name, caption)
    return path


def save_table(rows: list[dict], name: str, caption: str | None = None, floatfmt: str = ".4g") -> Path:
    """Write rows (dicts with the same keys) as out_dir/name.md (markdown) and name.csv; returns the .md."""
    import csv

    if not rows:
        raise ValueError("save_table needs at least one row")
    keys = list(rows[0].keys())

    def fmt(v):
        return format(v, floatfmt) if isinstance(v, float) else ("" if v is None else str(v))

    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += ["| " + " | ".join(fmt(r.get(k)) for k in keys) + " |" for r in rows]
    path = out_dir() / f"{name}.md"
    path.write_text((f"{caption}\n\n" if caption else "") + "\n".join(md) + "\n")
    with open(out_dir() / f"{name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    _record_caption(path.name, caption)
    return path
