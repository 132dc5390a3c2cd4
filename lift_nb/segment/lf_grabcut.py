"""`lf-grabcut`: the weight-free backend — GrabCut in the centre view, carried to every subview by
the light-field geometry, then refined per view.

Steps (paper §3.1 asks for object masks in all subviews; this is our weight-free way to get them):

1. Centre view: GrabCut from the prompt. Inside the prompt box the disparity splits into a near and
   a far layer (Otsu); when the layers are clearly apart the far one starts as probable background,
   so GrabCut's colour models begin from the geometry rather than from "everything in the box".
   No prompt uses the nearest compact disparity layer (`auto.nearest_compact_layer`) as the seed
   region and its box; a point uses the compact layer holding the point.
2. Propagation: the centre mask is forward-warped to view (s, t) pixel by pixel,
   (x, y) → (x − (t − t_c)·d, y − (s − s_c)·d), nearest first (`propagate`).
3. Per view (optional): a trimap from the warped mask — sure object inside, probable object /
   background in a band of `band_px` around the edge, sure background outside — and a short graph
   cut on the same features. "frozen" reuses the centre view's colour models (one appearance model
   for all 81 views, no re-learning), "grabcut" re-learns them per view, "none" keeps the warped
   masks. Why "frozen" by default, with the measured IoU and time: lift_nb/segment/design.md#per-view-refinement.

The reference code instead runs one offline SAM2 video track through all subviews of all frames.
Why: lift_nb/segment/design.md#propagation-instead-of-a-video-track.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from .auto import AutoPromptConfig, nearest_compact_layer
from .prompts import Prompt, box_pixels, clip_box, dilate_box, mask_to_box
from .propagate import close_cracks, forward_warp_labels, grid_offsets, harmonise_disparity

REFINE_MODES = ("frozen", "grabcut", "none")


@dataclass
class LFGrabCutConfig(ConfigNode):
    """Settings of the lf-grabcut backend.

    Attributes:
        iterations: GrabCut iterations in the centre view.
        context_px, context_frac: the centre GrabCut works on the box grown by
            max(px, frac · larger box side) on every side (background is learnt from that ring).
        disparity_feature: GrabCut on (two colour axes, disparity) instead of RGB (see FeatureMap).
        disparity_weight: share of the disparity channel's 8-bit range.
        disparity_init: start GrabCut from a near/far split of the disparity inside the box.
        min_layer_gap: smallest gap between the near and far layer means (pixels per view step) for
            the split to be used.
        refine: per-view refinement, one of "frozen", "grabcut", "none".
        refine_iterations: graph-cut iterations per view.
        band_px: half-width of the probable band around the warped mask's edge, pixels.
        close_px: crack-closing radius after the forward warp, pixels.
        harmonise_px, harmonise_tol: window radius (pixels) and tolerance (pixels per view step) of
            `propagate.harmonise_disparity` (radius 0 disables it).
        keep_largest: keep only the connected component that holds the seed (or the largest).
        seed_margin_px, seed_margin_frac: growth of the previous frame's box when it seeds this frame:
            margin = px + frac · larger box side.
        disparity_source: "auto", "estimate" or "depth" (see `api.resolve_disparity`).
        auto: settings of the automatic prompt.
    """

    iterations: int = 5
    context_px: int = 16
    context_frac: float = 0.5
    disparity_feature: bool = True
    disparity_weight: float = 1.0
    disparity_init: bool = True
    min_layer_gap: float = 0.15
    refine: str = "frozen"
    refine_iterations: int = 1
    band_px: int = 1
    close_px: int = 1
    harmonise_px: int = 2
    harmonise_tol: float = 0.3
    keep_largest: bool = True
    seed_margin_px: float = 4.0
    seed_margin_frac: float = 0.15
    disparity_source: str = "auto"
    auto: AutoPromptConfig = field(default_factory=AutoPromptConfig)

    def check(self) -> None:
        if self.refine not in REFINE_MODES:
            raise LiftDataError(f"LFGrabCutConfig.refine must be one of {REFINE_MODES}, got {self.refine!r}")
        if self.iterations < 1 or self.refine_iterations < 1:
            raise LiftDataError("LFGrabCutConfig iterations must be >= 1")
        if self.band_px < 1:
            raise LiftDataError(f"LFGrabCutConfig.band_px must be >= 1, got {self.band_px}")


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
    def fit(image: np.ndarray, disparity: np.ndarray, disparity_weight: float = 1.0) -> "FeatureMap":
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


# --- centre view ---------------------------------------------------------------------------------
def grabcut_centre(features: np.ndarray, disparity: np.ndarray, box, cfg: LFGrabCutConfig,
                   seed: np.ndarray | None = None, sure_fg: np.ndarray | None = None):
    """GrabCut of the centre view inside a box, started from the geometry.

    Args:
        features: (H, W, 3) uint8 GrabCut input (`FeatureMap` output, or plain RGB).
        disparity: (H, W) float, pixels per view step.
        box: (x0, y0, x1, y1) pixels; outside it is sure background.
        cfg: settings.
        seed: optional (H, W) bool region that starts as probable object.
        sure_fg: optional (H, W) bool pixels fixed as object.

    Returns:
        mask: (H, W) bool.
        models: (bgd_model, fgd_model) OpenCV GMM arrays (1, 65) float64, for frozen refinement.
        info: {"layer_split": threshold or None, "layer_gap": px/step or None}.
    """
    import cv2

    H, W = disparity.shape
    c0, r0, c1, r1 = box_pixels(box, W, H)
    inside = np.zeros((H, W), bool)
    inside[r0:r1 + 1, c0:c1 + 1] = True
    tri = np.full((H, W), cv2.GC_BGD, np.uint8)
    tri[inside] = cv2.GC_PR_FGD
    info = {"layer_split": None, "layer_gap": None}
    if cfg.disparity_init and inside.sum() > 16:
        tau, m_far, m_near = otsu_split(disparity[inside])
        info["layer_gap"] = m_near - m_far
        if m_near - m_far >= cfg.min_layer_gap:
            info["layer_split"] = tau
            tri[inside & (disparity < tau)] = cv2.GC_PR_BGD
    if seed is not None:
        tri[inside & seed] = cv2.GC_PR_FGD
    if sure_fg is not None:
        tri[sure_fg] = cv2.GC_FGD
    # GrabCut runs on the box plus a ring of context: outside the box everything is fixed background
    # anyway, and the ring is what the background model should learn from (the local background).
    m = max(cfg.context_px, cfg.context_frac * max(c1 - c0 + 1, r1 - r0 + 1))
    R0, R1 = max(int(r0 - m), 0), min(int(np.ceil(r1 + m)), H - 1)
    C0, C1 = max(int(c0 - m), 0), min(int(np.ceil(c1 + m)), W - 1)
    sub = tri[R0:R1 + 1, C0:C1 + 1].copy()
    if not np.isin(sub, (cv2.GC_BGD, cv2.GC_PR_BGD)).any():
        # A box over the whole image leaves GrabCut no background sample; let the border be one.
        ring = np.zeros(sub.shape, bool)
        ring[0], ring[-1], ring[:, 0], ring[:, -1] = True, True, True, True
        sub[ring & (sub != cv2.GC_FGD)] = cv2.GC_PR_BGD
    n_fg = int(np.isin(sub, (cv2.GC_FGD, cv2.GC_PR_FGD)).sum())
    n_bg = int(np.isin(sub, (cv2.GC_BGD, cv2.GC_PR_BGD)).sum())
    if n_fg < 10 or n_bg < 10:
        raise LiftDataError(f"the prompt box {tuple(round(v, 1) for v in box)} leaves GrabCut too few object "
                            f"({n_fg}) or background ({n_bg}) pixels to learn colours from")
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    cv2.grabCut(np.ascontiguousarray(features[R0:R1 + 1, C0:C1 + 1]), sub, None, bgd, fgd, cfg.iterations,
                cv2.GC_INIT_WITH_MASK)
    mask = np.zeros((H, W), bool)
    mask[R0:R1 + 1, C0:C1 + 1] = np.isin(sub, (cv2.GC_FGD, cv2.GC_PR_FGD))
    if cfg.keep_largest and mask.any():
        anchor = sure_fg if sure_fg is not None and sure_fg.any() else seed
        mask = keep_component(mask, anchor)
    return mask, (bgd, fgd), info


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
        cv2.grabCut(crop, t, None, bgd, fgd, cfg.refine_iterations, cv2.GC_INIT_WITH_MASK)
    out = np.zeros((H, W), bool)
    out[r0:r1 + 1, c0:c1 + 1] = np.isin(t, (cv2.GC_FGD, cv2.GC_PR_FGD))
    if cfg.keep_largest and out.any():
        out = keep_component(out, tri == cv2.GC_FGD)
    return out


# --- the backend ---------------------------------------------------------------------------------
def centre_seed(prompt: Prompt, disparity: np.ndarray, cfg: LFGrabCutConfig, previous_centre: np.ndarray | None):
    """Box, seed region and sure-object pixels for the centre GrabCut, from a prompt or the previous mask.

    Returns:
        (box, seed or None, sure_fg or None, info dict).
    """
    H, W = disparity.shape
    if previous_centre is not None:
        pbox = mask_to_box(previous_centre)
        if pbox is None:
            raise LiftDataError("the previous frame's centre mask is empty: nothing to seed this frame from")
        box = dilate_box(pbox, cfg.seed_margin_px, cfg.seed_margin_frac, W, H)
        return box, None, None, {"seed": "previous", "previous_box": pbox}
    if prompt.kind == "box":
        return prompt.box, None, None, {"seed": "box"}
    if prompt.kind == "point":
        px, py = int(round(prompt.point[0])), int(round(prompt.point[1]))
        sure = np.zeros((H, W), bool)
        sure[max(py - 1, 0):py + 2, max(px - 1, 0):px + 2] = True
        try:
            region, layer = nearest_compact_layer(disparity, config=cfg.auto, point=prompt.point)
            rbox = mask_to_box(region)
        except LiftDataError:
            # No disparity layer around the point: a square a quarter of the image wide around it.
            region, layer = None, None
            h = 0.125 * min(W, H)
            rbox = (px - h, py - h, px + h, py + h)
        box = dilate_box(rbox, cfg.seed_margin_px, cfg.seed_margin_frac, W, H)
        return box, region, sure, {"seed": "point", "layer": layer}
    if prompt.kind == "auto":
        region, layer = nearest_compact_layer(disparity, config=cfg.auto)
        box = dilate_box(mask_to_box(region), cfg.seed_margin_px, cfg.seed_margin_frac, W, H)
        return box, region, None, {"seed": "auto", "layer": layer}
    raise LiftDataError(f"lf-grabcut takes a box, a point or no prompt, not a {prompt.kind} prompt "
                        "(text prompts need backend='foundation')")


def segment_lf_grabcut(lf, prompt: Prompt, disparity: np.ndarray, cfg: LFGrabCutConfig,
                       previous_centre: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Masks of the prompted object in every subview of one light field.

    Args:
        lf: LightField.
        prompt: parsed prompt for the centre view (ignored when previous_centre is given).
        disparity: (H, W) float centre-view disparity, pixels per view step.
        cfg: settings.
        previous_centre: optional (H, W) bool centre mask of the previous frame (seeds the box).

    Returns:
        masks: (S, T, H, W) bool.
        info: seed, centre box, timings (seconds), layer split, refinement mode.
    """
    t0 = time.perf_counter()
    sc, tc = lf.centre_index
    box, seed, sure, info = centre_seed(prompt, disparity, cfg, previous_centre)
    box = clip_box(box, lf.W, lf.H)
    if cfg.disparity_feature:
        fmap = FeatureMap.fit(lf.images[sc, tc], disparity, cfg.disparity_weight)
        features = fmap(lf.images[sc, tc], disparity)
    else:
        fmap, features = None, _to_u8(lf.images[sc, tc])
    centre, models, cinfo = grabcut_centre(features, disparity, box, cfg, seed, sure)
    info.update(cinfo)
    info["centre_box"] = tuple(float(v) for v in box)
    if not centre.any():
        raise LiftDataError(f"GrabCut found no object in the centre view inside box {info['centre_box']}")
    if centre.all():
        raise LiftDataError("GrabCut labelled the whole centre view as the object")
    t1 = time.perf_counter()
    d = disparity
    if cfg.harmonise_px > 0:
        d = harmonise_disparity(disparity, centre, cfg.harmonise_px, cfg.harmonise_tol)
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
                fv = fmap(lf.images[s, t], fill_unknown_far(np.nan_to_num(wdisp[s, t]), known))
            else:
                fv = _to_u8(lf.images[s, t])
            masks[s, t] = refine_view(fv, labels[s, t], cfg, models, wdisp[s, t])
    t3 = time.perf_counter()
    info.update(refine=cfg.refine, time_centre_s=t1 - t0, time_warp_s=t2 - t1, time_refine_s=t3 - t2)
    return masks, info
