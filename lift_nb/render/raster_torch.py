"""Reference rasterizer: tile-culled front-to-back alpha compositing in plain torch (autograd backward).

Clarity first; it is the oracle the fast backends are tested against. Per camera, every visible
Gaussian is listed in the tiles its footprint box touches, in depth order; each tile then evaluates
all its pixels against all its Gaussians at once:

    alpha_i = min(alpha_max, o_i · exp(−½ dᵢᵀ Σᵢ⁻¹ dᵢ)),   set to 0 when < alpha_min,
    T_i     = Π_{j<i} (1 − alpha_j),
    w_i     = alpha_i · T_i  for the prefix of Gaussians with T_{i+1} ≥ transmittance_min, else 0,
    rgb     = Σ w_i c_i,  alpha = Σ w_i,  D = Σ w_i z_i.

The transmittance test on the running product gives exactly the sequential "stop at the first
Gaussian that would bring T below transmittance_min" rule, because the product never increases.
"""

from __future__ import annotations

import torch
from torch.utils.checkpoint import checkpoint

from .projection import ProjectedGaussians, RasterSettings, num_tiles, tile_rects


def _tile_lists(proj: ProjectedGaussians, cam: int, width: int, height: int, ts: int):
    """Depth-sorted Gaussian lists of the non-empty tiles of one camera.

    Returns:
        tiles: (T,) flat tile ids that hold at least one Gaussian.
        index: (T, M) Gaussian ids per tile, front to back, padded with -1.
    """
    ntx, nty = num_tiles(width, height, ts)
    device = proj.means2d.device
    ids = torch.nonzero(proj.visible[cam]).squeeze(-1)
    order = torch.sort(proj.depths[cam, ids].detach(), stable=True).indices
    ids = ids[order]
    rect = tile_rects(proj, width, height, ts)[cam, ids]  # (n, 4)
    span_x = rect[:, 2] - rect[:, 0] + 1
    span_y = rect[:, 3] - rect[:, 1] + 1
    counts = span_x * span_y
    owner = torch.repeat_interleave(torch.arange(len(ids), device=device), counts)
    first = torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    local = torch.arange(int(counts.sum()), device=device) - first
    tile_x = rect[owner, 0] + local % span_x[owner]
    tile_y = rect[owner, 1] + torch.div(local, span_x[owner], rounding_mode="floor")
    tile_id = tile_y * ntx + tile_x
    # A stable sort by tile keeps the depth order inside every tile.
    tile_id, perm = torch.sort(tile_id, stable=True)
    gauss = ids[owner[perm]]
    per_tile = torch.bincount(tile_id, minlength=ntx * nty)
    tiles = torch.nonzero(per_tile).squeeze(-1)
    width_m = int(per_tile.max()) if len(tiles) else 0
    slot = torch.arange(len(tile_id), device=device) - (torch.cumsum(per_tile, 0) - per_tile)[tile_id]
    row = torch.searchsorted(tiles, tile_id)
    index = torch.full((len(tiles), width_m), -1, dtype=torch.long, device=device)
    index[row, slot] = gauss
    return tiles, index


def _composite_tiles(means2d, conics, colors, depths, opacities, pix, index, s: RasterSettings):
    """Composite the tiles of one camera: returns (T, P, 3) rgb, (T, P) alpha, (T, P) D."""
    valid = index >= 0
    idx = index.clamp_min(0)
    mx, my = means2d[idx, 0], means2d[idx, 1]  # (T, M)
    ca, cb, cc = conics[idx, 0], conics[idx, 1], conics[idx, 2]
    dx = mx[:, None, :] - pix[:, :, None, 0]  # (T, P, M)
    dy = my[:, None, :] - pix[:, :, None, 1]
    sigma = 0.5 * (ca[:, None, :] * dx * dx + cc[:, None, :] * dy * dy) + cb[:, None, :] * dx * dy
    alpha = torch.clamp_max(opacities[idx][:, None, :] * torch.exp(-sigma), s.alpha_max)
    keep = valid[:, None, :] & (sigma >= 0) & (alpha >= s.alpha_min)
    alpha = torch.where(keep, alpha, torch.zeros_like(alpha))
    one_minus = 1.0 - alpha
    t_after = torch.cumprod(one_minus, dim=-1)
    t_before = torch.cat([torch.ones_like(t_after[..., :1]), t_after[..., :-1]], dim=-1)
    included = (t_after >= s.transmittance_min).detach()
    w = torch.where(included, alpha * t_before, torch.zeros_like(alpha))
    rgb = torch.einsum("tpm,tmd->tpd", w, colors[idx])
    D = torch.einsum("tpm,tm->tp", w, depths[idx])
    return rgb, w.sum(-1), D


