"""Dense, weight-free disparity D_d: a plane sweep over all subviews.

For each candidate disparity d_k every view (s, t) is resampled at (x − (t − t_c)·d_k, y − (s − s_c)·d_k)
(where a centre point of disparity d_k appears, docs/conventions.md) and compared with the centre
view by a truncated colour + gradient difference

    c(x, y, view, k) = (1 − λ)·min(|ΔI|, τ_c) + λ·min(|Δ∂I|, τ_g).

Occlusions: a point hidden in some views is usually visible in a half of the grid (left, right,
top or bottom of the centre), so the per-pixel cost is the smallest of the four half-grid means
("halves"); "none" averages all views. The cost slices are then aggregated by a colour guided filter
(He et al.) guided by the centre view, which smooths inside regions but not across colour edges.
Winner-take-all picks the disparity, an equiangular (V-shaped) fit through the three costs around
the minimum refines it below the sampling step, and the confidence is 1 − c_min / c_second (c_second:
the best cost outside ±2 samples of the winner), the peak-ratio measure.

Cost: one warp per view and candidate (cv2), so about S·T·K image warps. Why the defaults (view
stride, sub-pixel fit, truncation), with the measured numbers: lift_nb/disparity/design.md#plane-sweep.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..lightfield import LightField
from .result import DisparityResult


@dataclass
class PlaneSweepConfig(ConfigNode):
    """Parameters of :func:`plane_sweep_disparity` (the default dense prior).

    Why the defaults: lift_nb/disparity/design.md#plane-sweep.

    Attributes:
        disparity_range: (min, max) image-space disparity to sweep, px per view step; None estimates
            it from the light field (:func:`lift_nb.disparity.structure_tensor.estimate_disparity_range`).
        disparity_step: spacing of the candidates, px per view step (refined by `subpixel`).
        max_candidates: upper bound on the number of candidates (the step grows to respect it).
        views: "all" views or the centre "cross".
        view_stride: use every k-th view row and column (always including the centre ones); why 2
            (25 of 81 views): design.md#view-stride.
        gradient_weight: λ, share of the gradient term in the matching cost.
        color_truncation, gradient_truncation: τ_c, τ_g (intensity in [0, 1], per px); None picks
            max(min_truncation, 3·σ_noise) with σ_noise estimated from the centre view
            (:func:`estimate_noise_sigma`); design.md#truncation.
        min_truncation: floor of the automatic truncation.
        occlusion: "halves" (min over the four half-grid means) or "none".
        aggregation: "guided" (colour guided filter), "box" or "none".
        radius: window radius of the aggregation filter, px.
        eps: guided-filter regulariser (intensity²).
        subpixel: refinement of the winner between candidates: "equiangular" (V-shaped fit; default,
            design.md#sub-pixel-refinement), "parabola", or "none".
    """

    disparity_range: tuple[float, float] | None = None
    disparity_step: float = 0.05
    max_candidates: int = 128
    views: str = "all"
    view_stride: int = 2
    gradient_weight: float = 0.5
    color_truncation: float | None = None
    gradient_truncation: float | None = None
    min_truncation: float = 0.01
    occlusion: str = "halves"
    aggregation: str = "guided"
    radius: int = 3
    eps: float = 1e-4
    subpixel: str = "equiangular"

    def check(self) -> "PlaneSweepConfig":
        if self.views not in ("all", "cross"):
            raise LiftDataError(f"PlaneSweepConfig.views must be 'all' or 'cross', got {self.views!r}")
        if self.occlusion not in ("halves", "none"):
            raise LiftDataError(f"PlaneSweepConfig.occlusion must be 'halves' or 'none', got {self.occlusion!r}")
        if self.aggregation not in ("guided", "box", "none"):
            raise LiftDataError("PlaneSweepConfig.aggregation must be 'guided', 'box' or 'none', "
                                f"got {self.aggregation!r}")
        if not (self.disparity_step > 0 and self.max_candidates >= 3 and self.view_stride >= 1 and self.radius >= 0):
            raise LiftDataError("PlaneSweepConfig needs disparity_step > 0, max_candidates >= 3, view_stride >= 1 "
                                "and radius >= 0")
        if self.subpixel not in ("equiangular", "parabola", "none"):
            raise LiftDataError("PlaneSweepConfig.subpixel must be 'equiangular', 'parabola' or 'none', "
                                f"got {self.subpixel!r}")
        if self.disparity_range is not None:
            lo, hi = self.disparity_range
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise LiftDataError("disparity_range must be finite (min, max) with min <= max, "
                                    f"got {self.disparity_range}")
        return self


# --- pure helpers -----------------------------------------------------------------------------------
def box_mean(x: np.ndarray, radius: int) -> np.ndarray:
    """Mean over a (2r + 1)² window (mirror borders) of (H, W) or (H, W, C) float32."""
    import cv2

    if radius == 0:
        return x
    k = 2 * radius + 1
    out = np.empty_like(x)
    if x.ndim == 2 or x.shape[-1] <= 64:
        return cv2.boxFilter(x, -1, (k, k), normalize=True, borderType=cv2.BORDER_REFLECT).reshape(x.shape)
    for c0 in range(0, x.shape[-1], 64):
        out[..., c0:c0 + 64] = cv2.boxFilter(np.ascontiguousarray(x[..., c0:c0 + 64]), -1, (k, k), normalize=True,
                                             borderType=cv2.BORDER_REFLECT).reshape(x.shape[:-1] + (-1,))
    return out


class GuidedFilter:
    """Colour guided filter (He, Sun & Tang 2013) with the guide's statistics computed once.

    Args:
        guide: (H, W, 3) float32 guide image in [0, 1].
        radius: window radius, px.
        eps: regulariser (intensity²); larger smooths more across weak edges.
    """

    def __init__(self, guide: np.ndarray, radius: int, eps: float):
        I = np.asarray(guide, dtype=np.float32)
        if I.ndim != 3 or I.shape[-1] != 3:
            raise LiftDataError(f"guide must be (H, W, 3), got {I.shape}")
        self.I, self.r = I, radius
        self.mean_I = box_mean(I, radius)
        cov = np.empty(I.shape[:2] + (3, 3), np.float32)
        for i in range(3):
            for j in range(i, 3):
                cov_ij = box_mean(I[..., i] * I[..., j], radius) - self.mean_I[..., i] * self.mean_I[..., j]
                cov[..., i, j] = cov[..., j, i] = cov_ij
        cov += eps * np.eye(3, dtype=np.float32)
        self.inv = np.linalg.inv(cov.astype(np.float64)).astype(np.float32)  # (H, W, 3, 3)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """Filter (H, W) or (H, W, K) float32 inputs (each slice independently)."""
        squeeze = p.ndim == 2
        p = np.asarray(p, dtype=np.float32)[..., None] if squeeze else np.asarray(p, dtype=np.float32)
        r, I = self.r, self.I
        mean_p = box_mean(p, r)
        cov_Ip = np.stack([box_mean(I[..., c:c + 1] * p, r) - self.mean_I[..., c:c + 1] * mean_p for c in range(3)],
                          axis=2)                                     # (H, W, 3, K)
        a = np.einsum("hwij,hwjk->hwik", self.inv, cov_Ip)           # (H, W, 3, K)
        b = mean_p - np.einsum("hwi,hwik->hwk", self.mean_I, a)
        H, W, _, K = a.shape
        mean_a = box_mean(np.ascontiguousarray(a.reshape(H, W, 3 * K)), r).reshape(H, W, 3, K)
        q = np.einsum("hwi,hwik->hwk", I, mean_a) + box_mean(b, r)
        return q[..., 0] if squeeze else q


def estimate_noise_sigma(image: np.ndarray) -> float:
    """Robust σ of additive image noise (Immerkær's Laplacian-difference operator, median form).

    Args:
        image: (H, W, 3) or (H, W) float in [0, 1].

    Returns:
        σ in intensity units. The median makes texture count little (≈0 on noise-free renders).
    """
    import cv2

    g = np.asarray(image, dtype=np.float32)
    g = g.mean(axis=-1) if g.ndim == 3 else g
    N = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = cv2.filter2D(g, -1, N, borderType=cv2.BORDER_REFLECT)[1:-1, 1:-1]
    return float(1.4826 * np.median(np.abs(r)) / 6.0)


def candidate_disparities(disparity_range: tuple[float, float], step: float, max_candidates: int) -> np.ndarray:
    """Evenly spaced candidates covering the range (at least 3)."""
    lo, hi = disparity_range
    n = int(np.floor((hi - lo) / step)) + 1
    n = int(np.clip(n, 3, max_candidates))
    return np.linspace(lo, hi, n) if hi > lo else lo + step * (np.arange(3) - 1.0)


def _features(view: np.ndarray) -> np.ndarray:
    """(5, H, W) planar features: R, G, B and the x/y central-difference gradients of the grey image.

    Planar layout, because single-channel cv2 warps and arithmetic are several times faster than
    five-channel interleaved ones.
    """
    import cv2

    v = np.ascontiguousarray(view, dtype=np.float32)
    g = v.mean(axis=-1)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=1, borderType=cv2.BORDER_REFLECT) * 0.5
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=1, borderType=cv2.BORDER_REFLECT) * 0.5
    return np.stack([v[..., 0], v[..., 1], v[..., 2], gx, gy]).astype(np.float32)


def _selected_views(S: int, T: int, views: str, stride: int) -> list[tuple[int, int]]:
    sc, tc = S // 2, T // 2
    rows = sorted(set(range(sc % stride, S, stride)) | {sc})
    cols = sorted(set(range(tc % stride, T, stride)) | {tc})
    out = []
    for s in rows:
        for t in cols:
            if (s, t) == (sc, tc):
                continue
            if views == "cross" and s != sc and t != tc:
                continue
            out.append((s, t))
    return out


def _truncations(centre: np.ndarray, cfg: PlaneSweepConfig) -> tuple[float, float]:
    auto = None
    if cfg.color_truncation is None or cfg.gradient_truncation is None:
        auto = max(cfg.min_truncation, 3.0 * estimate_noise_sigma(centre))
    return (cfg.color_truncation if cfg.color_truncation is not None else auto,
            cfg.gradient_truncation if cfg.gradient_truncation is not None else auto)


def matching_cost_volume(images: np.ndarray, candidates: np.ndarray, cfg: PlaneSweepConfig) -> np.ndarray:
    """Raw (unaggregated) plane-sweep cost of every candidate.

    Args:
        images: (S, T, H, W, 3) float32 light field.
        candidates: (K,) disparities, px per view step.
        cfg: parameters (views, cost, occlusion rule).

    Returns:
        (H, W, K) float32 mean truncated cost (NaN-free; pixels no view sees get the maximum cost).
    """
    import cv2

    S, T, H, W = images.shape[:4]
    sc, tc = S // 2, T // 2
    ref = _features(images[sc, tc])
    views = _selected_views(S, T, cfg.views, cfg.view_stride)
    if not views:
        raise LiftDataError("the plane sweep needs at least one view besides the centre")
    feats = {v: _features(images[v]) for v in views}
    lam = cfg.gradient_weight
    tau_c, tau_g = _truncations(images[sc, tc], cfg)
    worst = (1 - lam) * tau_c + lam * tau_g
    # Half-grid membership: left, right, top, bottom of the centre (centre row/column views are in two).
    halves = np.array([[t < tc, t > tc, s < sc, s > sc] for s, t in views]) if cfg.occlusion == "halves" \
        else np.ones((len(views), 1), bool)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    volume = np.empty((H, W, len(candidates)), np.float32)
    for k, d in enumerate(candidates):
        acc = np.zeros((halves.shape[1], H, W), np.float32)
        cnt = np.zeros((halves.shape[1], H, W), np.float32)
        for i, (s, t) in enumerate(views):
            dx, dy = -(t - tc) * d, -(s - sc) * d
            M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
            f = feats[(s, t)]
            diff = [cv2.absdiff(cv2.warpAffine(f[c], M, (W, H), flags=flags, borderMode=cv2.BORDER_REPLICATE), ref[c])
                    for c in range(5)]
            colour = cv2.min(cv2.add(cv2.add(diff[0], diff[1]), diff[2]), 3.0 * tau_c)
            grad = cv2.min(cv2.add(diff[3], diff[4]), tau_g)
            cost = cv2.addWeighted(colour, (1 - lam) / 3.0, grad, lam, 0.0)
            # Only pixels whose sample lies inside the view count (a rectangle for a pure shift).
            x0, x1 = int(np.ceil(max(0.0, -dx))), int(np.floor(min(W - 1.0, W - 1 - dx))) + 1
            y0, y1 = int(np.ceil(max(0.0, -dy))), int(np.floor(min(H - 1.0, H - 1 - dy))) + 1
            if x1 <= x0 or y1 <= y0:
                continue
            for h in np.flatnonzero(halves[i]):
                acc[h, y0:y1, x0:x1] += cost[y0:y1, x0:x1]
                cnt[h, y0:y1, x0:x1] += 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            mean = np.where(cnt > 0, acc / np.maximum(cnt, 1e-9), np.inf)
        best = mean.min(axis=0)
        volume[..., k] = np.where(np.isfinite(best), best, worst)
    return volume


def winner_take_all(volume: np.ndarray, candidates: np.ndarray,
                    subpixel: str = "equiangular") -> tuple[np.ndarray, np.ndarray]:
    """Disparity and peak-ratio confidence from an aggregated (H, W, K) cost volume.

    Args:
        volume: (H, W, K) costs of the evenly spaced `candidates` (K,).
        subpixel: "equiangular" (fit a symmetric V through the minimum and its neighbours),
            "parabola", or "none".

    Returns:
        disparity (H, W) float32, confidence (H, W) float32 in [0, 1].
    """
    H, W, K = volume.shape
    k = np.argmin(volume, axis=-1)
    c0 = np.take_along_axis(volume, k[..., None], -1)[..., 0]
    d = candidates[k].astype(np.float64)
    if subpixel != "none" and K >= 3:
        km = np.clip(k - 1, 0, K - 1)
        kp = np.clip(k + 1, 0, K - 1)
        cm = np.take_along_axis(volume, km[..., None], -1)[..., 0]
        cp = np.take_along_axis(volume, kp[..., None], -1)[..., 0]
        inner = (k > 0) & (k < K - 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            if subpixel == "parabola":
                curv = cm - 2 * c0 + cp
                delta = np.where(inner & (curv > 1e-12), 0.5 * (cm - cp) / curv, 0.0)
            else:  # equiangular (V) fit: suits absolute-difference costs, which are V-shaped near the minimum
                rise = np.maximum(cm, cp) - c0
                delta = np.where(inner & (rise > 1e-12), 0.5 * (cm - cp) / rise, 0.0)
        step = (candidates[-1] - candidates[0]) / (K - 1)
        d = d + np.clip(delta, -0.5, 0.5) * step
    idx = np.arange(K)[None, None, :]
    far = np.abs(idx - k[..., None]) > 2
    c_second = np.where(far, volume, np.inf).min(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        conf = np.where(np.isfinite(c_second) & (c_second > 0), 1.0 - np.maximum(c0, 0) / c_second, 0.0)
    return d.astype(np.float32), np.clip(conf, 0.0, 1.0).astype(np.float32)


def plane_sweep_disparity(lf: LightField, config: PlaneSweepConfig | None = None) -> DisparityResult:
    """Dense centre-view disparity by a plane sweep over the subviews.

    Args:
        lf: the light field (ideal-rig geometry: views on a regular grid, docs/conventions.md).
        config: parameters.

    Returns:
        DisparityResult with a disparity at every pixel (image-space, px per view step) and the
        peak-ratio confidence; ``info`` holds the candidates and timing.
    """
    from .structure_tensor import _check_lightfield, estimate_disparity_range

    cfg = (config or PlaneSweepConfig()).validate()
    _check_lightfield(lf)
    t0 = time.perf_counter()
    rng = cfg.disparity_range if cfg.disparity_range is not None else estimate_disparity_range(lf)
    cands = candidate_disparities(rng, cfg.disparity_step, cfg.max_candidates)
    volume = matching_cost_volume(lf.images, cands, cfg)
    if cfg.aggregation == "guided":
        gf = GuidedFilter(lf.centre_view(), cfg.radius, cfg.eps)
        volume = np.concatenate([gf(volume[..., i:i + 16]) for i in range(0, volume.shape[-1], 16)], axis=-1)
    elif cfg.aggregation == "box":
        volume = box_mean(volume, cfg.radius)
    d, conf = winner_take_all(volume, cands, cfg.subpixel)
    info = {"method": "plane-sweep", "disparity_range": tuple(float(v) for v in rng), "candidates": cands.tolist(),
            "views": cfg.views, "view_stride": cfg.view_stride, "truncation": _truncations(lf.centre_view(), cfg),
            "seconds": time.perf_counter() - t0}
    return DisparityResult(d, conf, info)


def dense_disparity(lf: LightField, config: PlaneSweepConfig | None = None) -> DisparityResult:
    """The weight-free dense disparity map of the centre view (the default dense prior D_d).

    This is :func:`plane_sweep_disparity`; it needs nothing but the light field. Use it to shift masks
    across subviews: a centre pixel (x, y) lies at (x − (t − t_c)·d, y − (s − s_c)·d) in view (s, t).
    """
    return plane_sweep_disparity(lf, config)
