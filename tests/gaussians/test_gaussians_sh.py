"""SH basis and evaluation against gsplat's pure-torch reference (which runs on CPU)."""

from __future__ import annotations

import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import C0, eval_sh, rgb_to_sh_dc, sh_basis, sh_dc_to_rgb, sh_degree_from_bases, sh_to_rgb
from lift_nb.testing import random_directions

gsplat_impl = pytest.importorskip("gsplat.cuda._torch_impl", reason="gsplat not installed")


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_basis_matches_gsplat(degree):
    d = random_directions(200)
    k = (degree + 1) ** 2
    ours = sh_basis(degree, d)
    ref = gsplat_impl._eval_sh_bases_fast(k, d)
    assert ours.shape == (200, k)
    torch.testing.assert_close(ours, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_eval_sh_matches_gsplat_with_unnormalised_dirs(degree):
    g = torch.Generator().manual_seed(1)
    coeffs = torch.randn(50, 16, 3, generator=g, dtype=torch.float64)
    dirs = torch.randn(50, 3, generator=g, dtype=torch.float64) * 3.0  # eval_sh normalises
    ours = eval_sh(degree, coeffs, dirs)
    ref = gsplat_impl._spherical_harmonics(degree, dirs, coeffs)
    torch.testing.assert_close(ours, ref, rtol=0, atol=1e-12)


def test_dc_colour_convention():
    rgb = torch.tensor([[0.0, 0.25, 1.0]], dtype=torch.float64)
    dc = rgb_to_sh_dc(rgb)
    torch.testing.assert_close(sh_dc_to_rgb(dc), rgb)
    torch.testing.assert_close(dc, (rgb - 0.5) / 0.28209479177387814)
    # DC colour is independent of the direction and clamps at 0.
    coeffs = torch.zeros(1, 4, 3, dtype=torch.float64)
    coeffs[:, 0] = torch.tensor([-10.0, 0.0, 1.0])
    out = sh_to_rgb(1, coeffs, random_directions(1))
    torch.testing.assert_close(out, torch.tensor([[0.0, 0.5, 0.5 + C0]], dtype=torch.float64))


def test_degree_one_sign_convention():
    # 3DGS: Y_1 = (-C1 y, C1 z, -C1 x); a +z coefficient brightens views looking along +z.
    coeffs = torch.zeros(1, 4, 3, dtype=torch.float64)
    coeffs[0, 2] = 2.0
    forward = sh_to_rgb(1, coeffs, torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64))
    backward = sh_to_rgb(1, coeffs, torch.tensor([[0.0, 0.0, -1.0]], dtype=torch.float64))
    assert float(forward[0, 0]) == pytest.approx(0.5 + 2 * 0.4886025119029199)
    assert float(backward[0, 0]) == 0.0  # 0.5 − 0.977, clamped


def test_bad_degrees():
    with pytest.raises(LiftDataError):
        sh_degree_from_bases(5)
    with pytest.raises(LiftDataError):
        sh_basis(4, random_directions(2))
    with pytest.raises(LiftDataError):
        eval_sh(3, torch.zeros(2, 9, 3), random_directions(2))
