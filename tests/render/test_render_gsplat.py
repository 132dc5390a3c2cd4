"""gsplat backend (CUDA only) against the torch reference and the cpu backend; skipped without a CUDA
device (the backend choice of "auto" is tested everywhere)."""

from __future__ import annotations

import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.render import render, resolve_backend
from lift_nb.testing import object_gaussians, pinhole, rig_poses

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="the gsplat backend needs a CUDA GPU (none here)")


@needs_cuda
@pytest.mark.parametrize("sh_degree", [3, 0])
def test_gsplat_matches_torch_reference(sh_degree):
    pytest.importorskip("gsplat", reason="gsplat not installed")
    gs = object_gaussians(2000, seed=1)
    # Keep alpha below both clamps (ours 0.99, gsplat's 0.999) so the two models coincide.
    gs.opacity_logits = gs.opacity_logits.clamp(max=2.0)
    c2w = rig_poses(3, 3)
    K = pinhole(300.0, 64, 64)
    bg = torch.tensor([0.2, 0.4, 0.6])
    ref = render(gs, c2w, K, 64, 64, sh_degree=sh_degree, background=bg, backend="torch")
    g_cuda = gs.to("cuda").requires_grad_()
    out = render(g_cuda, c2w.cuda(), K.cuda(), 64, 64, sh_degree=sh_degree, background=bg.cuda(), backend="auto")
    assert out.backend == "gsplat"
    torch.testing.assert_close(out.rgb.cpu(), ref.rgb, atol=2e-3, rtol=0)
    torch.testing.assert_close(out.alpha.cpu(), ref.alpha, atol=2e-3, rtol=0)
    m = ref.alpha > 0.5
    torch.testing.assert_close(out.depth.cpu()[m], ref.depth[m], atol=1e-3, rtol=1e-3)
    out.rgb.sum().backward()
    assert all(torch.isfinite(t.grad).all() for t in g_cuda.parameters().values())


def test_gsplat_backend_refuses_cpu_tensors(dtype):
    gs = object_gaussians(10, dtype=dtype)
    with pytest.raises(LiftDataError, match="CUDA"):
        render(gs, rig_poses(1, 1, dtype=dtype), pinhole(100.0, 16, 16, dtype=dtype), 16, 16, backend="gsplat")


def _relative_error(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm().clamp_min(1e-30))


@needs_cuda
@pytest.mark.parametrize("sh_degree", [3, 0])
def test_gsplat_matches_cpu_backend_images_and_gradients(sh_degree):
    """CUDA/CPU parity: the same scene through backend="cpu" (CPU tensors) and backend="auto" (CUDA
    tensors, hence gsplat): images, and the gradients of every Gaussian field and the background."""
    pytest.importorskip("gsplat", reason="gsplat not installed")
    gs = object_gaussians(600, seed=2)
    # Alphas below both clamps (cpu 0.99, gsplat 0.999) and no pixel near the T = 1e-4 stop, so the
    # two models coincide up to float32 rounding and gsplat's footprint-radius rule.
    gs.opacity_logits = gs.opacity_logits.clamp(max=1.0)
    c2w = rig_poses(3, 3)
    K = pinhole(240.0, 48, 40)
    bg = torch.tensor([0.2, 0.4, 0.6])
    w_rgb = torch.rand(9, 40, 48, 3, generator=torch.Generator().manual_seed(0))
    w_alpha = torch.rand(9, 40, 48, generator=torch.Generator().manual_seed(1))

    def run(device, backend):
        g = gs.to(device).requires_grad_()
        background = bg.to(device).requires_grad_()
        out = render(g, c2w.to(device), K.to(device), 48, 40, sh_degree=sh_degree, background=background,
                     backend=backend)  # fmt: skip
        loss = (out.rgb * w_rgb.to(device)).sum() + (out.alpha * w_alpha.to(device)).sum()
        loss = loss + 0.1 * (out.depth * out.alpha.detach()).sum()
        loss.backward()
        return out, {**{k: v.grad.cpu() for k, v in g.parameters().items()}, "background": background.grad.cpu()}

    ref, g_ref = run("cpu", "cpu")
    out, g_gs = run("cuda", "auto")
    assert ref.backend == "cpu" and out.backend == "gsplat"
    assert ref.alpha.max() > 0.5
    torch.testing.assert_close(out.rgb.cpu(), ref.rgb, atol=2e-3, rtol=0)
    torch.testing.assert_close(out.alpha.cpu(), ref.alpha, atol=2e-3, rtol=0)
    m = ref.alpha > 0.5
    torch.testing.assert_close(out.depth.cpu()[m], ref.depth[m], atol=1e-3, rtol=1e-3)
    for name, grad in g_ref.items():
        if name == "sh" and sh_degree == 0:
            grad, other = grad[:, :1], g_gs[name][:, :1]  # higher bands unused: zero in both
        else:
            other = g_gs[name]
        assert torch.isfinite(other).all(), name
        assert _relative_error(other, grad) < 0.05, (name, _relative_error(other, grad))


@pytest.mark.parametrize("cuda_available", [True, False])
def test_auto_backend_is_gsplat_for_cuda_tensors_and_cpu_for_cpu_tensors(monkeypatch, cuda_available):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: cuda_available)
    assert resolve_backend("auto", torch.device("cpu")) == "cpu"
    assert resolve_backend("auto", torch.device("cuda")) == ("gsplat" if cuda_available else "torch")
    for name in ("cpu", "torch", "gsplat"):
        assert resolve_backend(name, torch.device("cpu")) == name
    with pytest.raises(LiftDataError, match="backend"):
        resolve_backend("vulkan", torch.device("cpu"))
