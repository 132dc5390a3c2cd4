"""gsplat backend (CUDA only) against the torch reference; skipped without a CUDA device."""

from __future__ import annotations

import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.render import render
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
