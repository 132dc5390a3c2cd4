"""`render`: differentiable 3DGS splatting of one Gaussian set into C cameras, with backend choice."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import LiftDataError
from ..gaussians.container import Gaussians
from .projection import RasterSettings, project_gaussians

BACKENDS = ("auto", "cpu", "torch", "gsplat")


@dataclass
class RenderOutput:
    """Images of C cameras.

    Attributes:
        rgb: (C, H, W, 3) colour, background composited as rgb + T_final · background.
        alpha: (C, H, W) accumulated opacity 1 − T_final, in [0, 1).
        depth: (C, H, W) alpha-normalised expected z-depth Σ wᵢ zᵢ / Σ wᵢ, metres (camera z, not
            ray length); 0 where nothing was drawn. Multiply by `alpha` for the accumulated Σ wᵢ zᵢ.
        means2d: (C, N, 2) projected centres (a non-leaf tensor: call ``retain_grad()`` on it before
            backward to read screen-space gradients, e.g. for densification); OpenCV pixel centres
            for cpu/torch, gsplat's (+0.5) for gsplat.
        visible: (C, N) bool, which Gaussians each camera rasterized.
        backend: the backend that ran ("cpu", "torch" or "gsplat").
    """

    rgb: torch.Tensor
    alpha: torch.Tensor
    depth: torch.Tensor
    means2d: torch.Tensor
    visible: torch.Tensor
    backend: str


def resolve_backend(backend: str, device: torch.device) -> str:
    """Concrete backend for a request: "auto" is gsplat for CUDA tensors when CUDA is available, else cpu."""
    if backend not in BACKENDS:
        raise LiftDataError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend != "auto":
        return backend
    if device.type == "cuda" and torch.cuda.is_available():
        return "gsplat"
    return "cpu" if device.type == "cpu" else "torch"


def _check_inputs(gaussians, cam_to_world, K, width, height, sh_degree, background):
    if not isinstance(gaussians, Gaussians):
        raise LiftDataError(f"gaussians must be a lift_nb.gaussians.Gaussians, got {type(gaussians)}")
    if not isinstance(cam_to_world, torch.Tensor) or cam_to_world.ndim != 3 or cam_to_world.shape[1:] != (4, 4):
        got = getattr(cam_to_world, "shape", cam_to_world)
        raise LiftDataError(f"cam_to_world must be a (C, 4, 4) tensor, got {got}")
    if cam_to_world.shape[0] == 0:
        raise LiftDataError("cam_to_world holds no camera (C = 0)")
    if not isinstance(K, torch.Tensor) or K.shape != (3, 3):
        raise LiftDataError(f"K must be a (3, 3) tensor, got {getattr(K, 'shape', K)}")
    if not bool(torch.isfinite(cam_to_world).all()) or not bool(torch.isfinite(K).all()):
        raise LiftDataError("cam_to_world or K contains NaN or infinite values")
    if float(K[0, 0]) <= 0 or float(K[1, 1]) <= 0:
        raise LiftDataError(f"K must have positive focal lengths, got fx={float(K[0, 0])}, fy={float(K[1, 1])}")
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise LiftDataError(f"{name} must be a positive int, got {v!r}")
    if sh_degree is not None and not 0 <= sh_degree <= gaussians.sh_degree:
        raise LiftDataError(
            f"sh_degree must be in 0..{gaussians.sh_degree} (the degree the Gaussians hold), got {sh_degree}"
        )
    C = cam_to_world.shape[0]
    if background is not None:
        if not isinstance(background, torch.Tensor) or background.shape not in ((3,), (C, 3)):
            got = getattr(background, "shape", background)
            raise LiftDataError(f"background must be a (3,) or (C={C}, 3) tensor, got {got}")


def _count_call(n_gaussians: int, n_views: int, width: int, height: int) -> None:
    """Rasterizer counters of the active stage clock (lift_nb.timing; benchmarks/frame_cost.py)."""
    from ..timing import count

    count("render_calls")
    count("render_views", n_views)
    count("render_pixels", n_views * width * height)
    count("render_gaussian_views", n_gaussians * n_views)


def render(
    gaussians: Gaussians,
    cam_to_world: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    sh_degree: int | None = None,
    background: torch.Tensor | None = None,
    backend: str = "auto",
    settings: RasterSettings | None = None,
) -> RenderOutput:
    """Render N Gaussians into C pinhole cameras (3DGS EWA splatting), differentiably.

    Gradients flow to every Gaussian field (means, quats, log_scales, opacity_logits, sh), so also
    to a rigid transform applied beforehand with :func:`lift_nb.gaussians.transform`, and to
    `cam_to_world` and `background`. See lift_nb/render/design.md for the model and the backends.

    Args:
        gaussians: N Gaussians in the centre-camera frame.
        cam_to_world: (C, 4, 4) camera-to-centre poses, e.g. ``LightField.poses.reshape(-1, 4, 4)``.
        K: (3, 3) pinhole matrix shared by all cameras; OpenCV pixel centres (docs/conventions.md).
        width, height: image size in pixels.
        sh_degree: SH degree used for colour; None: all the Gaussians hold. 0 is the ambient
            (DC-only, view-independent) colour used by pose refinement.
        background: (3,) or (C, 3) colour behind the Gaussians; None: black.
        backend: "auto" (gsplat for CUDA tensors when CUDA is available, else "cpu"), "cpu"
            (numba, CPU tensors), "torch" (pure-torch reference, any device) or "gsplat".
        settings: splatting parameters; None: :class:`RasterSettings` defaults (3DGS values).

    Returns:
        RenderOutput with rgb (C, H, W, 3), alpha (C, H, W), depth (C, H, W).

    Raises:
        LiftDataError: for wrong shapes or values of any argument, or an unusable backend.
    """
    _check_inputs(gaussians, cam_to_world, K, width, height, sh_degree, background)
    settings = settings or RasterSettings()
    if settings.tile_size <= 0:
        raise LiftDataError(f"settings.tile_size must be positive, got {settings.tile_size}")
    sh_degree = gaussians.sh_degree if sh_degree is None else int(sh_degree)
    dtype, device = gaussians.dtype, gaussians.device
    cam_to_world = cam_to_world.to(dtype=dtype, device=device)
    K = K.to(dtype=dtype, device=device)
    C = cam_to_world.shape[0]
    bg = torch.zeros(3, dtype=dtype, device=device) if background is None else background.to(dtype=dtype, device=device)
    bg = bg.expand(C, 3)
    name = resolve_backend(backend, device)
    _count_call(len(gaussians), C, width, height)

    if name == "gsplat":
        from .raster_gsplat import render_gsplat

        rgb, alpha, depth, means2d, visible = render_gsplat(
            gaussians, cam_to_world, K, width, height, sh_degree, bg.contiguous(), settings
        )
        return RenderOutput(rgb, alpha, depth, means2d, visible, name)

    if name == "cpu":
        if device.type != "cpu":
            raise LiftDataError(f"backend='cpu' needs CPU tensors, got Gaussians on {device}; use 'torch' or 'gsplat'")
        if dtype not in (torch.float32, torch.float64):
            raise LiftDataError(f"backend='cpu' supports float32 and float64, got {dtype}")
        from .raster_cpu import project_cpu as project
        from .raster_cpu import rasterize_cpu as rasterize
    else:
        from .raster_torch import rasterize_torch as rasterize

        project = project_gaussians
    proj = project(gaussians, cam_to_world, K, width, height, sh_degree, settings)
    rgb, alpha, depth = rasterize(proj, width, height, bg, settings)
    return RenderOutput(rgb, alpha, depth, proj.means2d, proj.visible, name)
