"""Compiled (numba) kernels of the structure tensor and the plane sweep.

Imported lazily by :mod:`lift_nb.disparity.structure_tensor` and :mod:`lift_nb.disparity.plane_sweep`
(compiled on first use, then loaded from numba's on-disk cache). Each kernel computes what the
numpy/OpenCV formulation computes (the readable versions stay in those modules, or in the tests, and
tests/disparity/test_disparity_fast_paths.py compares the two); only the order of floating-point
operations differs, so results agree to float32 rounding.

* Kernels are serial ``@njit(nogil=True)`` functions over a range ``[start, stop)`` of independent
  work items (an EPI line, an image row); :func:`parallel` runs chunks of the range on a pool of
  Python threads ($LIFT_DISPARITY_THREADS, else the usable cores), which run in parallel because the
  GIL is released. Every work item writes only its own outputs: no atomics, and the result does not
  depend on the number of threads.
* Scratch buffers are allocated once per chunk, and one work item's data (one EPI: views × pixels ×
  channels, ~55 kB per buffer) stays in the core's cache through all filter stages, instead of a
  full-size array per stage as in the numpy version: that, not the arithmetic, is most of the gain.
* Inner loops index views made before the loop with the bare loop counter: an index with a runtime
  offset makes numba check for negative indices on every access, which stops vectorisation.
* ``fastmath`` only allows contracting a·b + c into fused multiply-adds; NaN and infinity keep their
  IEEE meaning (the per-pixel orientation and fusion kernels do not use it at all).

Why and what each change bought: lift_nb/disparity/design.md#speed.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

_CACHE = True
_FM = {"contract"}
_POOL: tuple[ThreadPoolExecutor, int, int] | None = None   # (pool, threads, pid that made it)
_POOL_LOCK = threading.Lock()


def num_threads() -> int:
    """Worker threads: $LIFT_DISPARITY_THREADS, else the usable cores."""
    from ..threads import usable_cores

    return usable_cores("LIFT_DISPARITY_THREADS")


def parallel(kernel, n_items: int, *args) -> None:
    """Run ``kernel(start, stop, *args)`` over [0, n_items) in chunks on worker threads."""
    global _POOL
    threads = num_threads()
    if threads == 1 or n_items < 2:
        kernel(0, n_items, *args)
        return
    with _POOL_LOCK:
        # a new pool after a fork (the child has none of the parent's threads) or a thread-count change
        if _POOL is None or _POOL[1] != threads or _POOL[2] != os.getpid():
            if _POOL is not None and _POOL[2] == os.getpid():
                _POOL[0].shutdown(wait=False)
            _POOL = (ThreadPoolExecutor(max_workers=threads, thread_name_prefix="lift_disparity"), threads,
                     os.getpid())
        pool = _POOL[0]
    chunks = min(n_items, 16 * threads)  # small chunks: a thread that the OS preempts delays little
    bounds = np.linspace(0, n_items, chunks + 1).astype(np.int64)
    futures = [pool.submit(kernel, int(bounds[i]), int(bounds[i + 1]), *args) for i in range(chunks)]
    for f in futures:
        f.result()


# ---- shared helpers --------------------------------------------------------------------------------
@njit(cache=_CACHE, inline="always")
def _reflect(p, n):
    """OpenCV's BORDER_REFLECT index (… c b a | a b c … x y z | z y x …), any distance outside."""
    if n == 1:
        return 0
    while p < 0 or p >= n:
        if p < 0:
            p = -p - 1
        else:
            p = 2 * n - 1 - p
    return p


@njit(cache=_CACHE, inline="always")
def _clamp(p, n):
    return 0 if p < 0 else (n - 1 if p >= n else p)


@njit(cache=_CACHE, inline="always")
def _cubic_weights(f, w):
    """Keys cubic (a = −0.75, OpenCV's INTER_CUBIC) weights of the samples at −1, 0, 1, 2 for fraction f."""
    A = -0.75
    x = f + 1.0
    w0 = ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A
    w1 = ((A + 2.0) * f - (A + 3.0)) * f * f + 1.0
    x = 1.0 - f
    w2 = ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0
    w[0] = np.float32(w0)
    w[1] = np.float32(w1)
    w[2] = np.float32(w2)
    w[3] = np.float32(1.0 - w0 - w1 - w2)


