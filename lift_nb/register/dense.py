"""Full-density geometry: multi-scale point-to-plane ICP and the truncated point-to-plane residual.

Both work on every point of a frame's cloud (not on the capped Gaussian centres), so the tracker
can never do worse than plain ICP on its own points: the ICP result is one of its coarse
hypotheses, and the residual is the geometric half of the objective that chooses among the
hypotheses and the refined pose (lift_nb/method/objective.py).

Distances scale with the object: voxel sizes are fractions of its size (1/12, 1/25, 1/50 by
default), the correspondence distance is 2.5 voxels and a Tukey kernel one voxel wide keeps far
pairs out of the solve. The `icp` and `colored-icp` peers use the same schedule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..errors import LiftDataError
from .coarse import open3d_threads


@dataclass
class DenseIcpConfig(ConfigNode):
    """Coarse-to-fine ICP on all points.

    Attributes:
        voxel_fractions: voxel sizes as fractions of the object size, coarse to fine.
        iterations: ICP iterations per level.
        max_corr_voxels: correspondence distance, in voxels of the level.
        kernel_voxels: Tukey kernel width, in voxels of the level.
        lambda_geometric: colored ICP's weight of the geometric term (only with colours).
    """

    voxel_fractions: tuple[float, ...] = (1 / 12, 1 / 25, 1 / 50)
    iterations: tuple[int, ...] = (40, 30, 20)
    max_corr_voxels: float = 2.5
    kernel_voxels: float = 1.0
    lambda_geometric: float = 0.968

    def check(self) -> None:
        if len(self.voxel_fractions) != len(self.iterations) or not self.voxel_fractions:
            raise LiftDataError("dense ICP: voxel_fractions and iterations need one entry per level")
        if min(self.voxel_fractions) <= 0 or min(self.iterations) < 1:
            raise LiftDataError("dense ICP: voxel fractions must be > 0 and iterations >= 1")
        if not self.max_corr_voxels > 0 or not self.kernel_voxels > 0:
            raise LiftDataError("dense ICP: max_corr_voxels and kernel_voxels must be > 0")


def scaled_voxels(size: float, fractions=(1 / 12, 1 / 25, 1 / 50)) -> list[float]:
    """Coarse-to-fine voxel sizes (metres) as fractions of the object's size (at least 0.5 mm)."""
    return [max(size * f, 5e-4) for f in fractions]


def downsampled_cloud(points: np.ndarray, colors: np.ndarray | None, voxel: float, cache: dict | None = None):
    """An Open3D cloud voxel-downsampled to `voxel` metres, with normals turned towards the camera
    (the origin of the centre camera frame), cached in `cache` per voxel size when given."""
    import open3d as o3d

    key = ("pcd", round(voxel, 7))
    if cache is not None and key in cache:
        return cache[key]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if colors is not None:
        pcd.colors = o3d.utility.Vector3dVector(np.clip(np.asarray(colors, dtype=np.float64), 0, 1))
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
    down.orient_normals_towards_camera_location(np.zeros(3))
    if cache is not None:
        cache[key] = down
    return down


