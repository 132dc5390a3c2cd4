"""EWA projection of 3D Gaussians into C pinhole cameras, vectorised in torch (autograd backward).

Shared by the ``torch`` and ``cpu`` backends: both rasterize exactly these 2D Gaussians, so they
differ only in how they composite. Conventions: docs/conventions.md (OpenCV pixel centres, camera
axes, c2w poses) and lift_nb/render/design.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..gaussians.container import Gaussians
from ..gaussians.covariance import quat_scale_to_matrix
from ..gaussians.sh import C0, num_sh_bases, sh_basis


@dataclass(frozen=True)
class RasterSettings:
    """Knobs of the 3DGS splatting model, shared by all backends.

    Attributes:
        near_plane: Gaussians with camera depth z ≤ near_plane (metres) are culled.
        far_plane: Gaussians with z ≥ far_plane are culled.
        eps2d: low-pass filter, px²: added to the diagonal of every 2D covariance (3DGS's 0.3),
            so a Gaussian covers at least about one pixel and thin ones do not alias.
        tile_size: tile edge in pixels for binning (torch backend; the cpu backend works on whole views or row
            bands, see lift_nb/render/design.md, and gsplat uses its own).
        alpha_min: contributions with alpha below this are skipped (3DGS: 1/255).
        alpha_max: alpha is clamped to this (3DGS: 0.99; gsplat's CUDA kernel uses 0.999).
        transmittance_min: a pixel stops at the first Gaussian that would bring its transmittance
            below this; that Gaussian is not composited (3DGS: 1e-4).
        clamp_jacobian: clamp x/z and y/z to 1.3 × the half field of view when forming the
            projection Jacobian, as 3DGS and gsplat do, so Gaussians far outside the image do not
            get huge footprints. Means are never clamped.
    """

    near_plane: float = 0.01
    far_plane: float = 1e10
    eps2d: float = 0.3
    tile_size: int = 16
    alpha_min: float = 1.0 / 255.0
    alpha_max: float = 0.99
    transmittance_min: float = 1e-4
    clamp_jacobian: bool = True


@dataclass
class ProjectedGaussians:
    """N Gaussians as seen by C cameras (all tensors differentiable unless noted).

    Attributes:
        means2d: (C, N, 2) projected centres, pixels (OpenCV: integer = pixel centre).
        conics: (C, N, 3) (a, b, c) of the inverse 2D covariance [[a, b], [b, c]], 1/px².
        depths: (C, N) camera-frame z of the means, metres.
        colors: (C, N, 3) view-dependent rgb (3DGS SH colour, clamped at 0).
        opacities: (N,) sigmoid of the logits.
        extents: (C, N, 2) detached half-widths (px) of the box outside which alpha < alpha_min.
        visible: (C, N) bool, detached: in front of the camera, within near/far, opaque enough and
            with a footprint that touches at least one pixel centre of the image.
    """

    means2d: torch.Tensor
    conics: torch.Tensor
    depths: torch.Tensor
    colors: torch.Tensor
    opacities: torch.Tensor
    extents: torch.Tensor
    visible: torch.Tensor


def rigid_inverse(T: torch.Tensor) -> torch.Tensor:
    """Inverse of (..., 4, 4) rigid transforms as [Rᵀ, −Rᵀ t] (differentiable)."""
    R, t = T[..., :3, :3], T[..., :3, 3:]
    Rt = R.transpose(-1, -2)
    top = torch.cat([Rt, -Rt @ t], dim=-1)
    bottom = torch.zeros_like(T[..., 3:, :])
    bottom[..., 3] = 1
    return torch.cat([top, bottom], dim=-2)


def view_colors(gaussians: Gaussians, cam_centres: torch.Tensor, sh_degree: int) -> torch.Tensor:
    """Per-camera colours max(0, 0.5 + Σ c·Y(d)), d = normalize(mean − camera centre).

    Args:
        gaussians: N Gaussians.
        cam_centres: (C, 3) camera centres in the Gaussians' frame, metres.
        sh_degree: degree to evaluate (≤ the degree the set holds); 0 is view-independent.

    Returns:
        (C, N, 3) rgb.
    """
    C, N = cam_centres.shape[0], len(gaussians)
    if sh_degree == 0:
        rgb = torch.clamp_min(0.5 + C0 * gaussians.sh[:, 0, :], 0.0)
        return rgb.unsqueeze(0).expand(C, N, 3)
    dirs = gaussians.means.unsqueeze(0) - cam_centres[:, None, :]
    basis = sh_basis(sh_degree, torch.nn.functional.normalize(dirs, dim=-1))  # (C, N, K)
    raw = torch.einsum("cnk,nkd->cnd", basis, gaussians.sh[:, : num_sh_bases(sh_degree), :])
    return torch.clamp_min(raw + 0.5, 0.0)


def project_gaussians(
    gaussians: Gaussians,
    cam_to_world: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    sh_degree: int,
    settings: RasterSettings,
) -> ProjectedGaussians:
    """Project N Gaussians into C cameras (EWA splatting, 3DGS conventions).

    Σ₂ = J W Σ Wᵀ Jᵀ + eps2d·I with W the world-to-camera rotation and J the Jacobian of the
    pinhole projection at the mean.

    Args:
        gaussians: N Gaussians in the centre-camera ("world") frame.
        cam_to_world: (C, 4, 4) camera-to-centre poses (the view matrix is their inverse).
        K: (3, 3) pinhole matrix shared by all cameras, OpenCV pixel centres.
        width, height: image size, pixels.
        sh_degree: SH degree used for colour.
        settings: culling and filter parameters.

    Returns:
        ProjectedGaussians.
    """
    viewmats = rigid_inverse(cam_to_world)
    Rv, tv = viewmats[:, :3, :3], viewmats[:, :3, 3]
    means_c = torch.einsum("cij,nj->cni", Rv, gaussians.means) + tv[:, None, :]
    x, y, z = means_c.unbind(-1)
    in_depth = (z > settings.near_plane) & (z < settings.far_plane)
    # Culled entries get a harmless depth so that no inf/NaN reaches the (unused) gradients.
    zs = torch.where(in_depth, z, torch.ones_like(z))
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    u, v = x / zs, y / zs
    if settings.clamp_jacobian:
        tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
        u_j = torch.minimum(torch.maximum(u, -(cx + 0.5) / fx - 0.3 * tan_x), (width - 0.5 - cx) / fx + 0.3 * tan_x)
        v_j = torch.minimum(torch.maximum(v, -(cy + 0.5) / fy - 0.3 * tan_y), (height - 0.5 - cy) / fy + 0.3 * tan_y)
    else:
        u_j, v_j = u, v
    zero = torch.zeros_like(zs)
    J = torch.stack([fx / zs, zero, -fx * u_j / zs, zero, fy / zs, -fy * v_j / zs], dim=-1).unflatten(-1, (2, 3))
    JW = J @ Rv.unsqueeze(1)  # (C, N, 2, 3)
    M = quat_scale_to_matrix(gaussians.quats, gaussians.log_scales)  # (N, 3, 3), Σ = M Mᵀ
    A = JW @ M.unsqueeze(0)  # (C, N, 2, 3), Σ₂ = A Aᵀ
    a = (A[..., 0, :] ** 2).sum(-1) + settings.eps2d
    b = (A[..., 0, :] * A[..., 1, :]).sum(-1)
    c = (A[..., 1, :] ** 2).sum(-1) + settings.eps2d
    det = (a * c - b * b).clamp_min(1e-12)
    conics = torch.stack([c / det, -b / det, a / det], dim=-1)
    means2d = torch.stack([fx * u + cx, fy * v + cy], dim=-1)

    opacities = gaussians.opacities
    with torch.no_grad():
        # alpha ≥ alpha_min  ⇔  ½ dᵀΣ₂⁻¹d ≤ τ = ln(opacity / alpha_min); the box of that ellipse.
        tau = torch.log(opacities / settings.alpha_min).clamp_min(0.0)
        # Slightly enlarged (relative 1e-3 plus 1e-3 px) so rounding never drops a contribution.
        extents = torch.sqrt(2.0 * tau[None, :, None] * torch.stack([a, c], dim=-1)) * 1.001 + 1e-3
        lo = means2d - extents
        hi = means2d + extents
        touches = (hi[..., 0] >= 0) & (lo[..., 0] <= width - 1) & (hi[..., 1] >= 0) & (lo[..., 1] <= height - 1)
        # A box between two pixel centres covers none of them.
        covers = (torch.floor(hi[..., 0]) >= torch.ceil(lo[..., 0])) & (
            torch.floor(hi[..., 1]) >= torch.ceil(lo[..., 1])
        )
        finite = torch.isfinite(means2d).all(-1) & torch.isfinite(conics).all(-1)
        visible = in_depth & (tau > 0)[None, :] & touches & covers & finite
        extents = torch.where(visible[..., None], extents, torch.zeros_like(extents))

    colors = view_colors(gaussians, cam_to_world[:, :3, 3], sh_degree)
    return ProjectedGaussians(means2d, conics, z, colors, opacities, extents, visible)


def tile_rects(proj: ProjectedGaussians, width: int, height: int, tile_size: int) -> torch.Tensor:
    """Inclusive tile index boxes (tx0, ty0, tx1, ty1) per (camera, Gaussian), (C, N, 4) int64.

    A Gaussian is binned into every tile that holds a pixel centre inside its box; entries of
    invisible Gaussians are meaningless (filter with ``proj.visible``).
    """
    with torch.no_grad():
        lo = torch.ceil(proj.means2d - proj.extents)
        hi = torch.floor(proj.means2d + proj.extents)
        x0 = lo[..., 0].clamp(0, width - 1)
        x1 = hi[..., 0].clamp(0, width - 1)
        y0 = lo[..., 1].clamp(0, height - 1)
        y1 = hi[..., 1].clamp(0, height - 1)
        rect = torch.stack([x0, y0, x1, y1], dim=-1)
        rect = torch.nan_to_num(rect, nan=0.0)
        return torch.div(rect.long(), tile_size, rounding_mode="floor")


def num_tiles(width: int, height: int, tile_size: int) -> tuple[int, int]:
    """(tiles across, tiles down)."""
    return math.ceil(width / tile_size), math.ceil(height / tile_size)
