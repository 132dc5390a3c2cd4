"""Per-point spherical-harmonics initialisation from the light-field rays (paper §3.2, eq. 2).

Every object point X of the centre-view cloud becomes one Gaussian. Its colour is fitted to the rays
that see it:

1. project X into every subview with that view's true pose (``lf.poses`` are camera-to-centre, the
   view matrix is their inverse) and sample the view **bilinearly** there;
2. weight each ray by its visibility W_v: inside the image, inside the view's object mask, and not
   occluded — the cloud itself is splatted into a z-buffer of every view (one disc per point, of its
   projected footprint), and a ray is occluded when that buffer is nearer than X by more than a
   tolerance;
3. solve the weighted ridge least squares, batched over all points,

       (Yᵀ W_v Y + λ W) c = Yᵀ W_v (Π(X) − 0.5),    W = diag(w_l),  w_l = e^l (l ≥ 1),

   where Y holds the 3DGS real SH basis at the **true** viewing directions d = normalize(X − c_v)
   (c_v the view's centre, centre-camera frame), so the renderer's 0.5 + Σ c·Y(d) reproduces the
   observed colours. The DC weight w_0 is ``SHInitConfig.dc_ridge_weight`` (0 by default, see there).

Departures from the authors' code (integer shifts, no occlusion test, non-physical directions there;
a penalised DC in the paper): lift_nb/fitting/design.md#sh-initialisation.

Conventions: docs/conventions.md ("Light fields", "Gaussians and spherical harmonics").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..config import seed_of
from ..errors import LiftDataError
from ..gaussians.container import Gaussians
from ..gaussians.sh import C0, num_sh_bases, rgb_to_sh_dc, sh_basis
from ..lightfield import LightField
from .config import GaussiansConfig, SHInitConfig
from .points import (
    PointCloud,
    as_point_cloud,
    centre_pixels,
    depth_inliers,
    object_points,
    stratified_indices,
    subsample_indices,
)
from .threads import torch_threads


# ---- geometry of the rays ---------------------------------------------------------------------
def project_to_views(points: np.ndarray, cam_to_centre: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project centre-frame points into V views.

    Args:
        points: (N, 3) metres, centre-camera frame.
        cam_to_centre: (V, 4, 4) camera-to-centre poses (view matrix = inverse).
        K: (3, 3) intrinsics shared by the views.

    Returns:
        pixels (V, N, 2) float64 OpenCV pixel coordinates (x, y) and z (V, N) float64 camera depth,
        metres (pixels are meaningless where z ≤ 0).
    """
    P = np.asarray(points, dtype=np.float64)
    c2w = np.asarray(cam_to_centre, dtype=np.float64)
    R = c2w[:, :3, :3]
    t = c2w[:, :3, 3]
    # X_view = Rᵀ (X − t), per view as the row-vector product (X − t)·R (a batched matmul: BLAS, ~8×
    # faster than the einsum it replaced, equal to it within an ulp)
    Xv = np.matmul(P[None] - t[:, None, :], R)
    z = Xv[..., 2]
    zs = np.where(z > 1e-12, z, 1.0)
    K = np.asarray(K, dtype=np.float64)
    x = K[0, 0] * Xv[..., 0] / zs + K[0, 1] * Xv[..., 1] / zs + K[0, 2]
    y = K[1, 1] * Xv[..., 1] / zs + K[1, 2]
    return np.stack([x, y], axis=-1), z


