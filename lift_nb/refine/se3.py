"""se(3) ↔ SE(3) in torch, differentiable, one convention (docs/conventions.md).

ξ = (ρ, ω): translation part first, rotation vector second (kornia's `Se3` order),
exp(ξ) = [[R, V ρ], [0, 1]] with R = exp(ω^) (Rodrigues) and V the left Jacobian of SO(3).
Column vectors. Small angles use Taylor expansions so gradients stay finite at ξ = 0.
"""

from __future__ import annotations

import torch


def hat(w: torch.Tensor) -> torch.Tensor:
    """(..., 3) → (..., 3, 3) skew-symmetric matrices, hat(w) @ x = w × x.

    >>> import torch
    >>> hat(torch.tensor([1.0, 2.0, 3.0])).tolist()
    [[0.0, -3.0, 2.0], [3.0, 0.0, -1.0], [-2.0, 1.0, 0.0]]
    >>> w, x = torch.tensor([0.3, -0.1, 0.2]), torch.tensor([1.0, 2.0, -1.0])
    >>> torch.allclose(hat(w) @ x, torch.linalg.cross(w, x))
    True
    """
    z = torch.zeros_like(w[..., 0])
    return torch.stack([
        torch.stack([z, -w[..., 2], w[..., 1]], -1),
        torch.stack([w[..., 2], z, -w[..., 0]], -1),
        torch.stack([-w[..., 1], w[..., 0], z], -1),
    ], -2)


def _coefficients(theta2: torch.Tensor):
    """A = sin θ/θ, B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³, with series near 0."""
    small = theta2 < 1e-8
    t2 = torch.where(small, torch.ones_like(theta2), theta2)
    t = torch.sqrt(t2)
    A = torch.where(small, 1 - theta2 / 6, torch.sin(t) / t)
    B = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(t)) / t2)
    C = torch.where(small, 1.0 / 6 - theta2 / 120, (t - torch.sin(t)) / (t2 * t))
    return A, B, C


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors (radians) → (..., 3, 3) rotation matrices (Rodrigues).

    A quarter turn about +z maps +x onto +y:

    >>> import math, torch
    >>> R = so3_exp(torch.tensor([0.0, 0.0, math.pi / 2], dtype=torch.float64))
    >>> torch.allclose(R, torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64))
    True
    >>> so3_exp(torch.zeros(3)).tolist()  # the zero vector is the identity
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    A, B, _ = _coefficients((w * w).sum(-1))
    W = hat(w)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand(W.shape)
    return eye + A[..., None, None] * W + B[..., None, None] * (W @ W)


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """(..., 6) tangent vectors (ρ, ω) → (..., 4, 4) rigid transforms [[R, V ρ], [0, 1]].

    Args:
        xi: (..., 6) float tensor: ρ (translation part, metres when applied to metric points) then
            ω (rotation vector, radians).

    Returns:
        (..., 4, 4) transforms, same dtype and device as `xi`, acting on column vectors.

    With ω = 0 the translation is ρ itself; batches keep their leading shape:

    >>> import torch
    >>> T = se3_exp(torch.tensor([0.1, 0.2, 0.3, 0.0, 0.0, 0.0], dtype=torch.float64))
    >>> T[:3, 3].tolist(), torch.equal(T[:3, :3], torch.eye(3, dtype=torch.float64))
    ([0.1, 0.2, 0.3], True)
    >>> se3_exp(torch.zeros(5, 6)).shape
    torch.Size([5, 4, 4])
    """
    rho, w = xi[..., :3], xi[..., 3:]
    A, B, C = _coefficients((w * w).sum(-1))
    W = hat(w)
    WW = W @ W
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand(W.shape)
    R = eye + A[..., None, None] * W + B[..., None, None] * WW
    V = eye + B[..., None, None] * W + C[..., None, None] * WW
    t = (V @ rho[..., None])[..., 0]
    top = torch.cat([R, t[..., None]], -1)
    bottom = torch.zeros(*xi.shape[:-1], 1, 4, dtype=xi.dtype, device=xi.device)
    bottom[..., 0, 3] = 1
    return torch.cat([top, bottom], -2)


def se3_log(T: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) rigid transforms → (..., 6) tangent vectors (ρ, ω); rotation angle < π.

    The inverse of :func:`se3_exp` (for rotation angles below π):

    >>> import math, torch
    >>> xi = torch.tensor([0.1, -0.2, 0.3, 0.4, 0.5, -0.6], dtype=torch.float64)
    >>> torch.allclose(se3_log(se3_exp(xi)), xi)
    True
    >>> T = torch.eye(4, dtype=torch.float64)  # a quarter turn about +z
    >>> T[:3, :3] = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    >>> [round(v, 6) for v in se3_log(T)[3:].tolist()] == [0.0, 0.0, round(math.pi / 2, 6)]
    True
    """
    R, t = T[..., :3, :3], T[..., :3, 3]
    cos = ((R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1 + 1e-7, 1 - 1e-7)
    theta = torch.acos(cos)
    vee = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    small = theta < 1e-4
    scale = torch.where(small, 0.5 + theta ** 2 / 12, theta / (2 * torch.sin(torch.where(small, torch.ones_like(theta), theta))))
    w = scale[..., None] * vee
    A, B, C = _coefficients((w * w).sum(-1))
    W = hat(w)
    eye = torch.eye(3, dtype=T.dtype, device=T.device).expand(W.shape)
    V = eye + B[..., None, None] * W + C[..., None, None] * (W @ W)
    rho = torch.linalg.solve(V, t[..., None])[..., 0]
    return torch.cat([rho, w], -1)