def multiscale_icp(source: np.ndarray, target: np.ndarray, init: np.ndarray, size: float,
                   config: DenseIcpConfig | None = None, source_colors: np.ndarray | None = None,
                   target_colors: np.ndarray | None = None, colored: bool = False,
                   caches: tuple[dict, dict] | None = None) -> tuple[np.ndarray, dict]:
    """Register `source` onto `target` (target ≈ T · source) coarse to fine from `init`.

    A level whose solve runs away (fitness below half of what it started with, or a non-finite
    transform: point-to-plane is under-constrained along a box's edges on a sparse coarse cloud) is
    discarded, and the next level starts from before it.

    Args:
        source, target: (N, 3), (M, 3) float64 points, metres, same (centre camera) frame.
        init: (4, 4) initial transform.
        size: the object's size, metres (sets the voxel sizes).
        config: the schedule.
        source_colors, target_colors: (N, 3) / (M, 3) RGB in [0, 1] (needed with `colored`).
        colored: colored ICP (Park et al. 2017) instead of point-to-plane.
        caches: (source cache, target cache) dicts for the downsampled clouds, or None.

    Returns:
        ((4, 4) transform, info with "levels", "fitness" and "inlier_rmse" of the last kept level,
        "ok": a level was solved). Without any usable level the transform is `init`.
    """
    import open3d as o3d

    cfg = config or DenseIcpConfig()
    if colored and (source_colors is None or target_colors is None):
        raise LiftDataError("colored ICP needs the colours of both clouds")
    reg = o3d.pipelines.registration
    T = np.asarray(init, dtype=np.float64).copy()
    cs, ct = caches if caches is not None else (None, None)
    levels, res = [], None
    # One TBB thread: Open3D sums the normal equations in parallel in no fixed order, so more
    # threads give runs that differ in the last bits; the clouds are small.
    with open3d_threads(1):
        for voxel, iters in zip(scaled_voxels(size, cfg.voxel_fractions), cfg.iterations):
            src = downsampled_cloud(source, source_colors, voxel, cs)
            tgt = downsampled_cloud(target, target_colors, voxel, ct)
            if len(src.points) < 10 or len(tgt.points) < 10:
                continue
            kernel = reg.TukeyLoss(k=cfg.kernel_voxels * voxel)
            crit = reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=int(iters))
            dist = cfg.max_corr_voxels * voxel
            before = reg.evaluate_registration(src, tgt, dist, T)
            try:
                if colored:
                    est = reg.TransformationEstimationForColoredICP(cfg.lambda_geometric, kernel)
                    out = reg.registration_colored_icp(src, tgt, dist, T, est, crit)
                else:
                    out = reg.registration_icp(src, tgt, dist, T, reg.TransformationEstimationPointToPlane(kernel), crit)
            except RuntimeError:  # Open3D raises when no point has a correspondence at this level
                levels.append({"voxel_m": voxel, "fitness_before": float(before.fitness), "rejected": True,
                               "error": "no correspondences"})
                res = before
                continue
            level = {"voxel_m": voxel, "fitness_before": float(before.fitness), "fitness": float(out.fitness),
                     "inlier_rmse": float(out.inlier_rmse), "points": [len(src.points), len(tgt.points)]}
            if out.fitness < 0.5 * before.fitness or not np.all(np.isfinite(out.transformation)):
                level["rejected"] = True
                res = before
            else:
                res = out
                T = np.asarray(out.transformation).copy()
            levels.append(level)
    if res is None:
        return np.asarray(init, dtype=np.float64).copy(), {"levels": levels, "ok": False}
    return T, {"levels": levels, "fitness": float(res.fitness), "inlier_rmse": float(res.inlier_rmse), "ok": True}


@dataclass
class SurfaceIndex:
    """A target surface for point-to-plane residuals: points, unit normals and a KD-tree.

    Build with :func:`surface_index`. `spacing` is the median distance from a point to its nearest
    neighbour (metres), the cloud's own sampling scale.
    """

    points: np.ndarray
    normals: np.ndarray
    tree: object
    spacing: float


def surface_index(points: np.ndarray, k: int = 12) -> SurfaceIndex:
    """Normals by PCA over the k nearest neighbours of every point, and a KD-tree.

    Args:
        points: (N, 3) float64, metres (N ≥ 4).
        k: neighbours per normal.

    Raises:
        LiftDataError: fewer than 4 points or non-finite points.
    """
    from scipy.spatial import cKDTree

    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 4 or not np.all(np.isfinite(P)):
        raise LiftDataError(f"a surface needs at least 4 finite (N, 3) points, got {P.shape}")
    tree = cKDTree(P)
    k = min(k, len(P))
    dist, idx = tree.query(P, k=k)
    nb = P[idx] - P[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    return SurfaceIndex(P, normals, tree, float(np.median(dist[:, 1])) if k > 1 else 0.0)


def point_to_plane_residual(source: np.ndarray, surface: SurfaceIndex, motion: np.ndarray, tau: float) -> dict:
    """How well `motion · source` lies on `surface`: truncated point-to-plane distances.

    Every source point moved by `motion` is paired with its nearest surface point q (normal n); its
    residual is |n · (p − q)|, or τ when the pair is farther than τ apart (no overlap counts as
    the worst inlier, so a pose cannot score well by sliding the clouds apart).

    Args:
        source: (N, 3) float64 points, metres.
        surface: the target, from :func:`surface_index`.
        motion: (4, 4) transform applied to `source`.
        tau: truncation distance, metres (> 0).

    Returns:
        {"rms": sqrt(mean(min(r, τ)²)) metres, "overlap": share of points with a pair within τ}.
    """
    if not tau > 0:
        raise LiftDataError(f"tau must be > 0, got {tau}")
    M = np.asarray(motion, dtype=np.float64)
    P = np.asarray(source, dtype=np.float64) @ M[:3, :3].T + M[:3, 3]
    dist, idx = surface.tree.query(P, k=1, distance_upper_bound=tau)
    near = np.isfinite(dist)
    r = np.full(len(P), tau)
    if near.any():
        q, n = surface.points[idx[near]], surface.normals[idx[near]]
        r[near] = np.minimum(np.abs(np.einsum("ij,ij->i", P[near] - q, n)), tau)
    return {"rms": float(np.sqrt(np.mean(r * r))), "overlap": float(near.mean())}


__all__ = ["DenseIcpConfig", "SurfaceIndex", "multiscale_icp", "point_to_plane_residual", "scaled_voxels",
           "surface_index", "downsampled_cloud"]