@njit(cache=_CACHE, fastmath=_FM)
def _shift_line(src, out, shift, NS, C, w):
    """out[x·C + c] = src sampled at x + shift (cubic; a copy when the shift is whole; clamped ends)."""
    i0 = int(np.floor(shift))
    f = shift - i0
    if f == 0.0:
        lo = max(0, min(NS, -i0))
        hi = max(lo, min(NS, NS - i0))
        n = (hi - lo) * C
        dst = out[lo * C:lo * C + n]
        s0 = src[(lo + i0) * C:(lo + i0) * C + n]
        for j in range(n):
            dst[j] = s0[j]
        for part in range(2):          # the clamped ends: x < lo and x >= hi
            for x in range(lo) if part == 0 else range(hi, NS):
                xs = _clamp(x + i0, NS)
                for c in range(C):
                    out[x * C + c] = src[xs * C + c]
        return
    _cubic_weights(f, w)
    w0, w1, w2, w3 = w[0], w[1], w[2], w[3]
    lo = max(0, min(NS, 1 - i0))           # first x whose 4 samples are all inside
    hi = max(lo, min(NS, NS - 2 - i0))     # one past the last
    n = (hi - lo) * C
    if n > 0:
        b = (lo + i0 - 1) * C
        dst = out[lo * C:lo * C + n]
        s0, s1 = src[b:b + n], src[b + C:b + C + n]
        s2, s3 = src[b + 2 * C:b + 2 * C + n], src[b + 3 * C:b + 3 * C + n]
        for j in range(n):
            dst[j] = (w0 * s0[j] + w1 * s1[j]) + (w2 * s2[j] + w3 * s3[j])
    for part in range(2):              # the clamped ends: x < lo and x >= hi
        for x in range(lo) if part == 0 else range(hi, NS):
            p0, p1 = _clamp(x + i0 - 1, NS) * C, _clamp(x + i0, NS) * C
            p2, p3 = _clamp(x + i0 + 1, NS) * C, _clamp(x + i0 + 2, NS) * C
            for c in range(C):
                out[x * C + c] = (w0 * src[p0 + c] + w1 * src[p1 + c]) + (w2 * src[p2 + c] + w3 * src[p3 + c])



@njit(cache=_CACHE, fastmath=_FM)
def _reflect_pad(buf, L, pad, NS, C):
    """Fill the `pad` pixels on each side of buf[pad·C : pad·C + L] by BORDER_REFLECT."""
    for k in range(1, pad + 1):
        left = _reflect(-k, NS)
        right = _reflect(NS - 1 + k, NS)
        for c in range(C):
            buf[(pad - k) * C + c] = buf[(pad + left) * C + c]
            buf[(pad + NS - 1 + k) * C + c] = buf[(pad + right) * C + c]


@njit(cache=_CACHE, fastmath=_FM)
def _continue_rows(buf, A, n):
    """Rows 0 and A + 1 of buf (A + 2, ≥ n) continue rows 1..A linearly: v[−1] = 2·v[0] − v[1]."""
    two = np.float32(2.0)
    lo, l1, l2 = buf[0], buf[1], buf[2]
    hi, h1, h2 = buf[A + 1], buf[A], buf[A - 1]
    for j in range(n):
        lo[j] = two * l1[j] - l2[j]
        hi[j] = two * h1[j] - h2[j]


@njit(cache=_CACHE, fastmath=_FM)
def _spatial_taps(dst, src, taps, C, n):
    """dst[j] = Σ_k taps[k]·src[k·C + j] for j < n (a correlation along the pixels of a padded line).

    Up to eight taps per pass over the line, so the partial sums stay in registers; missing taps of
    the last group have weight 0 (inputs are finite)."""
    K = taps.shape[0]
    zero = np.float32(0.0)
    for k in range(0, K, 8):
        s0, s1, s2, s3 = src[k * C:k * C + n], src[k * C:k * C + n], src[k * C:k * C + n], src[k * C:k * C + n]
        s4, s5, s6, s7 = s0, s0, s0, s0
        w0, w1, w2, w3, w4, w5, w6, w7 = taps[k], zero, zero, zero, zero, zero, zero, zero
        if k + 1 < K:
            s1, w1 = src[(k + 1) * C:(k + 1) * C + n], taps[k + 1]
        if k + 2 < K:
            s2, w2 = src[(k + 2) * C:(k + 2) * C + n], taps[k + 2]
        if k + 3 < K:
            s3, w3 = src[(k + 3) * C:(k + 3) * C + n], taps[k + 3]
        if k + 4 < K:
            s4, w4 = src[(k + 4) * C:(k + 4) * C + n], taps[k + 4]
        if k + 5 < K:
            s5, w5 = src[(k + 5) * C:(k + 5) * C + n], taps[k + 5]
        if k + 6 < K:
            s6, w6 = src[(k + 6) * C:(k + 6) * C + n], taps[k + 6]
        if k + 7 < K:
            s7, w7 = src[(k + 7) * C:(k + 7) * C + n], taps[k + 7]
        if k == 0:
            for j in range(n):
                dst[j] = ((w0 * s0[j] + w1 * s1[j]) + (w2 * s2[j] + w3 * s3[j])) + \
                    ((w4 * s4[j] + w5 * s5[j]) + (w6 * s6[j] + w7 * s7[j]))
        else:
            for j in range(n):
                dst[j] += ((w0 * s0[j] + w1 * s1[j]) + (w2 * s2[j] + w3 * s3[j])) + \
                    ((w4 * s4[j] + w5 * s5[j]) + (w6 * s6[j] + w7 * s7[j]))


