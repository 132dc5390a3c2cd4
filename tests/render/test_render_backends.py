"""cpu (numba) backend against the torch reference: forward values, gradients, gradcheck."""

from __future__ import annotations

import pytest
import torch

from lift_nb.gaussians import Gaussians
from lift_nb.render import RasterSettings, render
from lift_nb.testing import random_gaussians, rig_poses

D64 = torch.float64


def _cameras(dtype, n=3):
    """Three cameras: identity, shifted, and shifted + rotated."""
    c2w = torch.eye(4, dtype=dtype).repeat(n, 1, 1)
    if n > 1:
        c2w[1, 0, 3] = 0.05
    if n > 2:
        c2w[2, 1, 3] = -0.1
        a = 0.08
        c2w[2, :3, :3] = torch.tensor(
            [[1, 0, 0], [0, torch.cos(torch.tensor(a)), -torch.sin(torch.tensor(a))],
             [0, torch.sin(torch.tensor(a)), torch.cos(torch.tensor(a))]], dtype=dtype)  # fmt: skip
    return c2w


def _K(dtype, f=60.0, w=32, h=24):
    return torch.tensor([[f, 0, (w - 1) / 2], [0, f * 1.1, (h - 1) / 2], [0, 0, 1]], dtype=dtype)


def _loss(out, dtype):
    # Distinct weights per output and channel so that every gradient path is exercised.
    g = torch.Generator().manual_seed(7)
    w_rgb = torch.rand(out.rgb.shape, generator=g, dtype=dtype)
    w_a = torch.rand(out.alpha.shape, generator=g, dtype=dtype)
    w_d = torch.rand(out.depth.shape, generator=g, dtype=dtype)
    return (out.rgb * w_rgb).sum() + (out.alpha * w_a).sum() + 0.3 * (out.depth * w_d).sum()


def _run(backend, gaussians, c2w, K, w, h, **kw):
    g = gaussians.clone().requires_grad_()
    cams = c2w.clone().requires_grad_()
    out = render(g, cams, K, w, h, backend=backend, **kw)
    out.means2d.retain_grad()  # screen-space gradients, as densification strategies read them
    _loss(out, gaussians.dtype).backward()
    return out, g, cams


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("sh_degree", [None, 0])
def test_forward_and_gradients_agree_float32(seed, sh_degree):
    gs = random_gaussians(80, seed=seed, dtype=torch.float32)
    c2w, K = _cameras(torch.float32), _K(torch.float32)
    bg = torch.tensor([0.2, 0.3, 0.4])
    ref, g_ref, c_ref = _run("torch", gs, c2w, K, 32, 24, sh_degree=sh_degree, background=bg)
    out, g_cpu, c_cpu = _run("cpu", gs, c2w, K, 32, 24, sh_degree=sh_degree, background=bg)
    assert out.backend == "cpu" and ref.backend == "torch"
    assert ref.alpha.max() > 0.5  # the scene is not empty
    torch.testing.assert_close(out.rgb, ref.rgb, atol=1e-5, rtol=0)
    torch.testing.assert_close(out.alpha, ref.alpha, atol=1e-5, rtol=0)
    torch.testing.assert_close(out.depth, ref.depth, atol=1e-4, rtol=1e-5)
    assert torch.equal(out.visible, ref.visible)
    for name, t in g_ref.parameters().items():
        scale = t.grad.abs().max()
        assert scale > 0, name
        torch.testing.assert_close(getattr(g_cpu, name).grad, t.grad, atol=2e-5 * scale, rtol=1e-3, msg=name)
    torch.testing.assert_close(c_cpu.grad, c_ref.grad, atol=2e-5 * c_ref.grad.abs().max(), rtol=1e-3)
    m2 = ref.means2d.grad
    torch.testing.assert_close(out.means2d.grad, m2, atol=2e-5 * m2.abs().max(), rtol=1e-3)


def test_forward_and_gradients_agree_float64_tightly():
    gs = random_gaussians(60, seed=4, dtype=D64)
    c2w, K = _cameras(D64), _K(D64)
    ref, g_ref, c_ref = _run("torch", gs, c2w, K, 32, 24)
    out, g_cpu, c_cpu = _run("cpu", gs, c2w, K, 32, 24)
    for name in ("rgb", "alpha", "depth"):
        torch.testing.assert_close(getattr(out, name), getattr(ref, name), atol=1e-12, rtol=1e-12)
    for name, t in g_ref.parameters().items():
        torch.testing.assert_close(getattr(g_cpu, name).grad, t.grad, atol=1e-10 * t.grad.abs().max(), rtol=1e-9)
    torch.testing.assert_close(c_cpu.grad, c_ref.grad, atol=1e-10 * c_ref.grad.abs().max(), rtol=1e-9)


def test_light_field_rig_agreement():
    """A 3×3 rig looking at a dense cluster: many overlapping splats and early termination."""
    gs = random_gaussians(150, seed=9, depth=0.6, spread=0.04, dtype=torch.float32)
    gs.opacity_logits = gs.opacity_logits + 2.0  # opaque enough for T to drop below 1e-4
    c2w, K = rig_poses(3, 3, baseline=0.01), _K(torch.float32, f=80.0, w=32, h=32)
    ref, g_ref, _ = _run("torch", gs, c2w, K, 32, 32)
    out, g_cpu, _ = _run("cpu", gs, c2w, K, 32, 32)
    assert (1 - ref.alpha).min() < 1e-3  # some pixels saturate
    torch.testing.assert_close(out.rgb, ref.rgb, atol=1e-5, rtol=0)
    torch.testing.assert_close(out.alpha, ref.alpha, atol=1e-5, rtol=0)
    for name, t in g_ref.parameters().items():
        torch.testing.assert_close(getattr(g_cpu, name).grad, t.grad, atol=5e-5 * t.grad.abs().max(), rtol=2e-3)


