"""`lf-grabcut`: the weight-free backend — GrabCut in the centre view, carried to every subview by
the light-field geometry, then refined per view.

Steps (paper §3.1 asks for object masks in all subviews; this is our weight-free way to get them):

1. Scene geometry: the support (table, floor) is fitted as a plane in the centre disparity
   (`auto.fit_support_plane`) and pushed to the far end of the range (`auto.support_suppressed`),
   so what stands on it is nearer than everything else, including the table in front of it.
2. Centre view: GrabCut from a trimap. The trimap comes from the prompt or, from frame 1 on, from the
   previous (or rendered) masks:
   * no prompt: the nearest compact layer of the suppressed disparity (`auto.nearest_compact_layer`),
     its box grown by a small margin is probable object, the layer itself (eroded) sure object;
   * a box: the box is probable object; a point: the compact layer holding the point, as above;
   * previous masks: the previous centre mask grown by a band (`prior_band_*`) plus the layer
     component that best matches it (`prior_candidate`) is probable object, that component (eroded)
     sure object.
   Inside, pixels that stand above the support but are clearly farther than the object (the wall
   behind it) start as probable background: farther than the layer's threshold by `far_tol`, or
   than a near/far split of the region; never pixels the object's layer encloses (a shiny body or
   dark glass reads far; with a prior, only deep inside it) nor pixels without an estimate.
   Outside is sure background. Colour and geometry (`FeatureMap`) then decide.
3. Propagation: the centre mask is forward-warped to view (s, t) pixel by pixel,
   (x, y) → (x − (t − t_c)·d, y − (s − s_c)·d), nearest first (`propagate`), with the object's own
   disparity made consistent first (`propagate.harmonise_disparity`, `propagate.fill_object_disparity`).
4. Per view (optional): a trimap from the warped mask — sure object inside, probable object /
   background in a band of `band_px` around the edge, sure background outside — and a short graph
   cut on the same features. "frozen" reuses the centre view's colour models (one appearance model
   for all 81 views, no re-learning), "grabcut" re-learns them per view, "none" keeps the warped
   masks. Why "frozen" by default, with the measured IoU and time: lift_nb/segment/design.md#per-view-refinement.

GrabCut's colour models start from OpenCV's k-means, which draws from OpenCV's global random state;
every call here seeds it (`seed`), so a frame always gives the same masks.

The reference code instead runs one offline SAM2 video track through all subviews of all frames.
Why: lift_nb/segment/design.md#propagation-instead-of-a-video-track.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigNode, seed_of
from ..errors import LiftDataError
from .auto import (
    AutoPromptConfig,
    SupportConfig,
    SupportPlane,
    fit_support_plane,
    nearest_compact_layer,
    support_suppressed,
)
from .prompts import Prompt, box_pixels, dilate_box, mask_to_box
from .propagate import close_cracks, fill_object_disparity, forward_warp_labels, grid_offsets, harmonise_disparity

REFINE_MODES = ("frozen", "grabcut", "none")
GEOMETRY_FEATURES = ("support", "disparity")


@dataclass
class LFGrabCutConfig(ConfigNode):
    """Settings of the lf-grabcut backend.

    Attributes:
        iterations: GrabCut iterations in the centre view.
        context_px, context_frac: the centre GrabCut works on the probable region's box grown by
            max(px, frac · its larger side) on every side (background is learnt from that ring).
        disparity_feature: GrabCut on (two colour axes, geometry) instead of RGB (see FeatureMap).
        geometry_feature: the geometry channel: "disparity" (plain) or "support" (disparity with the
            support pushed to the far end, `auto.support_suppressed`; it hides a shiny face whose
            reflection reads as the table, see design.md#grabcut-features-colour-and-disparity).
        disparity_weight: share of the geometry channel's 8-bit range.
        disparity_init: pixels above the support but clearly farther than the object start as
            probable background (for a box prompt: the far class of a near/far Otsu split).
        min_layer_gap: box prompt: smallest gap between the near and far class means (pixels per
            view step) for the split to be used.
        far_tol: "clearly farther": this much below the threshold of the object's layer, pixels per
            view step.
        sure_erode_px: the object's layer component, eroded by this, is fixed as object.
        auto_margin_px, auto_margin_frac: growth of the automatic region's box (and of the matched
            component around a previous mask): px + frac · larger box side.
        prior_band_px, prior_band_frac: the previous centre mask grown by px + frac · larger box side
            is probable object (it covers the object's motion since then).
        refine: per-view refinement, one of "frozen", "grabcut", "none".
        refine_iterations: graph-cut iterations per view.
        band_px: half-width of the probable band around the warped mask's edge, pixels.
        close_px: crack-closing radius after the forward warp, pixels.
        harmonise_px, harmonise_tol: window radius (pixels) and tolerance (pixels per view step) of
            `propagate.harmonise_disparity` (radius 0 disables it).
        fill_object: raise the object's disparity to its smooth upper envelope before warping
            (`propagate.fill_object_disparity`: reflections read too far).
        fill_ring_px: the object's outer ring of this width keeps its own disparity in that fill.
        keep_largest: keep only the connected component that holds the seed (or the largest).
        seed_margin_px, seed_margin_frac: growth of a point prompt's layer box: px + frac · larger side.
        seed: seed of OpenCV's random state before every GrabCut call (None: the config tree's
            root seed, 0 outside a tree).
        disparity_source: "auto", "estimate" or "depth" (see `api.resolve_disparity`).
        auto: settings of the automatic prompt.
        support: settings of the support-plane fit.
    """

    iterations: int = 5
    context_px: int = 16
    context_frac: float = 0.5
    disparity_feature: bool = True
    geometry_feature: str = "disparity"
    disparity_weight: float = 1.0
    disparity_init: bool = True
    min_layer_gap: float = 0.15
    far_tol: float = 0.3
    sure_erode_px: int = 2
    auto_margin_px: float = 4.0
    auto_margin_frac: float = 0.04
    prior_band_px: float = 4.0
    prior_band_frac: float = 0.06
    refine: str = "frozen"
    refine_iterations: int = 1
    band_px: int = 1
    close_px: int = 1
    harmonise_px: int = 2
    harmonise_tol: float = 0.3
    fill_object: bool = True
    fill_ring_px: int = 2
    keep_largest: bool = True
    seed_margin_px: float = 4.0
    seed_margin_frac: float = 0.15
    seed: int | None = None
    disparity_source: str = "auto"
    auto: AutoPromptConfig = field(default_factory=AutoPromptConfig)
    support: SupportConfig = field(default_factory=SupportConfig)

    def check(self) -> None:
        if self.refine not in REFINE_MODES:
            raise LiftDataError(f"LFGrabCutConfig.refine must be one of {REFINE_MODES}, got {self.refine!r}")
        if self.geometry_feature not in GEOMETRY_FEATURES:
            raise LiftDataError(f"LFGrabCutConfig.geometry_feature must be one of {GEOMETRY_FEATURES}, "
                                f"got {self.geometry_feature!r}")
        if self.iterations < 1 or self.refine_iterations < 1:
            raise LiftDataError("LFGrabCutConfig iterations must be >= 1")
        if self.band_px < 1:
            raise LiftDataError(f"LFGrabCutConfig.band_px must be >= 1, got {self.band_px}")
        if self.prior_band_px < 0 or self.prior_band_frac < 0 or self.auto_margin_px < 0 or self.auto_margin_frac < 0:
            raise LiftDataError("LFGrabCutConfig margins and bands must be >= 0")


# --- small helpers -------------------------------------------------------------------------------
def _to_u8(image: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8))


def _disc(radius: int):
    import cv2

    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def otsu_split(values: np.ndarray, bins: int = 64) -> tuple[float, float, float]:
    """Otsu threshold of 1-D values and the means of the two classes.

    Returns:
        (threshold, mean below, mean at or above).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    lo, hi = float(v.min()), float(v.max())
    if hi - lo < 1e-12:
        return lo, lo, lo
    hist, edges = np.histogram(v, bins=bins, range=(lo, hi))
    centres = 0.5 * (edges[:-1] + edges[1:])
    w0 = np.cumsum(hist)[:-1].astype(np.float64)
    w1 = v.size - w0
    s0 = np.cumsum(hist * centres)[:-1]
    m0 = s0 / np.maximum(w0, 1)
    m1 = (np.sum(hist * centres) - s0) / np.maximum(w1, 1)
    k = int(np.argmax(w0 * w1 * (m0 - m1) ** 2))
    tau = float(edges[k + 1])
    return tau, float(v[v < tau].mean()), float(v[v >= tau].mean())