@njit(cache=_CACHE, fastmath=_FM)
def _row_taps(dst, rows, idx, w, count, n):
    """dst[j] = Σ_i w[i]·rows[idx[i], j] over the `count` (≥ 1) listed rows, up to eight per pass."""
    zero = np.float32(0.0)
    for k in range(0, count, 8):
        s0 = rows[idx[k]]
        s1, s2, s3, s4, s5, s6, s7 = s0, s0, s0, s0, s0, s0, s0
        w0, w1, w2, w3, w4, w5, w6, w7 = w[k], zero, zero, zero, zero, zero, zero, zero
        if k + 1 < count:
            s1, w1 = rows[idx[k + 1]], w[k + 1]
        if k + 2 < count:
            s2, w2 = rows[idx[k + 2]], w[k + 2]
        if k + 3 < count:
            s3, w3 = rows[idx[k + 3]], w[k + 3]
        if k + 4 < count:
            s4, w4 = rows[idx[k + 4]], w[k + 4]
        if k + 5 < count:
            s5, w5 = rows[idx[k + 5]], w[k + 5]
        if k + 6 < count:
            s6, w6 = rows[idx[k + 6]], w[k + 6]
        if k + 7 < count:
            s7, w7 = rows[idx[k + 7]], w[k + 7]
        if k == 0:
            for j in range(n):
                dst[j] = ((w0 * s0[j] + w1 * s1[j]) + (w2 * s2[j] + w3 * s3[j])) + \
                    ((w4 * s4[j] + w5 * s5[j]) + (w6 * s6[j] + w7 * s7[j]))
        else:
            for j in range(n):
                dst[j] += ((w0 * s0[j] + w1 * s1[j]) + (w2 * s2[j] + w3 * s3[j])) + \
                    ((w4 * s4[j] + w5 * s5[j]) + (w6 * s6[j] + w7 * s7[j]))


