"""Quaternions, real-SH Wigner-D rotation and rigid transforms of Gaussian sets."""

from __future__ import annotations

import math

import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import (
    eval_sh,
    quat_multiply,
    quat_scale_to_covariance,
    quat_to_rotmat,
    rotate_sh,
    rotmat_to_quat,
    transform,
    wigner_d_real,
)
from lift_nb.testing import normal_gaussians, random_directions

D64 = torch.float64


def _rotvec_to_matrix(w: torch.Tensor) -> torch.Tensor:
    """Rodrigues in torch (differentiable away from 0), independent of the package."""
    theta = w.norm()
    k = w / theta
    Kx = torch.zeros(3, 3, dtype=w.dtype)
    Kx[0, 1], Kx[0, 2], Kx[1, 0], Kx[1, 2], Kx[2, 0], Kx[2, 1] = -k[2], k[1], k[2], -k[0], -k[1], k[0]
    return torch.eye(3, dtype=w.dtype) + torch.sin(theta) * Kx + (1 - torch.cos(theta)) * Kx @ Kx


def _random_rotation(seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return _rotvec_to_matrix(torch.randn(3, generator=g, dtype=D64) * 1.5)


def test_quat_to_rotmat_is_a_rotation_and_composes():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(2, 50, 4, generator=g, dtype=D64)
    Ra, Rb = quat_to_rotmat(a), quat_to_rotmat(b)
    eye = torch.eye(3, dtype=D64).expand(50, 3, 3)
    torch.testing.assert_close(Ra @ Ra.transpose(-1, -2), eye)
    torch.testing.assert_close(torch.linalg.det(Ra), torch.ones(50, dtype=D64))
    torch.testing.assert_close(quat_to_rotmat(quat_multiply(a, b)), Ra @ Rb)


def test_quat_matches_rodrigues():
    axis = torch.tensor([0.3, -0.5, 0.8], dtype=D64)
    axis = axis / axis.norm()
    angle = 1.1
    q = torch.cat([torch.tensor([math.cos(angle / 2)], dtype=D64), math.sin(angle / 2) * axis])
    torch.testing.assert_close(quat_to_rotmat(q), _rotvec_to_matrix(axis * angle))


@pytest.mark.parametrize("angle", [0.0, 0.7, math.pi - 1e-6, math.pi])
def test_rotmat_to_quat_round_trip_including_half_turns(angle):
    for axis in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0.6, -0.48, 0.64]):
        w = torch.tensor(axis, dtype=D64) * angle
        R = _rotvec_to_matrix(w) if angle > 0 else torch.eye(3, dtype=D64)
        q = rotmat_to_quat(R)
        assert torch.isfinite(q).all()
        torch.testing.assert_close(q.norm(), torch.tensor(1.0, dtype=D64))
        torch.testing.assert_close(quat_to_rotmat(q), R, atol=1e-10, rtol=0)


def test_rotmat_to_quat_gradcheck():
    w = torch.tensor([0.4, -1.2, 2.0], dtype=D64, requires_grad=True)
    torch.autograd.gradcheck(lambda v: rotmat_to_quat(_rotvec_to_matrix(v)), (w,))


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_rotated_field_is_field_at_rotated_direction(degree):
    """f'(d) = f(Rᵀ d) for random rotations and coefficients, on directions not used in the fit."""
    g = torch.Generator().manual_seed(degree)
    k = (degree + 1) ** 2
    coeffs = torch.randn(20, k, 3, generator=g, dtype=D64)
    d = random_directions(300, seed=5)
    for seed in range(3):
        R = _random_rotation(seed)
        rotated = rotate_sh(coeffs, R)
        lhs = eval_sh(degree, rotated[:, None], d[None])  # (20, 300, 3)
        rhs = eval_sh(degree, coeffs[:, None], (d @ R)[None])  # Rᵀ d as rows: d R
        torch.testing.assert_close(lhs, rhs, atol=1e-11, rtol=0)
        torch.testing.assert_close(rotated[:, 0], coeffs[:, 0])  # DC unchanged


