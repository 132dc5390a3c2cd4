"""Numba kernels of the ``cpu`` backend: projection, binning, compositing and their backwards.

Imported lazily by :mod:`lift_nb.render.raster_cpu` (never by ``import lift_nb``). The model is
exactly that of :mod:`lift_nb.render.projection` and :mod:`lift_nb.render.raster_torch`.

* Kernels are plain serial ``@njit(nogil=True, cache=True)`` functions over a range
  ``[start_item, stop_item)`` of work items; ``raster_cpu`` runs chunks of the range on Python
  threads (the GIL is released). Each work item writes only its own outputs, so no atomics:
  projection forward, binning and the gradient reduction loop per camera, Gaussian gradients per
  Gaussian, compositing per (camera, band of full image rows).
* Binning writes a *row table*: per visible (camera, Gaussian) and footprint row, the pixel span
  inside the footprint ellipse and the two exponentials that start the row's recurrence. Along a
  row exp(−σ) follows a two-term recurrence (σ is quadratic in x: g(x+1) = g(x)·s(x),
  s(x+1) = s(x)·exp(−a)), so no exp is evaluated per pixel (relative error ≲ 1e-6 in float32 over
  a row). Forward and backward read the same table, so they see bit-identical alphas. The pixel
  loops test only alpha < alpha_min: the span already excludes σ > ln(o/alpha_min) (widened), and
  σ ≥ 0 holds for the positive-definite conics the projection makes (Σ₂ ≥ eps2d·I).
* ``error_model="numpy"``: divisions follow IEEE (no per-division zero check); every division is by
  a quantity that is positive by construction.
* The compositing kernels are generic over float32/float64 (numba compiles one specialisation per
  dtype); their floating constants are passed in as arguments of the array dtype so that float32
  data stays float32 in the per-pixel loops. The projection kernels compute in float64 (they run
  per (camera, Gaussian) and are cheap); their (C, N)-sized outputs and incoming gradients are
  arrays of the render dtype, converted on load and store.
* Loop indices that are non-negative by construction are cast to unsigned (``np.uintp``) where
  they index the per-pixel state, which spares numba's negative-index wraparound in the hot loops.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_CACHE = True

# ---- binning into bands and the row table ---------------------------------------------------------


@njit(cache=_CACHE, error_model="numpy")
def reject_sigma(opacity, alpha_min, one):  # pragma: no cover - compiled
    """σ above which opacity·exp(−σ) < alpha_min for sure, so exp need not be evaluated.

    ln(opacity / alpha_min), widened by 1e-3·(1 + |value|) so that rounding never rejects an entry
    the exact test (alpha < alpha_min) would keep; the exact test still decides the others.
    """
    t = np.log(opacity / alpha_min)
    return t + (one + abs(t)) * (one / 1000)


@njit(cache=_CACHE, error_model="numpy")
def row_span(mx, my, ha, b, hc, thr, py, x0, x1):  # pragma: no cover - compiled
    """Pixel columns [lo, hi] of row `py`, clipped to [x0, x1), where σ ≤ thr (hi < lo: none).

    σ(dx, dy) = ha·dx² + b·dx·dy + hc·dy² with d = mean − pixel (ha = a/2, hc = c/2). For fixed dy
    the set σ ≤ thr is an interval in dx (a quadratic); it is widened by 1e-3 px so rounding never
    drops a pixel the exact per-pixel test would keep.
    """
    dy = my - py
    bq = b * dy
    disc = bq * bq - 4.0 * ha * (hc * dy * dy - thr)
    if disc < 0.0:
        return 1, 0
    root = np.sqrt(disc)
    dx_lo = (-bq - root) / (2.0 * ha)
    dx_hi = (-bq + root) / (2.0 * ha)
    lo = max(x0, int(np.ceil(mx - dx_hi - 1e-3)))
    hi = min(x1 - 1, int(np.floor(mx - dx_lo + 1e-3)))
    return lo, hi


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def bin_bands(
    start_item, stop_item, depths, means2d, extents, visible, height, band_h,
    order, row_range, band_counts, row_counts,
):  # fmt: skip  # pragma: no cover - compiled
    """Depth order, row ranges and per-band counts of the cameras [start_item, stop_item).

    depths (C, N); means2d, extents (C, N, 2) px; visible (C, N) bool. Outputs: order (C, N) int32,
    the stable depth order of every camera's Gaussians; row_range (C, N, 2) int32, the first and
    last image row of a visible Gaussian's footprint box (the pixel-centre rule of
    projection.tile_rects); band_counts (C, bands) int64, zeroed by the caller, how many visible
    Gaussians touch each band of `band_h` rows; row_counts (C,) int64, Σ rows of the visible boxes.
    """
    N = visible.shape[1]
    for c in range(start_item, stop_item):
        o = np.argsort(depths[c], kind="mergesort")
        for k in range(N):
            order[c, k] = o[k]
        rows = 0
        for n in range(N):
            if visible[c, n]:
                my = means2d[c, n, 1]
                ey = extents[c, n, 1]
                r0 = int(min(max(np.ceil(my - ey), 0.0), height - 1.0))
                r1 = int(min(max(np.floor(my + ey), 0.0), height - 1.0))
                row_range[c, n, 0] = r0
                row_range[c, n, 1] = r1
                rows += r1 - r0 + 1
                for band in range(r0 // band_h, r1 // band_h + 1):
                    band_counts[c, band] += 1
        row_counts[c] = rows


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def fill_bands(
    start_item, stop_item, order, visible, means2d, conics, opacities, row_range, band_h, offsets,
    row_offsets, xs, ys, half, one, alpha_min,
    ids, row_start, row_cols, row_exp, consts,
):  # fmt: skip  # pragma: no cover - compiled
    """Band lists and the row table of the cameras [start_item, stop_item).

    Per (camera, band) the ids of the visible Gaussians touching it, front to back, written to the
    range offsets[c·bands + band] of `ids` (int32). Per visible (camera c, Gaussian n): consts[c, n]
    = (σ rejection threshold, exp(−a)) and, for every row py of its box (row_start[c, n] + py −
    row_range[c, n, 0] indexes the table), row_cols = (lo, hi), the pixel columns inside its
    footprint ellipse (hi < lo: none), and row_exp = the exponents of (exp(−σ) at column lo, its
    ratio to the next column); the caller exponentiates row_exp in place (numpy's vectorised exp, one
    pass over the table). Forward and backward read the same table, so they see bit-identical
    alphas, and a Gaussian's rows are computed once, however many bands it touches.
    """
    C, N = visible.shape
    nb = (offsets.shape[0] - 1) // C
    W = xs.shape[0]
    zero = half - half
    for c in range(start_item, stop_item):
        fill = offsets[c * nb : (c + 1) * nb].copy()
        r = row_offsets[c]
        for k in range(N):
            n = order[c, k]
            if not visible[c, n]:
                continue
            r0 = row_range[c, n, 0]
            r1 = row_range[c, n, 1]
            for band in range(r0 // band_h, r1 // band_h + 1):
                ids[fill[band]] = n
                fill[band] += 1
            mx = means2d[c, n, 0]
            my = means2d[c, n, 1]
            ha = half * conics[c, n, 0]
            b = conics[c, n, 1]
            hc = half * conics[c, n, 2]
            thr = reject_sigma(opacities[n], alpha_min, one)
            consts[c, n, 0] = thr
            consts[c, n, 1] = np.exp(-(ha + ha))
            row_start[c, n] = r
            # row_span with the per-Gaussian factors hoisted: disc(dy) = (b² − 4·ha·hc)·dy² + 4·ha·thr.
            ha64 = np.float64(ha)
            k2 = np.float64(b) * np.float64(b) - 4.0 * ha64 * np.float64(hc)
            k0 = 4.0 * ha64 * thr
            inv = 0.5 / ha64
            for py in range(r0, r1 + 1):
                dy = my - ys[py]
                dy64 = np.float64(dy)
                disc = k2 * dy64 * dy64 + k0
                lo = 1
                hi = 0
                if disc >= 0.0:
                    root = np.sqrt(disc)
                    bq = np.float64(b * dy)
                    lo = max(0, int(np.ceil(mx + (bq - root) * inv - 1e-3)))
                    hi = min(W - 1, int(np.floor(mx + (bq + root) * inv + 1e-3)))
                row_cols[r, 0] = lo
                row_cols[r, 1] = hi
                if hi >= lo:
                    # exp(−σ) along the row: σ(dx − 1) − σ(dx) = −(2ha·dx − ha + b·dy), linear in dx.
                    # The exponents are stored; the caller exponentiates the whole table at once.
                    dx0 = mx - xs[lo]
                    row_exp[r, 0] = -(ha * dx0 * dx0 + hc * dy * dy + b * dx0 * dy)
                    row_exp[r, 1] = ha * (dx0 + dx0) - ha + b * dy
                else:
                    row_exp[r, 0] = zero
                    row_exp[r, 1] = zero
                r += 1


# ---- compositing ---------------------------------------------------------------------------------


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def composite_forward(
    start_item, stop_item,
    band_h, offsets, ids, means2d, conics, colors, depths, opacities, row_range, row_start, row_cols, row_exp,
    consts, xs, ys, half, one, alpha_min, alpha_max, t_min, depth_eps, background,
    out_rgb, out_alpha, out_depth, out_D, out_T, out_last,
):  # fmt: skip  # pragma: no cover - compiled
    """Front-to-back compositing of the (camera, band) work items [start_item, stop_item).

    A band is `band_h` full image rows. Entry-major: each band walks its depth-sorted list once,
    and every entry visits only the pixels inside its footprint ellipse (the row table of
    :func:`fill_bands`), so per-pixel work is the number of Gaussians that really reach the pixel.
    Each pixel still receives its entries front to back, so the result is the sequential 3DGS
    compositing, early stop included. The per-pixel state lives in the outputs: out_rgb and out_D
    accumulate Σ w·(r, g, b) and Σ w·z, out_T the transmittance (negated once the pixel has
    stopped), out_last one past the last composited entry of the pixel's band list (0 when none).

    Inputs (C cameras, N Gaussians): offsets (C·bands + 1,) and ids from the binning; means2d
    (C, N, 2) px; conics (C, N, 3); colors (C, N, 3); depths (C, N); opacities (N,); the row table
    (row_range, row_start, row_cols, row_exp, consts); xs (W,), ys (H,) pixel-centre coordinates;
    scalars of the array dtype (half = 0.5, one = 1); background (C, 3). Outputs (C, H, W[, 3]):
    out_rgb Σ w c + T·background; out_alpha 1 − T; out_depth Σ w z / max(alpha, depth_eps); and,
    for the backward, out_D Σ w z, out_T the final transmittance and out_last.
    """
    C, H, W = out_T.shape
    nb = (offsets.shape[0] - 1) // C
    zero = half - half
    for job in range(start_item, stop_item):
        c = job // nb
        y0 = (job - c * nb) * band_h
        y1 = min(y0 + band_h, H)
        for py in range(y0, y1):
            for px in range(W):
                out_rgb[c, py, px, 0] = zero
                out_rgb[c, py, px, 1] = zero
                out_rgb[c, py, px, 2] = zero
                out_D[c, py, px] = zero
                out_T[c, py, px] = one
                out_last[c, py, px] = 0
        npix = (y1 - y0) * W
        n_done = 0
        start = offsets[job]
        for j in range(offsets[job + 1] - start):
            n = ids[start + j]
            op = opacities[n]
            q = consts[c, n, 1]
            f0, f1, f2, f3 = colors[c, n, 0], colors[c, n, 1], colors[c, n, 2], depths[c, n]
            r0 = row_range[c, n, 0]
            pa = max(y0, r0)
            r = row_start[c, n] + (pa - r0)
            for py in range(pa, min(y1 - 1, row_range[c, n, 1]) + 1):
                lo = row_cols[r, 0]
                hi = row_cols[r, 1]
                gauss = row_exp[r, 0]
                step = row_exp[r, 1]
                r += 1
                for ipx in range(lo, hi + 1):
                    px = np.uintp(ipx)  # unsigned: no negative-index wraparound in the indexing below
                    g_cur = gauss
                    gauss *= step
                    step *= q
                    t_cur = out_T[c, py, px]
                    if t_cur < zero:
                        continue  # this pixel has stopped
                    alpha = min(alpha_max, op * g_cur)
                    if alpha < alpha_min:
                        continue
                    next_T = t_cur * (one - alpha)
                    if next_T < t_min:
                        out_T[c, py, px] = -t_cur
                        n_done += 1
                        continue
                    w = alpha * t_cur
                    out_rgb[c, py, px, 0] += w * f0
                    out_rgb[c, py, px, 1] += w * f1
                    out_rgb[c, py, px, 2] += w * f2
                    out_D[c, py, px] += w * f3
                    out_T[c, py, px] = next_T
                    out_last[c, py, px] = np.int32(j + 1)
            if n_done == npix:
                break
        for py in range(y0, y1):
            for px in range(W):
                t_final = abs(out_T[c, py, px])
                a = one - t_final
                out_T[c, py, px] = t_final
                out_rgb[c, py, px, 0] += t_final * background[c, 0]
                out_rgb[c, py, px, 1] += t_final * background[c, 1]
                out_rgb[c, py, px, 2] += t_final * background[c, 2]
                out_alpha[c, py, px] = a
                out_depth[c, py, px] = out_D[c, py, px] / max(a, depth_eps)


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def composite_backward(
    start_item, stop_item,
    band_h, offsets, ids, means2d, conics, colors, depths, opacities, row_range, row_start, row_cols, row_exp,
    consts, xs, ys, half, one, alpha_min, alpha_max, depth_eps, background,
    out_D, out_T, out_last, g_rgb, g_alpha, g_depth, grad_isect, grad_background,
):  # fmt: skip  # pragma: no cover - compiled
    """Gradients per band-list entry for the work items [start_item, stop_item), back to front.

    With T_i the transmittance before entry i, w_i = alpha_i T_i, a feature f (rgb, z) and the
    incoming gradient g of the pixel, the outputs F = Σ w_i f_i and A = 1 − T_final give

        ∂L/∂f_i = w_i g,
        ∂L/∂alpha_i = T_i (g·f_i) − (S_i − g_A T_final) / (1 − alpha_i),  S_i = Σ_{k>i} w_k (g·f_k),

    and T_i is recovered from the saved T_final as T_{i+1} / (1 − alpha_i) (the standard 3DGS
    backward). Through alpha = o·exp(−σ) (when not clamped at alpha_max), ∂alpha/∂o = exp(−σ),
    ∂alpha/∂σ = −alpha, and σ = ½(a dx² + c dy²) + b dx dy with d = mean − pixel. Entries visit the
    same pixels with the same alphas as in the forward (same row table), in reverse order.

    The per-pixel prologue turns the gradients of the final outputs (rgb + T·background, alpha,
    depth = D / max(alpha, depth_eps)) into g for (rgb, D) and g_A for A = alpha.

    g_rgb (C, H, W, 3), g_alpha (C, H, W), g_depth (C, H, W): incoming gradients. Outputs:
    grad_isect (n_entries, 10), per entry d/d(mean x, mean y, conic a, conic b, conic c, opacity,
    r, g, b, z), every entry of the items written; grad_background (C·bands, 3), zeroed by the
    caller, per work item Σ g_rgb·T_final.
    """
    C, H, W = out_T.shape
    nb = (offsets.shape[0] - 1) // C
    zero = half - half
    # Per pixel of a band: running transmittance, the suffix sum S (g is constant per pixel, so
    # the features enter only through g·f and one scalar does), g_A·T_final, g; and `last`.
    st = np.empty((min(band_h, H) * W, 7), dtype=out_T.dtype)
    last = np.empty(min(band_h, H) * W, dtype=np.int32)
    for job in range(start_item, stop_item):
        c = job // nb
        y0 = (job - c * nb) * band_h
        y1 = min(y0 + band_h, H)
        start = offsets[job]
        if offsets[job + 1] == start:
            for py in range(y0, y1):
                for px in range(W):
                    for ch in range(3):
                        grad_background[job, ch] += g_rgb[c, py, px, ch]  # T_final = 1
            continue
        max_last = 0
        for py in range(y0, y1):
            for px in range(W):
                li = (py - y0) * W + px
                t_final = out_T[c, py, px]
                gr0, gr1, gr2 = g_rgb[c, py, px, 0], g_rgb[c, py, px, 1], g_rgb[c, py, px, 2]
                grad_background[job, 0] += gr0 * t_final
                grad_background[job, 1] += gr1 * t_final
                grad_background[job, 2] += gr2 * t_final
                a = one - t_final
                den = max(a, depth_eps)
                g_A = g_alpha[c, py, px] - (gr0 * background[c, 0] + gr1 * background[c, 1] + gr2 * background[c, 2])
                if a > depth_eps:
                    g_A -= g_depth[c, py, px] * out_D[c, py, px] / (den * den)
                st[li, 0] = t_final
                st[li, 1] = zero
                st[li, 2] = g_A * t_final
                st[li, 3] = gr0
                st[li, 4] = gr1
                st[li, 5] = gr2
                st[li, 6] = g_depth[c, py, px] / den
                last[li] = out_last[c, py, px]
                max_last = max(max_last, last[li])
        for k in range(start + max_last, offsets[job + 1]):
            for i in range(10):
                grad_isect[k, i] = zero  # entries behind every pixel's last contribution
        for j in range(max_last - 1, -1, -1):
            n = ids[start + j]
            mx = means2d[c, n, 0]
            my = means2d[c, n, 1]
            a = conics[c, n, 0]
            b = conics[c, n, 1]
            cc = conics[c, n, 2]
            op = opacities[n]
            q = consts[c, n, 1]
            f0, f1, f2, f3 = colors[c, n, 0], colors[c, n, 1], colors[c, n, 2], depths[c, n]
            d_mx = zero
            d_my = zero
            d_a = zero
            d_b = zero
            d_c = zero
            d_o = zero
            d_f0 = zero
            d_f1 = zero
            d_f2 = zero
            d_f3 = zero
            r0 = row_range[c, n, 0]
            pa = max(y0, r0)
            r = row_start[c, n] + (pa - r0)
            for py in range(pa, min(y1 - 1, row_range[c, n, 1]) + 1):
                lo = row_cols[r, 0]
                hi = row_cols[r, 1]
                g_run = row_exp[r, 0]
                step = row_exp[r, 1]
                r += 1
                dy = my - ys[py]
                base = (py - y0) * W
                # Σ over the row of ∂L/∂σ · (1, dx, dx²): the five mean/conic gradients follow per row.
                s0 = zero
                s1 = zero
                s2 = zero
                for px in range(lo, hi + 1):
                    gauss = g_run
                    g_run *= step
                    step *= q
                    li = np.uintp(base + px)  # unsigned: no negative-index wraparound
                    upx = np.uintp(px)
                    if j >= last[li]:
                        continue
                    raw = op * gauss
                    alpha = min(alpha_max, raw)
                    if alpha < alpha_min:
                        continue
                    inv_one_minus = one / (one - alpha)
                    t_before = st[li, 0] * inv_one_minus
                    st[li, 0] = t_before
                    w = alpha * t_before
                    g0, g1, g2, g3 = st[li, 3], st[li, 4], st[li, 5], st[li, 6]
                    d_f0 += w * g0
                    d_f1 += w * g1
                    d_f2 += w * g2
                    d_f3 += w * g3
                    gf = g0 * f0 + g1 * f1 + g2 * f2 + g3 * f3
                    dL_dalpha = t_before * gf + (st[li, 2] - st[li, 1]) * inv_one_minus
                    st[li, 1] += w * gf
                    if raw > alpha_max:
                        continue  # clamped: alpha does not depend on o or σ here
                    d_o += dL_dalpha * gauss
                    dL_dsigma = -dL_dalpha * alpha
                    dx = mx - xs[upx]
                    s0 += dL_dsigma
                    t1 = dL_dsigma * dx
                    s1 += t1
                    s2 += t1 * dx
                d_a += half * s2
                d_b += dy * s1
                d_c += half * dy * dy * s0
                d_mx += a * s1 + b * dy * s0
                d_my += b * s1 + cc * dy * s0
            k = start + j
            grad_isect[k, 0] = d_mx
            grad_isect[k, 1] = d_my
            grad_isect[k, 2] = d_a
            grad_isect[k, 3] = d_b
            grad_isect[k, 4] = d_c
            grad_isect[k, 5] = d_o
            grad_isect[k, 6] = d_f0
            grad_isect[k, 7] = d_f1
            grad_isect[k, 8] = d_f2
            grad_isect[k, 9] = d_f3


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def reduce_gradients(
    start_item, stop_item, offsets, ids, grad_isect, g_means2d, g_conics, g_opac, g_colors, g_depths,
):  # fmt: skip  # pragma: no cover - compiled
    """Sum per-entry gradients into per-(camera, Gaussian) arrays for the cameras [start_item, stop_item).

    Outputs (every camera of the range written): g_means2d (C, N, 2), g_conics (C, N, 3), g_opac
    (C, N), g_colors (C, N, 3), g_depths (C, N). A camera's band lists are one contiguous range of
    `ids`, so cameras are independent work items.
    """
    C = g_depths.shape[0]
    nb = (offsets.shape[0] - 1) // C
    for c in range(start_item, stop_item):
        g_means2d[c] = 0.0
        g_conics[c] = 0.0
        g_opac[c] = 0.0
        g_colors[c] = 0.0
        g_depths[c] = 0.0
        for k in range(offsets[c * nb], offsets[(c + 1) * nb]):
            n = ids[k]
            g_means2d[c, n, 0] += grad_isect[k, 0]
            g_means2d[c, n, 1] += grad_isect[k, 1]
            g_conics[c, n, 0] += grad_isect[k, 2]
            g_conics[c, n, 1] += grad_isect[k, 3]
            g_conics[c, n, 2] += grad_isect[k, 4]
            g_opac[c, n] += grad_isect[k, 5]
            g_colors[c, n, 0] += grad_isect[k, 6]
            g_colors[c, n, 1] += grad_isect[k, 7]
            g_colors[c, n, 2] += grad_isect[k, 8]
            g_depths[c, n] += grad_isect[k, 9]


# ---- projection and SH colour --------------------------------------------------------------------
# The SH basis of lift_nb.gaussians.sh written as homogeneous polynomials P_k of degree l_k, so that
# Y_k(d / |d|) = P_k(d) / |d|^l_k and ∂Y_k/∂d = (∇P_k(d̂) − l_k P_k(d̂) d̂) / |d|.
_SH_C0 = 0.28209479177387814
_SH_C1 = 0.4886025119029199
_SH_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
_SH_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


@njit(cache=_CACHE, error_model="numpy")
def sh_basis(x, y, z, basis):  # pragma: no cover - compiled
    """Fill basis[k] = P_k(x, y, z) for k < len(basis) ≤ 16."""
    K = basis.shape[0]
    basis[0] = _SH_C0
    if K <= 1:
        return
    c1 = _SH_C1
    basis[1] = -c1 * y
    basis[2] = c1 * z
    basis[3] = -c1 * x
    if K <= 4:
        return
    xx, yy, zz = x * x, y * y, z * z
    a0, a1, a2, a3, a4 = _SH_C2
    basis[4] = a0 * x * y
    basis[5] = a1 * y * z
    basis[6] = a2 * (2.0 * zz - xx - yy)
    basis[7] = a3 * x * z
    basis[8] = a4 * (xx - yy)
    if K <= 9:
        return
    b0, b1, b2, b3, b4, b5, b6 = _SH_C3
    basis[9] = b0 * y * (3.0 * xx - yy)
    basis[10] = b1 * x * y * z
    basis[11] = b2 * y * (4.0 * zz - xx - yy)
    basis[12] = b3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)
    basis[13] = b4 * x * (4.0 * zz - xx - yy)
    basis[14] = b5 * z * (xx - yy)
    basis[15] = b6 * x * (xx - 3.0 * yy)


@njit(cache=_CACHE, error_model="numpy")
def sh_basis_grad(x, y, z, basis, grad):  # pragma: no cover - compiled
    """Fill basis[k] = P_k(x, y, z) (as :func:`sh_basis`) and grad[k] = ∇P_k(x, y, z) for k < len(basis) ≤ 16."""
    sh_basis(x, y, z, basis)
    K = basis.shape[0]
    grad[0, 0], grad[0, 1], grad[0, 2] = 0.0, 0.0, 0.0
    if K <= 1:
        return
    c1 = _SH_C1
    grad[1, 0], grad[1, 1], grad[1, 2] = 0.0, -c1, 0.0
    grad[2, 0], grad[2, 1], grad[2, 2] = 0.0, 0.0, c1
    grad[3, 0], grad[3, 1], grad[3, 2] = -c1, 0.0, 0.0
    if K <= 4:
        return
    xx, yy, zz = x * x, y * y, z * z
    a0, a1, a2, a3, a4 = _SH_C2
    grad[4, 0], grad[4, 1], grad[4, 2] = a0 * y, a0 * x, 0.0
    grad[5, 0], grad[5, 1], grad[5, 2] = 0.0, a1 * z, a1 * y
    grad[6, 0], grad[6, 1], grad[6, 2] = -2.0 * a2 * x, -2.0 * a2 * y, 4.0 * a2 * z
    grad[7, 0], grad[7, 1], grad[7, 2] = a3 * z, 0.0, a3 * x
    grad[8, 0], grad[8, 1], grad[8, 2] = 2.0 * a4 * x, -2.0 * a4 * y, 0.0
    if K <= 9:
        return
    b0, b1, b2, b3, b4, b5, b6 = _SH_C3
    grad[9, 0], grad[9, 1], grad[9, 2] = 6.0 * b0 * x * y, 3.0 * b0 * (xx - yy), 0.0
    grad[10, 0], grad[10, 1], grad[10, 2] = b1 * y * z, b1 * x * z, b1 * x * y
    grad[11, 0], grad[11, 1], grad[11, 2] = -2.0 * b2 * x * y, b2 * (4.0 * zz - xx - 3.0 * yy), 8.0 * b2 * y * z
    grad[12, 0], grad[12, 1], grad[12, 2] = -6.0 * b3 * x * z, -6.0 * b3 * y * z, b3 * (6.0 * zz - 3.0 * (xx + yy))
    grad[13, 0], grad[13, 1], grad[13, 2] = b4 * (4.0 * zz - 3.0 * xx - yy), -2.0 * b4 * x * y, 8.0 * b4 * x * z
    grad[14, 0], grad[14, 1], grad[14, 2] = 2.0 * b5 * x * z, -2.0 * b5 * y * z, b5 * (xx - yy)
    grad[15, 0], grad[15, 1], grad[15, 2] = 3.0 * b6 * (xx - yy), -6.0 * b6 * x * y, 0.0


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def project_forward(
    start_item, stop_item,
    means, M, sh, opacities, Rv, tv, campos, intr, limits, width, height, near, far, eps2d, alpha_min,
    out_means2d, out_conics, out_depths, out_colors, out_extents, out_visible,
):  # fmt: skip  # pragma: no cover - compiled
    """EWA projection and SH colour of all N Gaussians in the cameras [start_item, stop_item).

    means (N, 3); M (N, 3, 3) = R(q)·diag(scale), so Σ = M Mᵀ; sh (N, K, 3), K the bases used;
    opacities (N,); Rv (C, 3, 3), tv (C, 3) world-to-camera; campos (C, 3) camera centres;
    intr (fx, fy, cx, cy); limits (u_lo, u_hi, v_lo, v_hi) the Jacobian clamp bounds on x/z and
    y/z (±inf: off). Outputs are the (C, N, ·) fields of ProjectedGaussians (visible: bool).
    """
    N = means.shape[0]
    K = sh.shape[1]
    fx, fy, cx, cy = intr[0], intr[1], intr[2], intr[3]
    basis = np.empty(K)
    for c in range(start_item, stop_item):
        for n in range(N):
            px = Rv[c, 0, 0] * means[n, 0] + Rv[c, 0, 1] * means[n, 1] + Rv[c, 0, 2] * means[n, 2] + tv[c, 0]
            py = Rv[c, 1, 0] * means[n, 0] + Rv[c, 1, 1] * means[n, 1] + Rv[c, 1, 2] * means[n, 2] + tv[c, 1]
            pz = Rv[c, 2, 0] * means[n, 0] + Rv[c, 2, 1] * means[n, 1] + Rv[c, 2, 2] * means[n, 2] + tv[c, 2]
            in_depth = pz > near and pz < far
            zs = pz if in_depth else 1.0
            u = px / zs
            v = py / zs
            uj = min(max(u, limits[0]), limits[1])
            vj = min(max(v, limits[2]), limits[3])
            j00 = fx / zs
            j02 = -fx * uj / zs
            j11 = fy / zs
            j12 = -fy * vj / zs
            # Σ₂ = A Aᵀ + eps·I with A = J · Rv · M (2 × 3)
            s00 = 0.0
            s11 = 0.0
            s01 = 0.0
            for k in range(3):
                w0 = Rv[c, 0, 0] * M[n, 0, k] + Rv[c, 0, 1] * M[n, 1, k] + Rv[c, 0, 2] * M[n, 2, k]
                w1 = Rv[c, 1, 0] * M[n, 0, k] + Rv[c, 1, 1] * M[n, 1, k] + Rv[c, 1, 2] * M[n, 2, k]
                w2 = Rv[c, 2, 0] * M[n, 0, k] + Rv[c, 2, 1] * M[n, 1, k] + Rv[c, 2, 2] * M[n, 2, k]
                A0 = j00 * w0 + j02 * w2
                A1 = j11 * w1 + j12 * w2
                s00 += A0 * A0
                s11 += A1 * A1
                s01 += A0 * A1
            ca = s00 + eps2d
            cc = s11 + eps2d
            det = max(ca * cc - s01 * s01, 1e-12)
            m2x = fx * u + cx
            m2y = fy * v + cy
            out_means2d[c, n, 0] = m2x
            out_means2d[c, n, 1] = m2y
            out_conics[c, n, 0] = cc / det
            out_conics[c, n, 1] = -s01 / det
            out_conics[c, n, 2] = ca / det
            out_depths[c, n] = pz
            dx = means[n, 0] - campos[c, 0]
            dy = means[n, 1] - campos[c, 1]
            dz = means[n, 2] - campos[c, 2]
            inv_len = 1.0 / max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            sh_basis(dx * inv_len, dy * inv_len, dz * inv_len, basis)
            for ch in range(3):
                acc = 0.5
                for k in range(K):
                    acc += basis[k] * sh[n, k, ch]
                out_colors[c, n, ch] = max(acc, 0.0)
            # Culling box: alpha ≥ alpha_min ⇔ σ ≤ τ = ln(opacity / alpha_min).
            tau = max(np.log(opacities[n] / alpha_min), 0.0)
            ex = np.sqrt(2.0 * tau * ca) * 1.001 + 1e-3
            ey = np.sqrt(2.0 * tau * cc) * 1.001 + 1e-3
            lo_x, hi_x, lo_y, hi_y = m2x - ex, m2x + ex, m2y - ey, m2y + ey
            vis = (
                in_depth and tau > 0.0
                and hi_x >= 0.0 and lo_x <= width - 1 and hi_y >= 0.0 and lo_y <= height - 1
                and np.floor(hi_x) >= np.ceil(lo_x) and np.floor(hi_y) >= np.ceil(lo_y)
                and np.isfinite(m2x) and np.isfinite(m2y) and np.isfinite(det)
            )  # fmt: skip
            out_visible[c, n] = vis
            out_extents[c, n, 0] = ex if vis else 0.0
            out_extents[c, n, 1] = ey if vis else 0.0


@njit(cache=_CACHE, error_model="numpy")
def _project_vjp(
    c, n, means, M, sh, Rv, tv, campos, intr, limits, near, far, eps2d,
    g_means2d, g_conics, g_depths, g_colors, basis, grad, W, A, g_raw, gW, g_sh_row,
):  # fmt: skip  # pragma: no cover - compiled
    """Backward of one (camera c, Gaussian n) entry of project_forward.

    Returns the gradients w.r.t. the camera-frame mean p = Rv m + tv (3 values) and w.r.t. the
    unnormalised view direction d = m − campos (3 values); fills gW (3, 3) with the gradient w.r.t.
    W = Rv·M, and when g_sh_row has K rows adds the gradient w.r.t. sh[n] into it. basis (K,),
    grad (K, 3), W (3, 3), A (2, 3) and g_raw (3,) are scratch buffers.
    """
    fx, fy = intr[0], intr[1]
    px = Rv[c, 0, 0] * means[n, 0] + Rv[c, 0, 1] * means[n, 1] + Rv[c, 0, 2] * means[n, 2] + tv[c, 0]
    py = Rv[c, 1, 0] * means[n, 0] + Rv[c, 1, 1] * means[n, 1] + Rv[c, 1, 2] * means[n, 2] + tv[c, 1]
    pz = Rv[c, 2, 0] * means[n, 0] + Rv[c, 2, 1] * means[n, 1] + Rv[c, 2, 2] * means[n, 2] + tv[c, 2]
    in_depth = pz > near and pz < far
    zs = pz if in_depth else 1.0
    iz = 1.0 / zs
    u = px * iz
    v = py * iz
    uj = min(max(u, limits[0]), limits[1])
    vj = min(max(v, limits[2]), limits[3])
    j00 = fx * iz
    j02 = -fx * uj * iz
    j11 = fy * iz
    j12 = -fy * vj * iz
    for k in range(3):
        for r in range(3):
            W[r, k] = Rv[c, r, 0] * M[n, 0, k] + Rv[c, r, 1] * M[n, 1, k] + Rv[c, r, 2] * M[n, 2, k]
        A[0, k] = j00 * W[0, k] + j02 * W[2, k]
        A[1, k] = j11 * W[1, k] + j12 * W[2, k]
    ca = A[0, 0] * A[0, 0] + A[0, 1] * A[0, 1] + A[0, 2] * A[0, 2] + eps2d
    cc = A[1, 0] * A[1, 0] + A[1, 1] * A[1, 1] + A[1, 2] * A[1, 2] + eps2d
    cb = A[0, 0] * A[1, 0] + A[0, 1] * A[1, 1] + A[0, 2] * A[1, 2]
    det = ca * cc - cb * cb
    # conic = (cc, −cb, ca) / det, so with q = (g_A cc − g_B cb + g_C ca) / det²:
    g_ca = 0.0
    g_cb = 0.0
    g_cc = 0.0
    if det > 1e-12:
        gA_, gB_, gC_ = g_conics[c, n, 0], g_conics[c, n, 1], g_conics[c, n, 2]
        inv = 1.0 / det
        q = (gA_ * cc - gB_ * cb + gC_ * ca) * inv * inv
        g_ca = -cc * q + gC_ * inv
        g_cb = 2.0 * cb * q - gB_ * inv
        g_cc = -ca * q + gA_ * inv
    # Σ₂ = A Aᵀ + eps·I: ∂L/∂A = 2 G A with G = [[g_ca, g_cb / 2], [g_cb / 2, g_cc]].
    g_j00 = 0.0
    g_j02 = 0.0
    g_j11 = 0.0
    g_j12 = 0.0
    for k in range(3):
        gA0 = 2.0 * g_ca * A[0, k] + g_cb * A[1, k]
        gA1 = g_cb * A[0, k] + 2.0 * g_cc * A[1, k]
        g_j00 += gA0 * W[0, k]
        g_j02 += gA0 * W[2, k]
        g_j11 += gA1 * W[1, k]
        g_j12 += gA1 * W[2, k]
        gW[0, k] = j00 * gA0
        gW[1, k] = j11 * gA1
        gW[2, k] = j02 * gA0 + j12 * gA1
    # means2d = (fx u + cx, fy v + cy); J depends on iz and on u, v where they are not clamped.
    g_u = fx * g_means2d[c, n, 0]
    g_v = fy * g_means2d[c, n, 1]
    g_iz = fx * g_j00 - fx * uj * g_j02 + fy * g_j11 - fy * vj * g_j12
    if limits[0] < u < limits[1]:
        g_u += -fx * iz * g_j02
    if limits[2] < v < limits[3]:
        g_v += -fy * iz * g_j12
    g_px = g_u * iz
    g_py = g_v * iz
    g_iz += g_u * px + g_v * py
    g_pz = g_depths[c, n]
    if in_depth:
        g_pz += -g_iz * iz * iz
    # colour = max(0, 0.5 + Σ_k Y_k(d̂) sh_k)
    dx = means[n, 0] - campos[c, 0]
    dy = means[n, 1] - campos[c, 1]
    dz = means[n, 2] - campos[c, 2]
    length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
    ux, uy, uz = dx / length, dy / length, dz / length
    K = sh.shape[1]
    sh_basis_grad(ux, uy, uz, basis, grad)
    for ch in range(3):
        acc = 0.5
        for k in range(K):
            acc += basis[k] * sh[n, k, ch]
        g_raw[ch] = g_colors[c, n, ch] if acc >= 0.0 else 0.0
    gdx = 0.0
    gdy = 0.0
    gdz = 0.0
    for k in range(1, K):
        wk = sh[n, k, 0] * g_raw[0] + sh[n, k, 1] * g_raw[1] + sh[n, k, 2] * g_raw[2]
        radial = (1 if k < 4 else (2 if k < 9 else 3)) * basis[k]
        gdx += wk * (grad[k, 0] - radial * ux)
        gdy += wk * (grad[k, 1] - radial * uy)
        gdz += wk * (grad[k, 2] - radial * uz)
    if g_sh_row.shape[0] == K:
        for k in range(K):
            for ch in range(3):
                g_sh_row[k, ch] += basis[k] * g_raw[ch]
    return g_px, g_py, g_pz, gdx / length, gdy / length, gdz / length


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def project_backward_gaussians(
    start_item, stop_item,
    means, M, sh, Rv, tv, campos, intr, limits, near, far, eps2d,
    g_means2d, g_conics, g_depths, g_colors,
    g_means, g_M, g_sh,
):  # fmt: skip  # pragma: no cover - compiled
    """Gradients w.r.t. means (N, 3), M (N, 3, 3) and sh (N, K, 3) of the Gaussians
    [start_item, stop_item), summed over all cameras. Outputs are zeroed by the caller.

    The same backward as :func:`_project_vjp`, written with scalar locals and per-Gaussian
    accumulators (the arrays a numba function writes may alias its inputs, so values kept in
    scratch arrays are reloaded after every store; scalars stay in registers).
    """
    C = Rv.shape[0]
    K = sh.shape[1]
    fx, fy = intr[0], intr[1]
    basis = np.empty(K)
    grad = np.empty((K, 3))
    g_sh_row = np.empty((K, 3))
    # The incoming (C, N, ·) gradients of a block of Gaussians, gathered camera by camera (contiguous
    # reads) into one (block, C, 9) buffer, so the per-Gaussian loop over cameras reads contiguously.
    block = 16
    g_in = np.empty((block, C, 9), dtype=g_conics.dtype)
    for n in range(start_item, stop_item):
        b_i = (n - start_item) % block
        if b_i == 0:
            for c in range(C):
                for b_j in range(min(block, stop_item - n)):
                    m_ = n + b_j
                    g_in[b_j, c, 0] = g_means2d[c, m_, 0]
                    g_in[b_j, c, 1] = g_means2d[c, m_, 1]
                    g_in[b_j, c, 2] = g_conics[c, m_, 0]
                    g_in[b_j, c, 3] = g_conics[c, m_, 1]
                    g_in[b_j, c, 4] = g_conics[c, m_, 2]
                    g_in[b_j, c, 5] = g_depths[c, m_]
                    g_in[b_j, c, 6] = g_colors[c, m_, 0]
                    g_in[b_j, c, 7] = g_colors[c, m_, 1]
                    g_in[b_j, c, 8] = g_colors[c, m_, 2]
        g_sh_row[:] = 0.0
        m0, m1, m2 = means[n, 0], means[n, 1], means[n, 2]
        M00, M01, M02 = M[n, 0, 0], M[n, 0, 1], M[n, 0, 2]
        M10, M11, M12 = M[n, 1, 0], M[n, 1, 1], M[n, 1, 2]
        M20, M21, M22 = M[n, 2, 0], M[n, 2, 1], M[n, 2, 2]
        gm0 = gm1 = gm2 = 0.0
        gM00 = gM01 = gM02 = gM10 = gM11 = gM12 = gM20 = gM21 = gM22 = 0.0
        for c in range(C):
            R00, R01, R02 = Rv[c, 0, 0], Rv[c, 0, 1], Rv[c, 0, 2]
            R10, R11, R12 = Rv[c, 1, 0], Rv[c, 1, 1], Rv[c, 1, 2]
            R20, R21, R22 = Rv[c, 2, 0], Rv[c, 2, 1], Rv[c, 2, 2]
            px = R00 * m0 + R01 * m1 + R02 * m2 + tv[c, 0]
            py = R10 * m0 + R11 * m1 + R12 * m2 + tv[c, 1]
            pz = R20 * m0 + R21 * m1 + R22 * m2 + tv[c, 2]
            in_depth = pz > near and pz < far
            zs = pz if in_depth else 1.0
            iz = 1.0 / zs
            u = px * iz
            v = py * iz
            uj = min(max(u, limits[0]), limits[1])
            vj = min(max(v, limits[2]), limits[3])
            j00 = fx * iz
            j02 = -fx * uj * iz
            j11 = fy * iz
            j12 = -fy * vj * iz
            # W = Rv·M, A = J·W (rows 0 and 1)
            W00 = R00 * M00 + R01 * M10 + R02 * M20
            W01 = R00 * M01 + R01 * M11 + R02 * M21
            W02 = R00 * M02 + R01 * M12 + R02 * M22
            W10 = R10 * M00 + R11 * M10 + R12 * M20
            W11 = R10 * M01 + R11 * M11 + R12 * M21
            W12 = R10 * M02 + R11 * M12 + R12 * M22
            W20 = R20 * M00 + R21 * M10 + R22 * M20
            W21 = R20 * M01 + R21 * M11 + R22 * M21
            W22 = R20 * M02 + R21 * M12 + R22 * M22
            A00 = j00 * W00 + j02 * W20
            A01 = j00 * W01 + j02 * W21
            A02 = j00 * W02 + j02 * W22
            A10 = j11 * W10 + j12 * W20
            A11 = j11 * W11 + j12 * W21
            A12 = j11 * W12 + j12 * W22
            ca = A00 * A00 + A01 * A01 + A02 * A02 + eps2d
            cc = A10 * A10 + A11 * A11 + A12 * A12 + eps2d
            cb = A00 * A10 + A01 * A11 + A02 * A12
            det = ca * cc - cb * cb
            # conic = (cc, −cb, ca) / det, so with q = (g_A cc − g_B cb + g_C ca) / det²:
            g_ca = 0.0
            g_cb = 0.0
            g_cc = 0.0
            if det > 1e-12:
                gA_, gB_, gC_ = g_in[b_i, c, 2], g_in[b_i, c, 3], g_in[b_i, c, 4]
                inv = 1.0 / det
                qd = (gA_ * cc - gB_ * cb + gC_ * ca) * inv * inv
                g_ca = -cc * qd + gC_ * inv
                g_cb = 2.0 * cb * qd - gB_ * inv
                g_cc = -ca * qd + gA_ * inv
            # Σ₂ = A Aᵀ + eps·I: ∂L/∂A = 2 G A with G = [[g_ca, g_cb / 2], [g_cb / 2, g_cc]].
            gA00 = 2.0 * g_ca * A00 + g_cb * A10
            gA01 = 2.0 * g_ca * A01 + g_cb * A11
            gA02 = 2.0 * g_ca * A02 + g_cb * A12
            gA10 = g_cb * A00 + 2.0 * g_cc * A10
            gA11 = g_cb * A01 + 2.0 * g_cc * A11
            gA12 = g_cb * A02 + 2.0 * g_cc * A12
            g_j00 = gA00 * W00 + gA01 * W01 + gA02 * W02
            g_j02 = gA00 * W20 + gA01 * W21 + gA02 * W22
            g_j11 = gA10 * W10 + gA11 * W11 + gA12 * W12
            g_j12 = gA10 * W20 + gA11 * W21 + gA12 * W22
            gW00, gW01, gW02 = j00 * gA00, j00 * gA01, j00 * gA02
            gW10, gW11, gW12 = j11 * gA10, j11 * gA11, j11 * gA12
            gW20 = j02 * gA00 + j12 * gA10
            gW21 = j02 * gA01 + j12 * gA11
            gW22 = j02 * gA02 + j12 * gA12
            # means2d = (fx u + cx, fy v + cy); J depends on iz and on u, v where they are not clamped.
            g_u = fx * g_in[b_i, c, 0]
            g_v = fy * g_in[b_i, c, 1]
            g_iz = fx * g_j00 - fx * uj * g_j02 + fy * g_j11 - fy * vj * g_j12
            if limits[0] < u < limits[1]:
                g_u += -fx * iz * g_j02
            if limits[2] < v < limits[3]:
                g_v += -fy * iz * g_j12
            g_px = g_u * iz
            g_py = g_v * iz
            g_iz += g_u * px + g_v * py
            g_pz = g_in[b_i, c, 5]
            if in_depth:
                g_pz += -g_iz * iz * iz
            # colour = max(0, 0.5 + Σ_k Y_k(d̂) sh_k), d = m − campos
            dx = m0 - campos[c, 0]
            dy = m1 - campos[c, 1]
            dz = m2 - campos[c, 2]
            length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            ux, uy, uz = dx / length, dy / length, dz / length
            sh_basis_grad(ux, uy, uz, basis, grad)
            acc0 = 0.5
            acc1 = 0.5
            acc2 = 0.5
            for k in range(K):
                acc0 += basis[k] * sh[n, k, 0]
                acc1 += basis[k] * sh[n, k, 1]
                acc2 += basis[k] * sh[n, k, 2]
            gr0 = g_in[b_i, c, 6] if acc0 >= 0.0 else 0.0
            gr1 = g_in[b_i, c, 7] if acc1 >= 0.0 else 0.0
            gr2 = g_in[b_i, c, 8] if acc2 >= 0.0 else 0.0
            # ∂Y_k/∂d = (∇P_k(d̂) − l_k P_k(d̂) d̂) / |d|: accumulate Σ w_k ∇P_k and Σ w_k l_k P_k.
            gvx = 0.0
            gvy = 0.0
            gvz = 0.0
            radial = 0.0
            for k in range(K):
                bk = basis[k]
                g_sh_row[k, 0] += bk * gr0
                g_sh_row[k, 1] += bk * gr1
                g_sh_row[k, 2] += bk * gr2
                if k > 0:
                    wk = sh[n, k, 0] * gr0 + sh[n, k, 1] * gr1 + sh[n, k, 2] * gr2
                    gvx += wk * grad[k, 0]
                    gvy += wk * grad[k, 1]
                    gvz += wk * grad[k, 2]
                    radial += (1 if k < 4 else (2 if k < 9 else 3)) * wk * bk
            inv_len = 1.0 / length
            gdx = (gvx - radial * ux) * inv_len
            gdy = (gvy - radial * uy) * inv_len
            gdz = (gvz - radial * uz) * inv_len
            # p = Rv m + tv, W = Rv M, d = m − campos
            gm0 += R00 * g_px + R10 * g_py + R20 * g_pz + gdx
            gm1 += R01 * g_px + R11 * g_py + R21 * g_pz + gdy
            gm2 += R02 * g_px + R12 * g_py + R22 * g_pz + gdz
            gM00 += R00 * gW00 + R10 * gW10 + R20 * gW20
            gM01 += R00 * gW01 + R10 * gW11 + R20 * gW21
            gM02 += R00 * gW02 + R10 * gW12 + R20 * gW22
            gM10 += R01 * gW00 + R11 * gW10 + R21 * gW20
            gM11 += R01 * gW01 + R11 * gW11 + R21 * gW21
            gM12 += R01 * gW02 + R11 * gW12 + R21 * gW22
            gM20 += R02 * gW00 + R12 * gW10 + R22 * gW20
            gM21 += R02 * gW01 + R12 * gW11 + R22 * gW21
            gM22 += R02 * gW02 + R12 * gW12 + R22 * gW22
        g_means[n, 0] += gm0
        g_means[n, 1] += gm1
        g_means[n, 2] += gm2
        g_M[n, 0, 0] += gM00
        g_M[n, 0, 1] += gM01
        g_M[n, 0, 2] += gM02
        g_M[n, 1, 0] += gM10
        g_M[n, 1, 1] += gM11
        g_M[n, 1, 2] += gM12
        g_M[n, 2, 0] += gM20
        g_M[n, 2, 1] += gM21
        g_M[n, 2, 2] += gM22
        for k in range(K):
            for ch in range(3):
                g_sh[n, k, ch] = g_sh_row[k, ch]


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def project_backward_cameras(
    start_item, stop_item,
    means, M, sh, Rv, tv, campos, intr, limits, near, far, eps2d,
    g_means2d, g_conics, g_depths, g_colors,
    g_Rv, g_tv, g_campos,
):  # fmt: skip  # pragma: no cover - compiled
    """Gradients w.r.t. Rv (C, 3, 3), tv (C, 3) and campos (C, 3) of the cameras
    [start_item, stop_item), summed over all Gaussians. Outputs are zeroed by the caller."""
    N = means.shape[0]
    K = sh.shape[1]
    basis = np.empty(K)
    grad = np.empty((K, 3))
    W = np.empty((3, 3))
    A = np.empty((2, 3))
    g_raw = np.empty(3)
    gW = np.empty((3, 3))
    no_sh = np.zeros((0, 3))
    for c in range(start_item, stop_item):
        for n in range(N):
            g_px, g_py, g_pz, gdx, gdy, gdz = _project_vjp(
                c, n, means, M, sh, Rv, tv, campos, intr, limits, near, far, eps2d,
                g_means2d, g_conics, g_depths, g_colors, basis, grad, W, A, g_raw, gW, no_sh,
            )  # fmt: skip
            g_p = (g_px, g_py, g_pz)
            for r in range(3):
                g_tv[c, r] += g_p[r]
                for i in range(3):
                    # p = Rv m + tv and W = Rv M both depend on Rv.
                    g_Rv[c, r, i] += g_p[r] * means[n, i] + (
                        gW[r, 0] * M[n, i, 0] + gW[r, 1] * M[n, i, 1] + gW[r, 2] * M[n, i, 2]
                    )
            g_campos[c, 0] -= gdx
            g_campos[c, 1] -= gdy
            g_campos[c, 2] -= gdz