# ---- structure tensor on EPIs -----------------------------------------------------------------------
@njit(cache=_CACHE, fastmath=_FM)
def _epi_tensor(E, A, L, NS, C, nz_idx, nz_w, nz_n, g, wout, og, P, Smp, Dxp, Da, J, Jo, dst):
    """Steps 2–4 of :func:`epi_tensor_lines` on one sheared EPI E (A, L); dst (L·3,) receives
    (J_ss, J_aa, J_sa) per pixel and channel."""
    rg = g.shape[0] // 2
    ro = og.shape[0] // 2
    a3, b3 = np.float32(3.0 / 16.0), np.float32(10.0 / 16.0)
    half = np.float32(0.5)
    nhalf = np.float32(-0.5)
    # 2. angular Gaussian (matrix), spatial Gaussian (reflect), spatial difference.
    # (Inner loops index views with the bare loop counter: a runtime offset inside an index costs
    # numba a negative-index check per access and blocks vectorisation.)
    Pm = P[rg * C:rg * C + L]
    for a in range(A):
        if nz_n[a] == 0:
            for j in range(L):
                Pm[j] = 0.0
        else:
            _row_taps(Pm, E, nz_idx[a], nz_w[a], nz_n[a], L)
        _reflect_pad(P, L, rg, NS, C)
        Sa = Smp[a + 1]
        _spatial_taps(Sa[C:C + L], P, g, C, L)
        _reflect_pad(Sa, L, 1, NS, C)
        Xa = Dxp[a + 1]
        Sl, Sr = Sa[0:L], Sa[2 * C:2 * C + L]
        for j in range(L):
            Xa[j] = half * (Sr[j] - Sl[j])
    _continue_rows(Smp, A, L + 2 * C)
    _continue_rows(Dxp, A, L)
    # 3. gradients (Scharr: difference across, [3, 10, 3]/16 along) and their products, summed
    #    with the outer angular window
    o = ro * C
    Jss, Jaa, Jsa = J[0, o:o + L], J[1, o:o + L], J[2, o:o + L]
    for j in range(L):
        Jss[j] = 0.0
        Jaa[j] = 0.0
        Jsa[j] = 0.0
    Da0, Da1, Da2 = Da[0:L], Da[C:C + L], Da[2 * C:2 * C + L]
    for a in range(A):
        w = wout[a]
        if w == 0.0:
            continue
        Sp, Sn = Smp[a], Smp[a + 2]
        for j in range(L + 2 * C):
            Da[j] = nhalf * Sp[j] + half * Sn[j]
        Xp, Xc, Xn = Dxp[a], Dxp[a + 1], Dxp[a + 2]
        for j in range(L):
            gs = (a3 * Xp[j] + b3 * Xc[j]) + a3 * Xn[j]
            ga = (a3 * Da0[j] + b3 * Da1[j]) + a3 * Da2[j]
            Jss[j] += w * (gs * gs)
            Jaa[j] += w * (ga * ga)
            Jsa[j] += w * (gs * ga)
    # 4. outer spatial window (reflect)
    for q in range(3):
        _reflect_pad(J[q], L, ro, NS, C)
        _spatial_taps(Jo[q], J[q], og, C, L)
    o0, o1, o2 = Jo[0], Jo[1], Jo[2]
    for j in range(L):
        dst[3 * j] = o0[j]
        dst[3 * j + 1] = o1[j]
        dst[3 * j + 2] = o2[j]


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def epi_tensor_lines(start, stop, V, C, r_base, sh_line, sh_sp, Mg, g, wout, og, out):
    """Structure tensor of sheared EPIs on their centre angular line.

    Args:
        V: (R_all, A, NL, NS·C) float32: stacks of A views whose lines (NL of them, NS pixels × C
            channels each) are the EPIs' spatial axis: the view rows of a light field (S, T, H, W·C),
            or its view columns transposed (T, S, W, H·C) for vertical EPIs.
        C: number of channels.
        r_base: the first stack; out.shape[0] stacks from there are computed.
        sh_line, sh_sp: (R, A) float64: view (r, a) is resampled at (line + sh_line, spatial + sh_sp)
            (the shear; cubic along each axis with a fractional shift, a copy otherwise).
        Mg: (A, A) float32 angular pre-smoothing matrix (linear continuation at the ends).
        g: (2r + 1,) float32 spatial pre-smoothing taps; og: outer-window taps.
        wout: (A,) float32 outer-window weights of the centre angular line (renormalised).
        out: (R, NL, NS·C·3) float32: (J_ss, J_aa, J_sa) of every line, i.e. an (R, NL, NS, C, 3) array.

    Work item i = r·NL + line.
    """
    A, NL, L = V.shape[1:]
    NS = L // C
    rg = g.shape[0] // 2
    ro = og.shape[0] // 2
    E = np.empty((A, L), np.float32)
    tmp = np.empty(L, np.float32)
    P = np.empty(L + 2 * rg * C, np.float32)
    Smp = np.empty((A + 2, L + 2 * C), np.float32)   # smoothed EPI, rows 0 / A + 1 continued, 1 px reflected
    Dxp = np.empty((A + 2, L), np.float32)           # its spatial difference, rows 0 / A + 1 continued
    Da = np.empty(L + 2 * C, np.float32)
    J = np.empty((3, L + 2 * ro * C), np.float32)
    Jo = np.empty((3, L), np.float32)
    nz_idx = np.empty((A, A), np.int64)              # non-zero entries of each row of Mg
    nz_w = np.empty((A, A), np.float32)
    nz_n = np.zeros(A, np.int64)
    for a in range(A):
        for b in range(A):
            if Mg[a, b] != 0.0:
                nz_idx[a, nz_n[a]] = b
                nz_w[a, nz_n[a]] = Mg[a, b]
                nz_n[a] += 1
    wl = np.empty(4, np.float32)
    ws = np.empty(4, np.float32)
    for item in range(start, stop):
        ro_ = item // NL
        y = item - ro_ * NL
        r = r_base + ro_
        # 1. the sheared line of every view
        for a in range(A):
            sl = sh_line[ro_, a]
            j0 = int(np.floor(sl))
            f = sl - j0
            if f == 0.0:
                src = V[r, a, _clamp(y + j0, NL)]
            else:
                _cubic_weights(f, wl)
                r0, r1 = V[r, a, _clamp(y + j0 - 1, NL)], V[r, a, _clamp(y + j0, NL)]
                r2, r3 = V[r, a, _clamp(y + j0 + 1, NL)], V[r, a, _clamp(y + j0 + 2, NL)]
                w0, w1, w2, w3 = wl[0], wl[1], wl[2], wl[3]
                for j in range(L):
                    tmp[j] = (w0 * r0[j] + w1 * r1[j]) + (w2 * r2[j] + w3 * r3[j])
                src = tmp
            _shift_line(src, E[a], sh_sp[ro_, a], NS, C, ws)
        _epi_tensor(E, A, L, NS, C, nz_idx, nz_w, nz_n, g, wout, og, P, Smp, Dxp, Da, J, Jo, out[ro_, y])


