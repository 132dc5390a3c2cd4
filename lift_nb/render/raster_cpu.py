"""The ``cpu`` backend: numba kernels with hand-derived backwards, wrapped as torch autograd Functions.

* ``_ProjectCPU``: EWA projection + SH colour of every (camera, Gaussian); backward per Gaussian
  (means, covariance factor, SH) and, only when the poses need gradients, per camera.
* ``_CompositeCPU``: binning into bands of full image rows (with a row table of the footprints),
  front-to-back compositing per (camera, band), and its back-to-front backward.

Only the N-sized steps stay in torch autograd (quaternion and log-scale to the covariance factor
M, sigmoid, the pose inverse). The model is exactly :mod:`lift_nb.render.projection` +
:mod:`lift_nb.render.raster_torch`, the oracle of the tests. numba is imported on first use; the
kernels release the GIL and run in chunks on a small thread pool (see :func:`set_num_threads`).
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

from ..gaussians.container import Gaussians
from ..gaussians.covariance import quat_scale_to_matrix
from ..gaussians.sh import num_sh_bases
from .projection import ProjectedGaussians, RasterSettings, rigid_inverse

_KERNELS = None
_DEPTH_EPS = 1e-10  # depth = D / max(alpha, _DEPTH_EPS), like gsplat's "ED" mode
_POOL: ThreadPoolExecutor | None = None
_NUM_THREADS: int | None = None
_POOL_LOCK = threading.Lock()


def kernels():
    """The numba kernel module (imported, hence compiled or loaded from numba's cache, on first use)."""
    global _KERNELS
    if _KERNELS is None:
        from . import _numba_kernels

        _KERNELS = _numba_kernels
    return _KERNELS


def num_threads() -> int:
    """Worker threads of the cpu backend: set_num_threads(), else $LIFT_RENDER_THREADS, else the usable cores."""
    from ..threads import usable_cores

    return _NUM_THREADS if _NUM_THREADS is not None else usable_cores("LIFT_RENDER_THREADS")


def set_num_threads(n: int | None) -> None:
    """Use `n` worker threads in the cpu backend (None: back to the default, see :func:`num_threads`)."""
    global _NUM_THREADS, _POOL
    with _POOL_LOCK:
        _NUM_THREADS = None if n is None else max(1, int(n))
        if _POOL is not None:
            _POOL.shutdown(wait=True)
            _POOL = None


def _parallel(kernel, n_items: int, *args) -> None:
    """Run ``kernel(start, stop, *args)`` over [0, n_items) in chunks on the worker threads.

    The kernels are compiled with ``nogil=True``, so the threads run in parallel. About eight
    chunks per thread, handed out in order to the first free thread, keep the load balanced when
    work items differ in cost. The split depends on the thread count, the results do not: every
    work item writes only its own outputs.
    """
    threads = num_threads()
    if threads == 1 or n_items < 2:
        kernel(0, n_items, *args)
        return
    chunks = min(n_items, 8 * threads)
    bounds = np.linspace(0, n_items, chunks + 1).astype(np.int64)
    _run_on_pool(lambda i: kernel(int(bounds[i]), int(bounds[i + 1]), *args), range(chunks))


def _run_on_pool(fn, items) -> None:
    """fn(i) for every i on the worker threads, in submission order; returns when all are done."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=num_threads(), thread_name_prefix="lift_render")
        pool = _POOL
    futures = [pool.submit(fn, i) for i in items]
    for f in futures:
        f.result()


def exp_range(start: int, stop: int, flat: np.ndarray) -> None:
    """flat[start:stop] = exp(flat[start:stop]): numpy's vectorised exp (the ufunc releases the GIL)."""
    part = flat[start:stop]
    np.exp(part, out=part)


def _np(t: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy())


def _np_dtype(dtype: torch.dtype):
    return np.float32 if dtype == torch.float32 else np.float64


class _ProjectCPU(torch.autograd.Function):
    # The projection kernels compute in float64 (they are cheap, per (camera, Gaussian)); the
    # N-sized inputs are converted to float64, the (C, N)-sized outputs and incoming gradients stay
    # in the input dtype (the kernels convert on load and store, no extra pass over them).
    @staticmethod
    def forward(ctx, means, M, sh, opacities, Rv, tv, campos, intr, limits, width, height, settings):
        k = kernels()
        npdt = _np_dtype(means.dtype)
        arrays = tuple(_np(t).astype(np.float64, copy=False) for t in (means, M, sh, opacities, Rv, tv, campos))
        a_intr = np.asarray(intr, np.float64)
        a_limits = np.asarray(limits, np.float64)
        C, N = Rv.shape[0], means.shape[0]
        s = settings
        outs = tuple(np.empty(shape, npdt) for shape in ((C, N, 2), (C, N, 3), (C, N), (C, N, 3), (C, N, 2)))
        visible = np.empty((C, N), np.bool_)
        _parallel(k.project_forward, C, *arrays, a_intr, a_limits, width, height,
                  s.near_plane, s.far_plane, s.eps2d, s.alpha_min, *outs, visible)  # fmt: skip
        ctx.state = (arrays, a_intr, a_limits, settings, means.dtype)
        ctx.device = means.device
        tensors = tuple(torch.from_numpy(a).to(means.device) for a in (*outs, visible))
        ctx.mark_non_differentiable(tensors[4], tensors[5])
        return tensors

    @staticmethod
    def backward(ctx, g_means2d, g_conics, g_depths, g_colors, _g_extents, _g_visible):
        k = kernels()
        (means, M, sh, _opacities, Rv, tv, campos), a_intr, a_limits, s, dtype = ctx.state
        npdt = _np_dtype(dtype)
        incoming = tuple(_np(g).astype(npdt, copy=False) for g in (g_means2d, g_conics, g_depths, g_colors))
        common = (means, M, sh, Rv, tv, campos, a_intr, a_limits, s.near_plane, s.far_plane, s.eps2d, *incoming)
        need = ctx.needs_input_grad

        def to_torch(arrays):
            return (torch.from_numpy(a).to(device=ctx.device, dtype=dtype) for a in arrays)

        g_means = g_M = g_sh = g_Rv = g_tv = g_campos = None
        if need[0] or need[1] or need[2]:
            out = (np.zeros_like(means), np.zeros_like(M), np.zeros_like(sh))
            _parallel(k.project_backward_gaussians, len(means), *common, *out)
            g_means, g_M, g_sh = to_torch(out)
        if need[4] or need[5] or need[6]:
            out = (np.zeros_like(Rv), np.zeros_like(tv), np.zeros_like(campos))
            _parallel(k.project_backward_cameras, len(Rv), *common, *out)
            g_Rv, g_tv, g_campos = to_torch(out)
        return g_means, g_M, g_sh, None, g_Rv, g_tv, g_campos, None, None, None, None, None


def jacobian_limits(K: torch.Tensor, width: int, height: int, settings: RasterSettings):
    """(u_lo, u_hi, v_lo, v_hi): the bounds on x/z, y/z used in the projection Jacobian (see projection.py)."""
    fx, fy, cx, cy = (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    if not settings.clamp_jacobian:
        return (-np.inf, np.inf, -np.inf, np.inf)
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    return (
        -(cx + 0.5) / fx - 0.3 * tan_x,
        (width - 0.5 - cx) / fx + 0.3 * tan_x,
        -(cy + 0.5) / fy - 0.3 * tan_y,
        (height - 0.5 - cy) / fy + 0.3 * tan_y,
    )


def project_cpu(
    gaussians: Gaussians,
    cam_to_world: torch.Tensor,
    K: torch.Tensor,
    width: int,
    height: int,
    sh_degree: int,
    settings: RasterSettings,
) -> ProjectedGaussians:
    """Numba version of :func:`lift_nb.render.projection.project_gaussians` (same arguments and result
    up to rounding; differentiable w.r.t. the Gaussians and `cam_to_world`, K is a constant)."""
    viewmats = rigid_inverse(cam_to_world)
    intr = (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    M = quat_scale_to_matrix(gaussians.quats, gaussians.log_scales)
    opacities = gaussians.opacities
    sh = gaussians.sh[:, : num_sh_bases(sh_degree), :]
    means2d, conics, depths, colors, extents, visible = _ProjectCPU.apply(
        gaussians.means, M, sh, opacities, viewmats[:, :3, :3], viewmats[:, :3, 3], cam_to_world[:, :3, 3],
        intr, jacobian_limits(K, width, height, settings), width, height, settings,
    )  # fmt: skip
    return ProjectedGaussians(means2d, conics, depths, colors, opacities, extents, visible)


MIN_WORK_ITEMS = 64  # (camera, band) work items per compositing pass; see band_height()


def band_height(num_cameras: int, height: int) -> int:
    """Rows per compositing work item (a band of full image rows) for C cameras of `height` rows.

    Whole images when there are at least MIN_WORK_ITEMS cameras, else bands cut so that there are
    about MIN_WORK_ITEMS items: enough for dynamic load balancing on a few threads. It depends on
    the image shape only, never on the thread count, so results are bit-identical for any number of
    threads.
    """
    bands = max(1, min(height, -(-MIN_WORK_ITEMS // max(1, num_cameras))))
    return -(-height // bands)


class _CompositeCPU(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means2d, conics, colors, depths, opacities, background, extents, visible, width, height,
                settings):  # fmt: skip
        k = kernels()
        npdt = _np_dtype(means2d.dtype)
        C, N = depths.shape
        band_h = band_height(C, height)
        nb = -(-height // band_h)
        data = tuple(_np(t) for t in (means2d, conics, colors, depths, opacities))
        a_extents, a_visible, a_bg = _np(extents), _np(visible), _np(background)
        # Binning: per camera the stable depth order, per (camera, band) a front-to-back list of
        # Gaussian ids (ranges of one array), and per visible (camera, Gaussian) its rows.
        order = np.empty((C, N), np.int32)
        row_range = np.empty((C, N, 2), np.int32)
        band_counts = np.zeros((C, nb), np.int64)
        row_counts = np.zeros(C, np.int64)
        _parallel(k.bin_bands, C, data[3], data[0], a_extents, a_visible, height, band_h,
                  order, row_range, band_counts, row_counts)  # fmt: skip
        offsets = np.zeros(C * nb + 1, np.int64)
        np.cumsum(band_counts.reshape(-1), out=offsets[1:])
        row_offsets = np.zeros(C + 1, np.int64)
        np.cumsum(row_counts, out=row_offsets[1:])
        ids = np.empty(int(offsets[-1]), np.int32)
        row_start = np.empty((C, N), np.int64)
        row_cols = np.empty((int(row_offsets[-1]), 2), np.int16 if width < 2**15 else np.int32)
        row_exp = np.empty((int(row_offsets[-1]), 2), npdt)
        consts = np.empty((C, N, 2), npdt)
        xs, ys = np.arange(width, dtype=npdt), np.arange(height, dtype=npdt)
        half, one = npdt(0.5), npdt(1.0)
        _parallel(k.fill_bands, C, order, a_visible, data[0], data[1], data[4], row_range, band_h, offsets,
                  row_offsets, xs, ys, half, one, npdt(settings.alpha_min),
                  ids, row_start, row_cols, row_exp, consts)  # fmt: skip
        _parallel(exp_range, row_exp.size, row_exp.reshape(-1))
        table = (band_h, offsets, ids, *data, row_range, row_start, row_cols, row_exp, consts, xs, ys, half, one,
                 npdt(settings.alpha_min), npdt(settings.alpha_max))  # fmt: skip
        depth_eps = npdt(_DEPTH_EPS)
        out_rgb = np.empty((C, height, width, 3), npdt)
        out_alpha, out_depth, out_D, out_T = (np.empty((C, height, width), npdt) for _ in range(4))
        out_last = np.empty((C, height, width), np.int32)
        _parallel(k.composite_forward, C * nb, *table, npdt(settings.transmittance_min), depth_eps, a_bg,
                  out_rgb, out_alpha, out_depth, out_D, out_T, out_last)  # fmt: skip
        ctx.state = (table, depth_eps, a_bg, out_D, out_T, out_last)
        ctx.device = means2d.device
        return tuple(torch.from_numpy(a).to(means2d.device) for a in (out_rgb, out_alpha, out_depth))

    @staticmethod
    def backward(ctx, g_rgb, g_alpha, g_depth):
        k = kernels()
        table, depth_eps, a_bg, out_D, out_T, out_last = ctx.state
        offsets, ids, depths = table[1], table[2], table[6]
        npdt = depths.dtype
        C, N = depths.shape
        incoming = tuple(_np(g).astype(npdt, copy=False) for g in (g_rgb, g_alpha, g_depth))
        grad_isect = np.empty((len(ids), 10), npdt)  # the kernels write every entry
        grad_bg = np.zeros((len(offsets) - 1, 3), npdt)
        _parallel(k.composite_backward, len(offsets) - 1, *table, depth_eps, a_bg, out_D, out_T, out_last,
                  *incoming, grad_isect, grad_bg)  # fmt: skip
        g_means2d = np.empty((C, N, 2), npdt)  # reduce_gradients zeroes and fills every camera
        g_conics = np.empty((C, N, 3), npdt)
        g_opac = np.empty((C, N), npdt)
        g_colors = np.empty((C, N, 3), npdt)
        g_depths = np.empty((C, N), npdt)
        _parallel(k.reduce_gradients, C, offsets, ids, grad_isect, g_means2d, g_conics, g_opac, g_colors, g_depths)
        to = ctx.device
        return (
            torch.from_numpy(g_means2d).to(to),
            torch.from_numpy(g_conics).to(to),
            torch.from_numpy(g_colors).to(to),
            torch.from_numpy(g_depths).to(to),
            torch.from_numpy(g_opac.sum(0)).to(to),
            torch.from_numpy(grad_bg.reshape(C, -1, 3).sum(1)).to(to),
            None, None, None, None, None,
        )  # fmt: skip


def rasterize_cpu(proj: ProjectedGaussians, width: int, height: int, background: torch.Tensor,
                  settings: RasterSettings):  # fmt: skip
    """Composite projected Gaussians with the numba kernels (same contract as ``rasterize_torch``).

    Args:
        proj: projected Gaussians (C cameras).
        width, height: image size, pixels.
        background: (C, 3) colours.
        settings: thresholds (tile_size is not used: the cpu backend cuts bands of rows, see band_height).

    Returns:
        rgb (C, H, W, 3) with the background composited, alpha (C, H, W) = 1 − final transmittance,
        depth (C, H, W) = Σ w_i z_i / alpha (0 where nothing was drawn), metres.
    """
    return _CompositeCPU.apply(
        proj.means2d, proj.conics, proj.colors, proj.depths, proj.opacities, background, proj.extents, proj.visible,
        width, height, settings,
    )  # fmt: skip


def warmup(dtypes=(torch.float32,)) -> float:
    """Compile (or load from numba's cache) every cpu-backend kernel for `dtypes`; returns the seconds taken.

    Runs this module's own projection and compositing (what ``render(..., backend="cpu")`` runs),
    forward and backward, on one Gaussian in one 8×8 camera.
    """
    t0 = time.perf_counter()
    settings = RasterSettings()
    for dtype in dtypes:
        g = Gaussians.from_points(torch.tensor([[0.0, 0.0, 1.0]], dtype=dtype), scale=0.05).requires_grad_()
        c2w = torch.eye(4, dtype=dtype)[None].requires_grad_()
        K = torch.tensor([[8.0, 0, 3.5], [0, 8.0, 3.5], [0, 0, 1]], dtype=dtype)
        proj = project_cpu(g, c2w, K, 8, 8, g.sh_degree, settings)
        rgb, alpha, depth = rasterize_cpu(proj, 8, 8, torch.zeros(1, 3, dtype=dtype), settings)
        (rgb.sum() + alpha.sum() + depth.sum()).backward()
    return time.perf_counter() - t0
