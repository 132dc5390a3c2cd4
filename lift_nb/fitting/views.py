"""Which subviews train and which are held out, and the (cropped, resized) tensors the trainer uses
(the tensors themselves: lift_nb.views.ViewSet, shared with pose refinement)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import LiftDataError
from ..lightfield import LightField
from ..views import ViewSet, object_crop_box

__all__ = ["ViewSet", "heldout_views", "object_crop_box", "prepare_views", "split_views"]


def heldout_views(S: int, T: int, n: int) -> np.ndarray:
    """Flat indices k = s·T + t of `n` views spread over an S×T grid, never the centre view.

    Rule: a k×k lattice of views at rows round((i + ½)·S/k − ½) and columns likewise, with k the
    smallest integer such that k² − 1 ≥ n (for a 9×9 grid and n = 8: rows and columns {1, 4, 7},
    i.e. the 8 lattice views around the centre). When the lattice holds more than n views, they
    are taken in farthest-point order starting from the view nearest the top-left corner.

    Returns:
        (n,) int64 sorted flat indices.

    Raises:
        LiftDataError: when the grid has fewer than n + 1 views.
    """
    if n <= 0:
        return np.zeros(0, np.int64)
    if S * T < n + 1:
        raise LiftDataError(f"cannot hold out {n} of {S}x{T} views (the centre view must train)")
    sc, tc = S // 2, T // 2
    k = max(2, math.ceil(math.sqrt(n + 1)))
    while True:
        rows = sorted({int(round((i + 0.5) * S / k - 0.5)) for i in range(k)})
        cols = sorted({int(round((i + 0.5) * T / k - 0.5)) for i in range(k)})
        cand = [(s, t) for s in rows for t in cols if (s, t) != (sc, tc)]
        if len(cand) >= n or k >= max(S, T):
            break
        k += 1
    if len(cand) < n:  # very small grids: every non-centre view is a candidate
        cand = [(s, t) for s in range(S) for t in range(T) if (s, t) != (sc, tc)]
    pts = np.array(cand, dtype=np.float64)
    chosen = [int(np.argmin(pts.sum(1)))]
    dist = np.linalg.norm(pts - pts[chosen[0]], axis=1)
    while len(chosen) < n:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(pts - pts[nxt], axis=1))
    return np.sort(np.array([cand[i][0] * T + cand[i][1] for i in chosen], dtype=np.int64))


def split_views(lf: LightField, n_heldout: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) flat view indices; see :func:`heldout_views`."""
    held = heldout_views(lf.S, lf.T, n_heldout)
    train = np.setdiff1d(np.arange(lf.n_views), held)
    return train, held


def prepare_views(lf: LightField, index: np.ndarray, crop: bool, margin: int, max_side: int | None) -> ViewSet:
    """The light field's views `index`, optionally cropped to the object (plus `margin` px) and capped
    in size (see :meth:`lift_nb.views.ViewSet.from_lightfield`)."""
    if lf.masks is None:
        raise LiftDataError("training needs object masks for every subview (lf.masks is None)")
    box = object_crop_box(lf.masks, margin) if crop else None
    return ViewSet.from_lightfield(lf, box, max_side, views=np.asarray(index, dtype=np.int64))