def transpose_views(start, stop, V, out):
    """out[t, s] = V[s, t] transposed to (W, H, C), for the flat view indices i = s·T + t in [start, stop)
    (OpenCV's transpose releases the GIL, so the worker threads share the work)."""
    import cv2

    T = V.shape[1]
    for i in range(start, stop):
        s, t = divmod(i, T)
        view = V[s, t]
        out[t, s] = cv2.transpose(view if view.shape[-1] > 1 else view[..., 0]).reshape(out.shape[2:])


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def resample_sum(start, stop, Jst, coef, centre, r0, out):
    """out[i, j] = mean over r of Jst[r] sampled (linearly, clamped) at (i + coef[r]·r0[i, j], j); row
    `centre` as is.

    Jst (R, N1, N2·K) float32 (K values per pixel), coef (R,) float32, r0 (N1, N2) float32,
    out (N1, N2·K) float32. Work item = i. (Indices are unsigned: numba then skips its
    negative-index handling in the inner loop.)
    """
    R, N1, NK = Jst.shape
    N2 = r0.shape[1]
    K = NK // N2
    top = np.float32(N1 - 1)
    one = np.float32(1.0)
    for i in range(start, stop):
        o = out[i]
        for j in range(NK):
            o[j] = 0.0
        ri = r0[i]
        for r in range(R):
            if r == centre:
                src = Jst[r, i]
                for j in range(NK):
                    o[j] += src[j]
                continue
            cr = coef[r]
            Jr = Jst[r].reshape(N1 * NK)   # flat, indexed with unsigned offsets (no per-pixel views)
            for j in range(N2):
                pos = np.float32(i) + cr * ri[j]
                pos = min(max(pos, np.float32(0.0)), top)
                i0 = int(np.floor(pos))
                f = pos - np.float32(i0)
                g = one - f
                qa = np.uint64(i0 * NK + j * K)
                qb = np.uint64(min(i0 + 1, N1 - 1) * NK + j * K)
                base = np.uint64(j * K)
                for k in range(K):
                    u = np.uint64(k)
                    o[base + u] += Jr[qa + u] * g + Jr[qb + u] * f
        nR = np.float32(R)
        for j in range(NK):
            o[j] = o[j] / nR


@njit(cache=_CACHE, inline="always")
def _orient(Jss, Jaa, Jsa, min_energy):
    """(slope, coherence) as tensor_orientation computes them, float64 math rounded to float32."""
    diff = Jss - Jaa
    root = np.sqrt(diff * diff + 4.0 * Jsa * Jsa)
    trace = Jss + Jaa
    denom = diff + root
    if denom > 1e-12 * max(trace, 1e-30):
        slope = 2.0 * Jsa / denom
    else:
        slope = np.nan
    coh = root / trace if trace > min_energy else 0.0
    if np.isfinite(slope):
        coh = min(max(coh, 0.0), 1.0)
    else:
        coh = 0.0
    return slope, coh


@njit(cache=_CACHE, error_model="numpy")
def _fuse_rows(est, con, i0, n, tau, W, wsum, wd, sp, out_d, out_c):
    """fuse_by_confidence over the estimates i0 … i0 + n − 1 of a row: est, con (2C, W) float64
    (values already rounded to float32); out_d, out_c (W,) float32. Loops run over the pixels, so
    they vectorise; per pixel the operations are those of the numpy version, in the same order."""
    for x in range(W):
        wsum[x] = 0.0
        wd[x] = 0.0
        sp[x] = 0.0
    for i in range(i0, i0 + n):
        e, c = est[i], con[i]
        for x in range(W):
            ok = np.isfinite(e[x])
            w = c[x] * c[x] if ok else 0.0
            wsum[x] += w
            wd[x] += w * (e[x] if ok else 0.0)
    for x in range(W):
        out_d[x] = np.float32(wd[x] / wsum[x]) if wsum[x] > 0 else np.float32(np.nan)
    if tau > 0:
        for i in range(i0, i0 + n):
            e, c = est[i], con[i]
            for x in range(W):
                f0 = wd[x] / wsum[x] if wsum[x] > 0 else 0.0
                ok = np.isfinite(e[x])
                dev = (e[x] if ok else 0.0) - f0
                w = c[x] * c[x] if ok else 0.0
                sp[x] += w * (dev * dev)
        s2 = 2.0 * tau * tau
        for x in range(W):
            spx = sp[x] / wsum[x] if wsum[x] > 0 else 0.0
            out_c[x] = np.float32(np.sqrt(wsum[x] / n) * np.exp(-spx / s2))
    else:
        for x in range(W):
            out_c[x] = np.float32(np.sqrt(wsum[x] / n))


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def fused_estimate(start, stop, Jh, Jv, min_energy, tau, v_scale, parts, out):
    """Slopes and coherences of both EPI directions per channel, fused by confidence.

    Jh, Jv: (H, W, C, 3) float32 tensors (Jv may be a transposed view); the vertical slopes are
    multiplied by v_scale (1 / vertical_step_ratio). tau <= 0: no agreement term.
    out: (6, H, W) float32: fused (d, c) of all 2C estimates; with `parts`, also the fused (d, c) of
    the horizontal and of the vertical estimates. Work item = image row.
    """
    W, C = Jh.shape[1], Jh.shape[2]
    est = np.empty((2 * C, W), np.float64)
    con = np.empty((2 * C, W), np.float64)
    wsum = np.empty(W, np.float64)
    wd = np.empty(W, np.float64)
    sp = np.empty(W, np.float64)
    for y in range(start, stop):
        for c in range(C):
            for x in range(W):
                s, k = _orient(np.float64(Jh[y, x, c, 0]), np.float64(Jh[y, x, c, 1]), np.float64(Jh[y, x, c, 2]),
                               min_energy)
                est[c, x] = np.float64(np.float32(s))
                con[c, x] = np.float64(np.float32(k))
            for x in range(W):
                s, k = _orient(np.float64(Jv[y, x, c, 0]), np.float64(Jv[y, x, c, 1]), np.float64(Jv[y, x, c, 2]),
                               min_energy)
                est[C + c, x] = np.float64(np.float32(s * v_scale))
                con[C + c, x] = np.float64(np.float32(k))
        _fuse_rows(est, con, 0, 2 * C, tau, W, wsum, wd, sp, out[0, y], out[1, y])
        if parts:
            _fuse_rows(est, con, 0, C, tau, W, wsum, wd, sp, out[2, y], out[3, y])
            _fuse_rows(est, con, C, C, tau, W, wsum, wd, sp, out[4, y], out[5, y])


