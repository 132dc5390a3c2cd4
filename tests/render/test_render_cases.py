"""Analytic values, edge cases, equivariance and input errors of `render` (both CPU backends)."""

from __future__ import annotations

import math

import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import Gaussians, transform
from lift_nb.render import RasterSettings, render
from lift_nb.testing import pinhole, random_gaussians

BACKENDS = ["cpu", "torch"]
D64 = torch.float64


def _eye(n=1, dtype=D64):
    return torch.eye(4, dtype=dtype).repeat(n, 1, 1)


def _skip_unless_runs_on(backend, device):
    if backend == "cpu" and device.type != "cpu":
        pytest.skip("the cpu backend renders CPU tensors only")


@pytest.mark.parametrize("backend", BACKENDS)
def test_isotropic_gaussian_facing_the_camera_matches_the_analytic_splat(backend):
    """Peak alpha = opacity at the projected centre (an integer pixel: OpenCV centres), and the
    fall-off follows the 2D variance (f·s/Z)² + 0.3 px² of the EWA splat with the low-pass."""
    f, s, Z, o = 50.0, 0.02, 1.0, 0.7
    rgb = torch.tensor([[0.9, 0.4, 0.1]], dtype=D64)
    g = Gaussians.from_points(torch.tensor([[0.0, 0.0, Z]], dtype=D64), rgb=rgb, scale=s, opacity=o, sh_degree=2)
    K = torch.tensor([[f, 0, 7.0], [0, f, 5.0], [0, 0, 1]], dtype=D64)  # the mean projects to pixel (7, 5)
    bg = torch.tensor([0.0, 0.5, 1.0], dtype=D64)
    out = render(g, _eye(), K, 16, 12, background=bg, backend=backend)
    assert out.alpha[0, 5, 7] == pytest.approx(o, abs=1e-12)
    torch.testing.assert_close(out.rgb[0, 5, 7], o * rgb[0] + (1 - o) * bg)
    assert out.depth[0, 5, 7] == pytest.approx(Z, abs=1e-12)
    var = (f * s / Z) ** 2 + 0.3
    for dx, dy in ((1, 0), (0, 2), (2, 1), (-3, 0)):
        expected = o * math.exp(-0.5 * (dx * dx + dy * dy) / var)
        assert out.alpha[0, 5 + dy, 7 + dx] == pytest.approx(expected, rel=1e-9)
    far = o * math.exp(-0.5 * 49 / var)  # 7 px away the alpha is below 1/255 and skipped
    assert far < 1 / 255 and out.alpha[0, 5, 0] == 0.0 and out.depth[0, 5, 0] == 0.0
    torch.testing.assert_close(out.rgb[0, 5, 0], bg)


@pytest.mark.parametrize("backend", BACKENDS)
def test_view_dependent_colour_uses_direction_from_camera_centre(backend):
    # A degree-1 x coefficient: colour = 0.5 + c·(−C1·x̂) with x̂ from the camera centre to the mean.
    g = Gaussians.from_points(torch.tensor([[0.0, 0.0, 1.0]], dtype=D64), scale=0.05, opacity=0.9, sh_degree=1)
    g.sh[0, 3] = torch.tensor([0.3, 0.0, -0.3], dtype=D64)
    cams = _eye(2)
    cams[1, 0, 3] = 0.2  # camera centre at x = 0.2: the mean is seen towards −x, at pixel x = 7 − 20·0.2 = 3
    K = torch.tensor([[20.0, 0, 7.0], [0, 20.0, 7.0], [0, 0, 1]], dtype=D64)
    out = render(g, cams, K, 15, 15, backend=backend)
    d = torch.tensor([-0.2, 0.0, 1.0], dtype=D64)
    x_hat = float(d[0] / d.norm())
    c1 = 0.4886025119029199
    expected = torch.tensor([0.5 - 0.3 * c1 * x_hat, 0.5, 0.5 + 0.3 * c1 * x_hat], dtype=D64)
    # Black background, one Gaussian: colour = rgb / alpha at its centre pixel.
    torch.testing.assert_close(out.rgb[1, 7, 3] / out.alpha[1, 7, 3], expected)
    torch.testing.assert_close(out.rgb[0, 7, 7] / out.alpha[0, 7, 7], torch.full((3,), 0.5, dtype=D64))


