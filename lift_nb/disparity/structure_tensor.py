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
handled the same way; on a rig whose rows are spaced differently from its columns (or with
f_y ≠ f_x) a point moves d·r px per view row, r = `LightField.vertical_step_ratio`, so the
vertical slope is divided by r. Any S×T grid of at least 3×3 views works (even counts: the centre
is the view at S // 2, T // 2).

Large disparities. A finite-difference gradient across views is only meaningful when the EPI
lines are steep enough not to alias (|d| ≲ 1 px per view). So the light field is sheared
(refocused) at several offsets d₀: view (s, t) is resampled at (x − (t − t_c)·d₀, y − (s − s_c)·d₀·r),
which turns disparity d into the residual d − d₀. Each shear gives an estimate d₀ + r with its
coherence; per pixel we keep the shear whose residual |r| is inside the validity range and whose
coherence is highest (Diebold & Goldluecke's EPI refocusing).

Views. ``views="cross"`` uses only the centre view row and column (as the reference code, via
plenpy, does). ``views="all"`` also uses every other row and column of views: the tensor of view
row s is evaluated at the pixels of view (s, t_c), where a centre pixel (x, y) sits at
y − (s − s_c)·r·ρ (ρ the residual from the cross estimate of the same shear), so each row's tensor
is resampled there before the tensors of all rows are summed. Columns are treated alike.

Speed. The work per shear (shear, both Gaussians, Scharr gradients, products, outer window) runs in
one compiled kernel per EPI line (lift_nb/disparity/_kernels.py); the numpy/OpenCV functions below
(:func:`shear_views`, :func:`epi_structure_tensor`, :func:`tensor_orientation`,
:func:`fuse_by_confidence`) are the readable reference that tests/disparity/test_disparity_fast_paths.py
compares it with (equal to float32 rounding).

Differences from the reference (lift6dof-paper-and-code.md §2.3): the sign is kept (the reference
takes |d|), nothing is clipped to whole-image statistics, there is no uint8 quantisation or NL-means
step, and the work is compiled over whole view stacks instead of Python loops over EPIs.
Why: lift_nb/disparity/design.md#structure-tensor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode, check_range_pair
from ..errors import LiftDataError, ObjectNotVisible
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
    SIGNED = ("disparity_range",)  # disparities have a sign (near or far of the focal plane)
    disparity_range: tuple[float, float] | None = None
    shear_step: float = 0.5
    validity: float = 0.5
    min_energy: float = 1e-6
    agreement_scale: float | None = 0.05
    channels: str = "rgb"
    min_confidence: float = 0.9

    def check(self) -> StructureTensorConfig:
        if self.views not in ("all", "cross"):
            raise LiftDataError(f"StructureTensorConfig.views must be 'all' or 'cross', got {self.views!r}")
        if self.channels not in ("rgb", "gray"):
            raise LiftDataError(f"StructureTensorConfig.channels must be 'rgb' or 'gray', got {self.channels!r}")
        if not (self.inner_sigma > 0 and self.outer_sigma > 0):
            raise LiftDataError("StructureTensorConfig sigmas must be positive")
        if not (self.shear_step > 0 and self.validity > 0):
            raise LiftDataError("StructureTensorConfig.shear_step and .validity must be positive")
        check_range_pair("disparity_range", self.disparity_range)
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


def shear_views(images: np.ndarray, d0: float, vertical_step_ratio: float = 1.0) -> np.ndarray:
    """Refocus: resample view (s, t) at (x − (t − t_c)·d0, y − (s − s_c)·d0·ratio).

    A centre point of disparity d then moves by −(d − d0) px per view column step (and ratio times
    that per row step). Integer shifts are exact copies; fractional ones use bicubic interpolation
    (less blur than bilinear, which would smooth views unequally). Borders replicate; callers mask
    them out. This is the readable (OpenCV) version; :func:`single_shear_estimate` shears inside its
    compiled EPI kernel instead, with the same interpolation.

    Args:
        images: (S, T, H, W, C) float32.
        d0: shear offset, px per view (column) step.
        vertical_step_ratio: px a point moves per view row over px per view column
            (:attr:`LightField.vertical_step_ratio`; 1 for a square rig).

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
            dx, dy = -(t - tc) * d0, -(s - sc) * d0 * vertical_step_ratio
            M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
            interp = cv2.INTER_NEAREST if (float(dx).is_integer() and float(dy).is_integer()) else cv2.INTER_CUBIC
            res = cv2.warpAffine(images[s, t], M, (W, H), flags=interp | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_REPLICATE)
            out[s, t] = res.reshape(images.shape[2:])
    return out


def _kernels():
    from . import _kernels

    return _kernels


def transposed_views(images: np.ndarray) -> np.ndarray:
    """(S, T, H, W, C) → (T, S, W, H, C): the view columns as stacks whose lines are image columns, so
    that vertical EPIs go through the same line-contiguous kernel as horizontal ones (made once per
    light field: cheaper than gathering columns with a stride for every shear)."""
    images = np.ascontiguousarray(images, dtype=np.float32)
    S, T, H, W, C = images.shape
    out = np.empty((T, S, W, H, C), np.float32)
    k = _kernels()
    k.parallel(k.transpose_views, S * T, images, out)
    return out


def sheared_epi_tensors(stacks: np.ndarray, first: int, line_shift: np.ndarray, spatial_shift: np.ndarray,
                        centre: int, inner_sigma: float = 0.75, outer_sigma: float = 2.0,
                        out: np.ndarray | None = None) -> np.ndarray:
    """Structure tensor of sheared EPI stacks on their centre angular line (compiled).

    The stacks are the view rows of a light field (S, T, H, W, C) — horizontal EPIs — or its view
    columns, :func:`transposed_views` (T, S, W, H, C) — vertical EPIs. In stack r (from `first` on,
    line_shift.shape[0] of them) view a is first resampled at (line + line_shift[r, a],
    spatial + spatial_shift[r, a]) — lines are image rows (of the transposed views: columns),
    "spatial" the pixels along them — with the interpolation of :func:`shear_views`; then every
    EPI goes through exactly the steps of :func:`epi_structure_tensor` and is evaluated on the
    angular line `centre`. One EPI at a time stays in cache through all steps
    (lift_nb/disparity/design.md#speed).

    Args:
        stacks: (R_all, A, NL, NS, C) float32.
        first: index of the first stack computed.
        line_shift, spatial_shift: (R, A) shifts, px.
        centre: angular index of the output line.
        out: optional (R, NL, NS, C, 3) output buffer (reused across calls).

    Returns:
        (R, NL, NS, C, 3) float32 (J_ss, J_aa, J_sa).
    """
    stacks = np.ascontiguousarray(stacks, dtype=np.float32)
    R_all, A, NL, NS, C = stacks.shape
    R = line_shift.shape[0]
    if A < 2:
        raise LiftDataError(f"EPI stacks need at least 2 views, got {A}")
    if out is None or out.shape != (R, NL, NS, C, 3):
        out = np.empty((R, NL, NS, C, 3), np.float32)
    g = gaussian_kernel(inner_sigma)
    og = gaussian_kernel(outer_sigma)
    Mg = angular_filter_matrix(A, g).astype(np.float32)
    wout = angular_filter_matrix(A, og, "renormalise")[centre].astype(np.float32)
    k = _kernels()
    k.parallel(k.epi_tensor_lines, R * NL, stacks.reshape(R_all, A, NL, NS * C), C, int(first),
               np.ascontiguousarray(line_shift, dtype=np.float64), np.ascontiguousarray(spatial_shift, dtype=np.float64),
               Mg, g.astype(np.float32), wout, og.astype(np.float32), out.reshape(R, NL, NS * C * 3))
    return out


def _resample_sum(Jst: np.ndarray, coef: np.ndarray, centre: int, r0: np.ndarray,
                  out: np.ndarray | None = None) -> np.ndarray:
    """Mean over r of Jst[r] (R, N1, N2, ...) linearly resampled at row i + coef[r]·r0[i, j] (row `centre` as is)."""
    R, N1 = Jst.shape[:2]
    flat = np.ascontiguousarray(Jst.reshape(R, N1, -1))
    if out is None or out.shape != Jst.shape[1:]:
        out = np.empty(Jst.shape[1:], np.float32)
    k = _kernels()
    k.parallel(k.resample_sum, N1, flat, np.asarray(coef, np.float32), int(centre),
               np.ascontiguousarray(r0, dtype=np.float32), out.reshape(flat.shape[1:]))
    return out


def _fused_estimate(Jh: np.ndarray, Jv: np.ndarray, min_energy: float, agreement_scale: float | None,
                    return_parts: bool = False, vertical_step_ratio: float = 1.0):
    """Fuse channels and both EPI directions by confidence: compiled :func:`tensor_orientation` +
    :func:`fuse_by_confidence`. Jh, Jv: (H, W, C, 3); the vertical slopes (px per view row) are
    divided by the vertical step ratio, so that both are px per view column."""
    H, W = Jh.shape[:2]
    out = np.empty((6 if return_parts else 2, H, W), np.float32)
    k = _kernels()
    tau = float(agreement_scale) if agreement_scale else 0.0
    k.parallel(k.fused_estimate, H, Jh, Jv, float(min_energy), tau, 1.0 / float(vertical_step_ratio),
               bool(return_parts), out)
    if not return_parts:
        return out[0], out[1]
    return out[0], out[1], (out[2], out[3]), (out[4], out[5])


def single_shear_estimate(images: np.ndarray, d0: float, cfg: StructureTensorConfig,
                          vertical_step_ratio: float = 1.0, workspace: dict | None = None,
                          transposed: np.ndarray | None = None) -> dict:
    """Structure-tensor estimate of one shear.

    Args:
        images: (S, T, H, W, C) float32 light field (C = 3 or 1).
        d0: shear offset, px per view (column) step.
        cfg: parameters.
        vertical_step_ratio: px per view row over px per view column of a point's motion
            (:attr:`LightField.vertical_step_ratio`): the shear and the resampling of the view rows
            scale the vertical shifts by it, and the vertical EPI slopes are divided by it.
        workspace: optional dict in which the large intermediate arrays are kept and reused by the
            next call (the shears of one light field).
        transposed: optional :func:`transposed_views` of `images` (for views="cross" it may hold
            the centre view column alone), shared by the shears.

    Returns:
        dict with "disparity" (H, W) = d0 + residual, "confidence" (H, W), "residual" (H, W),
        and per-direction maps "h", "v": (disparity, confidence) of the horizontal and vertical EPIs.
    """
    images = np.ascontiguousarray(images, dtype=np.float32)
    S, T, H, W = images.shape[:4]
    sc, tc = S // 2, T // 2
    ratio = float(vertical_step_ratio)
    # View (s, t) is sampled at (y + dy[s], x + dx[t]): the shear of shear_views.
    dy = np.array([-(s - sc) * d0 * ratio for s in range(S)], np.float64)
    dx = np.array([-(t - tc) * d0 for t in range(T)], np.float64)
    si, so = cfg.inner_sigma, cfg.outer_sigma
    rows = [sc] if cfg.views == "cross" else list(range(S))
    cols = [tc] if cfg.views == "cross" else list(range(T))
    ws = {} if workspace is None else workspace
    if transposed is None:
        transposed = transposed_views(images if cfg.views == "all" else images[:, tc:tc + 1])
    # Row s's horizontal tensor lives at view (s, t_c); column t's vertical one at view (s_c, t)
    # (its maps come transposed, (W, H)).
    Jh_rows = ws["Jh_rows"] = sheared_epi_tensors(images, rows[0], np.repeat(dy[rows, None], T, 1),
                                                  np.repeat(dx[None], len(rows), 0), tc, si, so,
                                                  ws.get("Jh_rows"))                       # (R, H, W, C, 3)
    first_col = cols[0] if transposed.shape[0] == T else 0   # the centre column alone
    Jv_colsT = ws["Jv_colsT"] = sheared_epi_tensors(transposed, first_col, np.repeat(dx[cols, None], S, 1),
                                                    np.repeat(dy[None], len(cols), 0), sc, si, so,
                                                    ws.get("Jv_colsT"))                    # (R', W, H, C, 3)
    if cfg.views == "cross":
        Jh, Jv = Jh_rows[0], Jv_colsT[0].transpose(1, 0, 2, 3)
    else:
        r0 = _fused_estimate(Jh_rows[sc], Jv_colsT[tc].transpose(1, 0, 2, 3), cfg.min_energy, None,
                             vertical_step_ratio=ratio)[0]
        r0 = np.where(np.isfinite(r0), np.clip(r0, -cfg.validity * 2, cfg.validity * 2), 0.0).astype(np.float32)
        # A centre pixel (x, y) lies at y − (s − s_c)·ratio·r in view row s and at x − (t − t_c)·r in column t.
        Jh = ws["Jh"] = _resample_sum(Jh_rows, np.array([-(s - sc) * ratio for s in range(S)]), sc, r0, ws.get("Jh"))
        JvT = ws["JvT"] = _resample_sum(Jv_colsT, np.array([-(t - tc) for t in range(T)], np.float64), tc,
                                        np.ascontiguousarray(r0.T), ws.get("JvT"))
        Jv = JvT.transpose(1, 0, 2, 3)
    residual, conf, (dh, ch), (dv, cv_) = _fused_estimate(Jh, Jv, cfg.min_energy, cfg.agreement_scale,
                                                          return_parts=True, vertical_step_ratio=ratio)
    # Replicated borders make straight (zero-residual) EPI lines: no estimate where any view sampled outside.
    margin_x = int(np.ceil(abs(d0) * max(tc, T - 1 - tc))) + 1 if d0 else 0
    margin_y = int(np.ceil(abs(d0) * ratio * max(sc, S - 1 - sc))) + 1 if d0 else 0
    inside = np.zeros((H, W), bool)
    if H > 2 * margin_y and W > 2 * margin_x:
        inside[margin_y:H - margin_y, margin_x:W - margin_x] = True
    conf = np.where(inside, conf, 0.0)
    return {"disparity": (d0 + residual).astype(np.float32), "confidence": conf.astype(np.float32),
            "residual": residual, "h": (d0 + dh, np.where(inside, ch, 0.0)),
            "v": (d0 + dv, np.where(inside, cv_, 0.0))}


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


def structure_tensor_maps(images: np.ndarray, cfg: StructureTensorConfig, offsets: np.ndarray,
                          vertical_step_ratio: float = 1.0) -> dict:
    """Multi-shear structure-tensor disparity of a view array (the array-level core).

    Args:
        images: (S, T, H, W, 3) float32 light field.
        cfg: parameters.
        offsets: (K,) shear offsets d₀, px per view step.
        vertical_step_ratio: :attr:`LightField.vertical_step_ratio` of the rig (see
            :func:`single_shear_estimate`).

    Returns:
        dict with "disparity", "confidence" (H, W) float32, "shear_index" (H, W) int (which offset won),
        and the horizontal/vertical maps "h_disparity", "h_confidence", "v_disparity", "v_confidence".
    """
    imgs = np.ascontiguousarray(_as_channels(images, cfg.channels))
    offsets = np.asarray(offsets, dtype=np.float64)
    workspace = {}  # the large per-shear arrays, allocated once
    tc = imgs.shape[1] // 2
    transposed = transposed_views(imgs if cfg.views == "all" else imgs[:, tc:tc + 1])  # shared by all shears
    names = ("disparity", "confidence", "h_disparity", "h_confidence", "v_disparity", "v_confidence")
    stack = {n: np.empty((len(offsets),) + imgs.shape[2:4], np.float32) for n in names}  # (K, H, W)
    for i, d0 in enumerate(offsets):
        est = single_shear_estimate(imgs, float(d0), cfg, vertical_step_ratio, workspace, transposed)
        ok = np.isfinite(est["residual"]) & (np.abs(est["residual"]) <= cfg.validity)
        stack["disparity"][i] = est["disparity"]
        stack["confidence"][i] = np.where(ok, est["confidence"], 0.0)
        for name in ("h", "v"):
            stack[f"{name}_disparity"][i] = est[name][0]
            stack[f"{name}_confidence"][i] = np.where(ok, est[name][1], 0.0)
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


def _quick_maps(lf: LightField, min_side: int, max_abs: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(confidence, disparity, k) of the structure tensor on the grey centre cross of the views
    shrunk by k <= 4 (the shorter side stays >= min_side; disparities in px per view step of the
    shrunk views), integer shears covering ±max_abs px at full resolution."""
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
    maps = structure_tensor_maps(small[..., None], cfg, offsets, lf.vertical_step_ratio)
    return maps["confidence"], maps["disparity"], k


def estimate_disparity_range(lf: LightField, min_side: int = 48, max_abs: float = 12.0) -> tuple[float, float]:
    """A quick (min, max) of the image-space disparity of a light field, px per view step.

    The views are shrunk by a factor k ≤ 4 (so disparities shrink by k; the shorter side stays
    >= min_side), the structure tensor runs on the grey centre cross there with integer shears
    covering ±max_abs px at full resolution, and the 1st/99th percentiles of the confident
    estimates, scaled back by k and padded by k/4 px, give the range.

    Raises:
        ObjectNotVisible: when the light field has no confident texture at all.
    """
    conf, d, k = _quick_maps(lf, min_side, max_abs)
    keep = conf >= 0.9
    if keep.sum() < max(10, 0.001 * conf.size):
        keep = conf >= np.quantile(conf, 0.8)
        keep &= conf > 0.3
    if keep.sum() < 10:
        raise ObjectNotVisible("no textured region in the light field: cannot estimate its disparity range "
                               "(flat or empty views?)", lf.meta.get("path"))
    lo, hi = np.percentile(d[keep], [1, 99]) * k
    pad = 0.25 * k
    return float(lo - pad), float(hi + pad)


def quick_depth(lf: LightField, min_side: int = 48, max_abs: float = 12.0) -> np.ndarray | None:
    """The light field's own centre-view depth Z = f_x·b/d (metres) from the quick structure tensor
    of estimate_disparity_range, at its shrunk resolution (h, w): NaN where it is not confident or
    the disparity is below 0.5 px per view step (farther than f_x·b/0.5). None for a light field
    without EPIs to measure (a single view)."""
    try:
        conf, d, k = _quick_maps(lf, min_side, max_abs)
    except LiftDataError:
        return None
    with np.errstate(divide="ignore"):
        Z = lf.K[0, 0] * lf.baseline / (d * k)
    return np.where((conf >= 0.9) & (d * k > 0.5), Z, np.nan)


def depth_ratio(Z: np.ndarray, depth: np.ndarray, mask: np.ndarray | None = None) -> tuple[float, float] | None:
    """(median per-pixel ratio depth / Z, median Z in metres) of a (H, W) depth map (metres, 0 = none)
    against quick_depth's Z, over the pixels where both are valid (inside `mask` when given); None
    when fewer than 20 such pixels."""
    import cv2

    size = (Z.shape[1], Z.shape[0])
    ref = cv2.resize(np.asarray(depth, np.float32), size, interpolation=cv2.INTER_NEAREST)
    keep = np.isfinite(Z) & (ref > 0)
    if mask is not None:
        keep &= cv2.resize(np.asarray(mask, np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    if keep.sum() < 20:
        return None
    return float(np.median(ref[keep] / Z[keep])), float(np.median(Z[keep]))


def _check_lightfield(lf: LightField, min_views: tuple[int, int] = (3, 3)) -> None:
    """Raise LiftDataError unless `lf` is a finite light field with at least min_views (rows, columns)
    of views (and two views in all) and views of at least 8×8 px."""
    if not isinstance(lf, LightField):
        raise LiftDataError(f"expected a LightField, got {type(lf).__name__}")
    if lf.S < min_views[0] or lf.T < min_views[1] or lf.n_views < 2:
        what = "structure-tensor disparity (and the disparity range estimate)" if min_views[0] >= 3 else "disparity"
        raise LiftDataError(f"{what} needs at least {max(min_views[0], 1)}x{max(min_views[1], 2)} views, "
                            f"got {lf.S}x{lf.T}")
    if lf.H < 8 or lf.W < 8:
        raise LiftDataError(f"views of {lf.W}x{lf.H} px are too small for disparity estimation")
    if not np.all(np.isfinite(lf.images)):
        raise LiftDataError("light-field images contain NaN or infinite values")


def structure_tensor_disparity(lf: LightField, config: StructureTensorConfig | None = None) -> DisparityResult:
    """Sparse-ready centre-view disparity with coherence confidence (D_s before thresholding).

    Args:
        lf: the light field (any S×T ≥ 3×3 grid, even counts included; ideal-rig geometry with its own
            row and column spacing, `lf.vertical_step_ratio`; docs/conventions.md).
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
    maps = structure_tensor_maps(lf.images, cfg, offsets, lf.vertical_step_ratio)
    info = {"method": "structure-tensor", "views": cfg.views, "disparity_range": tuple(float(v) for v in rng),
            "shear_offsets": offsets.tolist(), "shear_index": maps["shear_index"],
            "horizontal": DisparityResult(maps["h_disparity"], maps["h_confidence"]),
            "vertical": DisparityResult(maps["v_disparity"], maps["v_confidence"]),
            "min_confidence": cfg.min_confidence, "seconds": time.perf_counter() - t0}
    return DisparityResult(maps["disparity"], maps["confidence"], info)