# ---- plane sweep --------------------------------------------------------------------------------------
@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def sweep_cost_rows(start, stop, feats, ref, shifts, halves, tau_c, tau_g, lam, worst, y_off, x_lo, x_hi, volume):
    """Plane-sweep cost of the output rows [start, stop) (image rows y_off + [start, stop)), columns
    [x_lo, x_hi), for every candidate.

    Args:
        feats: (V, 5, H + 1, W + 1) float32 features of the selected views (R, G, B, ∂x, ∂y of grey),
            padded by one replicated row and column (read with weight 0 only).
        ref: (5, H, W) float32 centre-view features.
        shifts: (K, V, 2) float64 (dy, dx): view v is sampled at (y + dy, x + dx) for candidate k.
        halves: (V, NH) bool membership of the views in the occlusion halves (NH = 4, or 1 for "none").
        tau_c, tau_g, lam, worst: truncations, gradient weight and the cost of pixels no view sees.
        y_off, x_lo, x_hi: the box the costs are wanted in: its first image row, and its columns
            (the samples are still taken from the whole views, so a pixel's cost does not depend on the box).
        volume: (h, W', K) float32 output, W' = x_hi − x_lo: min over halves of the mean truncated cost.

    Loop order row → view → candidate: the rows of one view that all candidates read (a few tens)
    stay in cache while its candidates are swept; the sums of every candidate (K × halves × W) are
    kept for the row. Inner loops run over pixels on views indexed by the bare loop counter.
    """
    NV = feats.shape[0]
    H = ref.shape[1]
    W = ref.shape[2]
    K = shifts.shape[0]
    NH = halves.shape[1]
    acc = np.zeros((K, NH, W), np.float32)
    cnt = np.zeros((K, NH, W + 1), np.int32)         # +1 at the first pixel of a view's rectangle, −1 past it
    cs = np.empty(W, np.float32)
    gs = np.empty(W, np.float32)
    hidx = np.full((NV, 2), -1, np.int64)
    for v in range(NV):
        m = 0
        for h in range(NH):
            if halves[v, h] and m < 2:
                hidx[v, m] = h
                m += 1
    tc3 = np.float32(3.0 * tau_c)
    tg = np.float32(tau_g)
    alpha = np.float32((1.0 - lam) / 3.0)
    beta = np.float32(lam)
    inf = np.float32(np.inf)
    wst = np.float32(worst)
    one = np.float32(1.0)
    for yo in range(start, stop):
        y = yo + y_off
        acc[:] = 0.0
        cnt[:] = 0
        for v in range(NV):
            hA, hB = hidx[v, 0], hidx[v, 1]
            if hA < 0:
                continue
            for k in range(K):
                dy = shifts[k, v, 0]
                dx = shifts[k, v, 1]
                # pixels whose sample lies inside the view (a rectangle for a pure shift)
                x0 = max(int(np.ceil(max(0.0, -dx))), x_lo)
                x1 = min(int(np.floor(min(W - 1.0, W - 1 - dx))) + 1, x_hi)
                y0 = int(np.ceil(max(0.0, -dy)))
                y1 = int(np.floor(min(H - 1.0, H - 1 - dy))) + 1
                if x1 <= x0 or y1 <= y0 or y < y0 or y >= y1:
                    continue
                iy = int(np.floor(dy))
                fy = np.float32(dy - iy)
                ix = int(np.floor(dx))
                fx = np.float32(dx - ix)
                w00 = (one - fy) * (one - fx)
                w01 = (one - fy) * fx
                w10 = fy * (one - fx)
                w11 = fy * fx
                ya = y + iy
                n = x1 - x0
                xa = x0 + ix
                for ch in range(5):
                    fa, fb = feats[v, ch, ya], feats[v, ch, ya + 1]
                    a0, a1 = fa[xa:xa + n], fa[xa + 1:xa + 1 + n]
                    b0, b1 = fb[xa:xa + n], fb[xa + 1:xa + 1 + n]
                    rf = ref[ch, y, x0:x1]
                    dst = cs[:n] if ch < 3 else gs[:n]
                    if ch == 0 or ch == 3:
                        for i in range(n):
                            dst[i] = abs((w00 * a0[i] + w01 * a1[i]) + (w10 * b0[i] + w11 * b1[i]) - rf[i])
                    else:
                        for i in range(n):
                            dst[i] += abs((w00 * a0[i] + w01 * a1[i]) + (w10 * b0[i] + w11 * b1[i]) - rf[i])
                c_, g_ = cs[:n], gs[:n]
                accA = acc[k, hA, x0:x1]
                if hB >= 0:
                    accB = acc[k, hB, x0:x1]
                    for i in range(n):
                        cost = min(c_[i], tc3) * alpha + min(g_[i], tg) * beta
                        accA[i] += cost
                        accB[i] += cost
                    cnt[k, hB, x0] += 1
                    cnt[k, hB, x1] -= 1
                else:
                    for i in range(n):
                        accA[i] += min(c_[i], tc3) * alpha + min(g_[i], tg) * beta
                cnt[k, hA, x0] += 1
                cnt[k, hA, x1] -= 1
        for k in range(K):
            for h in range(NH):
                run = 0
                ch_ = cnt[k, h]
                for x in range(W):
                    run += ch_[x]
                    ch_[x] = run
        for x in range(x_lo, x_hi):
            for k in range(K):
                best = inf
                for h in range(NH):
                    c = cnt[k, h, x]
                    if c > 0:
                        best = min(best, acc[k, h, x] / np.float32(c))
                volume[yo, x - x_lo, k] = best if best < inf else wst


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def guided_coefficients(start, stop, box_p, inv, mean_I, ab):
    """Per-pixel linear coefficients of the guided filter.

    box_p: (H, W, 4, K) float32 box means of (p, I_0·p, I_1·p, I_2·p); inv: (H, W, 3, 3) float32
    inverse of (cov_I + eps); mean_I (H, W, 3). ab: (H, W, 4, K) output (a_0, a_1, a_2, b).
    Work item = image row.
    """
    W, K = box_p.shape[1], box_p.shape[3]
    for y in range(start, stop):
        for x in range(W):
            m0, m1, m2 = mean_I[y, x, 0], mean_I[y, x, 1], mean_I[y, x, 2]
            for k in range(K):
                mp = box_p[y, x, 0, k]
                c0 = box_p[y, x, 1, k] - m0 * mp
                c1 = box_p[y, x, 2, k] - m1 * mp
                c2 = box_p[y, x, 3, k] - m2 * mp
                a0 = inv[y, x, 0, 0] * c0 + inv[y, x, 0, 1] * c1 + inv[y, x, 0, 2] * c2
                a1 = inv[y, x, 1, 0] * c0 + inv[y, x, 1, 1] * c1 + inv[y, x, 1, 2] * c2
                a2 = inv[y, x, 2, 0] * c0 + inv[y, x, 2, 1] * c1 + inv[y, x, 2, 2] * c2
                ab[y, x, 0, k] = a0
                ab[y, x, 1, k] = a1
                ab[y, x, 2, k] = a2
                ab[y, x, 3, k] = mp - (m0 * a0 + m1 * a1 + m2 * a2)


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def guided_products(start, stop, p, I, X):
    """X[y, x] = (p, I_0·p, I_1·p, I_2·p) for p (H, W, K), I (H, W, 3); X (H, W, 4, K). Item = row."""
    W, K = p.shape[1], p.shape[2]
    for y in range(start, stop):
        for x in range(W):
            i0, i1, i2 = I[y, x, 0], I[y, x, 1], I[y, x, 2]
            for k in range(K):
                v = p[y, x, k]
                X[y, x, 0, k] = v
                X[y, x, 1, k] = i0 * v
                X[y, x, 2, k] = i1 * v
                X[y, x, 3, k] = i2 * v