def bilinear_sample(images: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Bilinear samples of V images at V·N continuous pixel positions (OpenCV pixel centres).

    Positions outside [0, W−1] × [0, H−1] are clamped to the border (callers mask them out).

    Args:
        images: (V, H, W, C) array.
        pixels: (V, N, 2) (x, y) positions.

    Returns:
        (V, N, C) float64 samples.
    """
    V, H, W = images.shape[:3]
    x = np.clip(pixels[..., 0], 0.0, W - 1.0)
    y = np.clip(pixels[..., 1], 0.0, H - 1.0)
    x0 = np.clip(np.floor(x).astype(np.int64), 0, max(W - 2, 0))
    y0 = np.clip(np.floor(y).astype(np.int64), 0, max(H - 2, 0))
    x1 = np.minimum(x0 + 1, W - 1)
    y1 = np.minimum(y0 + 1, H - 1)
    wx = (x - x0)[..., None]
    wy = (y - y0)[..., None]
    v = np.arange(V)[:, None]
    img = images.astype(np.float64, copy=False)
    top = img[v, y0, x0] * (1 - wx) + img[v, y0, x1] * wx
    bottom = img[v, y1, x0] * (1 - wx) + img[v, y1, x1] * wx
    return top * (1 - wy) + bottom * wy


def point_zbuffers(
    points: np.ndarray,
    footprints: np.ndarray,
    cam_to_centre: np.ndarray,
    K: np.ndarray,
    width: int,
    height: int,
    radius_scale: float = 1.0,
    max_radius_px: int = 6,
) -> np.ndarray:
    """Z-buffers of a point cloud splatted into V views, each point as a disc of its footprint.

    A point of footprint σ (metres) at view depth z covers the pixels whose centres lie within
    ρ = radius_scale · f·σ / z pixels of its projection (at least its nearest pixel); each pixel keeps
    the smallest z.

    Args:
        points: (N, 3) metres, centre-camera frame.
        footprints: (N,) metres (e.g. the back-projected pixel footprint Z/f).
        cam_to_centre: (V, 4, 4) poses; K: (3, 3).
        width, height: view size, pixels.
        radius_scale: disc radius in units of the projected footprint.
        max_radius_px: discs are capped at this radius (bounds the cost for huge footprints).

    Returns:
        (V, H, W) float64 depths, metres; +inf where no point lands.
    """
    from ._kernels import zbuffer_discs

    pix, z, rho, R = _discs(points, footprints, cam_to_centre, K, radius_scale, max_radius_px)
    out = np.full((pix.shape[0], height * width), np.inf)
    zbuffer_discs(np.ascontiguousarray(pix, np.float64), np.ascontiguousarray(z, np.float64),
                  np.ascontiguousarray(rho, np.float64), R, int(width), int(height), out)
    return out.reshape(pix.shape[0], height, width)


def _discs(points, footprints, cam_to_centre, K, radius_scale: float, max_radius_px: int):
    """(pix (V, N, 2), z (V, N), disc radii rho (V, N) px, offset bound R) of :func:`point_zbuffers`."""
    pix, z = project_to_views(points, cam_to_centre, K)
    f = 0.5 * (float(K[0, 0]) + float(K[1, 1]))
    zs = np.where(z > 1e-9, z, np.inf)
    rho = np.maximum(radius_scale * f * np.asarray(footprints, dtype=np.float64)[None, :] / zs, 0.5)
    R = int(min(max_radius_px, math.ceil(float(np.max(rho, initial=0.5)))))
    return pix, z, rho, R


def point_zbuffers_numpy(points: np.ndarray, footprints: np.ndarray, cam_to_centre: np.ndarray, K: np.ndarray,
                         width: int, height: int, radius_scale: float = 1.0, max_radius_px: int = 6) -> np.ndarray:
    """:func:`point_zbuffers` in numpy and torch (the readable reference of the compiled kernel)."""
    pix, z, rho, R = _discs(points, footprints, cam_to_centre, K, radius_scale, max_radius_px)
    V = pix.shape[0]
    out = torch.full((V, height * width), float("inf"), dtype=torch.float64)
    centre = np.rint(pix)
    offsets = [(dx, dy) for dy in range(-R, R + 1) for dx in range(-R, R + 1)]
    front = z > 1e-9
    for v in range(V):
        px, py = centre[v, :, 0], centre[v, :, 1]
        idx_all, z_all = [], []
        for dx, dy in offsets:
            qx, qy = px + dx, py + dy
            d2 = (qx - pix[v, :, 0]) ** 2 + (qy - pix[v, :, 1]) ** 2
            # The nearest pixel always counts, so a sub-pixel disc still lands somewhere.
            ok = front[v] & ((d2 <= rho[v] ** 2) | ((dx == 0) & (dy == 0)))
            ok &= (qx >= 0) & (qx <= width - 1) & (qy >= 0) & (qy <= height - 1)
            idx_all.append((qy[ok] * width + qx[ok]).astype(np.int64))
            z_all.append(z[v, ok])
        idx = torch.from_numpy(np.concatenate(idx_all))
        vals = torch.from_numpy(np.concatenate(z_all))
        out[v].scatter_reduce_(0, idx, vals, reduce="amin")
    return out.view(V, height, width).numpy()


@dataclass
class RayObservations:
    """The rays of N points through V views (point-major layout).

    Attributes:
        dirs: (N, V, 3) float64 unit directions from each view's centre to the point, centre frame.
        colors: (N, V, 3) float64 bilinear colour samples (meaningful where `in_bounds`).
        pixels: (N, V, 2) float64 projected positions (x, y).
        depth: (N, V) float64 camera z of the point in each view, metres.
        in_bounds: (N, V) bool: in front of the view and inside [0, W−1] × [0, H−1].
        mask_value: (N, V) float64 bilinear mask value at the projection (0 where out of bounds).
        occluded: (N, V) bool: the view's z-buffer is nearer by more than the tolerance.
        used: (V,) bool views taking part in the fit.
        weights: (N, V) float64 visibility weights W_v.
    """

    dirs: np.ndarray
    colors: np.ndarray
    pixels: np.ndarray
    depth: np.ndarray
    in_bounds: np.ndarray
    mask_value: np.ndarray
    occluded: np.ndarray
    used: np.ndarray
    weights: np.ndarray

    @property
    def n_visible(self) -> np.ndarray:
        """(N,) number of views with non-zero weight."""
        return (self.weights > 0).sum(axis=1)


def observe_rays(
    lf: LightField,
    points: np.ndarray,
    zbuffers: np.ndarray | None,
    config: SHInitConfig,
    views: np.ndarray | None = None,
) -> RayObservations:
    """Associate every point with its rays in every subview and weight them.

    Args:
        lf: the light field (images, poses, K, optional masks).
        points: (N, 3) metres, centre frame.
        zbuffers: (V, H, W) depths from :func:`point_zbuffers` (None: no occlusion test).
        config: tolerances and the soft/hard visibility switch.
        views: (V,) bool or flat view indices taking part (default all); others get weight 0.

    Returns:
        RayObservations.
    """
    V = lf.n_views
    used = views_to_mask(views, V)
    poses = lf.poses.reshape(V, 4, 4)
    pix, z = project_to_views(points, poses, lf.K)  # (V, N, 2), (V, N)
    W, H = lf.W, lf.H
    in_bounds = (z > 1e-9) & (pix[..., 0] >= 0) & (pix[..., 0] <= W - 1) & (pix[..., 1] >= 0) & (pix[..., 1] <= H - 1)
    colors = bilinear_sample(lf.flat_images(), pix)
    if lf.masks is not None:
        m = lf.masks.reshape(V, H, W)
        if config.soft_visibility:
            mask_value = bilinear_sample(m[..., None].astype(np.float32), pix)[..., 0]
        else:
            ix = np.clip(np.rint(pix[..., 0]).astype(np.int64), 0, W - 1)
            iy = np.clip(np.rint(pix[..., 1]).astype(np.int64), 0, H - 1)
            mask_value = m[np.arange(V)[:, None], iy, ix].astype(np.float64)
    else:
        mask_value = np.ones_like(z)
    mask_value = np.where(in_bounds, mask_value, 0.0)
    if zbuffers is not None:
        ix = np.clip(np.rint(pix[..., 0]).astype(np.int64), 0, W - 1)
        iy = np.clip(np.rint(pix[..., 1]).astype(np.int64), 0, H - 1)
        nearest = zbuffers[np.arange(V)[:, None], iy, ix]
        tol = np.maximum(config.occlusion_abs_tol, config.occlusion_rel_tol * z)
        occluded = in_bounds & (nearest < z - tol)
    else:
        occluded = np.zeros_like(in_bounds)
    weights = np.where(in_bounds & ~occluded & used[:, None], mask_value, 0.0)
    if not config.soft_visibility:
        weights = (weights > 0.5).astype(np.float64)
    centres = poses[:, :3, 3]
    d = np.asarray(points, dtype=np.float64)[None, :, :] - centres[:, None, :]
    dirs = d / np.linalg.norm(d, axis=-1, keepdims=True).clip(1e-12)
    tr = lambda a: np.ascontiguousarray(np.swapaxes(a, 0, 1))  # noqa: E731  (V, N, ...) -> (N, V, ...)
    return RayObservations(tr(dirs), tr(colors), tr(pix), tr(z), tr(in_bounds), tr(mask_value), tr(occluded),
                           used, tr(weights))


def views_to_mask(views, n_views: int) -> np.ndarray:
    """(V,) bool from None (all), a bool mask or flat view indices."""
    if views is None:
        return np.ones(n_views, bool)
    views = np.asarray(views)
    if views.dtype == bool:
        if views.shape != (n_views,):
            raise LiftDataError(f"views mask must have shape ({n_views},), got {views.shape}")
        return views.copy()
    idx = views.astype(np.int64).ravel()
    if idx.size and (idx.min() < 0 or idx.max() >= n_views):
        raise LiftDataError(f"view indices must be in 0..{n_views - 1}, got {idx.min()}..{idx.max()}")
    out = np.zeros(n_views, bool)
    out[idx] = True
    return out


# ---- the ridge fit ----------------------------------------------------------------------------
def ridge_weights(degree: int, dc_weight: float = 0.0, dtype=torch.float64) -> torch.Tensor:
    """Diagonal of W: e^l for every coefficient of degree l ≥ 1, `dc_weight` for the DC one.

    Returns:
        ((degree + 1)²,) tensor.
    """
    ls = torch.cat([torch.full((2 * l + 1,), float(l), dtype=dtype) for l in range(degree + 1)])
    w = torch.exp(ls)
    w[0] = dc_weight
    return w


def normal_equations(dirs, weights, degree: int, ridge_lambda: float, dc_weight: float):
    """A = Yᵀ W_v Y + λW and the weighted basis Yᵀ W_v, batched over points.

    Args:
        dirs: (N, V, 3) unit viewing directions; weights: (N, V) visibility weights.

    Returns:
        A (N, K, K) float64 and YtW (N, K, V) float64 tensors.
    """
    d = torch.as_tensor(dirs, dtype=torch.float64)
    w = torch.as_tensor(weights, dtype=torch.float64)
    Y = sh_basis(degree, d)  # (N, V, K)
    YtW = (Y * w[..., None]).transpose(1, 2)
    A = YtW @ Y + ridge_lambda * torch.diag(ridge_weights(degree, dc_weight))
    return A, YtW


def _solve(A: torch.Tensor, B: torch.Tensor) -> torch.Tensor:
    """Batched solve with a pseudo-inverse fallback for singular systems."""
    X, info = torch.linalg.solve_ex(A, B)
    bad = info != 0
    if bool(bad.any()):
        X[bad] = torch.linalg.pinv(A[bad]) @ B[bad]
    return X


def fit_sh_coefficients(
    dirs,
    colors,
    weights,
    degree: int,
    ridge_lambda: float = 1e-4,
    dc_weight: float = 0.0,
    fallback_rgb=None,
) -> torch.Tensor:
    """Solve (YᵀW_vY + λW)c = YᵀW_v(rgb − 0.5) for every point (one batched solve).

    Args:
        dirs: (N, V, 3) unit viewing directions (camera centre → point), centre frame.
        colors: (N, V, 3) observed RGB in [0, 1].
        weights: (N, V) visibility weights (0/1 or soft).
        degree: SH degree of the fit.
        ridge_lambda: λ.
        dc_weight: W's DC entry (degrees l ≥ 1 get e^l).
        fallback_rgb: (N, 3) colour for points that no ray sees (default mid grey): they get it as
            DC and zero higher coefficients.

    Returns:
        (N, (degree + 1)², 3) float64 coefficients in the 3DGS convention.
    """
    A, YtW = normal_equations(dirs, weights, degree, ridge_lambda, dc_weight)
    target = torch.as_tensor(colors, dtype=torch.float64) - 0.5
    B = YtW @ target  # (N, K, 3)
    unseen = torch.as_tensor(weights, dtype=torch.float64).sum(-1) <= 0
    if bool(unseen.any()):
        K = A.shape[-1]
        A[unseen] = torch.eye(K, dtype=torch.float64)
        fb = torch.full((int(unseen.sum()), 3), 0.5, dtype=torch.float64) if fallback_rgb is None else \
            torch.as_tensor(fallback_rgb, dtype=torch.float64)[unseen]
        B[unseen] = 0.0
        B[unseen, 0] = rgb_to_sh_dc(fb)
    return _solve(A, B)


def condition_numbers(A: torch.Tensor) -> torch.Tensor:
    """(N,) 2-norm condition numbers of symmetric positive semi-definite (N, K, K) matrices
    (eigenvalue ratio; inf where the smallest eigenvalue is not positive)."""
    ev = torch.linalg.eigvalsh(A)
    lo, hi = ev[..., 0], ev[..., -1]
    return torch.where(lo > 0, hi / lo.clamp_min(1e-300), torch.full_like(hi, float("inf")))


def fit_diagnostics(dirs, weights, degree: int, ridge_lambda: float, dc_weight: float) -> dict[str, np.ndarray]:
    """How well the rays pin down the SH coefficients, per point.

    Returns:
        dict of (N,) float64 arrays: ``cond_gram`` (condition number of YᵀW_vY, no ridge),
        ``cond_ridge`` (of YᵀW_vY + λW), ``dc_share`` (for a colour that is the same from every ray,
        the fraction of (rgb − 0.5) that the fit puts into the DC term: 1 means a DC-only render
        reproduces it).
    """
    A, YtW = normal_equations(dirs, weights, degree, ridge_lambda, dc_weight)
    gram = A - ridge_lambda * torch.diag(ridge_weights(degree, dc_weight))
    ones = YtW.sum(-1, keepdim=True)  # Yᵀ W_v 1
    dc = _solve(A, ones)[:, 0, 0] * C0
    return {
        "cond_gram": condition_numbers(gram).numpy(),
        "cond_ridge": condition_numbers(A).numpy(),
        "dc_share": dc.numpy(),
    }


def predicted_colors(coeffs: torch.Tensor, dirs, degree: int | None = None) -> np.ndarray:
    """Colour 0.5 + Σ c·Y(d) of fitted coefficients at the ray directions (no clamp).

    Args:
        coeffs: (N, K, 3); dirs: (N, V, 3); degree: default the coefficients' degree.

    Returns:
        (N, V, 3) float64.
    """
    from ..gaussians.sh import eval_sh, sh_degree_from_bases

    degree = sh_degree_from_bases(coeffs.shape[1]) if degree is None else degree
    c = torch.as_tensor(coeffs, dtype=torch.float64)
    d = torch.as_tensor(dirs, dtype=torch.float64)
    return (eval_sh(degree, c[:, None], d) + 0.5).numpy()


# ---- Gaussians ----------------------------------------------------------------------------------
def gaussians_from_fit(
    points: np.ndarray,
    coeffs: torch.Tensor,
    scales: np.ndarray,
    config: SHInitConfig,
    dtype=torch.float32,
) -> Gaussians:
    """Isotropic Gaussians at the points with the fitted SH (padded with zeros to `config.sh_degree`).

    Orientation is the identity: the initial Gaussians are isotropic, so any rotation is the same
    Gaussian; training makes them anisotropic.
    """
    n = len(points)
    sh = torch.zeros(n, num_sh_bases(config.sh_degree), 3, dtype=torch.float64)
    k = min(coeffs.shape[1], sh.shape[1])
    sh[:, :k] = coeffs[:, :k]
    quats = torch.zeros(n, 4, dtype=torch.float64)
    quats[:, 0] = 1.0
    log_scales = torch.log(torch.as_tensor(scales, dtype=torch.float64))[:, None].expand(n, 3).clone()
    logit = math.log(config.init_opacity / (1.0 - config.init_opacity))
    return Gaussians(
        means=torch.as_tensor(np.asarray(points), dtype=dtype),
        quats=quats.to(dtype),
        log_scales=log_scales.to(dtype),
        opacity_logits=torch.full((n,), logit, dtype=dtype),
        sh=sh.to(dtype),
    )


@dataclass
class SHInitResult:
    """Everything the SH initialisation computed (for diagnostics and notebooks).

    Attributes:
        gaussians: the initial Gaussians (float32).
        cloud: the full point cloud the z-buffers were made from.
        index: (N,) indices of the kept points in `cloud`.
        points: (N, 3) float64 kept points, metres.
        scales: (N,) initial isotropic scales, metres.
        rays: RayObservations of the kept points.
        coeffs: (N, (fit_degree + 1)², 3) float64 fitted coefficients.
        config: the SHInitConfig used.
    """

    gaussians: Gaussians
    cloud: PointCloud
    index: np.ndarray
    points: np.ndarray
    scales: np.ndarray
    rays: RayObservations
    coeffs: torch.Tensor
    config: SHInitConfig

    def diagnostics(self) -> dict[str, np.ndarray]:
        """:func:`fit_diagnostics` for the kept points with this result's rays and config."""
        c = self.config
        return fit_diagnostics(self.rays.dirs, self.rays.weights, c.fit_degree, c.ridge_lambda, c.dc_ridge_weight)

    def fitted_colors(self) -> np.ndarray:
        """(N, V, 3) colours the fit predicts along every ray."""
        return predicted_colors(self.coeffs, self.rays.dirs)


def _init_config(config) -> SHInitConfig:
    if config is None:
        return SHInitConfig().validate()
    if isinstance(config, GaussiansConfig):
        return config.init.validate()
    if isinstance(config, SHInitConfig):
        return config.validate()
    raise LiftDataError(f"config must be an SHInitConfig or GaussiansConfig, got {type(config).__name__}")


def init_gaussians(
    lf: LightField,
    mask: np.ndarray | None = None,
    points=None,
    config: SHInitConfig | GaussiansConfig | None = None,
    views=None,
) -> SHInitResult:
    """SH initialisation with all intermediate results (see :func:`build_gaussians`)."""
    if not isinstance(lf, LightField):
        raise LiftDataError(f"lf must be a LightField, got {type(lf).__name__}")
    cfg = _init_config(config)
    with torch_threads(cfg.torch_threads):
        return _init(lf, mask, points, cfg, views)


def _init(lf, mask, points, cfg: SHInitConfig, views) -> SHInitResult:
    cloud = object_points(lf, mask, cfg.point_source) if points is None else as_point_cloud(points)
    if len(cloud) == 0:
        raise LiftDataError("the point cloud is empty")
    if np.any(cloud.points[:, 2] <= 0):
        raise LiftDataError(f"{int((cloud.points[:, 2] <= 0).sum())} points are not in front of the centre camera "
                            "(z <= 0)")
    inliers = depth_inliers(cloud.points[:, 2], cfg.depth_outlier_k)
    if not inliers.all():
        cloud = cloud.subset(np.nonzero(inliers)[0])
    P = cloud.points.astype(np.float64)
    f = 0.5 * (lf.K[0, 0] + lf.K[1, 1])
    footprint = P[:, 2] / f
    if cfg.subsample == "stratified":
        keep = stratified_indices(centre_pixels(cloud, lf.K), cfg.max_gaussians, seed_of(cfg.seed))
    else:
        keep = subsample_indices(len(P), cfg.max_gaussians, seed_of(cfg.seed))
    scales = cfg.footprint_scale * footprint[keep] * math.sqrt(len(P) / len(keep))
    used = views_to_mask(views, lf.n_views)
    if not used.any():
        raise LiftDataError("no view selected for the SH fit")
    # The z-buffers come from the whole (dense, one point per pixel) cloud, not the kept subset, so
    # occluding surfaces have no holes; the kept points are then tested against them.
    zb = point_zbuffers(P, footprint, lf.poses.reshape(-1, 4, 4)[used], lf.K, lf.W, lf.H, cfg.zbuffer_radius)
    if not used.all():  # unused views see nothing (observe_rays gives them no weight either)
        full = np.full((lf.n_views, lf.H, lf.W), np.inf)
        full[used] = zb
        zb = full
    rays = observe_rays(lf, P[keep], zb, cfg, used)
    if cfg.drop_unseen:
        seen = rays.weights.sum(axis=1) > 0
        if not seen.any():
            raise LiftDataError("no point of the cloud is seen by any selected view (check masks and poses)")
        if not seen.all():
            keep, scales = keep[seen], scales[seen]
            rays = RayObservations(*(getattr(rays, f)[seen] if f != "used" else rays.used
                                     for f in RayObservations.__dataclass_fields__))
    coeffs = fit_sh_coefficients(rays.dirs, rays.colors, rays.weights, cfg.fit_degree, cfg.ridge_lambda,
                                 cfg.dc_ridge_weight, fallback_rgb=cloud.colors[keep])
    g = gaussians_from_fit(P[keep], coeffs, scales, cfg)
    return SHInitResult(g, cloud, keep, P[keep], scales, rays, coeffs, cfg)


def build_gaussians(
    lf: LightField,
    mask: np.ndarray | None = None,
    points=None,
    config: SHInitConfig | GaussiansConfig | None = None,
    views=None,
) -> Gaussians:
    """One Gaussian per object point with SH colour fitted to the light-field rays (paper eq. 2).

    Args:
        lf: the frame's light field (images, K, true subview poses, masks for visibility).
        mask: (H, W) bool centre-view object mask (default ``lf.masks`` at the centre); used when
            points come from depth or disparity.
        points: the object point cloud: a PointCloud / PointCloudResult / (N, 3) array, metres,
            centre frame; None: from ``config.point_source``.
        config: SHInitConfig (or a GaussiansConfig, whose ``init`` is used); default SHInitConfig().
        views: views whose rays enter the fit (flat indices or a (S·T,) bool mask; default all),
            e.g. the training views, so held-out views stay unseen.

    Returns:
        Gaussians (float32, CPU) with ``config.sh_degree`` SH, fitted up to ``config.fit_degree``,
        isotropic scales of the back-projected pixel footprint, identity rotations and opacity
        ``config.init_opacity``.

    Raises:
        LiftDataError: for a missing mask/depth, an empty cloud, points behind the camera or an
            empty view selection.
    """
    return init_gaussians(lf, mask, points, config, views).gaussians
