"""A folder of grid-named views, `NAME_RR_CC.png` (1-based row RR, column CC), e.g. decoded Lytro.

No calibration comes with such a folder: K has an unknown focal length (nan) and the principal point
at the image centre; the baseline is nan. Disparity-only processing works; metric geometry does not.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..lightfield import LightField
from .images import read_rgb

GRID_NAME = re.compile(r"(.+)_(\d+)_(\d+)\.png", re.IGNORECASE)


def grid_views(root: Path) -> dict[tuple[int, int], Path]:
    out = {}
    for p in root.iterdir():
        m = GRID_NAME.fullmatch(p.name)
        if m:
            out[(int(m.group(2)), int(m.group(3)))] = p
    return out


def is_grid_folder(path: Path) -> bool:
    return path.is_dir() and len(grid_views(path)) > 1


def read_grid_folder(root: str | Path) -> LightField:
    """Read NAME_RR_CC.png views into an (S, T, H, W, 3) LightField (s = RR − 1, t = CC − 1)."""
    root = Path(root)
    if not root.is_dir():
        raise LiftDataError("view folder does not exist", root)
    views = grid_views(root)
    if not views:
        raise LiftDataError("no views named NAME_RR_CC.png", root)
    rows = sorted({r for r, _ in views})
    cols = sorted({c for _, c in views})
    S, T = len(rows), len(cols)
    if rows != list(range(rows[0], rows[0] + S)) or cols != list(range(cols[0], cols[0] + T)) or len(views) != S * T:
        raise LiftDataError(f"views do not form a complete grid: {len(views)} files for rows {rows[0]}..{rows[-1]} "
                            f"and columns {cols[0]}..{cols[-1]} (need {S * T})", root)
    imgs = []
    for r in rows:
        for c in cols:
            img = read_rgb(views[(r, c)])
            if imgs and img.shape != imgs[0].shape:
                raise LiftDataError(f"view size {img.shape[1]}x{img.shape[0]} differs from the first view's",
                                    views[(r, c)])
            imgs.append(img)
    H, W = imgs[0].shape[:2]
    K = np.array([[np.nan, 0, (W - 1) / 2], [0, np.nan, (H - 1) / 2], [0, 0, 1]])
    return LightField(images=np.stack(imgs).reshape(S, T, H, W, 3), K=K, baseline=float("nan"),
                      poses=np.tile(np.eye(4), (S, T, 1, 1)),
                      meta={"format": "grid", "path": str(root), "name": GRID_NAME.fullmatch(views[(rows[0], cols[0])].name).group(1),
                            "calibrated": False})
