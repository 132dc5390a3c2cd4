"""Rigid motion of a Gaussian set, differentiable with respect to the transform."""

from __future__ import annotations

import torch

from ..errors import LiftDataError
from .container import Gaussians
from .quaternion import quat_multiply, rotmat_to_quat
from .sh_rotation import rotate_sh


def transform(gaussians: Gaussians, T: torch.Tensor) -> Gaussians:
    """Apply a rigid transform X' = R X + t to every Gaussian.

    Means move, orientations rotate (q' = q_R ⊗ q, so Σ' = R Σ Rᵀ; scales and opacities are
    unchanged) and the SH colour field rotates with the object (c' = D(R) c, so the colour seen
    along direction R·d afterwards equals the colour seen along d before).

    Args:
        gaussians: the set, in the frame T maps from.
        T: (4, 4) rigid transform (column vectors, docs/conventions.md), e.g. ``rel`` or
            ``obj_to_cam``; gradients flow into it, so it may come from an se(3) exponential.

    Returns:
        A new Gaussians in the frame T maps to (same dtype and device as `gaussians`).
    """
    if not isinstance(T, torch.Tensor) or T.shape != (4, 4):
        shape = tuple(T.shape) if hasattr(T, "shape") else type(T)
        raise LiftDataError(f"transform: T must be a (4, 4) torch tensor, got {shape}")
    T = T.to(dtype=gaussians.dtype, device=gaussians.device)
    R, t = T[:3, :3], T[:3, 3]
    means = gaussians.means @ R.T + t
    quats = quat_multiply(rotmat_to_quat(R).expand_as(gaussians.quats), gaussians.quats)
    sh = rotate_sh(gaussians.sh, R)
    return Gaussians(means, quats, gaussians.log_scales, gaussians.opacity_logits, sh)
