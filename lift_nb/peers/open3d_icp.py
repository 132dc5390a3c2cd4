"""Open3D ICP peers: point-to-plane ICP (`icp`) and colored ICP (`colored-icp`, Park et al. 2017).

Both register the masked frame-t cloud onto the frame-t+1 cloud, coarse to fine over three voxel
sizes (1/12, 1/25, 1/50 of the object's size), with correspondence distances of 2.5 voxels, a
Tukey robust kernel of one voxel, and the constant-velocity prediction as the initial transform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..harness.registry import register_method
from ..register.dense import DenseIcpConfig, multiscale_icp
from .common import PeerConfig, PeerTracker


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


class _Icp(PeerTracker):
    config_class = IcpConfig
    colored = False

    def register(self, prev, curr, init):
        cfg = self.config
        schedule = DenseIcpConfig(voxel_fractions=tuple(cfg.voxel_fractions), iterations=tuple(cfg.iterations),
                                  max_corr_voxels=cfg.max_corr_voxels, kernel_voxels=cfg.kernel_voxels,
                                  lambda_geometric=cfg.lambda_geometric)
        T, info = multiscale_icp(prev.points, curr.points, init, self.size, schedule, prev.colors, curr.colors,
                                 colored=self.colored, caches=(prev.cache, curr.cache))
        if not info.pop("ok"):
            return init, info, False
        ok = bool(info["fitness"] >= cfg.min_fitness and np.all(np.isfinite(T)))
        return T, info, ok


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
