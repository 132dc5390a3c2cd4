"""Moving masks between the centre view and the subviews with a per-pixel disparity.

The light-field geometry (docs/conventions.md, "Disparity and depth"): a centre-view pixel (x, y)
of disparity d appears in view (s, t) at

    (x', y') = (x − (t − t_c)·d,  y − (s − s_c)·d).

`forward_warp_labels` splats every centre pixel there (rounded to the nearest pixel) with a
z-buffer on disparity: where several centre pixels land on one target, the nearest (largest d)
wins, so an occluder in front of the object hides it in the views where it moves over it.
Targets no centre pixel reaches (cracks from rounding, disoccluded background) stay "unknown";
`propagate_mask` closes small cracks inside the object. `warp_to_centre` goes the other way for
the consistency measure: it samples each view's mask at the centre pixels' targets, only where
the centre pixel is the visible one there.

The model uses the grid offsets (s − s_c, t − t_c), i.e. an ideal planar rig, as the disparity
convention does; it is exact for the project's ideal rigs and a first-order model for real ones.
"""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError

UNKNOWN = -1


def grid_offsets(S: int, T: int) -> np.ndarray:
    """(S, T, 2) int (Δs, Δt) = (s − S//2, t − T//2) offsets of every view."""
    ds, dt = np.meshgrid(np.arange(S) - S // 2, np.arange(T) - T // 2, indexing="ij")
    return np.stack([ds, dt], axis=-1)


def _check_disparity(disparity, shape: tuple[int, int]) -> np.ndarray:
    d = np.asarray(disparity, dtype=np.float64)
    if d.shape != shape:
        raise LiftDataError(f"disparity must have shape {shape} (H, W), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise LiftDataError("disparity contains NaN or infinite values (fill them before warping)")
    return d


def depth_order(disparity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, rank) of the flat centre pixels by increasing disparity (ties by flat index)."""
    d = np.asarray(disparity).reshape(-1)
    order = np.lexsort((np.arange(d.size), d))
    rank = np.empty(d.size, np.int64)
    rank[order] = np.arange(d.size)
    return order, rank


def splat_targets(disparity: np.ndarray, ds: int, dt: int, order_rank=None):
    """Where every centre pixel lands in the view at offset (ds, dt), and who wins each target.

    Args:
        disparity: (H, W) float, pixels per view step, centre view.
        ds, dt: view offset (s − s_c, t − t_c).
        order_rank: `depth_order(disparity)`, to reuse across views.

    Returns:
        target: (H·W,) int64 flat target index of each centre pixel, −1 where it leaves the image.
        winner: (H·W,) int64 flat index of the centre pixel seen at each target pixel (the one with
            the largest disparity; ties go to the larger flat index), −1 where none lands.
    """
    H, W = disparity.shape
    d = disparity.reshape(-1)
    ys, xs = np.divmod(np.arange(H * W), W)
    # Round half up (not numpy's half-to-even), so a half-pixel shift moves every pixel the same way.
    tx = np.floor(xs - dt * d + 0.5).astype(np.int64)
    ty = np.floor(ys - ds * d + 0.5).astype(np.int64)
    inside = (tx >= 0) & (tx < W) & (ty >= 0) & (ty < H)
    target = np.where(inside, ty * W + tx, -1)
    # The z-buffer keeps the highest disparity rank per target; maximum.at is deterministic with
    # repeated indices, unlike fancy assignment.
    order, rank = depth_order(disparity) if order_rank is None else order_rank
    best = np.full(H * W, -1, np.int64)
    np.maximum.at(best, target[inside], rank[inside])
    winner = np.where(best >= 0, order[np.maximum(best, 0)], -1)
    return target, winner


def forward_warp_labels(labels: np.ndarray, disparity: np.ndarray, offsets: np.ndarray,
                        return_disparity: bool = False):
    """Forward-warp centre-view labels into views, nearest (largest disparity) first.

    Args:
        labels: (H, W) int or bool labels of the centre view (e.g. 1 = object, 0 = background).
        disparity: (H, W) float, pixels per view step.
        offsets: (..., 2) integer view offsets (Δs, Δt).
        return_disparity: also return the disparity of the winning centre pixel at each target.

    Returns:
        (..., H, W) int8 warped labels; UNKNOWN (−1) where no centre pixel lands.
        With return_disparity, also (..., H, W) float32 warped disparity (NaN where unknown).
    """
    labels = np.asarray(labels)
    H, W = labels.shape
    d = _check_disparity(disparity, (H, W))
    offsets = np.asarray(offsets)
    if offsets.shape[-1] != 2:
        raise LiftDataError(f"offsets must have shape (..., 2), got {offsets.shape}")
    flat_off = offsets.reshape(-1, 2)
    lab = labels.reshape(-1).astype(np.int8)
    out = np.full((len(flat_off), H * W), UNKNOWN, np.int8)
    wd = np.full((len(flat_off), H * W), np.nan, np.float32) if return_disparity else None
    dflat = d.reshape(-1)
    order_rank = depth_order(d)
    for i, (ds, dt) in enumerate(flat_off):
        _, winner = splat_targets(d, int(ds), int(dt), order_rank)
        hit = winner >= 0
        out[i, hit] = lab[winner[hit]]
        if wd is not None:
            wd[i, hit] = dflat[winner[hit]]
    shape = (*offsets.shape[:-1], H, W)
    return (out.reshape(shape), wd.reshape(shape)) if return_disparity else out.reshape(shape)


def close_cracks(warped: np.ndarray, close_px: int = 1, warped_disparity: np.ndarray | None = None,
                 tol: float = 0.25) -> np.ndarray:
    """Object mask of one warped label map, with cracks inside the object filled.

    A forward warp stretches surfaces that face the view, leaving target pixels that no object pixel
    reaches: either nothing lands there (UNKNOWN) or a farther background pixel shows through. A
    morphological closing of the object proposes the fill; it is accepted on UNKNOWN pixels and, when
    the warped disparity is given, on pixels whose winner is more than `tol` farther than the nearest
    object pixel next to it (background seen through a crack). Nearer pixels are never overwritten,
    so real occlusions stay.

    Args:
        warped: (H, W) int8 labels from forward_warp_labels (1 object, 0 background, −1 unknown).
        close_px: closing radius in pixels (kernel 2·r + 1); 0 disables.
        warped_disparity: optional (H, W) disparity of each target's winner (NaN where unknown).
        tol: disparity margin for "farther", pixels per view step.

    Returns:
        (H, W) bool.
    """
    import cv2

    fg = warped == 1
    if close_px <= 0 or not fg.any():
        return fg
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * close_px + 1, 2 * close_px + 1))
    closed = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_CLOSE, k).astype(bool)
    fillable = warped == UNKNOWN
    if warped_disparity is not None:
        fg_d = np.where(fg, warped_disparity, -np.inf).astype(np.float32)
        near = cv2.dilate(fg_d, k)
        behind = np.isfinite(warped_disparity) & (warped_disparity < near - tol)
        fillable |= behind & (warped == 0)
    return fg | (closed & fillable)


def propagate_mask(mask: np.ndarray, disparity: np.ndarray, views: tuple[int, int], close_px: int = 1,
                   return_labels: bool = False):
    """Carry a centre-view object mask to every subview through the per-pixel disparity.

    Args:
        mask: (H, W) bool object mask in the centre view.
        disparity: (H, W) float centre-view disparity, pixels per view step.
        views: (S, T) grid size.
        close_px: crack-closing radius (see close_cracks).
        return_labels: also return the raw (S, T, H, W) int8 warped labels (1 / 0 / −1 unknown).

    Returns:
        (S, T, H, W) bool masks (and the labels when asked). The centre view gets `mask` back.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise LiftDataError(f"centre mask must be (H, W), got shape {mask.shape}")
    S, T = views
    labels, wd = forward_warp_labels(mask, disparity, grid_offsets(S, T), return_disparity=True)
    out = np.empty((S, T) + mask.shape, bool)
    for s in range(S):
        for t in range(T):
            out[s, t] = close_cracks(labels[s, t], close_px, wd[s, t])
    out[S // 2, T // 2] = mask
    return (out, labels) if return_labels else out


def warp_to_centre(masks: np.ndarray, disparity: np.ndarray, visible_tol: float = 0.25):
    """Pull every view's mask back into the centre view through the centre disparity.

    Centre pixel p of disparity d(p) reads view (s, t) at its target (x − Δt·d, y − Δs·d). It is
    valid only where the target is inside the image and p is visible there: p's disparity is within
    `visible_tol` of the nearest disparity landing on that target (otherwise something nearer covers it).

    Args:
        masks: (S, T, H, W) bool.
        disparity: (H, W) float, pixels per view step.
        visible_tol: disparity tolerance of the visibility test, pixels per view step.

    Returns:
        pulled: (S, T, H, W) bool, view masks seen from the centre (False where invalid).
        valid: (S, T, H, W) bool.
    """
    masks = np.asarray(masks, dtype=bool)
    if masks.ndim != 4:
        raise LiftDataError(f"masks must be (S, T, H, W), got shape {masks.shape}")
    S, T, H, W = masks.shape
    d = _check_disparity(disparity, (H, W))
    dflat = d.reshape(-1)
    pulled = np.zeros_like(masks)
    valid = np.zeros_like(masks)
    order_rank = depth_order(d)
    for s in range(S):
        for t in range(T):
            target, winner = splat_targets(d, s - S // 2, t - T // 2, order_rank)
            inside = target >= 0
            tsafe = np.where(inside, target, 0)
            front = np.where(winner[tsafe] >= 0, dflat[np.maximum(winner[tsafe], 0)], -np.inf)
            ok = inside & (dflat >= front - visible_tol)
            view = masks[s, t].reshape(-1)
            pulled[s, t].reshape(-1)[ok] = view[tsafe[ok]]
            valid[s, t].reshape(-1)[ok] = True
    return pulled, valid


def region_disparity_by_matching(lf, region: np.ndarray, d_range: tuple[float, float] = (-4.0, 8.0),
                                 step: float = 0.05, max_offset: int = 2) -> float:
    """One disparity for an image region, by matching the centre view against nearby views.

    A weight-free fallback for when no per-pixel disparity is available: for each candidate d the
    region's pixels are compared with the views of the centre cross up to `max_offset` steps away,
    sampled at (x − Δt·d, y − Δs·d) (bilinear); the d with the lowest mean absolute colour
    difference wins.

    Args:
        lf: LightField.
        region: (H, W) bool pixels of the object in the centre view.
        d_range: candidate disparities (min, max), pixels per view step.
        step: candidate spacing.
        max_offset: largest |Δs| or |Δt| used.

    Returns:
        float disparity, pixels per view step.
    """
    import cv2

    region = np.asarray(region, dtype=bool)
    if not region.any():
        raise LiftDataError("cannot estimate the disparity of an empty region")
    sc, tc = lf.centre_index
    ys, xs = np.nonzero(region)
    ref = lf.images[sc, tc][ys, xs]
    pairs = [(ds, 0) for ds in range(-max_offset, max_offset + 1) if ds and 0 <= sc + ds < lf.S]
    pairs += [(0, dt) for dt in range(-max_offset, max_offset + 1) if dt and 0 <= tc + dt < lf.T]
    if not pairs:
        raise LiftDataError("a 1x1 light field has no neighbouring views to match")
    cands = np.arange(d_range[0], d_range[1] + step / 2, step)
    cost = np.zeros(len(cands))
    for ds, dt in pairs:
        view = lf.images[sc + ds, tc + dt]
        for i, d in enumerate(cands):
            mx = (xs - dt * d).astype(np.float32)[None]
            my = (ys - ds * d).astype(np.float32)[None]
            smp = cv2.remap(view, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
            cost[i] += np.abs(smp - ref).mean()
    return float(cands[int(np.argmin(cost))])


def harmonise_disparity(disparity: np.ndarray, mask: np.ndarray, radius: int = 2, tol: float = 0.3) -> np.ndarray:
    """Make disparity agree with the mask near its boundary before warping.

    Disparity maps put boundary pixels on the wrong side of a depth edge (anti-aliasing in rendered
    depth, foreground fattening and blur in estimated disparity). Warped with such a value a mask pixel
    jumps to the background's place, or a background pixel carrying the object's disparity wins the
    z-buffer over the object. So within `radius` pixels of the mask's edge, on each side, a pixel
    whose disparity differs by more than `tol` from that of the nearest pixel of its own label's core
    (the label eroded by `radius`) takes the core's value: the surface is extended up to its edge.

    Args:
        disparity: (H, W) float, pixels per view step.
        mask: (H, W) bool labels.
        radius: band half-width, pixels (0 disables).
        tol: allowed deviation, pixels per view step.

    Returns:
        (H, W) float64 disparity.
    """
    import cv2
    from scipy.ndimage import distance_transform_edt

    d = _check_disparity(disparity, np.asarray(mask).shape)
    m = np.asarray(mask, dtype=bool)
    out = d.copy()
    if radius <= 0:
        return out
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    for lab in (m, ~m):
        core = cv2.erode(lab.astype(np.uint8), k, borderType=cv2.BORDER_REPLICATE).astype(bool)
        band = lab & ~core
        if not core.any() or not band.any():
            continue
        iy, ix = distance_transform_edt(~core, return_distances=False, return_indices=True)
        ref = d[iy, ix]
        fix = band & (np.abs(d - ref) > tol)
        out[fix] = ref[fix]
    return out


def fill_object_disparity(disparity: np.ndarray, mask: np.ndarray, ring_px: int = 2, iterations: int = 300,
                          kernel_px: int = 2) -> np.ndarray:
    """Raise the object's disparity to its smooth upper envelope, keeping its outer ring.

    A reflection on a shiny (planar or convex) surface is a virtual image behind the surface, so the
    plane sweep reads such pixels too far (too small a disparity); where the diffuse texture wins it
    reads them right. Inside the mask, f is iterated to f = max(d, blur(f)) (the blur a normalised box
    filter over the mask), i.e. the smallest function at least d that is smooth where it is above d:
    dips (reflections) are filled from the surrounding surface, true values stay. The outer ring of
    `ring_px` keeps its own disparity, so the silhouette moves as the estimate says (and a slope
    leaving the object is not flattened at the edge). Warping with the filled map keeps a shiny
    face's pixels inside the object in every view. Measured on the suite's shiny box:
    lift_nb/segment/design.md#object-disparity-fill.

    Args:
        disparity: (H, W) float, pixels per view step.
        mask: (H, W) bool object mask (centre view).
        ring_px: width of the ring that keeps its values, pixels (0: none).
        iterations: fixed-point iterations (information moves about `kernel_px` pixels per iteration).
        kernel_px: box filter radius, pixels.

    Returns:
        (H, W) float64; unchanged outside the mask.
    """
    import cv2

    d = _check_disparity(disparity, np.asarray(mask).shape)
    m = np.asarray(mask, dtype=bool)
    out = d.copy()
    box = np.nonzero(m)
    if box[0].size == 0 or iterations <= 0:
        return out
    r0, r1, c0, c1 = box[0].min(), box[0].max() + 1, box[1].min(), box[1].max() + 1
    mc = m[r0:r1, c0:c1]
    dc = d[r0:r1, c0:c1].astype(np.float32)
    w = mc.astype(np.float32)
    k = (2 * kernel_px + 1, 2 * kernel_px + 1)
    den = np.maximum(cv2.blur(w, k, borderType=cv2.BORDER_CONSTANT), 1e-6)
    fixed = np.zeros_like(mc)
    if ring_px > 0:
        se = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * ring_px + 1, 2 * ring_px + 1))
        fixed = mc & ~cv2.erode(mc.astype(np.uint8), se, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    free = mc & ~fixed
    f = np.where(mc, dc, 0).astype(np.float32)
    for _ in range(iterations):
        b = cv2.blur(f, k, borderType=cv2.BORDER_CONSTANT) / den
        f[free] = np.maximum(dc[free], b[free])
    lifted = free & (f > dc)
    out[r0:r1, c0:c1][lifted] = f[lifted]
    return out
