"""Real spherical harmonics in the 3DGS / gsplat convention (see docs/conventions.md, "Gaussians and SH").

The basis, its ordering and its signs are those of the INRIA 3DGS CUDA code and gsplat
(Sloan's "Efficient Spherical Harmonic Evaluation" constants): coefficient ``k = l² + l + m``
holds ``Y_lm`` with ``m = -l..l``, e.g. degree 1 is ``(-C1·y, C1·z, -C1·x)``. Colour is
``rgb(d) = max(0, 0.5 + Σ_k c_k · Y_k(d))`` with ``d`` the unit direction from the camera centre to
the Gaussian mean, in the coefficients' frame.
"""

from __future__ import annotations

import torch

from ..errors import LiftDataError

#: Degree-0 constant, 1 / (2·sqrt(pi)).
C0 = 0.28209479177387814
#: Degree-1 constant, sqrt(3 / (4·pi)).
C1 = 0.4886025119029199
_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)

#: Highest degree implemented (16 coefficients).
MAX_SH_DEGREE = 3


def num_sh_bases(degree: int) -> int:
    """Number of coefficients of an SH expansion up to `degree`: (degree + 1)².

    >>> [num_sh_bases(d) for d in range(4)]
    [1, 4, 9, 16]
    """
    return (int(degree) + 1) ** 2


def sh_degree_from_bases(num_bases: int) -> int:
    """Inverse of :func:`num_sh_bases`.

    Raises:
        LiftDataError: if `num_bases` is not a square between 1 and 16.

    >>> sh_degree_from_bases(9)
    2
    >>> sh_degree_from_bases(10)
    Traceback (most recent call last):
        ...
    lift_nb.errors.LiftDataError: SH coefficient count 10 is not (L+1)² for a degree L in 0..3
    """
    degree = int(round(num_bases**0.5)) - 1
    if degree < 0 or num_sh_bases(degree) != num_bases or degree > MAX_SH_DEGREE:
        raise LiftDataError(f"SH coefficient count {num_bases} is not (L+1)² for a degree L in 0..{MAX_SH_DEGREE}")
    return degree


def sh_basis(degree: int, dirs: torch.Tensor) -> torch.Tensor:
    """Real SH basis functions up to `degree` at unit directions.

    Args:
        degree: 0..3.
        dirs: (..., 3) unit directions (not re-normalised here).

    Returns:
        (..., (degree + 1)²) basis values, same dtype and device as `dirs`.

    >>> import torch
    >>> sh_basis(0, torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)).tolist()  # C0 = 1 / (2·sqrt(pi))
    [[0.28209479177387814]]
    >>> sh_basis(3, torch.zeros(5, 3)).shape
    torch.Size([5, 16])
    """
    if not 0 <= degree <= MAX_SH_DEGREE:
        raise LiftDataError(f"sh degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, C0)]
    if degree >= 1:
        out += [-C1 * y, C1 * z, -C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        xy, yz, xz = x * y, y * z, x * z
        out += [
            _C2[0] * xy,
            _C2[1] * yz,
            _C2[2] * (2.0 * zz - xx - yy),
            _C2[3] * xz,
            _C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            _C3[0] * y * (3.0 * xx - yy),
            _C3[1] * xy * z,
            _C3[2] * y * (4.0 * zz - xx - yy),
            _C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            _C3[4] * x * (4.0 * zz - xx - yy),
            _C3[5] * z * (xx - yy),
            _C3[6] * x * (xx - 3.0 * yy),
        ]
    return torch.stack(out, dim=-1)


def eval_sh(degree: int, coeffs: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Evaluate an SH expansion: Σ_k c_k · Y_k(d) over the first (degree + 1)² coefficients.

    This is the raw expansion, like gsplat's ``spherical_harmonics``; colour is
    :func:`sh_to_rgb` (adds 0.5 and clamps).

    Args:
        degree: degree to use, 0..3; must not exceed the degree the coefficients hold.
        coeffs: (..., K, 3) coefficients, K ≥ (degree + 1)².
        dirs: (..., 3) view directions, broadcastable against ``coeffs[..., 0, :]``; normalised here.

    Returns:
        (..., 3) values.

    A DC-only expansion is the same from every direction:

    >>> import torch
    >>> coeffs = torch.zeros(16, 3, dtype=torch.float64)
    >>> coeffs[0] = torch.tensor([1.0, -1.0, 0.0])
    >>> dirs = torch.tensor([[0.0, 0.0, 1.0], [1.0, 1.0, 0.0]], dtype=torch.float64)  # not unit: normalised
    >>> torch.allclose(eval_sh(3, coeffs, dirs), torch.tensor([[C0, -C0, 0.0]] * 2, dtype=torch.float64))
    True
    """
    n = num_sh_bases(degree)
    if coeffs.shape[-2] < n:
        raise LiftDataError(f"sh degree {degree} needs {n} coefficients, got {coeffs.shape[-2]}")
    basis = sh_basis(degree, torch.nn.functional.normalize(dirs, dim=-1))
    return (basis.unsqueeze(-1) * coeffs[..., :n, :]).sum(dim=-2)


def sh_to_rgb(degree: int, coeffs: torch.Tensor, dirs: torch.Tensor) -> torch.Tensor:
    """Colour of the 3DGS convention: max(0, 0.5 + eval_sh(degree, coeffs, dirs)); shapes as :func:`eval_sh`."""
    return torch.clamp_min(eval_sh(degree, coeffs, dirs) + 0.5, 0.0)


def rgb_to_sh_dc(rgb: torch.Tensor) -> torch.Tensor:
    """DC coefficient whose colour is `rgb` (any shape): (rgb − 0.5) / C0.

    >>> import torch
    >>> rgb_to_sh_dc(torch.tensor(0.5)).item()  # mid grey is the zero coefficient
    0.0
    >>> rgb = torch.tensor([0.0, 0.25, 1.0], dtype=torch.float64)
    >>> torch.allclose(sh_dc_to_rgb(rgb_to_sh_dc(rgb)), rgb)
    True
    """
    return (rgb - 0.5) / C0


def sh_dc_to_rgb(dc: torch.Tensor) -> torch.Tensor:
    """Colour of a DC-only expansion (any shape), before the clamp: 0.5 + C0·dc.

    >>> import torch
    >>> round(sh_dc_to_rgb(torch.tensor(1.0, dtype=torch.float64)).item(), 6)  # 0.5 + C0
    0.782095
    """
    return 0.5 + C0 * dc
