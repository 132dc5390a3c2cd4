"""Mask quality: agreement with ground truth per subview, and agreement between subviews.

* `iou_per_view`: intersection over union against ground-truth masks, one number per view.
* `cross_view_consistency`: each subview's mask pulled back into the centre view through the
  centre disparity (`propagate.warp_to_centre`) and compared with the centre mask on the pixels
  visible in both. A perfect, geometrically consistent segmentation scores 1 everywhere without any
  ground truth, so this also works on real captures (LFSAM reports a similar reprojection measure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LiftDataError
from .propagate import warp_to_centre


def _check_pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred, dtype=bool)
    gt = np.asarray(gt, dtype=bool)
    if pred.shape != gt.shape:
        raise LiftDataError(f"predicted masks {pred.shape} and ground truth {gt.shape} differ in shape")
    if pred.ndim < 2:
        raise LiftDataError(f"masks must be (..., H, W), got shape {pred.shape}")
    return pred, gt


def iou_per_view(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Intersection over union of every view's mask.

    Args:
        pred, gt: (..., H, W) bool, e.g. (S, T, H, W).

    Returns:
        (...) float64 in [0, 1]; 1 where both masks are empty (nothing to find, nothing found).
    """
    pred, gt = _check_pair(pred, gt)
    inter = (pred & gt).sum(axis=(-2, -1))
    union = (pred | gt).sum(axis=(-2, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def summarise(values: np.ndarray) -> dict:
    """{"mean", "min", "max", "argmin": (s, t)} of a per-view (S, T) score."""
    v = np.asarray(values, dtype=np.float64)
    k = np.unravel_index(int(np.argmin(v)), v.shape)
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max()),
            "argmin": tuple(int(i) for i in k)}


@dataclass
class Consistency:
    """Cross-view agreement of a light-field segmentation.

    Attributes:
        iou: (S, T) float64 IoU between the centre mask and view (s, t)'s mask pulled back into the
            centre, over centre pixels visible in that view (1 at the centre).
        visible_fraction: (S, T) fraction of centre pixels visible in each view.
        mean, min: summary of `iou`.
    """

    iou: np.ndarray
    visible_fraction: np.ndarray
    mean: float
    min: float


def cross_view_consistency(masks: np.ndarray, disparity: np.ndarray, visible_tol: float = 0.25) -> Consistency:
    """How well every subview's mask agrees with the centre mask through the light-field geometry.

    Args:
        masks: (S, T, H, W) bool.
        disparity: (H, W) float centre-view disparity, pixels per view step.
        visible_tol: visibility tolerance, pixels per view step (see warp_to_centre).

    Returns:
        Consistency.
    """
    masks = np.asarray(masks, dtype=bool)
    if masks.ndim != 4:
        raise LiftDataError(f"masks must be (S, T, H, W), got shape {masks.shape}")
    S, T = masks.shape[:2]
    pulled, valid = warp_to_centre(masks, disparity, visible_tol)
    centre = masks[S // 2, T // 2][None, None]
    inter = (pulled & centre & valid).sum(axis=(2, 3))
    union = ((pulled | centre) & valid).sum(axis=(2, 3))
    iou = np.where(union > 0, inter / np.maximum(union, 1), 1.0)
    vis = valid.mean(axis=(2, 3))
    return Consistency(iou=iou, visible_fraction=vis, mean=float(iou.mean()), min=float(iou.min()))