@pytest.mark.parametrize("backend", BACKENDS)
def test_front_to_back_order_and_early_stop(backend):
    """Two opaque layers: the near one is drawn first whatever the input order; with many layers
    the pixel stops once the transmittance would fall below 1e-4."""
    near = Gaussians.from_points(torch.tensor([[0.0, 0.0, 1.0]], dtype=D64), rgb=torch.tensor([[1.0, 0, 0]], dtype=D64),
                                 scale=0.2, opacity=0.95)  # fmt: skip
    far = Gaussians.from_points(torch.tensor([[0.0, 0.0, 2.0]], dtype=D64), rgb=torch.tensor([[0, 0, 1.0]], dtype=D64),
                                scale=0.4, opacity=0.95)  # fmt: skip
    K = torch.tensor([[10.0, 0, 3.0], [0, 10.0, 3.0], [0, 0, 1]], dtype=D64)
    for g in (Gaussians.cat([far, near]), Gaussians.cat([near, far])):
        out = render(g, _eye(), K, 7, 7, backend=backend)
        a1 = 0.95
        assert out.rgb[0, 3, 3, 0] == pytest.approx(a1, abs=1e-12)
        assert out.rgb[0, 3, 3, 2] == pytest.approx(a1 * (1 - a1), abs=1e-12)
        assert out.depth[0, 3, 3] == pytest.approx((a1 * 1.0 + a1 * (1 - a1) * 2.0) / (1 - (1 - a1) ** 2), abs=1e-12)
    # Five layers of alpha 0.9: T after 4 is 1e-4 (kept), the 5th would give 1e-5 and is not drawn.
    layers = Gaussians.from_points(torch.tensor([[0.0, 0.0, 1.0 + 0.1 * i] for i in range(5)], dtype=D64),
                                   rgb=torch.eye(3, dtype=D64)[[0, 1, 2, 0, 1]], scale=0.3, opacity=0.9)  # fmt: skip
    layers.opacity_logits[3] = math.log(0.899 / 0.101)  # T after 4 layers slightly above 1e-4
    out = render(layers, _eye(), K, 7, 7, backend=backend)
    T4 = 0.1**3 * 0.101
    assert out.alpha[0, 3, 3] == pytest.approx(1 - T4, abs=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_behind_camera_degenerate_and_empty_views(backend, device):
    _skip_unless_runs_on(backend, device)
    K = torch.tensor([[30.0, 0, 7.5], [0, 30.0, 7.5], [0, 0, 1]], dtype=D64)
    behind = Gaussians.from_points(torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, 0.005]], dtype=D64, device=device),
                                   scale=0.3, opacity=0.9).requires_grad_()  # fmt: skip
    out = render(behind, _eye(), K, 16, 16, backend=backend)
    assert out.alpha.abs().max() == 0 and not out.visible.any()
    out.rgb.sum().backward()
    assert all(torch.isfinite(t.grad).all() and (t.grad == 0).all() for t in behind.parameters().values())

    # Near-zero scales: the 0.3 px² low-pass still gives a one-pixel splat with finite gradients.
    tiny = Gaussians.from_points(torch.tensor([[0.0, 0.0, 1.0]], dtype=D64, device=device), scale=1e-12,
                                 opacity=0.8).requires_grad_()  # fmt: skip
    out = render(tiny, _eye(), K, 16, 16, backend=backend)
    assert out.alpha[0, 7:9, 7:9].max() > 0.1 and out.alpha.sum() < 4
    (out.rgb.sum() + out.alpha.sum()).backward()
    assert all(torch.isfinite(t.grad).all() for t in tiny.parameters().values())
    assert tiny.means.grad.abs().sum() > 0

    # A view that sees nothing (the Gaussian is off to the side) next to one that does.
    side = Gaussians.from_points(torch.tensor([[0.0, 0.0, 1.0]], dtype=D64, device=device), scale=0.05, opacity=0.9)
    cams = _eye(2)
    cams[1, 0, 3] = 5.0
    out = render(side, cams, K, 16, 16, backend=backend, background=torch.tensor([0.1, 0.2, 0.3], dtype=D64))
    assert out.alpha[0].max() > 0.5 and out.alpha[1].max() == 0
    torch.testing.assert_close(out.rgb[1].cpu(), torch.tensor([0.1, 0.2, 0.3], dtype=D64).expand(16, 16, 3))


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_gaussians(backend, dtype, device):
    _skip_unless_runs_on(backend, device)
    g = Gaussians.empty(sh_degree=3, dtype=dtype, device=device).requires_grad_()
    bg = torch.tensor([0.3, 0.6, 0.9], dtype=dtype, device=device)
    out = render(g, _eye(3, dtype), pinhole(10.0, 6, 5, dtype=dtype), 6, 5, background=bg, backend=backend)
    assert out.rgb.shape == (3, 5, 6, 3) and out.alpha.shape == (3, 5, 6) and out.depth.shape == (3, 5, 6)
    torch.testing.assert_close(out.rgb, bg.expand(3, 5, 6, 3))
    assert (out.alpha == 0).all() and (out.depth == 0).all()
    out.rgb.sum().backward()
    assert g.means.grad.shape == (0, 3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_moving_the_gaussians_equals_moving_the_cameras(backend):
    """render(T·G, T·c2w) == render(G, c2w): checks transform (means, rotations, SH rotation)
    together with the view-dependent colour and the projection."""
    gs = random_gaussians(40, seed=2, dtype=D64)
    cams = _eye(2)
    cams[1, :3, 3] = torch.tensor([0.05, -0.02, 0.0], dtype=D64)
    K = pinhole(40.0, 24, 20, dtype=D64)
    T = torch.eye(4, dtype=D64)
    w = torch.tensor([0.3, -0.2, 0.4], dtype=D64)
    th = w.norm()
    k = w / th
    Kx = torch.tensor([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]], dtype=D64)
    T[:3, :3] = torch.eye(3, dtype=D64) + torch.sin(th) * Kx + (1 - torch.cos(th)) * Kx @ Kx
    T[:3, 3] = torch.tensor([0.1, 0.05, -0.2], dtype=D64)
    a = render(gs, cams, K, 24, 20, backend=backend, settings=RasterSettings(clamp_jacobian=False))
    b = render(transform(gs, T), T @ cams, K, 24, 20, backend=backend, settings=RasterSettings(clamp_jacobian=False))
    assert a.alpha.max() > 0.3
    for name in ("rgb", "alpha", "depth"):
        torch.testing.assert_close(getattr(b, name), getattr(a, name), atol=1e-9, rtol=1e-9)


