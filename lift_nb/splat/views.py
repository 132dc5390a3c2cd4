"""Which subviews train and which are held out, and the (cropped, resized) tensors the trainer uses."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import LiftDataError
from ..lightfield import LightField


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


def object_crop_box(masks: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """(x0, y0, width, height) of the union of all views' object masks plus a margin, in the image.

    Args:
        masks: (..., H, W) bool masks.
        margin: pixels added on every side (clipped at the image border).
    """
    union = np.asarray(masks).reshape(-1, *masks.shape[-2:]).any(axis=0)
    if not union.any():
        raise LiftDataError("every object mask is empty: nothing to crop to")
    H, W = union.shape
    ys, xs = np.nonzero(union)
    x0, x1 = max(int(xs.min()) - margin, 0), min(int(xs.max()) + margin, W - 1)
    y0, y1 = max(int(ys.min()) - margin, 0), min(int(ys.max()) + margin, H - 1)
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


@dataclass
class ViewSet:
    """Subviews as tensors for rendering and losses.

    Attributes:
        images: (V, H, W, 3) float32 RGB in [0, 1].
        masks: (V, H, W) bool object masks.
        cam_to_centre: (V, 4, 4) float32 poses.
        K: (3, 3) float32 intrinsics of these (cropped / resized) views.
        index: (V,) flat view indices into the light field.
        width, height: pixels.
    """

    images: torch.Tensor
    masks: torch.Tensor
    cam_to_centre: torch.Tensor
    K: torch.Tensor
    index: np.ndarray
    width: int
    height: int

    def to(self, device) -> "ViewSet":
        return ViewSet(self.images.to(device), self.masks.to(device), self.cam_to_centre.to(device),
                       self.K.to(device), self.index, self.width, self.height)

    def select(self, rows) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(images, masks, poses) of the given rows of this set."""
        rows = torch.as_tensor(rows, dtype=torch.long, device=self.images.device)
        return self.images[rows], self.masks[rows], self.cam_to_centre[rows]


def prepare_views(lf: LightField, index: np.ndarray, crop: bool, margin: int, max_side: int | None) -> ViewSet:
    """The light field's views `index`, optionally cropped to the object and capped in size.

    Cropping (``LightField.crop``) and resizing (``LightField.resize``, area filter, masks nearest)
    update K, so the Gaussians render into the same rays.
    """
    if lf.masks is None:
        raise LiftDataError("training needs object masks for every subview (lf.masks is None)")
    if crop:
        lf = lf.crop(*object_crop_box(lf.masks, margin))
    if max_side is not None and max(lf.W, lf.H) > max_side:
        s = max_side / max(lf.W, lf.H)
        lf = lf.resize(max(1, int(round(lf.W * s))), max(1, int(round(lf.H * s))))
    index = np.asarray(index, dtype=np.int64)
    return ViewSet(
        images=torch.from_numpy(np.ascontiguousarray(lf.flat_images()[index])),
        masks=torch.from_numpy(np.ascontiguousarray(lf.masks.reshape(lf.n_views, lf.H, lf.W)[index])),
        cam_to_centre=torch.from_numpy(lf.poses.reshape(-1, 4, 4)[index]).float(),
        K=torch.from_numpy(lf.K).float(),
        index=index,
        width=lf.W,
        height=lf.H,
    )