@njit(nogil=True, cache=_CACHE, fastmath=_FM)
def guided_output(start, stop, box_ab, I, q):
    """q = I·mean(a) + mean(b) from box_ab (H, W, 4, K); q (H, W, K). Item = row."""
    W, K = box_ab.shape[1], box_ab.shape[3]
    for y in range(start, stop):
        for x in range(W):
            i0, i1, i2 = I[y, x, 0], I[y, x, 1], I[y, x, 2]
            for k in range(K):
                q[y, x, k] = (i0 * box_ab[y, x, 0, k] + i1 * box_ab[y, x, 1, k] + i2 * box_ab[y, x, 2, k]) \
                    + box_ab[y, x, 3, k]


@njit(nogil=True, cache=_CACHE, error_model="numpy")
def winner_take_all_rows(start, stop, volume, candidates, mode, out_d, out_c):
    """Winner-take-all with sub-pixel fit and peak-ratio confidence (see plane_sweep.winner_take_all).

    mode: 0 none, 1 equiangular, 2 parabola. Work item = image row.
    """
    W, K = volume.shape[1], volume.shape[2]
    step = (candidates[K - 1] - candidates[0]) / (K - 1) if K > 1 else 0.0
    for y in range(start, stop):
        for x in range(W):
            v = volume[y, x]
            k = 0
            c0 = v[0]
            for i in range(1, K):
                if v[i] < c0:
                    c0 = v[i]
                    k = i
            d = np.float64(candidates[k])
            if mode != 0 and K >= 3:
                # float32 arithmetic, as the numpy version does on the float32 volume
                cm = v[max(k - 1, 0)]
                cp = v[min(k + 1, K - 1)]
                inner = k > 0 and k < K - 1
                delta = np.float32(0.0)
                if mode == 2:
                    curv = cm - np.float32(2.0) * c0 + cp
                    if inner and curv > 1e-12:
                        delta = np.float32(0.5) * (cm - cp) / curv
                else:
                    rise = max(cm, cp) - c0
                    if inner and rise > 1e-12:
                        delta = np.float32(0.5) * (cm - cp) / rise
                delta = min(max(delta, np.float32(-0.5)), np.float32(0.5))
                d = d + np.float64(delta) * step
            c2 = np.float32(np.inf)
            for i in range(K):
                if abs(i - k) > 2 and v[i] < c2:
                    c2 = v[i]
            if np.isfinite(c2) and c2 > 0:
                conf = np.float32(1.0) - max(c0, np.float32(0.0)) / c2
            else:
                conf = np.float32(0.0)
            conf = min(max(conf, np.float32(0.0)), np.float32(1.0))
            out_d[y, x] = np.float32(d)
            out_c[y, x] = conf


