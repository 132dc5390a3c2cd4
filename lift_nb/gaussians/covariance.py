"""3D covariance of a Gaussian from its rotation and scale."""

from __future__ import annotations

import torch

from .quaternion import quat_to_rotmat


def quat_scale_to_matrix(quats: torch.Tensor, log_scales: torch.Tensor) -> torch.Tensor:
    """The factor M = R(q) · diag(exp(log_scales)) with Σ = M Mᵀ.

    Args:
        quats: (..., 4) (w, x, y, z), normalised here.
        log_scales: (..., 3) natural-log standard deviations along the Gaussian's own axes, metres.

    Returns:
        (..., 3, 3) M; column i is axis i of the Gaussian scaled by its standard deviation.
    """
    return quat_to_rotmat(quats) * torch.exp(log_scales)[..., None, :]


def quat_scale_to_covariance(quats: torch.Tensor, log_scales: torch.Tensor) -> torch.Tensor:
    """Covariance Σ = R S² Rᵀ, (..., 3, 3) in m², in the frame of the means (shapes as above)."""
    M = quat_scale_to_matrix(quats, log_scales)
    return M @ M.transpose(-1, -2)
