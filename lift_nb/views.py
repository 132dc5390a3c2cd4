"""Training/refinement views: a light field's subviews cropped to the object and capped in size.

Both per-frame Gaussian training and pose refinement supervise renders with subviews. On the CPU
they only need the pixels around the object: `object_box` finds one crop window valid for every
subview (and for several frames), `ViewSet.from_lightfield` crops, resizes (K follows) and turns the
views into torch tensors laid out as the renderer wants them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .errors import LiftDataError
from .lightfield import LightField


def object_box(masks: list[np.ndarray], margin: float = 0.1, min_margin: int = 4) -> tuple[int, int, int, int]:
    """(x0, y0, width, height) covering the object in every given subview mask, plus a margin.

    Args:
        masks: arrays (..., H, W) bool (e.g. each frame's (S, T, H, W) masks).
        margin: extra border as a fraction of the box's longer side; min_margin: at least this many px.
    """
    from .splat.views import object_crop_box

    stack = np.concatenate([np.asarray(m, dtype=bool).reshape(-1, *np.shape(m)[-2:]) for m in masks]) \
        if masks else np.zeros((0, 1, 1), bool)
    if not stack.any():
        raise LiftDataError("no object pixel in any mask: cannot choose a crop")
    _, _, w, h = object_crop_box(stack, 0)
    return object_crop_box(stack, max(min_margin, int(round(margin * max(w, h)))))


@dataclass
class ViewSet:
    """C supervision views.

    Attributes:
        images: (C, H, W, 3) float32 RGB in [0, 1].
        masks: (C, H, W) float32 object masks (1 = object).
        cam_to_world: (C, 4, 4) float32 camera-to-centre poses.
        K: (3, 3) float32 intrinsics of the (cropped, resized) views.
        flat_index: (C,) long, k = s·T + t of each view in the light field.
    """

    images: torch.Tensor
    masks: torch.Tensor
    cam_to_world: torch.Tensor
    K: torch.Tensor
    flat_index: torch.Tensor

    @property
    def width(self) -> int:
        return int(self.images.shape[2])

    @property
    def height(self) -> int:
        return int(self.images.shape[1])

    def __len__(self) -> int:
        return int(self.images.shape[0])

    def subset(self, index) -> "ViewSet":
        index = torch.as_tensor(index, dtype=torch.long)
        return ViewSet(self.images[index], self.masks[index], self.cam_to_world[index], self.K,
                       self.flat_index[index])

    @staticmethod
    def from_lightfield(lf: LightField, box: tuple[int, int, int, int] | None = None,
                        max_side: int | None = None, masks: np.ndarray | None = None,
                        views: list[int] | None = None) -> "ViewSet":
        """Crop (to `box`, default: the whole image), shrink so the longer side is ≤ max_side.

        Args:
            lf: the light field; its masks are used unless `masks` (S, T, H, W) is given.
            views: flat indices to keep (default all S·T).
        """
        if masks is not None:
            lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
        if lf.masks is None:
            raise LiftDataError("the light field has no masks to supervise with")
        if box is not None:
            lf = lf.crop(*box)
        if max_side is not None and max(lf.W, lf.H) > max_side:
            k = max_side / max(lf.W, lf.H)
            lf = lf.resize(max(1, int(round(lf.W * k))), max(1, int(round(lf.H * k))))
        idx = np.arange(lf.n_views) if views is None else np.asarray(views, dtype=np.int64)
        return ViewSet(
            images=torch.from_numpy(np.ascontiguousarray(lf.flat_images()[idx])),
            masks=torch.from_numpy(lf.masks.reshape(lf.n_views, lf.H, lf.W)[idx].astype(np.float32)),
            cam_to_world=torch.from_numpy(lf.poses.reshape(-1, 4, 4)[idx].astype(np.float32)),
            K=torch.from_numpy(lf.K.astype(np.float32)),
            flat_index=torch.from_numpy(idx),
        )
