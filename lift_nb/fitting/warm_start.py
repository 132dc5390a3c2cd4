"""Warm start: frame t+1's Gaussians from frame t's trained ones, moved by a motion, then a short update.

    g0 = warm_start_gaussians(prev_gaussians, motion, lf, mask, cloud, config.gaussians.warm_start,
                              config.gaussians.init)
    res = train_gaussians(lf, g0, warm_train_config(config.gaussians.train, config.gaussians.warm_start))

Pure functions: nothing here reads or keeps tracker state. The motion is frame t → t+1 in the centre
camera frame (docs/conventions.md: X_{t+1} = motion · X_t), e.g. the constant-velocity prediction or
a registration result. What it costs and buys, measured: lift_nb/fitting/design.md#warm-start.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch

from ..errors import LiftDataError
from ..gaussians import Gaussians, transform
from ..gaussians.sh import num_sh_bases, rgb_to_sh_dc
from ..lightfield import LightField
from ..pointcloud import PointCloud
from .config import SHInitConfig, TrainConfig, WarmStartConfig
from .points import centre_mask_or_raise, centre_pixels, depth_inliers, stratified_indices

__all__ = ["inside_mask", "move_gaussians", "uncovered_points", "warm_start_gaussians", "warm_train_config"]


def move_gaussians(gaussians: Gaussians, motion) -> Gaussians:
    """The Gaussians moved rigidly by `motion` ((4, 4) numpy or torch, applied in float64):
    means X' = R X + t, orientations q' = q_R ⊗ q, SH rotated with the object
    (:func:`lift_nb.gaussians.transform`); scales and opacities unchanged. Detached, float32, CPU."""
    T = torch.as_tensor(np.asarray(motion, dtype=np.float64) if not torch.is_tensor(motion) else motion,
                        dtype=torch.float64)
    if T.shape != (4, 4) or not bool(torch.isfinite(T).all()):
        raise LiftDataError(f"motion must be a finite (4, 4) transform, got shape {tuple(T.shape)}")
    R = T[:3, :3]
    if not torch.allclose(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-5) or float(torch.det(R)) <= 0:
        raise LiftDataError("motion's rotation block is not a rotation")
    g = gaussians.detach().to(device="cpu", dtype=torch.float64)
    return transform(g, T).to(dtype=torch.float32)


def inside_mask(points: np.ndarray, lf: LightField, mask: np.ndarray, margin: int) -> np.ndarray:
    """(N,) bool: the centre-frame points project in front of the centre camera into `mask` dilated by
    `margin` pixels (nearest pixel)."""
    mask = np.asarray(mask, dtype=bool)
    if margin > 0:
        from scipy.ndimage import binary_dilation

        mask = binary_dilation(mask, iterations=int(margin))
    P = np.asarray(points, dtype=np.float64)
    z = P[:, 2]
    zs = np.where(z > 1e-9, z, 1.0)
    K = np.asarray(lf.K, dtype=np.float64)
    x = np.rint(K[0, 0] * P[:, 0] / zs + K[0, 1] * P[:, 1] / zs + K[0, 2]).astype(np.int64)
    y = np.rint(K[1, 1] * P[:, 1] / zs + K[1, 2]).astype(np.int64)
    ok = (z > 1e-9) & (x >= 0) & (x < mask.shape[1]) & (y >= 0) & (y < mask.shape[0])
    out = np.zeros(len(P), bool)
    out[ok] = mask[y[ok], x[ok]]
    return out


def uncovered_points(centres: np.ndarray, cloud_points: np.ndarray, distance: float) -> tuple[np.ndarray, float]:
    """Cloud points that no centre covers: (indices of the points farther than `distance` × the median
    nearest-neighbour spacing of the centres from every centre, that spacing in metres)."""
    from scipy.spatial import cKDTree

    centres = np.asarray(centres, dtype=np.float64)
    tree = cKDTree(centres)
    if len(centres) >= 2:
        spacing = float(np.median(tree.query(centres, k=2)[0][:, 1]))
    else:
        spacing = 0.0
    if spacing <= 0 or len(cloud_points) == 0:
        return np.zeros(0, np.int64), spacing
    d, _ = tree.query(np.asarray(cloud_points, dtype=np.float64), k=1)
    return np.nonzero(d > distance * spacing)[0].astype(np.int64), spacing


def warm_start_gaussians(
    previous: Gaussians,
    motion,
    lf: LightField,
    mask: np.ndarray | None,
    cloud: PointCloud | None,
    config: WarmStartConfig | None = None,
    init: SHInitConfig | None = None,
) -> Gaussians:
    """Frame t+1's starting Gaussians: frame t's (trained) ones moved by `motion`, pruned against the
    new frame's mask and completed from its cloud.

    1. Move (:func:`move_gaussians`): means, rotations and SH with the object.
    2. With ``config.prune_outside_mask``: drop the moved Gaussians whose centre projects outside the
       new centre-view mask dilated by ``config.mask_margin`` px (kept all when that would drop all).
    3. With ``config.add_new_points`` and a cloud: the cloud's depth inliers (``init.depth_outlier_k``)
       that no kept centre covers (:func:`uncovered_points`) become new Gaussians, subsampled to the
       kept set's density (stratified over the centre image), isotropic with the SH
       initialisation's scale rule (``init.footprint_scale`` · z/f · sqrt(cloud / Gaussians)), opacity
       ``init.init_opacity``, the cloud's colour as DC and zero higher SH; at most
       ``init.max_gaussians`` in all.

    Args:
        previous: frame t's Gaussians, centre camera frame.
        motion: (4, 4) frame t → t+1 motion, centre camera frame (numpy or torch).
        lf: frame t+1's light field (K, and the centre mask when `mask` is None).
        mask: (H, W) bool centre-view mask of frame t+1 (None: ``lf.masks`` at the centre).
        cloud: frame t+1's object point cloud (centre camera frame), or None (nothing is added).
        config: WarmStartConfig (default WarmStartConfig()).
        init: the SH initialisation's settings, for the added Gaussians (default SHInitConfig()).

    Returns:
        Gaussians (float32, CPU, detached) with `previous`'s SH degree.

    Raises:
        LiftDataError: an empty `previous`, a non-rigid or non-finite motion, a missing mask.
    """
    cfg = (config or WarmStartConfig()).validate()
    icfg = (init or SHInitConfig()).validate()
    if not isinstance(previous, Gaussians) or len(previous) == 0:
        raise LiftDataError("warm_start_gaussians needs the previous frame's non-empty Gaussians")
    g = move_gaussians(previous, motion)
    need_mask = cfg.prune_outside_mask
    mask = centre_mask_or_raise(lf, mask) if need_mask or mask is not None else None
    if cfg.prune_outside_mask:
        keep = inside_mask(g.means.double().numpy(), lf, mask, cfg.mask_margin)
        if keep.any() and not keep.all():
            g = g[torch.from_numpy(keep)]
    if not cfg.add_new_points or cloud is None or len(cloud) == 0:
        return g
    P = np.asarray(cloud.points, dtype=np.float64)
    inl = np.nonzero(depth_inliers(P[:, 2], icfg.depth_outlier_k))[0]
    cand, _spacing = uncovered_points(g.means.double().numpy(), P[inl], cfg.add_distance)
    room = icfg.max_gaussians - len(g)
    if len(cand) == 0 or room <= 0:
        return g
    idx = inl[cand]
    # as dense as the kept Gaussians are on the cloud: one new Gaussian per len(cloud)/len(g) points
    density = min(1.0, len(g) / max(len(inl), 1))
    cap = min(room, max(1, round(len(idx) * density)))
    pick = stratified_indices(centre_pixels(cloud.subset(idx), lf.K), cap, seed=0)
    idx = idx[pick]
    f = 0.5 * (lf.K[0, 0] + lf.K[1, 1])
    scale = icfg.footprint_scale * P[idx, 2] / f * math.sqrt(1.0 / max(density, 1e-9))
    colours = (torch.full((len(idx), 3), 0.5) if cloud.colors is None
               else torch.as_tensor(cloud.colors[idx], dtype=torch.float32))
    n = len(idx)
    sh = torch.zeros(n, num_sh_bases(g.sh_degree), 3)
    sh[:, 0] = rgb_to_sh_dc(colours)
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1.0
    added = Gaussians(
        means=torch.as_tensor(P[idx], dtype=torch.float32),
        quats=quats,
        log_scales=torch.log(torch.as_tensor(scale, dtype=torch.float32))[:, None].expand(n, 3).clone(),
        opacity_logits=torch.full((n,), math.log(icfg.init_opacity / (1.0 - icfg.init_opacity))),
        sh=sh,
    )
    return Gaussians.cat([g, added])


def warm_train_config(train: TrainConfig, warm: WarmStartConfig) -> TrainConfig:
    """The short update's TrainConfig: `train` with ``steps`` and ``sh_unfreeze_every`` from `warm`
    (every other setting, early stopping included, is `train`'s)."""
    return replace(train, steps=warm.steps, sh_unfreeze_every=warm.sh_unfreeze_every).validate()
