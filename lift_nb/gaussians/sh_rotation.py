"""Rotation of real SH coefficients (Wigner-D matrices in the 3DGS real basis), degrees 0..3.

Rotating a colour field f by R gives f'(d) = f(Rᵀ d). Each degree-l block of the basis spans a
rotation-invariant space, so there is a (2l+1)×(2l+1) matrix D_l(R) with

    Y_l(Rᵀ d) = Y_l(d) · D_l(R)        (Y_l as a row vector)

and the rotated coefficients are c'_l = D_l(R) · c_l. We obtain D_l exactly by sampling: on a fixed
set of P well-spread unit directions, Y_l(Rᵀ p) = Y_l(p) · D_l, and Y_l(p) (P × (2l+1)) has full
column rank, so D_l = pinv(Y_l(p)) · Y_l(Rᵀ p). The pseudo-inverse is a constant (computed once in
float64); Y_l(Rᵀ p) is a polynomial in R, so D_l is exact up to rounding and differentiable with
respect to R in torch (usable inside pose refinement). D_0 = 1: the DC colour does not rotate.
"""

from __future__ import annotations

import math
from functools import lru_cache

import torch

from ..errors import LiftDataError
from .sh import MAX_SH_DEGREE, sh_basis, sh_degree_from_bases

_NUM_SAMPLES = 48


def _fibonacci_sphere(n: int) -> torch.Tensor:
    i = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1.0 - 2.0 * i / n
    r = torch.sqrt(1.0 - z * z)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], dim=-1)


@lru_cache(maxsize=None)
def _sampling_operators(dtype: torch.dtype, device: str):
    """(sample directions (P, 3), [pinv of Y_l(samples), l = 1..3]) in `dtype` on `device`."""
    dirs = _fibonacci_sphere(_NUM_SAMPLES)
    basis = sh_basis(MAX_SH_DEGREE, dirs)
    pinvs = []
    for l in range(1, MAX_SH_DEGREE + 1):
        block = basis[:, l * l : (l + 1) * (l + 1)]
        pinvs.append(torch.linalg.pinv(block).to(dtype=dtype, device=device))
    return dirs.to(dtype=dtype, device=device), pinvs


def wigner_d_real(R: torch.Tensor, degree: int) -> list[torch.Tensor]:
    """Per-degree rotation matrices of the real SH coefficients.

    Args:
        R: (..., 3, 3) rotation matrices (column-vector convention).
        degree: highest degree, 0..3.

    Returns:
        List of `degree + 1` tensors; entry l is (..., 2l+1, 2l+1) with c'_l = D_l c_l.
    """
    if not 0 <= degree <= MAX_SH_DEGREE:
        raise LiftDataError(f"sh degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
    if R.shape[-2:] != (3, 3):
        raise LiftDataError(f"rotation must have shape (..., 3, 3), got {tuple(R.shape)}")
    ones = torch.ones(R.shape[:-2] + (1, 1), dtype=R.dtype, device=R.device)
    if degree == 0:
        return [ones]
    dirs, pinvs = _sampling_operators(R.dtype, str(R.device))
    # Rᵀ p for every sample p, as rows: p · R.
    rotated = torch.einsum("pi,...ij->...pj", dirs, R)
    basis = sh_basis(degree, rotated)  # (..., P, (degree+1)²)
    out = [ones]
    for l in range(1, degree + 1):
        out.append(pinvs[l - 1] @ basis[..., l * l : (l + 1) * (l + 1)])
    return out


def rotate_sh(coeffs: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """Rotate SH coefficients so that the rotated field is f'(d) = f(Rᵀ d).

    Args:
        coeffs: (..., K, 3) with K = (L+1)², L ≤ 3.
        R: (3, 3) one rotation for all, or (..., 3, 3) broadcastable against ``coeffs[..., 0, 0]``.

    Returns:
        (..., K, 3) rotated coefficients (the DC block is unchanged).
    """
    degree = sh_degree_from_bases(coeffs.shape[-2])
    if degree == 0:
        return coeffs
    blocks = wigner_d_real(R.to(coeffs.dtype), degree)
    out = [coeffs[..., :1, :]]
    for l in range(1, degree + 1):
        out.append(blocks[l] @ coeffs[..., l * l : (l + 1) * (l + 1), :])
    return torch.cat(out, dim=-2)
