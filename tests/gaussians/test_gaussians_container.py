"""The Gaussians container: validation, helpers, covariance."""

from __future__ import annotations

import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import C0, Gaussians, quat_scale_to_covariance

gsplat_impl = pytest.importorskip("gsplat.cuda._torch_impl", reason="gsplat not installed")


def test_from_points_and_activations():
    means = torch.tensor([[0.0, 0.0, 1.0], [0.1, 0.2, 0.5]])
    rgb = torch.tensor([[1.0, 0.5, 0.0], [0.2, 0.3, 0.4]])
    g = Gaussians.from_points(means, rgb=rgb, scale=0.01, opacity=0.3, sh_degree=2)
    assert len(g) == 2 and g.sh_degree == 2 and g.sh.shape == (2, 9, 3)
    torch.testing.assert_close(g.opacities, torch.full((2,), 0.3))
    torch.testing.assert_close(g.scales, torch.full((2, 3), 0.01))
    torch.testing.assert_close(0.5 + C0 * g.sh[:, 0], rgb)
    assert (g.sh[:, 1:] == 0).all()


def test_validation_names_the_field():
    ok = Gaussians.from_points(torch.zeros(3, 3))
    with pytest.raises(LiftDataError, match="quats"):
        Gaussians(ok.means, ok.quats[:, :3], ok.log_scales, ok.opacity_logits, ok.sh)
    with pytest.raises(LiftDataError, match="sh"):
        Gaussians(ok.means, ok.quats, ok.log_scales, ok.opacity_logits, ok.sh[:, :5])
    with pytest.raises(LiftDataError, match="dtype"):
        Gaussians(ok.means.double(), ok.quats, ok.log_scales, ok.opacity_logits, ok.sh)
    bad = ok.clone()
    bad.means[1, 2] = float("nan")
    with pytest.raises(LiftDataError, match="means"):
        bad.check_finite()


def test_cat_select_and_leaf_parameters():
    a = Gaussians.from_points(torch.randn(4, 3), sh_degree=3)
    b = Gaussians.from_points(torch.randn(2, 3), sh_degree=0)
    u = Gaussians.cat([a, b])
    assert len(u) == 6 and u.sh_degree == 3
    assert (u.sh[4:, 1:] == 0).all()
    assert len(u[u.means[:, 0] > 0]) == int((u.means[:, 0] > 0).sum())
    p = u.clone().requires_grad_()
    assert all(t.is_leaf and t.requires_grad for t in p.parameters().values())
    assert set(p.parameters()) == {"means", "quats", "log_scales", "opacity_logits", "sh"}
    assert len(Gaussians.empty()) == 0


def test_covariance_matches_gsplat():
    g = torch.Generator().manual_seed(0)
    quats = torch.randn(20, 4, generator=g, dtype=torch.float64)
    log_scales = torch.randn(20, 3, generator=g, dtype=torch.float64)
    covars, _ = gsplat_impl._quat_scale_to_covar_preci(quats, torch.exp(log_scales), compute_preci=False)
    torch.testing.assert_close(quat_scale_to_covariance(quats, log_scales), covars)