def keep_component(mask: np.ndarray, anchor: np.ndarray | None = None) -> np.ndarray:
    """The connected component (8-neighbourhood) overlapping `anchor` most, else the largest one."""
    import cv2

    n, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask.copy()
    idx = lab.reshape(-1)
    score = None
    if anchor is not None and (anchor & mask).any():
        score = np.bincount(idx[anchor.reshape(-1)], minlength=n).astype(np.float64)
    if score is None or score[1:].max() == 0:
        score = np.bincount(idx, minlength=n).astype(np.float64)
    score[0] = -1
    return lab == int(np.argmax(score))


@dataclass(frozen=True)
class FeatureMap:
    """The 3-channel 8-bit image GrabCut sees: two colour axes and disparity.

    OpenCV's GrabCut models 8-bit 3-channel pixels: the features are the two main principal axes of
    the centre view's colours plus disparity, each mapped to [0, 255]. The map is fitted once on the
    centre view and reused for every subview, so frozen colour models stay valid. Why disparity:
    lift_nb/segment/design.md#grabcut-features-colour-and-disparity.

    Attributes:
        mean: (3,) mean RGB of the centre view.
        axes: (3, 2) principal colour axes.
        colour_scale: half-range of the projected colours.
        d_lo, d_hi: disparity range mapped to [0, 255], pixels per view step.
        disparity_weight: share of the 8-bit range given to disparity (1 = all of it).
    """

    mean: np.ndarray
    axes: np.ndarray
    colour_scale: float
    d_lo: float
    d_hi: float
    disparity_weight: float = 1.0

    @staticmethod
    def fit(image: np.ndarray, disparity: np.ndarray, disparity_weight: float = 1.0) -> FeatureMap:
        X = image.reshape(-1, 3).astype(np.float64)
        mean = X.mean(0)
        _, vecs = np.linalg.eigh(np.cov((X - mean).T) + 1e-12 * np.eye(3))
        axes = vecs[:, ::-1][:, :2]
        scale = float(np.abs((X - mean) @ axes).max()) or 1.0
        lo, hi = (float(v) for v in np.quantile(disparity, [0.005, 0.995]))
        if hi - lo < 1e-6:
            hi = lo + 1e-6
        return FeatureMap(mean, axes, scale, lo, hi, disparity_weight)

    def __call__(self, image: np.ndarray, disparity: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 features of an (H, W, 3) image with its (H, W) disparity."""
        H, W = disparity.shape
        P = (image.reshape(-1, 3).astype(np.float64) - self.mean) @ self.axes
        out = np.empty((H * W, 3))
        out[:, :2] = 0.5 + 0.5 * P / self.colour_scale
        dn = (disparity.reshape(-1) - self.d_lo) / (self.d_hi - self.d_lo)
        out[:, 2] = 0.5 + self.disparity_weight * (dn - 0.5)
        return np.ascontiguousarray(np.clip(np.rint(out * 255.0), 0, 255).astype(np.uint8).reshape(H, W, 3))


def fill_unknown_far(values: np.ndarray, known: np.ndarray, max_iter: int = 64) -> np.ndarray:
    """Fill pixels where `known` is False from their farthest (smallest-disparity) known neighbour.

    Pixels no centre pixel reaches after a forward warp are mostly background uncovered beside a
    nearer object, so they take the background's side of the edge. Grows one pixel per iteration;
    anything left after `max_iter` takes the smallest known value.
    """
    import cv2

    v = np.where(known, values, np.inf).astype(np.float32)
    todo = ~known
    k = np.ones((3, 3), np.uint8)
    for _ in range(max_iter):
        if not todo.any():
            break
        grown = cv2.erode(v, k, borderType=cv2.BORDER_REPLICATE)
        newly = todo & np.isfinite(grown)
        v[newly] = grown[newly]
        todo &= ~newly
    if todo.any():
        v[todo] = values[known].min() if known.any() else 0.0
    return v.astype(np.float64)


# --- scene geometry ------------------------------------------------------------------------------
@dataclass
class SceneGeometry:
    """The centre view's geometry as the backend uses it.

    Attributes:
        disparity: (H, W) float64, pixels per view step.
        plane: the support plane, or None (no floor-like plane found, or disabled).
        suppressed: (H, W) float64 disparity with the support at the far end (`auto.support_suppressed`).
        above: (H, W) bool pixels standing above the support (all True without a support).
        far_value: the disparity given to support pixels in `suppressed`.
        unknown: (H, W) bool pixels without a disparity estimate (filled in by the caller).
    """

    disparity: np.ndarray
    plane: SupportPlane | None
    suppressed: np.ndarray
    above: np.ndarray
    far_value: float
    unknown: np.ndarray

    @staticmethod
    def of(disparity: np.ndarray, cfg: LFGrabCutConfig, unknown: np.ndarray | None = None) -> SceneGeometry:
        d = np.asarray(disparity, dtype=np.float64)
        unknown = np.zeros(d.shape, bool) if unknown is None else np.asarray(unknown, bool)
        plane = fit_support_plane(d, valid=~unknown, config=cfg.support)
        g, above = support_suppressed(d, plane, cfg.support.above_tol)
        return SceneGeometry(d, plane, g, above, float(np.quantile(d, 0.005)), unknown)

    def channel(self, cfg: LFGrabCutConfig) -> np.ndarray:
        """The geometry channel GrabCut sees in the centre view."""
        return self.suppressed if cfg.geometry_feature == "support" else self.disparity

    def view_channel(self, warped_disparity: np.ndarray, ds: int, dt: int, cfg: LFGrabCutConfig) -> np.ndarray:
        """The geometry channel of view (ds, dt) from its warped disparity (filled, no NaN).

        The support plane in view (ds, dt): a centre pixel x = x' + dt·d, y = y' + ds·d on the plane
        d = a·x + b·y + c gives d = (a·x' + b·y' + c) / (1 − a·dt − b·ds).
        """
        if cfg.geometry_feature != "support" or self.plane is None:
            return warped_disparity
        a, b, c = self.plane.coef
        H, W = warped_disparity.shape
        ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
        plane = (a * xs + b * ys + c) / (1.0 - a * dt - b * ds)
        above = warped_disparity - plane > self.support_tol(cfg)
        return np.where(above, warped_disparity, self.far_value)

    @staticmethod
    def support_tol(cfg: LFGrabCutConfig) -> float:
        return cfg.support.above_tol

    def contact_rows(self, cfg: LFGrabCutConfig) -> float:
        """Rows above its contact line that an upright face standing on the support stays within
        `above_tol` of the plane (so it is missing from the layer): above_tol / (disparity gain per
        row of the plane); 0 without a support."""
        if self.plane is None:
            return 0.0
        return float(cfg.support.above_tol / max(self.plane.coef[1], 1e-9))


def prior_candidate(g: np.ndarray, prior: np.ndarray, zone: np.ndarray, cfg: AutoPromptConfig,
                    min_inside: float = 0.5) -> tuple[np.ndarray | None, dict]:
    """The near layer's components that best match a previous (or rendered) mask.

    For each layer of `g` (thresholds at the configured quantiles, near to far) the components lying
    mostly (`min_inside`) inside `zone` are united; the layer whose union has the highest IoU with
    `prior` wins.

    Args:
        g: (H, W) float suppressed disparity (`auto.support_suppressed`), pixels per view step.
        prior: (H, W) bool previous centre mask.
        zone: (H, W) bool where the object can be now (the prior grown by the motion band).
        cfg: the automatic prompt's settings (quantiles, opening, smallest component).

    Returns:
        (union (H, W) bool or None when no layer has a component in the zone, info with "quantile",
        "threshold", "iou_prior").
    """
    import cv2

    H, W = g.shape
    kernel = None
    if cfg.open_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * cfg.open_px + 1, 2 * cfg.open_px + 1))
    min_area = cfg.group_min_area_frac * H * W
    n_prior = int(prior.sum())
    best, info = None, {"quantile": None, "threshold": None, "iou_prior": 0.0}
    for q in cfg.quantiles:
        tau = float(np.quantile(g, q))
        layer = (g >= tau).astype(np.uint8)
        if kernel is not None:
            layer = cv2.morphologyEx(layer, cv2.MORPH_OPEN, kernel)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(layer, connectivity=8)
        if n <= 1:
            continue
        inside = np.bincount(lab[zone], minlength=n)
        area = stats[:, cv2.CC_STAT_AREA]
        keep = (inside >= min_inside * area) & (area >= min_area)
        keep[0] = False
        if not keep.any():
            continue
        union = keep[lab]
        inter = int(np.count_nonzero(union & prior))
        iou = inter / max(int(union.sum()) + n_prior - inter, 1)
        if iou > info["iou_prior"]:
            best, info = union, {"quantile": q, "threshold": tau, "iou_prior": iou}
    return best, info


# --- centre view ---------------------------------------------------------------------------------
def _filled(mask: np.ndarray, close_px: int = 3) -> np.ndarray:
    """The mask closed by `close_px` with its holes filled."""
    import cv2
    from scipy.ndimage import binary_fill_holes

    closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, _disc(close_px)).astype(bool)
    return binary_fill_holes(closed)


def _point_region(point, px: int, py: int, geo: SceneGeometry, cfg: LFGrabCutConfig):
    """The layer region a point prompt selects: (region or None, layer info or None, box, grow box?).

    The compact layer holding the point; failing that, the automatic region when its box (grown as
    in the automatic prompt) holds the point (a shiny face reads as the table or the wall behind it,
    so the point itself may look like background); failing that, a near point gets a square a
    quarter of the image wide, and a point on the support or as far as the background an error.
    """
    d, g = geo.disparity, geo.suppressed
    H, W = d.shape
    where = f"prompt point ({point[0]:g}, {point[1]:g})"
    on_support = geo.plane is not None and not geo.above[py, px]
    ref = geo.above & ~geo.unknown
    # The far background (a wall) is most of what stands above the support: a point within far_tol
    # of its lower quartile is on it.
    far = ref.sum() > 16 and d[py, px] < float(np.quantile(d[ref], 0.25)) + cfg.far_tol
    if not on_support and not far:
        try:
            region, layer = nearest_compact_layer(g, config=cfg.auto, point=point)
            return region, layer, mask_to_box(region), True
        except LiftDataError:
            pass
    try:
        region, layer = nearest_compact_layer(g, config=cfg.auto)
        box = dilate_box(mask_to_box(region), cfg.auto_margin_px, cfg.auto_margin_frac, W, H)
        box = (box[0], box[1], box[2], min(box[3] + geo.contact_rows(cfg), H - 1.0))
        if box[0] <= px <= box[2] and box[1] <= py <= box[3]:
            return region, layer, box, False
    except LiftDataError:
        pass
    if on_support:
        raise LiftDataError(f"{where} is on the supporting surface (table or floor), not on an object")
    if far or d[py, px] <= float(np.median(d)):
        raise LiftDataError(f"{where} is on the background: it is as far as the scene behind the object "
                            "(point at the object, or give a box)")
    h = 0.125 * min(W, H)
    return None, None, (px - h, py - h, px + h, py + h), True


def centre_trimap(prompt: Prompt, geo: SceneGeometry, cfg: LFGrabCutConfig,
                  previous_centre: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """GrabCut's starting labels in the centre view, from a prompt or the previous mask.

    Args:
        prompt: parsed prompt (ignored when previous_centre is given).
        geo: the centre view's SceneGeometry.
        cfg: settings.
        previous_centre: optional (H, W) bool centre mask of the previous frame, or the object's
            silhouette rendered at the predicted pose.

    Returns:
        tri: (H, W) uint8 OpenCV labels (GC_BGD / GC_PR_BGD / GC_PR_FGD / GC_FGD).
        anchor: (H, W) bool pixels that must be in the final component (or None).
        info: "seed" ("auto", "box", "point", "previous"), "centre_box" (box of the probable region),
            and the layer's or the prior match's details.
    """
    import cv2

    d = geo.disparity
    H, W = d.shape
    g = geo.suppressed
    tri = np.full((H, W), cv2.GC_BGD, np.uint8)
    core = None  # the layer component fixed as object (eroded)
    far_from = None  # the object's layer threshold: clearly below it (and above the support) is far background
    keep_in = None   # pixels that are never far background
    pin = None   # a point prompt's pixels

    def box_region(box):
        c0, r0, c1, r1 = box_pixels(box, W, H)
        m = np.zeros((H, W), bool)
        m[r0:r1 + 1, c0:c1 + 1] = True
        return m

    if previous_centre is not None:
        prev = np.asarray(previous_centre, bool)
        pbox = mask_to_box(prev)
        if pbox is None:
            raise LiftDataError("the previous frame's centre mask is empty: nothing to seed this frame from")
        side = max(pbox[2] - pbox[0] + 1, pbox[3] - pbox[1] + 1)
        band = round(cfg.prior_band_px + cfg.prior_band_frac * side)
        zone = cv2.dilate(prev.astype(np.uint8), _disc(band)).astype(bool) if band > 0 else prev.copy()
        # Deep inside the prior (farther than the motion band from its edge) is the object still,
        # whatever the disparity says there (dark glass, a reflection): never far background ...
        keep_in = cv2.erode(prev.astype(np.uint8), _disc(band), borderType=cv2.BORDER_CONSTANT,
                            borderValue=0).astype(bool) if band > 0 else prev.copy()
        cand, cinfo = prior_candidate(g, prev, zone, cfg.auto)
        region = zone.copy()
        if cand is not None:
            grow = round(cfg.auto_margin_px + cfg.auto_margin_frac * side)
            region |= cv2.dilate(cand.astype(np.uint8), _disc(max(grow, 1))).astype(bool)
            core, far_from = cand, cinfo["threshold"]
            # ... but only where the object's layer encloses it now (its holes: windows, a shiny
            # patch), so a mistake in the prior beside the object does not stay object for good.
            keep_in &= _filled(cand, max(grow, 3))
        elif (prev & geo.above).any():
            far_from = float(np.quantile(d[prev & geo.above], 0.05))
        info = {"seed": "previous", "previous_box": pbox, "prior_band_px": band, "prior_match": cinfo}
    elif prompt.kind == "auto":
        region_px, layer = nearest_compact_layer(g, config=cfg.auto)
        core = layer.pop("core")
        box = dilate_box(mask_to_box(region_px), cfg.auto_margin_px, cfg.auto_margin_frac, W, H)
        box = (box[0], box[1], box[2], min(box[3] + geo.contact_rows(cfg), H - 1.0))
        region, far_from = box_region(box), layer["threshold"]
        keep_in = _filled(core)  # what the object's layer encloses (a shiny body reads far inside its rim)
        info = {"seed": "auto", "layer": layer}
    elif prompt.kind == "point":
        px, py = int(np.clip(round(prompt.point[0]), 0, W - 1)), int(np.clip(round(prompt.point[1]), 0, H - 1))
        region_px, layer, rbox, grow = _point_region(prompt.point, px, py, geo, cfg)
        if region_px is not None:
            core = layer.pop("core")
            far_from = layer["threshold"]
            keep_in = _filled(core)
        region = box_region(rbox if not grow else dilate_box(rbox, cfg.seed_margin_px, cfg.seed_margin_frac, W, H))
        pin = np.zeros((H, W), bool)
        pin[max(py - 1, 0):py + 2, max(px - 1, 0):px + 2] = True
        info = {"seed": "point", "layer": layer}
    elif prompt.kind == "box":
        region = box_region(prompt.box)
        info = {"seed": "box", "layer_split": None, "layer_gap": None}
        cand = region & geo.above & ~geo.unknown
        if cfg.disparity_init and cand.sum() > 16:
            tau, m_far, m_near = otsu_split(d[cand])
            info["layer_gap"] = m_near - m_far
            if m_near - m_far >= cfg.min_layer_gap:
                info["layer_split"] = tau
                tri[region & cand & (d < tau)] = cv2.GC_PR_BGD
        tri[region & (tri == cv2.GC_BGD)] = cv2.GC_PR_FGD
    else:
        raise LiftDataError(f"lf-grabcut takes a box, a point or no prompt, not a {prompt.kind} prompt "
                            "(text prompts need backend='foundation')")

    if prompt.kind != "box" or previous_centre is not None:
        tri[region] = cv2.GC_PR_FGD
        # The layer's threshold can sit anywhere in the gap between the object and what is behind it
        # (and a layer matched to a lagging prior reaches past the object); a near/far split of what
        # stands above the support in the region keeps the things behind as probable background too.
        info["layer_split"] = None
        sample = region & geo.above & ~geo.unknown
        if cfg.disparity_init and sample.sum() > 16:
            tau, m_far, m_near = otsu_split(d[sample])
            if m_near - m_far >= cfg.min_layer_gap:
                info["layer_split"] = tau
                far_from = tau + cfg.far_tol if far_from is None else max(far_from, tau + cfg.far_tol)
        far = np.zeros((H, W), bool)
        if cfg.disparity_init and far_from is not None:
            info["far_below"] = far_from - cfg.far_tol
            far = region & geo.above & (d < far_from - cfg.far_tol) & ~geo.unknown
            if keep_in is not None:
                far &= ~keep_in
            tri[far] = cv2.GC_PR_BGD
        if core is not None and core.any():
            sure = core
            if cfg.sure_erode_px > 0:
                sure = cv2.erode(core.astype(np.uint8), _disc(cfg.sure_erode_px)).astype(bool)
            tri[sure & region & ~far] = cv2.GC_FGD
    if pin is not None:
        tri[pin] = cv2.GC_FGD
    rbox = mask_to_box(tri != cv2.GC_BGD)
    if rbox is None:
        raise LiftDataError("the prompt leaves GrabCut no pixel to label")
    info["centre_box"] = tuple(float(v) for v in rbox)
    anchor = pin if pin is not None else (None if core is None else core & region)
    return tri, anchor, info


def grabcut_centre(features: np.ndarray, tri: np.ndarray, cfg: LFGrabCutConfig,
                   anchor: np.ndarray | None = None):
    """GrabCut of the centre view from starting labels.

    Args:
        features: (H, W, 3) uint8 GrabCut input (`FeatureMap` output, or plain RGB).
        tri: (H, W) uint8 starting labels (`centre_trimap`); sure background outside the probable region.
        cfg: settings.
        anchor: optional (H, W) bool pixels whose component is kept (`keep_largest`).

    Returns:
        mask: (H, W) bool.
        models: (bgd_model, fgd_model) OpenCV GMM arrays (1, 65) float64, for frozen refinement.
    """
    import cv2

    H, W = tri.shape
    ys, xs = np.nonzero(tri != cv2.GC_BGD)
    r0, r1, c0, c1 = ys.min(), ys.max(), xs.min(), xs.max()
    # GrabCut runs on the probable region's box plus a ring of context: outside it everything is
    # fixed background anyway, and the ring is what the background model should learn from.
    m = max(cfg.context_px, cfg.context_frac * max(c1 - c0 + 1, r1 - r0 + 1))
    R0, R1 = max(int(r0 - m), 0), min(int(np.ceil(r1 + m)), H - 1)
    C0, C1 = max(int(c0 - m), 0), min(int(np.ceil(c1 + m)), W - 1)
    sub = tri[R0:R1 + 1, C0:C1 + 1].copy()
    if not np.isin(sub, (cv2.GC_BGD, cv2.GC_PR_BGD)).any():
        # A region over the whole image leaves GrabCut no background sample; let the border be one.
        ring = np.zeros(sub.shape, bool)
        ring[0], ring[-1], ring[:, 0], ring[:, -1] = True, True, True, True
        sub[ring & (sub != cv2.GC_FGD)] = cv2.GC_PR_BGD
    n_fg = int(np.isin(sub, (cv2.GC_FGD, cv2.GC_PR_FGD)).sum())
    n_bg = int(np.isin(sub, (cv2.GC_BGD, cv2.GC_PR_BGD)).sum())
    if n_fg < 10 or n_bg < 10:
        raise LiftDataError(f"the prompt region {(int(c0), int(r0), int(c1), int(r1))} leaves GrabCut too few "
                            f"object ({n_fg}) or background ({n_bg}) pixels to learn colours from")
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(seed_of(cfg.seed))
    cv2.grabCut(np.ascontiguousarray(features[R0:R1 + 1, C0:C1 + 1]), sub, None, bgd, fgd, cfg.iterations,
                cv2.GC_INIT_WITH_MASK)
    mask = np.zeros((H, W), bool)
    mask[R0:R1 + 1, C0:C1 + 1] = np.isin(sub, (cv2.GC_FGD, cv2.GC_PR_FGD))
    if cfg.keep_largest and mask.any():
        mask = keep_component(mask, anchor)
    return mask, (bgd, fgd)


# --- per-view refinement -------------------------------------------------------------------------
def trimap_from_warped(warped: np.ndarray, band_px: int, close_px: int = 1,
                       warped_disparity: np.ndarray | None = None) -> np.ndarray:
    """GrabCut trimap from a warped label map (1 object, 0 background, −1 unknown).

    Sure object: the warped object eroded by band_px. Probable object: the rest of the warped object.
    Probable background: pixels within band_px outside it (including unknown, disoccluded pixels).
    Sure background: everything else.

    Returns:
        (H, W) uint8 with OpenCV's GC_BGD / GC_FGD / GC_PR_BGD / GC_PR_FGD values.
    """
    import cv2

    fg = close_cracks(warped, close_px, warped_disparity).astype(np.uint8)
    k = _disc(band_px)
    inner = cv2.erode(fg, k, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    outer = cv2.dilate(fg, k).astype(bool)
    tri = np.full(fg.shape, cv2.GC_BGD, np.uint8)
    tri[outer] = cv2.GC_PR_BGD
    tri[fg.astype(bool)] = cv2.GC_PR_FGD
    tri[inner] = cv2.GC_FGD
    return tri


def refine_view(features: np.ndarray, warped: np.ndarray, cfg: LFGrabCutConfig, models=None,
                warped_disparity: np.ndarray | None = None) -> np.ndarray:
    """Refine one view's warped mask with a graph cut restricted to a band around its edge.

    Args:
        features: (H, W, 3) uint8 GrabCut input of this view (same feature map as the centre's).
        warped: (H, W) int8 warped labels.
        cfg: settings (refine mode, band, iterations).
        models: (bgd, fgd) centre-view GMMs, required for refine="frozen".
        warped_disparity: optional (H, W) warped disparity (NaN where unknown), for crack filling.

    Returns:
        (H, W) bool.
    """
    import cv2

    fg0 = close_cracks(warped, cfg.close_px, warped_disparity)
    if cfg.refine == "none" or not fg0.any():
        return fg0
    tri = trimap_from_warped(warped, cfg.band_px, cfg.close_px, warped_disparity)
    H, W = fg0.shape
    # Work in a crop around the band: the cut only changes band pixels, and a learning GrabCut
    # still sees a ring of sure background around it.
    pad = 3 * cfg.band_px + 8
    ys, xs = np.nonzero(tri != cv2.GC_BGD)
    r0, r1 = max(ys.min() - pad, 0), min(ys.max() + pad, H - 1)
    c0, c1 = max(xs.min() - pad, 0), min(xs.max() + pad, W - 1)
    crop = np.ascontiguousarray(features[r0:r1 + 1, c0:c1 + 1])
    t = np.ascontiguousarray(tri[r0:r1 + 1, c0:c1 + 1])
    if not np.isin(t, (cv2.GC_PR_BGD, cv2.GC_PR_FGD)).any():
        return fg0
    if cfg.refine == "frozen":
        if models is None:
            raise LiftDataError("refine='frozen' needs the centre view's colour models")
        bgd, fgd = models[0].copy(), models[1].copy()
        cv2.grabCut(crop, t, None, bgd, fgd, cfg.refine_iterations, cv2.GC_EVAL_FREEZE_MODEL)
    else:
        if not (t == cv2.GC_BGD).any() and not (t == cv2.GC_PR_BGD).any():
            return fg0
        bgd = np.zeros((1, 65), np.float64)
        fgd = np.zeros((1, 65), np.float64)
        cv2.setRNGSeed(seed_of(cfg.seed))
        cv2.grabCut(crop, t, None, bgd, fgd, cfg.refine_iterations, cv2.GC_INIT_WITH_MASK)
    out = np.zeros((H, W), bool)
    out[r0:r1 + 1, c0:c1 + 1] = np.isin(t, (cv2.GC_FGD, cv2.GC_PR_FGD))
    if cfg.keep_largest and out.any():
        out = keep_component(out, tri == cv2.GC_FGD)
    return out


# --- the backend ---------------------------------------------------------------------------------
def segment_lf_grabcut(lf, prompt: Prompt, disparity: np.ndarray, cfg: LFGrabCutConfig,
                       previous_centre: np.ndarray | None = None,
                       unknown: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Masks of the prompted object in every subview of one light field.

    Args:
        lf: LightField.
        prompt: parsed prompt for the centre view (ignored when previous_centre is given).
        disparity: (H, W) float centre-view disparity, pixels per view step.
        cfg: settings.
        previous_centre: optional (H, W) bool centre mask of the previous frame (or the silhouette
            rendered at the predicted pose); it seeds this frame (see `centre_trimap`).
        unknown: optional (H, W) bool pixels whose disparity was filled in (no estimate); they never
            start as far background.

    Returns:
        masks: (S, T, H, W) bool.
        info: seed, centre box, support plane, timings (seconds), refinement mode.
    """
    t0 = time.perf_counter()
    sc, tc = lf.centre_index
    geo = SceneGeometry.of(disparity, cfg, unknown)
    tri, anchor, info = centre_trimap(prompt, geo, cfg, previous_centre)
    info["support"] = None if geo.plane is None else {"coef": geo.plane.coef, "inlier_frac": geo.plane.inlier_frac}
    if cfg.disparity_feature:
        channel = geo.channel(cfg)
        fmap = FeatureMap.fit(lf.images[sc, tc], channel, cfg.disparity_weight)
        features = fmap(lf.images[sc, tc], channel)
    else:
        fmap, features = None, _to_u8(lf.images[sc, tc])
    centre, models = grabcut_centre(features, tri, cfg, anchor)
    if not centre.any():
        raise LiftDataError(f"GrabCut found no object in the centre view inside box {info['centre_box']}")
    if centre.all():
        raise LiftDataError("GrabCut labelled the whole centre view as the object")
    t1 = time.perf_counter()
    d = geo.disparity
    if cfg.harmonise_px > 0:
        d = harmonise_disparity(d, centre, cfg.harmonise_px, cfg.harmonise_tol)
    if cfg.fill_object:
        d = fill_object_disparity(d, centre, cfg.fill_ring_px)
    labels, wdisp = forward_warp_labels(centre, d, grid_offsets(lf.S, lf.T), return_disparity=True)
    t2 = time.perf_counter()
    masks = np.empty((lf.S, lf.T, lf.H, lf.W), bool)
    for s in range(lf.S):
        for t in range(lf.T):
            if (s, t) == (sc, tc):
                masks[s, t] = centre
                continue
            if cfg.refine == "none":
                masks[s, t] = close_cracks(labels[s, t], cfg.close_px, wdisp[s, t])
                continue
            if fmap is not None:
                known = np.isfinite(wdisp[s, t])
                wd = fill_unknown_far(np.nan_to_num(wdisp[s, t]), known)
                fv = fmap(lf.images[s, t], geo.view_channel(wd, s - sc, t - tc, cfg))
            else:
                fv = _to_u8(lf.images[s, t])
            masks[s, t] = refine_view(fv, labels[s, t], cfg, models, wdisp[s, t])
    t3 = time.perf_counter()
    info.update(refine=cfg.refine, time_centre_s=t1 - t0, time_warp_s=t2 - t1, time_refine_s=t3 - t2)
    return masks, info
