"""Sparse disparity D_s from the structure tensor of epipolar-plane images (paper §3.1).

The method is Bigün's structure tensor as used by Wanner & Goldluecke on light fields. In a
horizontal EPI E(t, x) (view row fixed, image row fixed) a centre-view point of disparity d traces
the line x(t) = x_c − (t − t_c)·d (docs/conventions.md), i.e. E(t, x) = f(x + (t − t_c)·d). Its
gradient therefore satisfies g_t = d·g_x. With the tensor

    J = G_σo ∗ [[g_x², g_x·g_t], [g_x·g_t, g_t²]],   g = ∇(G_σi ∗ E)   (Scharr derivatives),

the total-least-squares line direction is the eigenvector of J's smallest eigenvalue, which gives

    d = 2·J_xt / (J_xx − J_tt + sqrt((J_xx − J_tt)² + 4·J_xt²)),
    coherence = sqrt((J_xx − J_tt)² + 4·J_xt²) / (J_xx + J_tt)   ∈ [0, 1].

Positive d means the point moves left (and up) as the view moves right (and down): nearer points
of an unsheared rig have larger positive d, as in docs/conventions.md. Vertical EPIs E(s, y) are
handled the same way.

Large disparities. A finite-difference gradient across views is only meaningful when the EPI
lines are steep enough not to alias (|d| ≲ 1 px per view). So the light field is sheared
(refocused) at several offsets d₀: view (s, t) is resampled at (x − (t − t_c)·d₀, y − (s − s_c)·d₀),
which turns disparity d into the residual d − d₀. Each shear gives an estimate d₀ + r with its
coherence; per pixel we keep the shear whose residual |r| is inside the validity range and whose
coherence is highest (Diebold & Goldluecke's EPI refocusing).

Views. ``views="cross"`` uses only the centre view row and column (as the reference code, via
plenpy, does). ``views="all"`` also uses every other row and column of views: the tensor of view
row s is evaluated at the pixels of view (s, t_c), where a centre pixel (x, y) sits at
y − (s − s_c)·r, so each row's tensor is resampled there (r from the cross estimate of the same
shear) before the tensors of all rows are summed. Columns are treated alike.

Differences from the reference (lift6dof-paper-and-code.md §2.3): the sign is kept (the reference
takes |d|), nothing is clipped to whole-image statistics, there is no uint8 quantisation or NL-means
step, and the work is vectorised over whole view stacks instead of Python loops over EPIs.
Why: lift_nb/disparity/design.md#structure-tensor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from ..lightfield import LightField
from .result import DisparityResult

# Scharr's derivative is a central difference across the gradient direction and a [3, 10, 3]/16
# smoothing along it; both are written per unit step so gradients are "intensity per pixel/view".
_SCHARR_DIFF = np.array([-0.5, 0.0, 0.5])
_SCHARR_SMOOTH = np.array([3.0, 10.0, 3.0]) / 16.0


@dataclass
class StructureTensorConfig(ConfigNode):
    """Parameters of :func:`structure_tensor_disparity`.

    Attributes:
        inner_sigma: pre-smoothing σ of the EPI before differentiation (pixels and views); the
            reference uses 0.75.
        outer_sigma: σ of the window that averages the tensor (pixels and views); reference 2.0.
        views: "all" (every view row and column) or "cross" (centre row and column only, the
            reference's choice).
        disparity_range: (min, max) image-space disparity to cover, px per view step; None
            estimates it with :func:`estimate_disparity_range`.
        shear_step: spacing of the shear offsets d₀, px per view step.
        validity: largest residual |d − d₀| accepted from one shear, px per view step.
        min_energy: trace of the tensor (intensity² per px²) below which the EPI is treated as
            textureless and the confidence is 0.
        agreement_scale: τ (px per view step) of the agreement term of the fused confidence (see
            :func:`fuse_by_confidence`); None gives the plain coherence rule of the reference.
        channels: "rgb" (each colour channel separately, fused by confidence) or "gray".
        min_confidence: the threshold that turns the map into the sparse D_s.
    """

    inner_sigma: float = 0.75
    outer_sigma: float = 2.0
    views: str = "all"
    disparity_range: tuple[float, float] | None = None
    shear_step: float = 0.5
    validity: float = 0.5
    min_energy: float = 1e-6
    agreement_scale: float | None = 0.05
    channels: str = "rgb"
    min_confidence: float = 0.9

    def check(self) -> "StructureTensorConfig":
        if self.views not in ("all", "cross"):
            raise LiftDataError(f"StructureTensorConfig.views must be 'all' or 'cross', got {self.views!r}")
        if self.channels not in ("rgb", "gray"):
            raise LiftDataError(f"StructureTensorConfig.channels must be 'rgb' or 'gray', got {self.channels!r}")
        if not (self.inner_sigma > 0 and self.outer_sigma > 0):
            raise LiftDataError("StructureTensorConfig sigmas must be positive")
        if not (self.shear_step > 0 and self.validity > 0):
            raise LiftDataError("StructureTensorConfig.shear_step and .validity must be positive")
        if self.disparity_range is not None:
            lo, hi = self.disparity_range
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise LiftDataError("disparity_range must be finite (min, max) with min <= max, "
                                    f"got {self.disparity_range}")
        return self


# --- small pure helpers ---------------------------------------------------------------------------
def gaussian_kernel(sigma: float, truncate: float = 3.0) -> np.ndarray:
    """Normalised 1-D Gaussian taps, radius ceil(truncate·σ)."""
    radius = max(1, int(np.ceil(truncate * sigma)))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def angular_filter_matrix(n: int, taps: np.ndarray, boundary: str = "linear") -> np.ndarray:
    """(n, n) matrix M with (M @ v)[i] = Σ_j taps[j]·v[i + j − r] for a length-n angular axis.

    Angular axes are short (9 views), so filtering them is a small matrix product, and the boundary
    rule can be chosen freely:

    * "linear": the signal is continued by point reflection, v[−k] = 2·v[0] − v[k]. Along the
      angular axis of an EPI the intensity changes almost linearly (a slanted line), and this
      continuation keeps that slope; mirror padding would bias the end views' slopes towards 0
      (why, with the size of the bias: lift_nb/disparity/design.md#angular-boundary).
    * "renormalise": taps that fall outside are dropped and the rest rescaled to sum 1 (for
      averaging non-negative tensor entries).
    """
    taps = np.asarray(taps, dtype=np.float64)
    r = len(taps) // 2
    M = np.zeros((n, n))
    for i in range(n):
        for j, w in enumerate(taps):
            k = i + j - r
            if 0 <= k < n:
                M[i, k] += w
            elif boundary == "linear":
                edge = 0 if k < 0 else n - 1
                mirror = int(np.clip(2 * edge - k, 0, n - 1))
                M[i, edge] += 2 * w
                M[i, mirror] -= w
            elif boundary != "renormalise":
                raise ValueError(f"unknown boundary rule {boundary!r}")
        if boundary == "renormalise":
            M[i] /= M[i].sum()
    return M


def _spatial_filter(stack: np.ndarray, taps: np.ndarray, axis: int) -> np.ndarray:
    """Correlate (A, H, W, C) float32 along axis 1 (y) or 2 (x) with mirror boundaries (cv2, fast)."""
    import cv2

    k = np.asarray(taps, dtype=np.float32).reshape(-1, 1)
    one = np.ones((1, 1), np.float32)
    kx, ky = (k, one) if axis == 2 else (one, k)
    out = np.empty_like(stack)
    for a in range(stack.shape[0]):
        res = cv2.sepFilter2D(stack[a], cv2.CV_32F, kx, ky, borderType=cv2.BORDER_REFLECT)
        out[a] = res.reshape(stack.shape[1:])
    return out


def _angular_apply(M: np.ndarray, stack: np.ndarray) -> np.ndarray:
    """M (A', A) applied along axis 0 of an (A, ...) stack."""
    A = stack.shape[0]
    flat = stack.reshape(A, -1)
    return np.einsum("ij,jk->ik", M.astype(np.float32), flat).reshape((M.shape[0],) + stack.shape[1:])


def _angular_3tap(stack: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """Correlate axis 0 with 3 taps, continuing the ends linearly (v[−1] = 2·v[0] − v[1]); slice arithmetic."""
    a, b, c = (float(t) for t in taps)
    pad = np.concatenate([2 * stack[:1] - stack[1:2], stack, 2 * stack[-1:] - stack[-2:-1]], axis=0)
    return a * pad[:-2] + b * pad[1:-1] + c * pad[2:]


def epi_structure_tensor(epis: np.ndarray, spatial_axis: int, centre: int, inner_sigma: float = 0.75,
                         outer_sigma: float = 2.0, rows: np.ndarray | None = None) -> np.ndarray:
    """Structure tensor of a stack of EPIs, evaluated on chosen angular lines.

    The EPIs are smoothed by G_σi in both axes, differentiated with Scharr's kernels (central
    difference across, [3, 10, 3]/16 along), and the products averaged by G_σo. Along the short
    angular axis the ends are continued linearly (see :func:`angular_filter_matrix`) and the outer
    window is renormalised, so the first and last views do not bias the slope.

    Args:
        epis: (A, H, W, C) float32: A views along one angular axis (a view row or column of the light
            field); the EPIs are the (A, spatial) slices through it.
        spatial_axis: 2 when the views are a view row (horizontal EPIs, spatial axis x), 1 when they
            are a view column (vertical EPIs, spatial axis y).
        centre: index of the angular line on which the tensor is wanted when `rows` is None.
        inner_sigma, outer_sigma: Gaussian σ before differentiation and of the tensor window,
            in pixels along the spatial axis and views along the angular axis.
        rows: optional (R,) angular indices to evaluate (default [centre]).

    Returns:
        (R, H, W, C, 3) float32 tensor entries (J_ss, J_aa, J_sa) — s = spatial, a = angular — in
        intensity² per px² (per px·view, per view²).
    """
    epis = np.asarray(epis, dtype=np.float32)
    if epis.ndim != 4 or epis.shape[0] < 2:
        raise LiftDataError(f"EPI stack must be (A >= 2, H, W, C), got shape {epis.shape}")
    A = epis.shape[0]
    rows = np.array([centre]) if rows is None else np.asarray(rows)
    g = gaussian_kernel(inner_sigma)
    # One Gaussian pass in each axis is shared by both derivatives; the 3-tap Scharr parts follow.
    smoothed = _spatial_filter(_angular_apply(angular_filter_matrix(A, g), epis), g, spatial_axis)
    g_s = _angular_3tap(_spatial_filter(smoothed, _SCHARR_DIFF, spatial_axis), _SCHARR_SMOOTH)
    g_a = _spatial_filter(_angular_3tap(smoothed, _SCHARR_DIFF), _SCHARR_SMOOTH, spatial_axis)
    W_out = angular_filter_matrix(A, gaussian_kernel(outer_sigma), "renormalise")[rows]  # (R, A)
    J = np.stack([_angular_apply(W_out, g_s * g_s), _angular_apply(W_out, g_a * g_a),
                  _angular_apply(W_out, g_s * g_a)], axis=-1)  # (R, H, W, C, 3)
    og = gaussian_kernel(outer_sigma)
    R, H, Wd, C, _ = J.shape
    J = _spatial_filter(J.reshape(R, H, Wd, C * 3), og, spatial_axis).reshape(J.shape)
    return J


def tensor_orientation(J: np.ndarray, min_energy: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Slope and coherence from tensor entries.

    Args:
        J: (..., 3) entries (J_ss, J_aa, J_sa) of an EPI structure tensor.
        min_energy: J_ss + J_aa below this gives coherence 0 (textureless).

    Returns:
        slope (...) float32: d = g_a / g_s in px per view step (NaN where undefined), and
        coherence (...) float32 in [0, 1].
    """
    Jss, Jaa, Jsa = (J[..., i].astype(np.float64) for i in range(3))
    diff = Jss - Jaa
    root = np.sqrt(diff * diff + 4.0 * Jsa * Jsa)
    trace = Jss + Jaa
    denom = diff + root
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(denom > 1e-12 * np.maximum(trace, 1e-30), 2.0 * Jsa / denom, np.nan)
        coherence = np.where(trace > min_energy, root / trace, 0.0)
    coherence = np.where(np.isfinite(slope), np.clip(coherence, 0.0, 1.0), 0.0)
    return slope.astype(np.float32), coherence.astype(np.float32)


def fuse_by_confidence(estimates: np.ndarray, confidences: np.ndarray, axis: int = -1,
                       agreement_scale: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Confidence-weighted fusion of several estimates per pixel.

    d = Σ c²·d / Σ c² over the estimates (weights c²); the fused confidence is the reference
    code's sqrt(mean c²), multiplied by exp(−σ_w² / (2·τ²)) when τ = agreement_scale is given,
    where σ_w² = Σ c²·(d_i − d)² / Σ c² is the weighted spread of the estimates (it lowers the
    confidence at occlusion boundaries; why and the measured gain:
    lift_nb/disparity/design.md#agreement-weighted-confidence).

    Args:
        estimates, confidences: arrays with the K estimates along `axis`.
        agreement_scale: τ in px per view step, or None for the plain rule.

    Returns:
        (fused estimate with NaN where no weight, fused confidence in [0, 1]).
    """
    finite = np.isfinite(estimates)
    c = np.where(finite, confidences, 0.0).astype(np.float64)
    d = np.where(finite, estimates, 0.0).astype(np.float64)
    w = c * c
    wsum = w.sum(axis=axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        fused = np.where(wsum > 0, (w * d).sum(axis=axis) / wsum, np.nan)
        conf = np.sqrt(w.mean(axis=axis))
        if agreement_scale:
            spread2 = (w * (d - np.expand_dims(np.nan_to_num(fused), axis)) ** 2).sum(axis=axis)
            spread2 = np.where(wsum > 0, spread2 / wsum, 0.0)
            conf = conf * np.exp(-spread2 / (2.0 * agreement_scale ** 2))
    return fused.astype(np.float32), conf.astype(np.float32)


def shear_views(images: np.ndarray, d0: float) -> np.ndarray:
    """Refocus: resample view (s, t) at (x − (t − t_c)·d0, y − (s − s_c)·d0).

    A centre point of disparity d then moves by −(d − d0) px per view step. Integer shifts are
    exact copies; fractional ones use bicubic interpolation (less blur than bilinear, which would
    smooth views unequally). Borders replicate; callers mask them out.

    Args:
        images: (S, T, H, W, C) float32.
        d0: shear offset, px per view step.

    Returns:
        (S, T, H, W, C) float32.
    """
    import cv2

    S, T, H, W = images.shape[:4]
    if d0 == 0:
        return images
    out = np.empty_like(images)
    sc, tc = S // 2, T // 2
    for s in range(S):
        for t in range(T):
            dx, dy = -(t - tc) * d0, -(s - sc) * d0
            M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
            interp = cv2.INTER_NEAREST if (float(dx).is_integer() and float(dy).is_integer()) else cv2.INTER_CUBIC
            res = cv2.warpAffine(images[s, t], M, (W, H), flags=interp | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_REPLICATE)
            out[s, t] = res.reshape(images.shape[2:])
    return out


def _sample_along(J: np.ndarray, offset: np.ndarray, axis: int) -> np.ndarray:
    """Linear resampling of (H, W, K) maps at y + offset (axis 0) or x + offset (axis 1), clamped."""
    H, W = J.shape[:2]
    n = H if axis == 0 else W
    base = np.arange(n, dtype=np.float32)[:, None] if axis == 0 else np.arange(n, dtype=np.float32)[None, :]
    pos = np.clip(base + offset, 0, n - 1)
    i0 = np.floor(pos).astype(np.int64)
    i1 = np.minimum(i0 + 1, n - 1)
    f = (pos - i0)[..., None].astype(np.float32)
    if axis == 0:
        cols = np.arange(W)[None, :]
        return J[i0, cols] * (1 - f) + J[i1, cols] * f
    rows = np.arange(H)[:, None]
    return J[rows, i0] * (1 - f) + J[rows, i1] * f


def single_shear_estimate(images: np.ndarray, d0: float, cfg: StructureTensorConfig) -> dict:
    """Structure-tensor estimate of one shear.

    Args:
        images: (S, T, H, W, C) float32 light field (C = 3 or 1).
        d0: shear offset, px per view step.
        cfg: parameters.

    Returns:
        dict with "disparity" (H, W) = d0 + residual, "confidence" (H, W), "residual" (H, W),
        and per-direction maps "h", "v": (disparity, confidence) of the horizontal and vertical EPIs.
    """
    S, T, H, W, C = images.shape
    sc, tc = S // 2, T // 2
    L = shear_views(images, d0)
    si, so = cfg.inner_sigma, cfg.outer_sigma
    if cfg.views == "cross":
        Jh = epi_structure_tensor(L[sc], 2, tc, si, so)[0]       # (H, W, C, 3)
        Jv = epi_structure_tensor(L[:, tc], 1, sc, si, so)[0]
    else:
        # Row s's horizontal tensor lives at view (s, t_c); column t's vertical one at view (s_c, t).
        Jh_rows = np.stack([epi_structure_tensor(L[s], 2, tc, si, so)[0] for s in range(S)])  # (S, H, W, C, 3)
        Jv_cols = np.stack([epi_structure_tensor(L[:, t], 1, sc, si, so)[0] for t in range(T)])
        r0 = _fused_estimate(Jh_rows[sc], Jv_cols[tc], cfg.min_energy, None)[0]
        r0 = np.where(np.isfinite(r0), np.clip(r0, -cfg.validity * 2, cfg.validity * 2), 0.0).astype(np.float32)
        Jh = np.zeros_like(Jh_rows[0])
        Jv = np.zeros_like(Jv_cols[0])
        K = C * 3
        for s in range(S):
            Js = Jh_rows[s].reshape(H, W, K)
            Jh += (Js if s == sc else _sample_along(Js, -(s - sc) * r0, axis=0)).reshape(Jh.shape)
        for t in range(T):
            Jt = Jv_cols[t].reshape(H, W, K)
            Jv += (Jt if t == tc else _sample_along(Jt, -(t - tc) * r0, axis=1)).reshape(Jv.shape)
        Jh /= S
        Jv /= T
    residual, conf, (dh, ch), (dv, cv_) = _fused_estimate(Jh, Jv, cfg.min_energy, cfg.agreement_scale,
                                                          return_parts=True)
    # Replicated borders make straight (zero-residual) EPI lines: no estimate where any view sampled outside.
    margin_x = int(np.ceil(abs(d0) * max(tc, T - 1 - tc))) + 1 if d0 else 0
    margin_y = int(np.ceil(abs(d0) * max(sc, S - 1 - sc))) + 1 if d0 else 0
    inside = np.zeros((H, W), bool)
    if H > 2 * margin_y and W > 2 * margin_x:
        inside[margin_y:H - margin_y, margin_x:W - margin_x] = True
    conf = np.where(inside, conf, 0.0)
    return {"disparity": (d0 + residual).astype(np.float32), "confidence": conf.astype(np.float32),
            "residual": residual, "h": (d0 + dh, np.where(inside, ch, 0.0)),
            "v": (d0 + dv, np.where(inside, cv_, 0.0))}


def _fused_estimate(Jh: np.ndarray, Jv: np.ndarray, min_energy: float, agreement_scale: float | None,
                    return_parts: bool = False):
    """Fuse channels and both EPI directions by confidence. Jh, Jv: (H, W, C, 3)."""
    dh, ch = tensor_orientation(Jh, min_energy)   # (H, W, C)
    dv, cv_ = tensor_orientation(Jv, min_energy)
    est = np.concatenate([dh, dv], axis=-1)
    con = np.concatenate([ch, cv_], axis=-1)
    d, c = fuse_by_confidence(est, con, -1, agreement_scale)
    if not return_parts:
        return d, c
    return d, c, fuse_by_confidence(dh, ch, -1, agreement_scale), fuse_by_confidence(dv, cv_, -1, agreement_scale)


def _as_channels(images: np.ndarray, channels: str) -> np.ndarray:
    images = np.asarray(images, dtype=np.float32)
    if channels == "gray":
        return images.mean(axis=-1, keepdims=True)
    return images


def shear_offsets(disparity_range: tuple[float, float], step: float) -> np.ndarray:
    """Shear offsets d₀ covering [min, max] with spacing `step`, on a grid through 0."""
    lo, hi = disparity_range
    k0, k1 = int(np.floor(lo / step + 0.5)), int(np.ceil(hi / step - 0.5))
    return np.arange(k0, max(k0, k1) + 1) * step


def structure_tensor_maps(images: np.ndarray, cfg: StructureTensorConfig, offsets: np.ndarray) -> dict:
    """Multi-shear structure-tensor disparity of a view array (the array-level core).

    Args:
        images: (S, T, H, W, 3) float32 light field.
        cfg: parameters.
        offsets: (K,) shear offsets d₀, px per view step.

    Returns:
        dict with "disparity", "confidence" (H, W) float32, "shear_index" (H, W) int (which offset won),
        and the horizontal/vertical maps "h_disparity", "h_confidence", "v_disparity", "v_confidence".
    """
    imgs = _as_channels(images, cfg.channels)
    offsets = np.asarray(offsets, dtype=np.float64)
    names = ("disparity", "confidence", "h_disparity", "h_confidence", "v_disparity", "v_confidence")
    stack = {n: [] for n in names}
    for d0 in offsets:
        est = single_shear_estimate(imgs, float(d0), cfg)
        ok = np.isfinite(est["residual"]) & (np.abs(est["residual"]) <= cfg.validity)
        stack["disparity"].append(est["disparity"])
        stack["confidence"].append(np.where(ok, est["confidence"], 0.0))
        for name in ("h", "v"):
            stack[f"{name}_disparity"].append(est[name][0])
            stack[f"{name}_confidence"].append(np.where(ok, est[name][1], 0.0))
    stack = {n: np.stack(v).astype(np.float32) for n, v in stack.items()}  # (K, H, W)
    conf = stack["confidence"]
    disp = np.where(np.isfinite(stack["disparity"]), stack["disparity"], offsets[:, None, None])
    # The most coherent shear gives a reference; the estimate is then taken from the shear nearest
    # to it (smallest residual), since accuracy falls with |residual| (less aliasing, less interpolation).
    ref = np.argmax(conf, axis=0)
    d_ref = np.take_along_axis(disp, ref[None], 0)[0]
    near = np.argmin(np.abs(offsets[:, None, None] - d_ref[None]), axis=0)
    d_near = np.take_along_axis(disp, near[None], 0)[0]
    c_near = np.take_along_axis(conf, near[None], 0)[0]
    use_near = (c_near > 0) & (np.abs(d_near - d_ref) <= 0.5 * cfg.validity)
    index = np.where(use_near, near, ref).astype(np.int32)
    out = {n: np.take_along_axis(v, index[None], 0)[0] for n, v in stack.items()}
    lo, hi = offsets.min() - cfg.validity, offsets.max() + cfg.validity
    out["disparity"] = np.clip(np.where(np.isfinite(out["disparity"]), out["disparity"], d_ref), lo, hi)
    for name in ("h", "v"):
        out[f"{name}_disparity"] = np.clip(np.nan_to_num(out[f"{name}_disparity"], nan=0.0), lo, hi)
    out["confidence"] = np.clip(out["confidence"], 0.0, 1.0)
    out["shear_index"] = index
    return out


def estimate_disparity_range(lf: LightField, min_side: int = 48, max_abs: float = 12.0) -> tuple[float, float]:
    """A quick (min, max) of the image-space disparity of a light field, px per view step.

    The views are shrunk by a factor k ≤ 4 (so disparities shrink by k; the shorter side stays
    >= min_side), the structure tensor runs on the grey centre cross there with integer shears
    covering ±max_abs px at full resolution, and the 1st/99th percentiles of the confident
    estimates, scaled back by k and padded by k/4 px, give the range.

    Raises:
        LiftDataError: when the light field has no confident texture at all.
    """
    import cv2

    H, W = lf.H, lf.W
    k = 1
    while min(H, W) // (2 * k) >= min_side and k < 4:
        k *= 2
    gray = lf.images.mean(axis=-1)
    if k > 1:
        small = np.stack([cv2.resize(v, (W // k, H // k), interpolation=cv2.INTER_AREA)
                          for v in gray.reshape(-1, H, W)])
        small = small.reshape(lf.S, lf.T, H // k, W // k)
    else:
        small = gray
    cfg = StructureTensorConfig(views="cross", channels="gray", validity=0.5, shear_step=1.0)
    reach = max(1, int(np.ceil(max_abs / k)))
    offsets = np.arange(-reach, reach + 1, dtype=np.float64)
    maps = structure_tensor_maps(small[..., None], cfg, offsets)
    conf, d = maps["confidence"], maps["disparity"]
    keep = conf >= 0.9
    if keep.sum() < max(10, 0.001 * conf.size):
        keep = conf >= np.quantile(conf, 0.8)
        keep &= conf > 0.3
    if keep.sum() < 10:
        raise LiftDataError("no textured region in the light field: cannot estimate its disparity range "
                            "(flat or empty views?)")
    lo, hi = np.percentile(d[keep], [1, 99]) * k
    pad = 0.25 * k
    return float(lo - pad), float(hi + pad)


def _check_lightfield(lf: LightField) -> None:
    if not isinstance(lf, LightField):
        raise LiftDataError(f"expected a LightField, got {type(lf).__name__}")
    if lf.S < 3 or lf.T < 3:
        raise LiftDataError(f"structure-tensor disparity needs at least 3x3 views, got {lf.S}x{lf.T}")
    if lf.H < 8 or lf.W < 8:
        raise LiftDataError(f"views of {lf.W}x{lf.H} px are too small for disparity estimation")
    if not np.all(np.isfinite(lf.images)):
        raise LiftDataError("light-field images contain NaN or infinite values")


def structure_tensor_disparity(lf: LightField, config: StructureTensorConfig | None = None) -> DisparityResult:
    """Sparse-ready centre-view disparity with coherence confidence (D_s before thresholding).

    Args:
        lf: the light field (any S×T ≥ 3×3 grid; ideal-rig geometry, see docs/conventions.md).
        config: parameters (defaults: σ 0.75 / 2.0, all views, range estimated, shears every 0.5 px).

    Returns:
        DisparityResult with disparity (H, W) in px per view step (image space: for HCI's sheared
        rig it is d_hci, directly comparable with gt_disp_lowres.pfm), confidence = coherence of the
        winning shear (0 where textureless, at borders the shear pushed outside, or where no shear's
        residual was valid). ``info`` holds the offsets, the range, the per-direction maps and timing.
        ``result.thresholded(config.min_confidence)`` is the sparse D_s.
    """
    cfg = (config or StructureTensorConfig()).validate()
    _check_lightfield(lf)
    t0 = time.perf_counter()
    rng = cfg.disparity_range if cfg.disparity_range is not None else estimate_disparity_range(lf)
    offsets = shear_offsets(rng, cfg.shear_step)
    maps = structure_tensor_maps(lf.images, cfg, offsets)
    info = {"method": "structure-tensor", "views": cfg.views, "disparity_range": tuple(float(v) for v in rng),
            "shear_offsets": offsets.tolist(), "shear_index": maps["shear_index"],
            "horizontal": DisparityResult(maps["h_disparity"], maps["h_confidence"]),
            "vertical": DisparityResult(maps["v_disparity"], maps["v_confidence"]),
            "min_confidence": cfg.min_confidence, "seconds": time.perf_counter() - t0}
    return DisparityResult(maps["disparity"], maps["confidence"], info)