def rasterize_torch(proj: ProjectedGaussians, width: int, height: int, background: torch.Tensor,
                    settings: RasterSettings):  # fmt: skip
    """Composite projected Gaussians into C images (pure torch, differentiable).

    Args:
        proj: output of :func:`lift_nb.render.projection.project_gaussians`.
        width, height: image size, pixels.
        background: (C, 3) colours, composited as rgb + T_final · background.
        settings: compositing thresholds and tile size.

    Returns:
        rgb (C, H, W, 3), alpha (C, H, W) = Σ w_i = 1 − T_final, depth (C, H, W) = Σ w_i z_i / alpha
        (metres; 0 where nothing was drawn).
    """
    ts = settings.tile_size
    C = proj.means2d.shape[0]
    ntx, _ = num_tiles(width, height, ts)
    dtype, device = proj.means2d.dtype, proj.means2d.device
    py, px = torch.meshgrid(torch.arange(ts, device=device), torch.arange(ts, device=device), indexing="ij")
    local = torch.stack([px.reshape(-1), py.reshape(-1)], dim=-1)  # (P, 2) offsets (x, y) inside a tile
    out_rgb, out_alpha, out_D = [], [], []
    needs_grad = torch.is_grad_enabled() and any(
        t.requires_grad for t in (proj.means2d, proj.conics, proj.colors, proj.depths, proj.opacities)
    )
    for cam in range(C):
        tiles, index = _tile_lists(proj, cam, width, height, ts)
        origin = torch.stack([tiles % ntx, torch.div(tiles, ntx, rounding_mode="floor")], dim=-1) * ts  # (T, 2)
        pix_int = origin[:, None, :] + local[None, :, :]  # (T, P, 2) pixel (x, y) of every tile pixel
        args = (proj.means2d[cam], proj.conics[cam], proj.colors[cam], proj.depths[cam], proj.opacities,
                pix_int.to(dtype), index, settings)  # fmt: skip
        if needs_grad and len(tiles):
            # Recompute each camera in backward instead of keeping (tiles × pixels × Gaussians) tensors.
            rgb_t, alpha_t, D_t = checkpoint(_composite_tiles, *args, use_reentrant=False)
        else:
            rgb_t, alpha_t, D_t = _composite_tiles(*args)
        inside = (pix_int[..., 0] < width) & (pix_int[..., 1] < height)  # partial tiles at the border
        flat = (pix_int[..., 1] * width + pix_int[..., 0])[inside]
        img_rgb = torch.zeros(height * width, 3, dtype=dtype, device=device).index_put((flat,), rgb_t[inside])
        img_alpha = torch.zeros(height * width, dtype=dtype, device=device).index_put((flat,), alpha_t[inside])
        img_D = torch.zeros(height * width, dtype=dtype, device=device).index_put((flat,), D_t[inside])
        out_rgb.append(img_rgb.view(height, width, 3))
        out_alpha.append(img_alpha.view(height, width))
        out_D.append(img_D.view(height, width))
    rgb, alpha, D = torch.stack(out_rgb), torch.stack(out_alpha), torch.stack(out_D)
    rgb = rgb + (1.0 - alpha).unsqueeze(-1) * background[:, None, None, :]
    return rgb, alpha, D / alpha.clamp_min(1e-10)