def test_rotation_round_trip_and_composition():
    coeffs = torch.randn(10, 16, 3, generator=torch.Generator().manual_seed(3), dtype=D64)
    R1, R2 = _random_rotation(10), _random_rotation(11)
    torch.testing.assert_close(rotate_sh(rotate_sh(coeffs, R1), R1.T), coeffs, atol=1e-11, rtol=0)
    torch.testing.assert_close(rotate_sh(rotate_sh(coeffs, R2), R1), rotate_sh(coeffs, R1 @ R2), atol=1e-11, rtol=0)
    for D in wigner_d_real(R1, 3)[1:]:  # real Wigner-D matrices are orthogonal
        torch.testing.assert_close(D @ D.T, torch.eye(D.shape[0], dtype=D64), atol=1e-11, rtol=0)


def test_degree_one_block_is_the_permuted_rotation():
    # Y_1 = -C1 (y, -z, x): with P mapping (x, y, z) to (y, -z, x) up to sign, D_1 = P R Pᵀ.
    R = _random_rotation(4)
    P = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]], dtype=D64)
    torch.testing.assert_close(wigner_d_real(R, 1)[1], P @ R @ P.T, atol=1e-12, rtol=0)


def test_rotate_sh_gradcheck_wrt_rotation():
    coeffs = torch.randn(1, 16, 3, generator=torch.Generator().manual_seed(2), dtype=D64)
    w = torch.tensor([0.3, 0.2, -0.5], dtype=D64, requires_grad=True)
    torch.autograd.gradcheck(lambda v: rotate_sh(coeffs, _rotvec_to_matrix(v)), (w,))


def test_transform_moves_means_covariances_and_colours():
    gs = normal_gaussians(12)
    R = _random_rotation(7)
    t = torch.tensor([0.1, -0.2, 0.3], dtype=D64)
    T = torch.eye(4, dtype=D64)
    T[:3, :3], T[:3, 3] = R, t
    out = transform(gs, T)
    torch.testing.assert_close(out.means, gs.means @ R.T + t)
    cov = quat_scale_to_covariance(gs.quats, gs.log_scales)
    torch.testing.assert_close(quat_scale_to_covariance(out.quats, out.log_scales), R @ cov @ R.T)
    torch.testing.assert_close(out.log_scales, gs.log_scales)
    torch.testing.assert_close(out.opacity_logits, gs.opacity_logits)
    # The colour seen along R d after the motion equals the colour seen along d before it.
    d = random_directions(40, seed=5)
    torch.testing.assert_close(eval_sh(3, out.sh[:, None], (d @ R.T)[None]), eval_sh(3, gs.sh[:, None], d[None]))
    # T then T⁻¹ restores the set (quaternions up to sign).
    back = transform(out, torch.linalg.inv(T))
    torch.testing.assert_close(back.means, gs.means)
    torch.testing.assert_close(back.sh, gs.sh, atol=1e-11, rtol=0)
    torch.testing.assert_close(quat_to_rotmat(back.quats), quat_to_rotmat(gs.quats))


def test_transform_gradcheck_wrt_pose_parameters():
    gs = normal_gaussians(2, sh_degree=2, seed=1)

    def f(xi):
        T = torch.eye(4, dtype=D64)
        T = T.clone()
        T[:3, :3] = _rotvec_to_matrix(xi[3:])
        T[:3, 3] = xi[:3]
        out = transform(gs, T)
        return out.means, out.quats, out.sh

    xi = torch.tensor([0.01, -0.02, 0.03, 0.2, -0.1, 0.3], dtype=D64, requires_grad=True)
    torch.autograd.gradcheck(f, (xi,))


def test_transform_rejects_bad_matrix():
    with pytest.raises(LiftDataError, match="4, 4"):
        transform(normal_gaussians(12), torch.eye(3, dtype=D64))
