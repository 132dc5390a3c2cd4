"""Automatic prompt: the nearest compact disparity layer of the centre view, and the supporting surface.

Without a prompt, the object is taken to be the thing nearest the camera that is not the floor,
the table or a wall: the largest compact connected region among the nearest disparities that keeps
away from the image border (largest by area × edge contrast × solidity). Layers are tried from near to far (thresholds at decreasing quantiles of
the disparity); each layer's connected components are candidates when they are big enough, do not
touch the border band, and are compact (area / convex-hull area). A supporting surface nearer than
the object touches the border, so it is skipped; a layer that reaches the background merges with
it and touches the border too, so the object's region stops growing there. Components of the same
layer close to the chosen one and within its disparity range join it (a shiny face that the
disparity only sees in patches).

The support (`fit_support_plane`): a plane of the scene is an affine function of the pixel in
disparity, d = a·x + b·y + c (1/Z is affine over a plane's image, and disparity is f·b/Z minus a
constant). The table or floor is the plane with the most inliers among those that recede upwards in
the image. Pixels on it are not object, however near: `support_suppressed` gives them the far end of
the disparity range, so the table in front of an object no longer forms the nearest layer. Why:
lift_nb/segment/design.md#the-support-plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode, seed_of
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
        group_disparity_tol: another component of the chosen layer joins the region when its median
            disparity is within this of the chosen component's 5–95 % disparity range (pixels per
            view step; 0 disables grouping) ...
        group_gap_frac: ... and its box is at most this fraction of the region's larger box side away ...
        group_min_area_frac: ... and it covers at least this fraction of the image.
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
    group_disparity_tol: float = 0.4
    group_gap_frac: float = 0.15
    group_min_area_frac: float = 0.002


@dataclass
class SupportConfig(ConfigNode):
    """Fit of the supporting surface (table, floor) in the centre view's disparity.

    Attributes:
        enabled: look for a support at all (off: the object is found in the plain disparity).
        inlier_tol: a pixel is on the plane within this, pixels per view step.
        min_rise: the plane must gain at least this much disparity from the top image row to the
            bottom one (a floor recedes upwards; a wall facing the camera does not), and its inliers
            must span at least this much disparity (5–95 %), pixels per view step.
        min_inlier_frac: the plane must hold at least this fraction of the image.
        trials: RANSAC draws.
        sample: pixels the inliers are counted on during the draws.
        above_tol: a pixel at least this much nearer than the plane stands above it (object); nearer
            by less, it is on the support. Pixels per view step.
        bottom_band, bottom_min_inliers: the support is what the bottom of the image shows: at least
            `bottom_min_inliers` of the valid pixels in the bottom `bottom_band` of the rows must be on it.
        seed: random seed of the draws (the fit is deterministic; None: the config tree's root seed,
            0 outside a tree).
    """

    enabled: bool = True
    inlier_tol: float = 0.1
    min_rise: float = 0.5
    min_inlier_frac: float = 0.1
    trials: int = 200
    sample: int = 4000
    above_tol: float = 0.2
    bottom_band: float = 0.1
    bottom_min_inliers: float = 0.3
    seed: int | None = None

    def check(self) -> None:
        if self.inlier_tol <= 0 or self.above_tol < 0:
            raise LiftDataError("SupportConfig.inlier_tol must be > 0 and above_tol >= 0")
        if self.trials < 1 or self.sample < 3:
            raise LiftDataError("SupportConfig.trials must be >= 1 and sample >= 3")


@dataclass(frozen=True)
class SupportPlane:
    """The support's disparity plane d = a·x + b·y + c (x, y pixels, d pixels per view step).

    Attributes:
        coef: (a, b, c).
        inlier_frac: fraction of the image's valid pixels within the inlier tolerance.
    """

    coef: tuple[float, float, float]
    inlier_frac: float

    def disparity(self, height: int, width: int) -> np.ndarray:
        """(H, W) float64 disparity of the plane at every pixel."""
        a, b, c = self.coef
        ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
        return a * xs + b * ys + c


def fit_support_plane(disparity: np.ndarray, valid: np.ndarray | None = None,
                      config: SupportConfig | None = None) -> SupportPlane | None:
    """The supporting plane (table, floor) of a disparity map, or None when there is none.

    RANSAC over affine disparity planes that gain at least `min_rise` from the top row to the bottom
    one and whose inliers span at least `min_rise` of disparity; the plane with the most inliers on a
    fixed pixel sample wins and is refitted by least squares on all its inliers (twice). It is kept
    only when it also holds the bottom rows of the image (`bottom_band`, `bottom_min_inliers`).

    Args:
        disparity: (H, W) float, pixels per view step.
        valid: optional (H, W) bool of pixels to fit on.
        config: settings.

    Returns:
        SupportPlane, or None (disabled, too few pixels, or no plane with enough inliers).
    """
    cfg = config or SupportConfig()
    if not cfg.enabled:
        return None
    d = np.asarray(disparity, dtype=np.float64)
    H, W = d.shape
    ok = np.isfinite(d) if valid is None else (np.asarray(valid, bool) & np.isfinite(d))
    idx = np.flatnonzero(ok)
    if idx.size < 64:
        return None
    rng = np.random.default_rng(seed_of(cfg.seed))
    ys, xs = np.divmod(idx, W)
    X = np.stack([xs, ys, np.ones(idx.size)], 1).astype(np.float64)
    D = d.reshape(-1)[idx]
    sub = rng.choice(idx.size, size=min(cfg.sample, idx.size), replace=False)
    Xs, Ds = X[sub], D[sub]
    min_b = cfg.min_rise / max(H - 1, 1)
    best, best_n = None, 0
    for _ in range(cfg.trials):
        pick = rng.choice(sub.size, 3, replace=False)
        A = Xs[pick]
        if abs(np.linalg.det(A)) < 1e-6:
            continue
        coef = np.linalg.solve(A, Ds[pick])
        if coef[1] < min_b:
            continue
        inl = np.abs(Xs @ coef - Ds) < cfg.inlier_tol
        n = int(np.count_nonzero(inl))
        if n > best_n and _span(Ds[inl]) >= cfg.min_rise:
            best, best_n = coef, n
    if best is None:
        return None
    coef = best
    for _ in range(2):
        inl = np.abs(X @ coef - D) < cfg.inlier_tol
        if inl.sum() < 3:
            return None
        coef = np.linalg.lstsq(X[inl], D[inl], rcond=None)[0]
    inl = np.abs(X @ coef - D) < cfg.inlier_tol
    frac = float(np.mean(inl))
    if coef[1] < min_b or frac < cfg.min_inlier_frac or _span(D[inl]) < cfg.min_rise:
        return None
    bottom = ys >= (1.0 - cfg.bottom_band) * H
    if not bottom.any() or float(np.mean(inl[bottom])) < cfg.bottom_min_inliers:
        return None
    return SupportPlane(tuple(float(v) for v in coef), frac)


def _span(values: np.ndarray) -> float:
    """5–95 % quantile range of a plane's inlier disparities (a floor spans many depths; a slanted
    plane through a wall facing the camera spans only twice the inlier tolerance)."""
    if values.size < 3:
        return 0.0
    lo, hi = np.quantile(values, [0.05, 0.95])
    return float(hi - lo)


def support_suppressed(disparity: np.ndarray, plane: SupportPlane | None,
                       above_tol: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Disparity with the support pushed to the far end, and the pixels that stand above it.

    Args:
        disparity: (H, W) float, pixels per view step.
        plane: the support, or None (then the disparity is returned as it is and every pixel counts
            as above).
        above_tol: pixels per view step nearer than the plane for "above".

    Returns:
        g: (H, W) float64: the disparity above the support, the map's 0.5 % quantile on it.
        above: (H, W) bool.
    """
    d = np.asarray(disparity, dtype=np.float64)
    if plane is None:
        return d.copy(), np.ones(d.shape, bool)
    above = (d - plane.disparity(*d.shape)) > above_tol
    far = float(np.quantile(d[np.isfinite(d)], 0.005))
    return np.where(above, d, far), above