def test_pose_gradient_through_transform_matches_finite_differences():
    """The pose-refinement use: d loss / d se(3) parameters through transform + cpu render."""
    gs = random_gaussians(30, seed=6, dtype=D64)
    target = render(gs, _eye(), pinhole(40.0, 20, 16, dtype=D64), 20, 16, sh_degree=0).rgb.detach()

    def loss(xi):
        w = xi[3:]
        th = torch.sqrt((w * w).sum() + 1e-30)
        k = w / th
        Kx = torch.zeros(3, 3, dtype=D64)
        Kx[0, 1], Kx[0, 2], Kx[1, 0], Kx[1, 2], Kx[2, 0], Kx[2, 1] = -k[2], k[1], k[2], -k[0], -k[1], k[0]
        T = torch.eye(4, dtype=D64).clone()
        T[:3, :3] = torch.eye(3, dtype=D64) + torch.sin(th) * Kx + (1 - torch.cos(th)) * Kx @ Kx
        T[:3, 3] = xi[:3]
        out = render(transform(gs, T), _eye(), pinhole(40.0, 20, 16, dtype=D64), 20, 16, sh_degree=0, backend="cpu")
        return ((out.rgb - target) ** 2).sum()

    xi = torch.tensor([0.01, -0.005, 0.02, 0.03, -0.02, 0.04], dtype=D64, requires_grad=True)
    assert torch.autograd.gradcheck(loss, (xi,), eps=1e-6, atol=1e-6, rtol=1e-4)


def test_bad_inputs_raise_lift_data_error(dtype):
    g = Gaussians.from_points(torch.zeros(1, 3, dtype=dtype))
    K = pinhole(10.0, 8, 8, dtype=dtype)
    with pytest.raises(LiftDataError, match="cam_to_world"):
        render(g, torch.eye(4), K, 8, 8)
    with pytest.raises(LiftDataError, match="K"):
        render(g, _eye(1, dtype), torch.eye(4), 8, 8)
    with pytest.raises(LiftDataError, match="width"):
        render(g, _eye(1, dtype), K, 0, 8)
    with pytest.raises(LiftDataError, match="sh_degree"):
        render(g.with_sh_degree(1), _eye(1, dtype), K, 8, 8, sh_degree=2)
    with pytest.raises(LiftDataError, match="background"):
        render(g, _eye(1, dtype), K, 8, 8, background=torch.zeros(4))
    with pytest.raises(LiftDataError, match="backend"):
        render(g, _eye(1, dtype), K, 8, 8, backend="vulkan")
    with pytest.raises(LiftDataError, match="gaussians"):
        render({"means": 1}, _eye(1, dtype), K, 8, 8)
    with pytest.raises(LiftDataError, match="NaN"):
        render(g, torch.full((1, 4, 4), float("nan"), dtype=dtype), K, 8, 8)
