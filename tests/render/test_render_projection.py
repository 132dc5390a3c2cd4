"""EWA projection: torch version against gsplat's pure-torch reference, numba version against torch."""

from __future__ import annotations

import pytest
import torch

from lift_nb.gaussians import quat_scale_to_covariance
from lift_nb.render import RasterSettings, project_gaussians, rigid_inverse, view_colors
from lift_nb.render.raster_cpu import project_cpu
from lift_nb.testing import pinhole, random_gaussians, rig_poses

D64 = torch.float64


def _setup(dtype=D64):
    gs = random_gaussians(200, seed=3, depth=0.8, spread=0.4, dtype=dtype)  # some behind / off-screen
    c2w = rig_poses(3, 3, baseline=0.05, dtype=dtype)
    c2w[4, :3, :3] = torch.tensor([[0.96, -0.28, 0.0], [0.28, 0.96, 0.0], [0.0, 0.0, 1.0]], dtype=dtype)
    K = pinhole(70.0, 48, 40, dtype=dtype)
    return gs, c2w, K


def test_projection_matches_gsplat_torch_impl():
    gsplat_impl = pytest.importorskip("gsplat.cuda._torch_impl", reason="gsplat not installed")
    gs, c2w, K = _setup()
    proj = project_gaussians(gs, c2w, K, 48, 40, 3, RasterSettings())
    K_g = K.clone()
    K_g[:2, 2] += 0.5  # gsplat: pixel centres at i + 0.5
    covars = quat_scale_to_covariance(gs.quats, gs.log_scales)
    radii, means2d, depths, conics, _ = gsplat_impl._fully_fused_projection(
        gs.means, covars, rigid_inverse(c2w), K_g.expand(9, 3, 3), 48, 40, eps2d=0.3, near_plane=0.01
    )
    ok = radii.min(-1).values > 0
    assert ok.float().mean() > 0.3
    torch.testing.assert_close(proj.means2d[ok] + 0.5, means2d[ok])
    torch.testing.assert_close(proj.depths[ok], depths[ok])
    torch.testing.assert_close(proj.conics[ok], conics[ok])
    # Our opacity-aware culling box never exceeds gsplat's 3.33σ box, and culls what is behind.
    assert not proj.visible[depths <= 0.01].any()
    assert (proj.extents[ok] <= radii[ok].to(D64) + 1e-2).all()


def test_view_colours_use_direction_from_each_camera_centre():
    gsplat_impl = pytest.importorskip("gsplat.cuda._torch_impl", reason="gsplat not installed")
    gs, c2w, _ = _setup()
    colours = view_colors(gs, c2w[:, :3, 3], 3)
    dirs = gs.means[None] - c2w[:, None, :3, 3]
    ref = gsplat_impl._spherical_harmonics(3, dirs, gs.sh[None].expand(9, -1, -1, -1))
    torch.testing.assert_close(colours, torch.clamp_min(ref + 0.5, 0.0))


@pytest.mark.parametrize("clamp", [True, False])
def test_numba_projection_matches_torch(clamp):
    gs, c2w, K = _setup()
    settings = RasterSettings(clamp_jacobian=clamp)
    ref = project_gaussians(gs, c2w, K, 48, 40, 2, settings)
    out = project_cpu(gs, c2w, K, 48, 40, 2, settings)
    assert torch.equal(out.visible, ref.visible)
    assert 0.2 < ref.visible.float().mean() < 0.95  # both culled and kept Gaussians are exercised
    v = ref.visible
    for name in ("means2d", "conics", "depths", "colors", "extents"):
        torch.testing.assert_close(getattr(out, name)[v], getattr(ref, name)[v], atol=1e-10, rtol=1e-10, msg=name)


def test_numba_projection_gradients_match_torch():
    gs, c2w, K = _setup()
    g = torch.Generator().manual_seed(0)
    weights = None  # one set of random output weights for both implementations (culled entries included)
    grads = {}
    for name, fn in (("torch", project_gaussians), ("cpu", project_cpu)):
        gg = gs.clone().requires_grad_()
        cams = c2w.clone().requires_grad_()
        p = fn(gg, cams, K, 48, 40, 3, RasterSettings())
        outs = (p.means2d, p.conics, p.depths, p.colors)
        if weights is None:
            weights = [torch.randn(o.shape, generator=g, dtype=D64) for o in outs]
        sum((o * w).sum() for o, w in zip(outs, weights)).backward()
        grads[name] = [t.grad for t in gg.parameters().values()] + [cams.grad]
    for a, b in zip(grads["cpu"], grads["torch"]):
        if b is None:  # opacity logits: the projection uses them only for (non-differentiable) culling
            assert a is None
            continue
        torch.testing.assert_close(a, b, atol=1e-10 * b.abs().max(), rtol=1e-9)
