"""Quaternion helpers in torch, differentiable: (w, x, y, z), Hamilton product (docs/conventions.md)."""

from __future__ import annotations

import torch


def normalize_quat(q: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """(..., 4) quaternions scaled to unit norm (norm clamped at `eps` so zeros stay finite).

    >>> import torch
    >>> normalize_quat(torch.tensor([2.0, 0.0, 0.0, 0.0])).tolist()
    [1.0, 0.0, 0.0, 0.0]
    """
    return q / q.norm(dim=-1, keepdim=True).clamp_min(eps)


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a ⊗ b of (..., 4) (w, x, y, z) quaternions; R(a ⊗ b) = R(a) R(b).

    >>> import torch
    >>> i, j = torch.tensor([0.0, 1.0, 0.0, 0.0]), torch.tensor([0.0, 0.0, 1.0, 0.0])
    >>> quat_multiply(i, j).tolist()  # i ⊗ j = k
    [0.0, 0.0, 0.0, 1.0]
    """
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of (..., 4) quaternions (normalised first): (..., 3, 3), acting on column vectors.

    A quarter turn about +z, q = (cos 45°, 0, 0, sin 45°), maps +x onto +y:

    >>> import math, torch
    >>> q = torch.tensor([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)], dtype=torch.float64)
    >>> R = quat_to_rotmat(q)
    >>> torch.allclose(R, torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64))
    True
    >>> torch.allclose(quat_to_rotmat(2 * q), R)  # the norm does not matter
    True
    """
    w, x, y, z = normalize_quat(q).unbind(-1)
    row0 = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], dim=-1)
    row1 = torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], dim=-1)
    row2 = torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def rotmat_to_quat(R: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (w, x, y, z) of (..., 3, 3) rotation matrices, differentiable.

    Shepperd's method: of the four algebraically equivalent formulas the one with the largest
    square-root argument is used, so the division is always by a number ≥ 1/2 and the gradient
    stays finite. The sign is chosen per branch (q and −q are the same rotation).

    >>> import torch
    >>> rotmat_to_quat(torch.eye(3)).tolist()
    [1.0, 0.0, 0.0, 0.0]
    >>> q = normalize_quat(torch.tensor([0.9, 0.1, -0.3, 0.2], dtype=torch.float64))
    >>> torch.allclose(rotmat_to_quat(quat_to_rotmat(q)), q)  # w is the largest part, so the same sign
    True
    """
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    # 4·(component)² for each candidate largest component; clamped so unused branches stay finite.
    args = torch.stack([1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], dim=-1)
    roots = torch.sqrt(args.clamp_min(1e-12))  # 2·|component|
    r_w, r_x, r_y, r_z = roots.unbind(-1)
    cands = torch.stack(
        [
            torch.stack([r_w * r_w, m21 - m12, m02 - m20, m10 - m01], dim=-1) / (2 * r_w[..., None]),
            torch.stack([m21 - m12, r_x * r_x, m01 + m10, m02 + m20], dim=-1) / (2 * r_x[..., None]),
            torch.stack([m02 - m20, m01 + m10, r_y * r_y, m12 + m21], dim=-1) / (2 * r_y[..., None]),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, r_z * r_z], dim=-1) / (2 * r_z[..., None]),
        ],
        dim=-2,
    )  # (..., 4 branches, 4)
    best = args.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    return normalize_quat(q)
