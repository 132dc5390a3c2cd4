"""Dense, weight-free disparity D_d: a plane sweep over all subviews.

For each candidate disparity d_k every view (s, t) is resampled at (x, y) + d_k·(dy, dx)[s, t], where
(dy, dx) = (−(s − s_c)·r, −(t − t_c)) is the displacement of a unit-disparity point
(`LightField.disparity_shifts`, r = `vertical_step_ratio`, 1 for a square rig; docs/conventions.md),
and compared with the centre view by a truncated colour + gradient difference

    c(x, y, view, k) = (1 − λ)·min(|ΔI|, τ_c) + λ·min(|Δ∂I|, τ_g).

Occlusions: a point hidden in some views is usually visible in a half of the grid (left, right,
top or bottom of the centre), so the per-pixel cost is the smallest of the four half-grid means
("halves"); "none" averages all views. The cost slices are then aggregated by a colour guided filter
(He et al.) guided by the centre view, which smooths inside regions but not across colour edges.
Winner-take-all picks the disparity, an equiangular (V-shaped) fit through the three costs around
the minimum refines it below the sampling step, and the confidence is 1 − c_min / c_second (c_second:
the best cost outside ±2 samples of the winner), the peak-ratio measure.

Cost: S·T·K bilinear samples per pixel (views × candidates), done by one compiled kernel that keeps
the rows one view needs for all candidates in cache (lift_nb/disparity/_kernels.py); the guided
filter and the winner-take-all are compiled too. Why the defaults (view stride, sub-pixel fit,
truncation) and the times: lift_nb/disparity/design.md#plane-sweep and #speed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode, check_range_pair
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

    SIGNED = ("disparity_range",)  # disparities have a sign (near or far of the focal plane)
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

    def check(self) -> PlaneSweepConfig:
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
        check_range_pair("disparity_range", self.disparity_range)
        return self


# --- pure helpers -----------------------------------------------------------------------------------
def box_mean(x: np.ndarray, radius: int, out: np.ndarray | None = None) -> np.ndarray:
    """Mean over a (2r + 1)² window (mirror borders, OpenCV's BORDER_REFLECT) of (H, W) or (H, W, C)
    float32: compiled running sums in float64 (equal to cv2.boxFilter), so many channels (cost-volume
    slices) cost no more per value than one. `out`: optional contiguous result buffer."""
    if radius == 0:
        if out is None:
            return x
        out.reshape(np.shape(x))[...] = x
        return out
    x = np.ascontiguousarray(x, dtype=np.float32)
    x3 = x[..., None] if x.ndim == 2 else x
    out = np.empty_like(x3) if out is None else out.reshape(x3.shape)
    k = _kernels()
    k.parallel(k.box_mean_rows, x3.shape[0], x3, int(radius), out)
    return out.reshape(x.shape)


def _kernels():
    from . import _kernels

    return _kernels


class GuidedFilter:
    """Colour guided filter (He, Sun & Tang 2013) with the guide's statistics computed once.

    The box means (:func:`box_mean`) and the per-pixel 3×3 algebra (the inverse covariance, the
    linear coefficients a, b and the output I·mean(a) + mean(b)) run in compiled kernels, in the
    float32 arithmetic of the plain numpy formulation (tests/disparity: against a brute-force filter).

    Args:
        guide: (H, W, 3) float32 guide image in [0, 1].
        radius: window radius, px.
        eps: regulariser (intensity²); larger smooths more across weak edges.
    """

    def __init__(self, guide: np.ndarray, radius: int, eps: float):
        I = np.ascontiguousarray(guide, dtype=np.float32)
        if I.ndim != 3 or I.shape[-1] != 3:
            raise LiftDataError(f"guide must be (H, W, 3), got {I.shape}")
        self.I, self.r = I, radius
        self._work = None  # (X, box) work arrays of the last K
        self.mean_I = np.ascontiguousarray(box_mean(I, radius))
        cov = np.empty(I.shape[:2] + (3, 3), np.float32)
        for i in range(3):
            for j in range(i, 3):
                cov_ij = box_mean(I[..., i] * I[..., j], radius) - self.mean_I[..., i] * self.mean_I[..., j]
                cov[..., i, j] = cov[..., j, i] = cov_ij
        cov += eps * np.eye(3, dtype=np.float32)
        self.inv = np.empty_like(cov)  # (H, W, 3, 3)
        k = _kernels()
        k.parallel(k.inverse_3x3, I.shape[0], cov.astype(np.float64), self.inv)

    def __call__(self, p: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Filter (H, W) or (H, W, K) float32 inputs (each slice independently).

        `out` (same shape as p; may be p itself, e.g. slices of a cost volume filtered in place)
        receives the result. Two (H, W, 4, K) work arrays are kept for the next call of the same K.
        """
        squeeze = p.ndim == 2
        p = np.asarray(p, dtype=np.float32)
        p3 = p[..., None] if squeeze else p
        H, W, K = p3.shape
        if out is None:
            out = np.empty(p.shape, np.float32)
        q = out[..., None] if squeeze else out
        k = _kernels()
        if self._work is None or self._work[0].shape != (H, W, 4, K):
            self._work = (np.empty((H, W, 4, K), np.float32), np.empty((H, W, 4, K), np.float32))
        X, box = self._work
        k.parallel(k.guided_products, H, p3, self.I, X)               # p, I_0·p, I_1·p, I_2·p
        box_mean(X.reshape(H, W, 4 * K), self.r, box)
        k.parallel(k.guided_coefficients, H, box, self.inv, self.mean_I, X)   # a_0, a_1, a_2, b (into X)
        box_mean(X.reshape(H, W, 4 * K), self.r, box)
        k.parallel(k.guided_output, H, box, self.I, q)
        return out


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


def _features(view: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(5, H, W) planar features: R, G, B and the x/y central-difference gradients of the grey image.

    Planar layout: the sweep kernel reads one feature row at a time with stride-1 loops. `out`: an
    optional (5, ≥ H, ≥ W) array whose top-left (5, H, W) block receives the features.
    """
    import cv2

    v = np.ascontiguousarray(view, dtype=np.float32)
    H, W = v.shape[:2]
    out = np.empty((5, H, W), np.float32) if out is None else out
    g = v.mean(axis=-1)
    for c in range(3):
        out[c, :H, :W] = v[..., c]
    out[3, :H, :W] = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=1, borderType=cv2.BORDER_REFLECT) * 0.5
    out[4, :H, :W] = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=1, borderType=cv2.BORDER_REFLECT) * 0.5
    return out


def _selected_views(S: int, T: int, views: str, stride: int) -> list[tuple[int, int]]:
    """The views the sweep compares with the centre: every stride-th row and column through the
    centre (all of them, or the centre's row and column for "cross"). A stride that leaves only the
    centre (a 3×3 light field at stride 2) falls back to stride 1 rather than failing."""
    sc, tc = S // 2, T // 2
    if stride > 1 and all(k // 2 < stride and (k - 1) - k // 2 < stride for k in (S, T)):
        stride = 1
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


def unit_disparity_shifts(S: int, T: int, vertical_step_ratio: float = 1.0) -> np.ndarray:
    """(S, T, 2) (dy, dx) displacement of a unit-disparity centre point in view (s, t) of an ideal
    S×T rig: (−(s − s_c)·ratio, −(t − t_c)), as :meth:`LightField.disparity_shifts`."""
    sc, tc = S // 2, T // 2
    s, t = np.meshgrid(np.arange(S) - sc, np.arange(T) - tc, indexing="ij")
    return np.stack([-s * float(vertical_step_ratio), -t.astype(np.float64)], axis=-1)


def _padded_features(view: np.ndarray, out: np.ndarray) -> np.ndarray:
    """:func:`_features` into out (5, H + 1, W + 1), with one replicated row and column (read with
    weight 0 only)."""
    H, W = view.shape[:2]
    _features(view, out)
    out[:, :H, W] = out[:, :H, W - 1]
    out[:, H, :] = out[:, H - 1, :]
    return out


def matching_cost_volume(images: np.ndarray, candidates: np.ndarray, cfg: PlaneSweepConfig,
                         disparity_shifts: np.ndarray | None = None, box: tuple | None = None) -> np.ndarray:
    """Raw (unaggregated) plane-sweep cost of every candidate.

    View (s, t) is sampled (bilinear, like cv2.warpAffine) at (y, x) + d·disparity_shifts[s, t] for
    candidate d, and only where that sample lies inside the view. One compiled pass per image row
    computes every candidate plane and view from cached rows (lift_nb/disparity/design.md#speed).

    Args:
        images: (S, T, H, W, 3) float32 light field.
        candidates: (K,) disparities, px per view (column) step.
        cfg: parameters (views, cost, occlusion rule).
        disparity_shifts: (S, T, 2) (dy, dx) pixel displacement of a unit-disparity point in each view
            (:meth:`LightField.disparity_shifts`); None: a square rig, (−(s − s_c), −(t − t_c)).
        box: (x0, y0, w, h) centre-view pixels the costs are wanted at, or None for all. The views
            are sampled over their whole extent either way, so a pixel's cost is the same with and
            without a box; only the pixels outside it are not computed.

    Returns:
        (H, W, K) float32 mean truncated cost, (h, w, K) with a box (NaN-free; pixels no view sees
        get the maximum cost).
    """
    S, T, H, W = images.shape[:4]
    x0, y0, w, h = _checked_box(box, W, H)
    sc, tc = S // 2, T // 2
    unit = unit_disparity_shifts(S, T) if disparity_shifts is None else np.asarray(disparity_shifts, np.float64)
    if unit.shape != (S, T, 2):
        raise LiftDataError(f"disparity_shifts must have shape ({S}, {T}, 2), got {unit.shape}")
    views = _selected_views(S, T, cfg.views, cfg.view_stride)
    if not views:
        raise LiftDataError("the plane sweep needs at least one view besides the centre")
    ref = _features(images[sc, tc])
    feats = np.empty((len(views), 5, H + 1, W + 1), np.float32)
    for i, v in enumerate(views):
        _padded_features(images[v], feats[i])
    lam = cfg.gradient_weight
    tau_c, tau_g = _truncations(images[sc, tc], cfg)
    worst = (1 - lam) * tau_c + lam * tau_g
    # Half-grid membership: left, right, top, bottom of the centre (centre row/column views are in one,
    # the others in two).
    halves = np.array([[t < tc, t > tc, s < sc, s > sc] for s, t in views]) if cfg.occlusion == "halves" \
        else np.ones((len(views), 1), bool)
    cand = np.asarray(candidates, np.float64)
    shifts = np.stack([[d * unit[v] for v in views] for d in cand]) if len(cand) else np.zeros((0, len(views), 2))
    volume = np.empty((h, w, len(cand)), np.float32)
    k = _kernels()
    k.parallel(k.sweep_cost_rows, h, feats, ref, np.ascontiguousarray(shifts), np.ascontiguousarray(halves),
               float(tau_c), float(tau_g), float(lam), float(worst), int(y0), int(x0), int(x0 + w), volume)
    return volume


def _checked_box(box, W: int, H: int) -> tuple[int, int, int, int]:
    """(x0, y0, w, h) of a box inside a W × H image (the whole image for None)."""
    if box is None:
        return 0, 0, W, H
    x0, y0, w, h = (int(v) for v in box)
    if w <= 0 or h <= 0 or x0 < 0 or y0 < 0 or x0 + w > W or y0 + h > H:
        raise LiftDataError(f"plane-sweep box (x0, y0, w, h) = {tuple(box)} does not fit in {W}x{H} views")
    return x0, y0, w, h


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
    volume = np.ascontiguousarray(volume, dtype=np.float32)
    H, W = volume.shape[:2]
    d = np.empty((H, W), np.float32)
    conf = np.empty((H, W), np.float32)
    k = _kernels()
    k.parallel(k.winner_take_all_rows, H, volume, np.asarray(candidates, np.float64),
               {"none": 0, "parabola": 2}.get(subpixel, 1), d, conf)
    return d, conf


def plane_sweep_disparity(lf: LightField, config: PlaneSweepConfig | None = None,
                          box: tuple | None = None) -> DisparityResult:
    """Dense centre-view disparity by a plane sweep over the subviews.

    Args:
        lf: the light field (ideal-rig geometry: views on a regular S×T grid, any counts, rows and columns
            spaced apart independently; `lf.disparity_shifts()` gives each view's shift, docs/conventions.md).
            With `disparity_range` given a single view row or column works too.
        config: parameters.
        box: (x0, y0, w, h): estimate only there (NaN disparity, 0 confidence elsewhere). Inside,
            the result is that of the whole image, except within the aggregation's reach
            (2·radius px) of the box's edges, which the filter sees as image borders: make the box
            that much larger than the pixels you read (:func:`sweep_box`).

    Returns:
        DisparityResult with a disparity at every pixel (image-space, px per view step) and the
        peak-ratio confidence; ``info`` holds the candidates and timing (and the box).
    """
    from .structure_tensor import _check_lightfield, estimate_disparity_range

    cfg = (config or PlaneSweepConfig()).validate()
    _check_lightfield(lf, min_views=(1, 1) if cfg.disparity_range is not None else (3, 3))
    t0 = time.perf_counter()
    rng = cfg.disparity_range if cfg.disparity_range is not None else estimate_disparity_range(lf)
    cands = candidate_disparities(rng, cfg.disparity_step, cfg.max_candidates)
    x0, y0, w, h = _checked_box(box, lf.W, lf.H)
    volume = matching_cost_volume(lf.images, cands, cfg, lf.disparity_shifts(), (x0, y0, w, h))
    if cfg.aggregation == "guided":
        gf = GuidedFilter(lf.centre_view()[y0:y0 + h, x0:x0 + w], cfg.radius, cfg.eps)
        for i in range(0, volume.shape[-1], 8):   # in place, eight slices at a time
            gf(volume[..., i:i + 8], out=volume[..., i:i + 8])
    elif cfg.aggregation == "box":
        volume = box_mean(volume, cfg.radius)
    d, conf = winner_take_all(volume, cands, cfg.subpixel)
    if (w, h) != (lf.W, lf.H):
        d_box, c_box = d, conf
        d, conf = np.full((lf.H, lf.W), np.nan, np.float32), np.zeros((lf.H, lf.W), np.float32)
        d[y0:y0 + h, x0:x0 + w], conf[y0:y0 + h, x0:x0 + w] = d_box, c_box
    info = {"method": "plane-sweep", "disparity_range": tuple(float(v) for v in rng), "candidates": cands.tolist(),
            "views": cfg.views, "view_stride": cfg.view_stride, "truncation": _truncations(lf.centre_view(), cfg),
            "box": (x0, y0, w, h), "seconds": time.perf_counter() - t0}
    return DisparityResult(d, conf, info)


def sweep_box(pixels: np.ndarray, config: PlaneSweepConfig) -> tuple[int, int, int, int]:
    """The smallest box (x0, y0, w, h) whose plane sweep equals the whole image's at `pixels`
    ((H, W) bool): their bounding box grown by the aggregation's reach, clipped to the image."""
    ys, xs = np.nonzero(pixels)
    if ys.size == 0:
        raise LiftDataError("sweep_box needs at least one pixel")
    H, W = pixels.shape
    reach = 0 if config.aggregation == "none" else 2 * config.radius + 1
    x0, y0 = max(0, int(xs.min()) - reach), max(0, int(ys.min()) - reach)
    x1, y1 = min(W, int(xs.max()) + 1 + reach), min(H, int(ys.max()) + 1 + reach)
    return x0, y0, x1 - x0, y1 - y0


def dense_disparity(lf: LightField, config: PlaneSweepConfig | None = None,
                    box: tuple | None = None) -> DisparityResult:
    """The weight-free dense disparity map of the centre view (the default dense prior D_d).

    This is :func:`plane_sweep_disparity`; it needs nothing but the light field. Use it to shift masks
    across subviews: a centre pixel (x, y) lies at (x, y) + d·lf.disparity_shifts()[s, t] in view (s, t),
    i.e. (x − (t − t_c)·d, y − (s − s_c)·d·lf.vertical_step_ratio).
    """
    return plane_sweep_disparity(lf, config, box)
