"""Automatic prompt: the nearest compact disparity layer of the centre view.

Without a prompt, the object is taken to be the thing nearest the camera that is not the floor,
the table or a wall: the largest compact connected region among the nearest disparities that keeps
away from the image border. Layers are tried from near to far (thresholds at decreasing quantiles of
the disparity); each layer's connected components are candidates when they are big enough, do not
touch the border band, and are compact (area / convex-hull area). A supporting surface nearer than
the object touches the border, so it is skipped; a layer that reaches the background merges with
it and touches the border too, so the object's region stops growing there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError


@dataclass
class AutoPromptConfig(ConfigNode):
    """Search for the nearest compact disparity layer.

    Attributes:
        quantiles: disparity quantiles tried as layer thresholds, near to far.
        min_area_frac: smallest candidate, as a fraction of the image.
        max_area_frac: largest candidate, as a fraction of the image.
        border_px: width of the border band a candidate must not touch, pixels.
        min_solidity: smallest area / convex-hull area of a candidate.
        open_px: radius of the opening that detaches thin bridges before labelling, pixels.
        ring_px: width of the rings inside and outside a candidate's boundary for its edge contrast.
        min_contrast_frac: a candidate's edge contrast relative to the best candidate's, at least.
    """

    quantiles: tuple[float, ...] = (0.99, 0.97, 0.95, 0.92, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6, 0.5, 0.4, 0.3,
                                    0.2)
    min_area_frac: float = 0.005
    max_area_frac: float = 0.6
    border_px: int = 2
    min_solidity: float = 0.7
    open_px: int = 1
    ring_px: int = 2
    min_contrast_frac: float = 0.7


def nearest_compact_layer(disparity: np.ndarray, valid: np.ndarray | None = None,
                          config: AutoPromptConfig | None = None,
                          point: tuple[float, float] | None = None) -> tuple[np.ndarray, dict]:
    """The largest compact near region of a disparity map, away from the image border.

    Args:
        disparity: (H, W) float centre-view disparity, pixels per view step (larger = nearer).
        valid: optional (H, W) bool of trustworthy pixels (e.g. confident disparity); others are
            never part of a layer.
        config: search settings.
        point: optional (x, y) pixel: only regions holding it are candidates, and they may touch the
            border (the user pointed at the object, wherever it is).

    Returns:
        region: (H, W) bool.
        info: {"threshold": disparity threshold (px/step), "quantile", "area", "solidity"}.

    Raises:
        LiftDataError: when no layer has a compact region away from the border.
    """
    import cv2

    cfg = config or AutoPromptConfig()
    d = np.asarray(disparity, dtype=np.float64)
    if d.ndim != 2:
        raise LiftDataError(f"disparity must be (H, W), got shape {d.shape}")
    H, W = d.shape
    ok = np.isfinite(d) if valid is None else (np.asarray(valid, bool) & np.isfinite(d))
    if ok.sum() < 16:
        raise LiftDataError("automatic prompt: fewer than 16 valid disparity pixels")
    n_img = H * W
    border = np.zeros((H, W), bool)
    b = max(int(cfg.border_px), 1)
    border[:b], border[-b:], border[:, :b], border[:, -b:] = True, True, True, True
    kernel = None
    if cfg.open_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * cfg.open_px + 1, 2 * cfg.open_px + 1))
    if point is not None:
        px, py = int(np.clip(round(point[0]), 0, W - 1)), int(np.clip(round(point[1]), 0, H - 1))
    ring = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * cfg.ring_px + 1, 2 * cfg.ring_px + 1))
    cands = []
    for q in cfg.quantiles:
        tau = float(np.quantile(d[ok], q))
        layer = (ok & (d >= tau)).astype(np.uint8)
        if kernel is not None:
            layer = cv2.morphologyEx(layer, cv2.MORPH_OPEN, kernel)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(layer, connectivity=8)
        for i in range(1, n):
            area = int(stats[i, cv2.CC_STAT_AREA])
            if not (cfg.min_area_frac * n_img <= area <= cfg.max_area_frac * n_img):
                continue
            comp = lab == i
            if point is not None:
                if not comp[py, px]:
                    continue
            elif (comp & border).any():
                continue
            c8 = comp.astype(np.uint8)
            contours, _ = cv2.findContours(c8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            hull = cv2.convexHull(np.concatenate(contours))
            hull_area = max(float(cv2.contourArea(hull)), 1.0)
            # contourArea runs through pixel centres, so it misses about half the boundary pixels.
            solidity = min(1.0, (area - 0.5 * cv2.arcLength(hull, True)) / hull_area)
            if solidity < cfg.min_solidity:
                continue
            inner = comp & ~cv2.erode(c8, ring).astype(bool) & ok
            outer = cv2.dilate(c8, ring).astype(bool) & ~comp & ok
            if not inner.any() or not outer.any():
                continue
            contrast = float(d[inner].mean() - d[outer].mean())
            cands.append((comp, {"threshold": tau, "quantile": q, "area": area, "solidity": solidity,
                                 "edge_contrast": contrast}))
    best_contrast = max((c[1]["edge_contrast"] for c in cands), default=0.0)
    cands = [c for c in cands if best_contrast > 0 and c[1]["edge_contrast"] >= cfg.min_contrast_frac * best_contrast]
    if not cands:
        if point is not None:
            raise LiftDataError(f"no compact disparity layer holds the point ({point[0]:g}, {point[1]:g})")
        raise LiftDataError("automatic prompt found no compact near region away from the image border; "
                            "give a box or a point")
    region, info = max(cands, key=lambda c: c[1]["area"])
    return region, info