def _box_gap(a, b) -> float:
    """Chebyshev gap between two (x0, y0, x1, y1) boxes (0 when they overlap)."""
    gx = max(0.0, b[0] - a[2], a[0] - b[2])
    gy = max(0.0, b[1] - a[3], a[1] - b[3])
    return max(gx, gy)


def nearest_compact_layer(disparity: np.ndarray, valid: np.ndarray | None = None,
                          config: AutoPromptConfig | None = None,
                          point: tuple[float, float] | None = None) -> tuple[np.ndarray, dict]:
    """The largest compact near region of a disparity map, away from the image border.

    Among the candidates (see the module docstring) the one with the largest area × edge contrast
    (mean disparity in a ring inside its edge minus in a ring outside) × solidity wins.

    Args:
        disparity: (H, W) float centre-view disparity, pixels per view step (larger = nearer); pass
            `support_suppressed(...)[0]` to keep a table or floor out of the layers.
        valid: optional (H, W) bool of trustworthy pixels (e.g. confident disparity); others are
            never part of a layer.
        config: search settings.
        point: optional (x, y) pixel: only regions holding it are candidates, and they may touch the
            border (the user pointed at the object, wherever it is).

    Returns:
        region: (H, W) bool: the chosen component with the components grouped to it.
        info: {"threshold": disparity threshold (px/step), "quantile", "area" (of the chosen
            component), "solidity", "edge_contrast", "grouped" (components joined), "core" ((H, W)
            bool: the chosen component alone)}.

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
    cands, layers = [], {}
    for q in cfg.quantiles:
        tau = float(np.quantile(d[ok], q))
        layer = (ok & (d >= tau)).astype(np.uint8)
        if kernel is not None:
            layer = cv2.morphologyEx(layer, cv2.MORPH_OPEN, kernel)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(layer, connectivity=8)
        layers[q] = (n, lab, stats)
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
                                 "edge_contrast": contrast, "label": i}))
    best_contrast = max((c[1]["edge_contrast"] for c in cands), default=0.0)
    cands = [c for c in cands if best_contrast > 0 and c[1]["edge_contrast"] >= cfg.min_contrast_frac * best_contrast]
    if not cands:
        if point is not None:
            raise LiftDataError(f"no compact disparity layer holds the point ({point[0]:g}, {point[1]:g})")
        raise LiftDataError("automatic prompt found no compact near region away from the image border; "
                            "give a box or a point")
    # The largest candidate weighted by its edge contrast and solidity: a layer that has just merged
    # the object with something farther behind it is larger, but its edge runs partly along the
    # farther thing and it is less convex; so is a patchy piece of a shiny face.
    core, info = max(cands, key=lambda c: c[1]["area"] * c[1]["edge_contrast"] * c[1]["solidity"])
    info = dict(info)
    region = core.copy()
    info["grouped"] = 0
    if cfg.group_disparity_tol > 0:
        n, lab, stats = layers[info["quantile"]]
        box = _stats_box(stats, info["label"])
        reach = cfg.group_gap_frac * max(box[2] - box[0] + 1, box[3] - box[1] + 1)
        lo, hi = (float(v) for v in np.quantile(d[core], [0.05, 0.95]))
        for j in range(1, n):
            if j == info["label"] or stats[j, cv2.CC_STAT_AREA] < cfg.group_min_area_frac * n_img:
                continue
            if _box_gap(box, _stats_box(stats, j)) > reach:
                continue
            comp = lab == j
            dj = float(np.median(d[comp]))
            if (comp & border).any() or max(lo - dj, dj - hi, 0.0) > cfg.group_disparity_tol:
                continue
            region |= comp
            info["grouped"] += 1
    info.pop("label")
    info["core"] = core
    return region, info


def _stats_box(stats: np.ndarray, i: int) -> tuple[float, float, float, float]:
    import cv2

    x, y = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
    return (float(x), float(y), float(x + stats[i, cv2.CC_STAT_WIDTH] - 1), float(y + stats[i, cv2.CC_STAT_HEIGHT] - 1))