def _tiny_scene():
    g = torch.Generator().manual_seed(3)
    n = 4
    means = torch.tensor([[0.0, 0.0, 1.0], [0.05, -0.03, 1.2], [-0.06, 0.04, 0.9], [0.02, 0.05, 1.1]], dtype=D64)
    return Gaussians(
        means=means,
        quats=torch.randn(n, 4, generator=g, dtype=D64),
        log_scales=torch.log(torch.tensor([0.03, 0.04, 0.05], dtype=D64))
        + 0.2 * torch.randn(n, 3, generator=g, dtype=D64),
        opacity_logits=torch.tensor([0.5, -0.2, 0.8, 0.1], dtype=D64),
        sh=0.3 * torch.randn(n, 4, 3, generator=g, dtype=D64),
    )


@pytest.mark.parametrize("backend", ["cpu", "torch"])
def test_gradcheck_float64(backend):
    gs = _tiny_scene()
    c2w = _cameras(D64, n=2)
    K = torch.tensor([[12.0, 0, 3.5], [0, 12.0, 3.5], [0, 0, 1]], dtype=D64)
    bg = torch.tensor([0.1, 0.2, 0.3], dtype=D64)

    def f(means, quats, log_scales, opacity_logits, sh, cams, background):
        out = render(Gaussians(means, quats, log_scales, opacity_logits, sh), cams, K, 8, 8, background=background,
                     backend=backend)  # fmt: skip
        return out.rgb, out.alpha, out.depth

    inputs = tuple(t.clone().requires_grad_() for t in (*gs.parameters().values(), c2w, bg))
    # The full Jacobian for the fast backend; random projections (fast mode) for the slower reference.
    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-6, rtol=1e-4, fast_mode=(backend == "torch"))


def test_tile_size_does_not_change_the_image():
    gs = random_gaussians(50, seed=5, dtype=D64)
    c2w, K = _cameras(D64), _K(D64)
    ref = render(gs, c2w, K, 32, 24, backend="torch", settings=RasterSettings(tile_size=32))  # one tile: dense
    for backend, ts in (("torch", 8), ("cpu", 4), ("cpu", 16), ("cpu", 64)):
        out = render(gs, c2w, K, 32, 24, backend=backend, settings=RasterSettings(tile_size=ts))
        torch.testing.assert_close(out.rgb, ref.rgb, atol=1e-12, rtol=0)
        torch.testing.assert_close(out.alpha, ref.alpha, atol=1e-12, rtol=0)


def test_auto_backend_on_cpu_is_cpu(dtype):
    gs = random_gaussians(5, seed=0, dtype=dtype)
    out = render(gs, _cameras(dtype, 1), _K(dtype), 8, 8)
    assert out.backend == "cpu"


def _all_results(out, g, cams):
    """Every output and every gradient of a `_run`, by name."""
    res = {"rgb": out.rgb, "alpha": out.alpha, "depth": out.depth, "visible": out.visible,
           "means2d.grad": out.means2d.grad, "cam_to_world.grad": cams.grad}  # fmt: skip
    res.update({f"{name}.grad": t.grad for name, t in g.parameters().items()})
    return res


def test_cpu_backend_is_bitwise_identical_for_1_2_and_3_threads(dtype):
    """The work split (camera × band of rows) depends on the image shape only, and every work item
    writes only its own outputs, so any thread count gives the same bits, gradients included."""
    from lift_nb.render import raster_cpu

    gs = random_gaussians(120, seed=8, dtype=dtype)
    c2w, K = rig_poses(3, 3, baseline=0.02, dtype=dtype), _K(dtype)
    assert raster_cpu.band_height(len(c2w), 24) < 24  # several bands per view: Gaussians cross band edges
    results = []
    try:
        for threads in (1, 2, 3):
            raster_cpu.set_num_threads(threads)
            assert raster_cpu.num_threads() == threads
            results.append(_all_results(*_run("cpu", gs, c2w, K, 32, 24)))
    finally:
        raster_cpu.set_num_threads(None)
    assert results[0]["alpha"].max() > 0.5
    for other in results[1:]:
        for name, t in results[0].items():
            assert torch.equal(t, other[name]), name


def test_cpu_band_height_changes_only_the_gradient_summation_order(dtype, monkeypatch):
    """Whole views (1 band), the default and 1-row bands: identical images (each pixel sees the same
    entries with the same row-table values); gradients differ only by the order in which per-band
    partial sums are added. Measured spread: ≤ 3e-7 (float32) and ≤ 7e-16 (float64) of each
    gradient's largest entry; the tolerances leave ~7× margin."""
    from lift_nb.render import raster_cpu

    gs = random_gaussians(120, seed=8, dtype=dtype)
    c2w, K = rig_poses(3, 3, baseline=0.02, dtype=dtype), _K(dtype)
    results = []
    for items in (1, raster_cpu.MIN_WORK_ITEMS, 10**6):
        monkeypatch.setattr(raster_cpu, "MIN_WORK_ITEMS", items)
        results.append(_all_results(*_run("cpu", gs, c2w, K, 32, 24)))
    assert raster_cpu.band_height(9, 24) == 1  # the last split: 1-row bands
    tol = 2e-6 if dtype == torch.float32 else 5e-15
    for other in (results[0], results[2]):
        for name, t in results[1].items():
            if name.endswith(".grad"):
                torch.testing.assert_close(other[name], t, atol=tol * float(t.abs().max()), rtol=0, msg=name)
            else:
                assert torch.equal(other[name], t), name
