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


# --- plausibility of a frame's masks against its prior ------------------------------------------------
# Thresholds of `plausibility` (their measured basis: lift_nb/segment/design.md#plausibility-check).
AREA_RATIO_MAX = 1.5
"""Flag "area_jump" when the masks' total area differs from the prior's by more than this factor
(new / prior above it or below its inverse)."""
PRIOR_IOU_MIN = 0.5
"""Flag "low_prior_iou" when the centre mask's IoU with the prior's centre mask is below this."""
CONSISTENCY_MIN = 0.9
"""Flag "low_consistency" when the mean cross-view consistency (`cross_view_consistency`) is below this."""
EMPTY_VIEWS_MAX = 0
"""Flag "empty_views" when more views than this have an empty mask."""


def plausibility(masks: np.ndarray, prior: np.ndarray | None = None, disparity: np.ndarray | None = None,
                 area_ratio_max: float = AREA_RATIO_MAX, prior_iou_min: float = PRIOR_IOU_MIN,
                 consistency_min: float = CONSISTENCY_MIN) -> dict:
    """Whether a frame's masks look like the same object as the prior: numbers and flags, no ground truth.

    Meant for the tracker: `prior` is the previous frame's masks or the model's silhouette rendered at
    the predicted pose (the masks that seeded this frame). A flagged frame is one to re-seed, re-prompt
    or not trust.

    Args:
        masks: (S, T, H, W) bool new masks.
        prior: optional (S, T, H, W) bool (or (H, W) centre-view) prior masks.
        disparity: optional (H, W) centre-view disparity (pixels per view step) for the cross-view
            consistency; without it that check is skipped.
        area_ratio_max, prior_iou_min, consistency_min: thresholds (defaults: the module constants).

    Returns:
        {"area_ratio": new / prior total area (None without a prior), "prior_iou": centre-view IoU
        with the prior (None without one), "consistency_mean", "consistency_min" (None without
        disparity), "empty_views": count, "flags": list of names among "area_jump", "low_prior_iou",
        "low_consistency", "empty_views", "ok": no flag}.
    """
    m = np.asarray(masks, dtype=bool)
    if m.ndim != 4:
        raise LiftDataError(f"masks must be (S, T, H, W), got shape {m.shape}")
    S, T = m.shape[:2]
    centre = m[S // 2, T // 2]
    out: dict = {"area_ratio": None, "prior_iou": None, "consistency_mean": None, "consistency_min": None}
    flags = []
    n_empty = int(np.count_nonzero(~m.any(axis=(2, 3))))
    out["empty_views"] = n_empty
    if n_empty > EMPTY_VIEWS_MAX:
        flags.append("empty_views")
    if prior is not None:
        p = np.asarray(prior, dtype=bool)
        if p.shape == m.shape:
            p_centre, p_area, area = p[S // 2, T // 2], int(p.sum()), int(m.sum())
        elif p.shape == centre.shape:
            p_centre, p_area, area = p, int(p.sum()), int(centre.sum())
        else:
            raise LiftDataError(f"prior masks must have shape {m.shape} or {centre.shape}, got {p.shape}")
        ratio = area / p_area if p_area else float("inf")
        out["area_ratio"] = float(ratio)
        if not (1.0 / area_ratio_max <= ratio <= area_ratio_max):
            flags.append("area_jump")
        out["prior_iou"] = float(iou_per_view(centre, p_centre))
        if out["prior_iou"] < prior_iou_min:
            flags.append("low_prior_iou")
    if disparity is not None:
        c = cross_view_consistency(m, disparity)
        out["consistency_mean"], out["consistency_min"] = c.mean, c.min
        if c.mean < consistency_min:
            flags.append("low_consistency")
    out["flags"] = flags
    out["ok"] = not flags
    return out
