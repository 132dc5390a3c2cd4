"""Open3D ICP peers: point-to-plane ICP (`icp`) and colored ICP (`colored-icp`, Park et al. 2017).

Both register the masked frame-t cloud onto the frame-t+1 cloud, coarse to fine over three voxel
sizes (1/12, 1/25, 1/50 of the object's size), with correspondence distances of 2.5 voxels, a
Tukey robust kernel of one voxel, and the constant-velocity prediction as the initial transform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..harness.registry import register_method
from ..register.coarse import open3d_threads
from .common import Observation, PeerConfig, PeerTracker, scaled_voxels


@dataclass
class IcpConfig(PeerConfig):
    """PeerConfig plus the ICP schedule.

    Attributes:
        voxel_fractions: coarse-to-fine voxel sizes as fractions of the object size.
        iterations: ICP iterations per level.
        max_corr_voxels: correspondence distance in voxels of the level.
        kernel_voxels: Tukey kernel width in voxels.
        min_fitness: share of source points with a correspondence below which the result is rejected.
        lambda_geometric: colored ICP's weight of the geometric term (Open3D's default 0.968).
    """

    voxel_fractions: tuple = (1 / 12, 1 / 25, 1 / 50)
    iterations: tuple = (40, 30, 20)
    max_corr_voxels: float = 2.5
    kernel_voxels: float = 1.0
    min_fitness: float = 0.3
    lambda_geometric: float = 0.968


def _cloud(obs: Observation, voxel: float):
    """Downsampled cloud with normals (towards the camera) and colours, cached per voxel size."""
    import open3d as o3d

    key = ("pcd", round(voxel, 7))
    if key not in obs.cache:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(obs.points))
        pcd.colors = o3d.utility.Vector3dVector(np.clip(obs.colors, 0, 1))
        down = pcd.voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
        down.orient_normals_towards_camera_location(np.zeros(3))
        obs.cache[key] = down
    return obs.cache[key]


class _Icp(PeerTracker):
    config_class = IcpConfig
    colored = False

    def register(self, prev, curr, init):
        # Open3D sums the ICP normal equations over its TBB threads (parallel reduction, not in a
        # fixed order), so runs differed in the last bits (~1e-15) from one run to the next, whatever
        # OMP_NUM_THREADS says. One thread for the solve makes `--method icp` and `colored-icp`
        # bitwise reproducible; the clouds are small (no measurable slowdown: ~45 ms/frame either way
        # on 2 cores at 160x120).
        with open3d_threads(1):
            return self._register(prev, curr, init)

    def _register(self, prev, curr, init):
        import open3d as o3d

        reg = o3d.pipelines.registration
        cfg = self.config
        T = np.asarray(init, dtype=np.float64).copy()
        levels = []
        res = None
        for voxel, iters in zip(scaled_voxels(self.size, cfg.voxel_fractions), cfg.iterations):
            src, tgt = _cloud(prev, voxel), _cloud(curr, voxel)
            if len(src.points) < 10 or len(tgt.points) < 10:
                continue
            kernel = reg.TukeyLoss(k=cfg.kernel_voxels * voxel)
            crit = reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=int(iters))
            dist = cfg.max_corr_voxels * voxel
            before = reg.evaluate_registration(src, tgt, dist, T)
            try:
                if self.colored:
                    est = reg.TransformationEstimationForColoredICP(cfg.lambda_geometric, kernel)
                    out = reg.registration_colored_icp(src, tgt, dist, T, est, crit)
                else:
                    est = reg.TransformationEstimationPointToPlane(kernel)
                    out = reg.registration_icp(src, tgt, dist, T, est, crit)
            except RuntimeError:  # Open3D raises when no point has a correspondence at this level
                levels.append({"voxel_m": voxel, "fitness_before": float(before.fitness), "rejected": True,
                               "error": "no correspondences"})
                res = before
                continue
            level = {"voxel_m": voxel, "fitness_before": float(before.fitness), "fitness": float(out.fitness),
                     "inlier_rmse": float(out.inlier_rmse), "points": [len(src.points), len(tgt.points)]}
            # A level whose solve runs away (a sparse coarse cloud of a box: point-to-plane is
            # under-constrained along its edges) is discarded and the next level starts from before it.
            if out.fitness < 0.5 * before.fitness or not np.all(np.isfinite(out.transformation)):
                level["rejected"] = True
                res = before
            else:
                res = out
                T = np.asarray(out.transformation).copy()
            levels.append(level)
        if res is None:
            return init, {"levels": levels}, False
        ok = bool(res.fitness >= cfg.min_fitness and np.all(np.isfinite(T)))
        return T, {"levels": levels, "fitness": float(res.fitness), "inlier_rmse": float(res.inlier_rmse)}, ok


@register_method
class IcpTracker(_Icp):
    """Point-to-plane ICP on the masked depth (Open3D `registration_icp`)."""

    name = "icp"
    help = "Open3D point-to-plane ICP, multi-scale, Tukey kernel, frame to frame"


@register_method
class ColoredIcpTracker(_Icp):
    """Colored ICP (photometric + geometric) on the masked RGB-D cloud (Open3D `registration_colored_icp`)."""

    name = "colored-icp"
    help = "Open3D colored ICP (Park 2017), multi-scale, Tukey kernel, frame to frame"
    colored = True
