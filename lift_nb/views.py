"""Supervision views: a light field's subviews cropped to the object, capped in size, as tensors.

Per-frame Gaussian training, SH-fit checks and pose refinement all supervise renders with subviews.
On the CPU they only need the pixels around the object: `object_crop_box` / `object_box` find one
crop window valid for every subview (and for several frames), `ViewSet.from_lightfield` crops,
resizes (K follows, so the Gaussians render into the same rays) and lays the views out as the
renderer wants them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from .errors import LiftDataError
from .lightfield import LightField


def object_crop_box(masks: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """(x0, y0, width, height) of the union of all views' object masks plus a margin, in the image.

    Args:
        masks: (..., H, W) bool masks.
        margin: pixels added on every side (clipped at the image border).
    """
    masks = np.asarray(masks)
    union = masks.reshape(-1, *masks.shape[-2:]).any(axis=0)
    if not union.any():
        raise LiftDataError("every object mask is empty: nothing to crop to")
    H, W = union.shape
    ys, xs = np.nonzero(union)
    x0, x1 = max(int(xs.min()) - margin, 0), min(int(xs.max()) + margin, W - 1)
    y0, y1 = max(int(ys.min()) - margin, 0), min(int(ys.max()) + margin, H - 1)
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


def object_box(masks: list[np.ndarray], margin: float = 0.1, min_margin: int = 4) -> tuple[int, int, int, int]:
    """(x0, y0, width, height) covering the object in every given subview mask, plus a margin.

    Args:
        masks: arrays (..., H, W) bool (e.g. each frame's (S, T, H, W) masks).
        margin: extra border as a fraction of the box's longer side; min_margin: at least this many px.
    """
    stack = np.concatenate([np.asarray(m, dtype=bool).reshape(-1, *np.shape(m)[-2:]) for m in masks]) \
        if masks else np.zeros((0, 1, 1), bool)
    if not stack.any():
        raise LiftDataError("no object pixel in any mask: cannot choose a crop")
    _, _, w, h = object_crop_box(stack, 0)
    return object_crop_box(stack, max(min_margin, int(round(margin * max(w, h)))))


@dataclass
class ViewSet:
    """V supervision views.

    Attributes:
        images: (V, H, W, 3) float32 RGB in [0, 1].
        masks: (V, H, W) bool object masks.
        cam_to_centre: (V, 4, 4) float32 camera-to-centre poses.
        K: (3, 3) float32 intrinsics of these (cropped / resized) views.
        index: (V,) int64 numpy, flat view index k = s·T + t of each view in the light field.
    """

    images: torch.Tensor
    masks: torch.Tensor
    cam_to_centre: torch.Tensor
    K: torch.Tensor
    index: np.ndarray

    @property
    def width(self) -> int:
        return int(self.images.shape[2])

    @property
    def height(self) -> int:
        return int(self.images.shape[1])

    def __len__(self) -> int:
        return int(self.images.shape[0])

    def to(self, device) -> "ViewSet":
        return ViewSet(self.images.to(device), self.masks.to(device), self.cam_to_centre.to(device),
                       self.K.to(device), self.index)

    def subset(self, rows) -> "ViewSet":
        """The views at positions `rows` of this set (not flat light-field indices)."""
        rows = np.asarray(torch.as_tensor(rows, dtype=torch.long).cpu(), dtype=np.int64)
        t = torch.as_tensor(rows, device=self.images.device)
        return ViewSet(self.images[t], self.masks[t], self.cam_to_centre[t], self.K, self.index[rows])

    def select(self, rows) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(images, masks, poses) of the given rows of this set."""
        rows = torch.as_tensor(rows, dtype=torch.long, device=self.images.device)
        return self.images[rows], self.masks[rows], self.cam_to_centre[rows]

    @staticmethod
    def from_lightfield(lf: LightField, box: tuple[int, int, int, int] | None = None,
                        max_side: int | None = None, masks: np.ndarray | None = None,
                        views=None) -> "ViewSet":
        """Crop (to `box`, default: the whole image), then shrink so the longer side is ≤ max_side.

        Cropping (``LightField.crop``) and resizing (``LightField.resize``, area filter, masks
        nearest) update K.

        Args:
            lf: the light field; its masks are used unless `masks` (S, T, H, W) is given.
            box: (x0, y0, width, height), e.g. from :func:`object_box`.
            max_side: cap on the longer side in pixels (None: no resize).
            views: flat indices to keep (default all S·T).
        """
        if masks is not None:
            lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
        if lf.masks is None:
            raise LiftDataError("supervision needs object masks for every subview (the light field has none)")
        idx = np.arange(lf.n_views) if views is None else np.asarray(views, dtype=np.int64)
        if views is not None:  # crop and resize only the views kept, as a 1 × V strip of the grid
            lf = replace(lf, images=lf.flat_images()[idx][None], poses=lf.poses.reshape(-1, 4, 4)[idx][None],
                         masks=lf.masks.reshape(lf.n_views, lf.H, lf.W)[idx][None])
        if box is not None:
            lf = lf.crop(*box)
        if max_side is not None and max(lf.W, lf.H) > max_side:
            k = max_side / max(lf.W, lf.H)
            lf = lf.resize(max(1, int(round(lf.W * k))), max(1, int(round(lf.H * k))))
        rows = np.arange(lf.n_views)  # indexing copies: the set never shares memory with the light field
        return ViewSet(
            images=torch.from_numpy(np.ascontiguousarray(lf.flat_images()[rows])),
            masks=torch.from_numpy(np.ascontiguousarray(lf.masks.reshape(lf.n_views, lf.H, lf.W)[rows].astype(bool))),
            cam_to_centre=torch.from_numpy(lf.poses.reshape(-1, 4, 4)[rows].astype(np.float32)),
            K=torch.from_numpy(lf.K.astype(np.float32)),
            index=idx,
        )
