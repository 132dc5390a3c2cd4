"""The ``gsplat`` backend (CUDA only): one call to ``gsplat.rasterization`` (gsplat 1.5.3 API).

Imported only when this backend is selected, never on CPU paths. Differences to the cpu/torch
backends, all inside gsplat's CUDA kernels: alpha is clamped at 0.999 (``RasterSettings.alpha_max``
is not forwarded), a pixel stops when T ≤ 1e-4 rather than T < 1e-4, and the footprint radius is
gsplat's own. gsplat puts pixel centres at i + 0.5, so cx and cy are shifted by +0.5 here.
"""

from __future__ import annotations

import torch

from ..errors import LiftDataError
from ..gaussians.container import Gaussians
from ..gaussians.sh import num_sh_bases
from .projection import RasterSettings, rigid_inverse


def render_gsplat(
    gaussians: Gaussians,
    cam_to_world: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    sh_degree: int,
    background: torch.Tensor,
    settings: RasterSettings,
):
    """Render with gsplat; returns (rgb (C, H, W, 3) with background, alpha (C, H, W),
    expected depth (C, H, W), means2d (C, N, 2) in gsplat's pixel convention, visible (C, N))."""
    try:
        from gsplat import rasterization
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise LiftDataError(f"backend='gsplat' needs the gsplat package ({exc})") from exc
    if gaussians.device.type != "cuda":
        raise LiftDataError(f"backend='gsplat' needs CUDA tensors, got Gaussians on {gaussians.device}")
    C = cam_to_world.shape[0]
    viewmats = rigid_inverse(cam_to_world)
    K_gsplat = K.clone()
    K_gsplat[0, 2] = K[0, 2] + 0.5  # OpenCV centres (i) -> gsplat centres (i + 0.5)
    K_gsplat[1, 2] = K[1, 2] + 0.5
    colors, alphas, meta = rasterization(
        means=gaussians.means,
        quats=gaussians.quats,
        scales=gaussians.scales,
        opacities=gaussians.opacities,
        colors=gaussians.sh[:, : num_sh_bases(sh_degree), :],
        viewmats=viewmats,
        Ks=K_gsplat.expand(C, 3, 3),
        width=width,
        height=height,
        near_plane=settings.near_plane,
        far_plane=settings.far_plane,
        eps2d=settings.eps2d,
        sh_degree=sh_degree,
        packed=False,
        tile_size=settings.tile_size,
        backgrounds=background,
        render_mode="RGB+ED",
        rasterize_mode="classic",
    )
    radii = meta["radii"]
    visible = (radii > 0).all(dim=-1) if radii.dim() == 3 else radii > 0
    return colors[..., :3], alphas[..., 0], colors[..., 3], meta["means2d"], visible