@njit(nogil=True, cache=_CACHE)
def inverse_3x3(start, stop, cov, out):
    """out[y, x] = inverse of the symmetric 3×3 cov[y, x] (float64, cofactors), as float32. Item = row."""
    W = cov.shape[1]
    for y in range(start, stop):
        for x in range(W):
            m = cov[y, x]
            c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
            c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
            c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
            det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
            inv_det = 1.0 / det
            o = out[y, x]
            o[0, 0] = np.float32(c00 * inv_det)
            o[1, 0] = np.float32(c01 * inv_det)
            o[2, 0] = np.float32(c02 * inv_det)
            o[0, 1] = np.float32((m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]) * inv_det)
            o[1, 1] = np.float32((m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]) * inv_det)
            o[2, 1] = np.float32((m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]) * inv_det)
            o[0, 2] = np.float32((m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]) * inv_det)
            o[1, 2] = np.float32((m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]) * inv_det)
            o[2, 2] = np.float32((m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) * inv_det)


@njit(nogil=True, cache=_CACHE)
def box_mean_rows(start, stop, x, r, out):
    """Mean over the (2r + 1)² window (BORDER_REFLECT) of x (H, W, K) float32, rows [start, stop).

    Running sums in float64 (as OpenCV's box filter sums float input in double): the column sums
    of the window move down one row at a time, and each output row is a running sum of them
    along x. Work item = output row (a chunk re-initialises its column sums once).
    """
    H, W, K = x.shape
    n = W * K
    col = np.zeros(n, np.float64)
    pad = np.empty((W + 2 * r) * K, np.float64)
    run = np.empty(K, np.float64)
    scale = 1.0 / ((2 * r + 1) * (2 * r + 1))
    xf = x.reshape(H, n)
    of = out.reshape(H, n)
    for y in range(start, stop):
        if y == start:
            col[:] = 0.0
            for dy in range(-r, r + 1):
                src = xf[_reflect(y + dy, H)]
                for j in range(n):
                    col[j] += src[j]
        else:
            add = xf[_reflect(y + r, H)]
            sub = xf[_reflect(y - r - 1, H)]
            for j in range(n):
                col[j] += np.float64(add[j]) - np.float64(sub[j])
        # reflect-pad the column sums by r pixels, then a running sum along x
        mid = pad[r * K:r * K + n]
        for j in range(n):
            mid[j] = col[j]
        for k in range(1, r + 1):
            left = _reflect(-k, W)
            right = _reflect(W - 1 + k, W)
            for c in range(K):
                pad[(r - k) * K + c] = col[left * K + c]
                pad[(r + W - 1 + k) * K + c] = col[right * K + c]
        dst = of[y]
        run[:] = 0.0
        for k in range(2 * r + 1):
            pk = pad[k * K:(k + 1) * K]
            for c in range(K):
                run[c] += pk[c]
        d0 = dst[0:K]
        for c in range(K):
            d0[c] = np.float32(run[c] * scale)
        for xx in range(1, W):
            pa = pad[(xx + 2 * r) * K:(xx + 2 * r + 1) * K]
            pb = pad[(xx - 1) * K:xx * K]
            dx_ = dst[xx * K:(xx + 1) * K]
            for c in range(K):
                run[c] += pa[c] - pb[c]
                dx_[c] = np.float32(run[c] * scale)
