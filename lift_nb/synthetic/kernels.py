"""Numba kernels for the per-sample work of the renderer (shading, map lookups, normal interpolation).

They are the numerical core of `render.py` / `environment.py` / `textures.py`; the numpy versions of
the same formulas are kept in those modules' docstrings' terms (see `materials.py` for the BRDF).
Compiled on first use and cached on disk (`cache=True`), so only the first run pays for it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI = np.float32(np.pi)


@njit(cache=True, fastmath=True, inline="always")
def _equirect(img, dx, dy, dz):
    """Bilinear lookup of an equirectangular map (rows = polar angle from +z) in unit direction d."""
    H = img.shape[0]
    W = img.shape[1]
    th = math.acos(min(1.0, max(-1.0, dz)))
    ph = math.atan2(dy, dx)
    if ph < 0:
        ph += 2 * math.pi
    x = ph / (2 * math.pi) * W - 0.5
    y = th / math.pi * H - 0.5
    if y < 0:
        y = 0.0
    if y > H - 1.001:
        y = H - 1.001
    x0 = math.floor(x)
    y0 = int(math.floor(y))
    fx = x - x0
    fy = y - y0
    xa = int(x0) % W
    xb = (xa + 1) % W
    y1 = min(y0 + 1, H - 1)
    w00 = (1 - fx) * (1 - fy)
    w01 = fx * (1 - fy)
    w10 = (1 - fx) * fy
    w11 = fx * fy
    r0 = img[y0, xa, 0] * w00 + img[y0, xb, 0] * w01 + img[y1, xa, 0] * w10 + img[y1, xb, 0] * w11
    r1 = img[y0, xa, 1] * w00 + img[y0, xb, 1] * w01 + img[y1, xa, 1] * w10 + img[y1, xb, 1] * w11
    r2 = img[y0, xa, 2] * w00 + img[y0, xb, 2] * w01 + img[y1, xa, 2] * w10 + img[y1, xb, 2] * w11
    return r0, r1, r2


@njit(cache=True, fastmath=True, inline="always")
def _room_dir(px, py, pz, dx, dy, dz, lo, hi, centre):
    """Direction from the room centre to where the ray p + t·d leaves the room box (parallax)."""
    # Keep the origin inside the box.
    px = min(max(px, lo[0] + 1e-3), hi[0] - 1e-3)
    py = min(max(py, lo[1] + 1e-3), hi[1] - 1e-3)
    pz = min(max(pz, lo[2] + 1e-3), hi[2] - 1e-3)
    t = 1e30
    if dx > 1e-12:
        t = min(t, (hi[0] - px) / dx)
    elif dx < -1e-12:
        t = min(t, (lo[0] - px) / dx)
    if dy > 1e-12:
        t = min(t, (hi[1] - py) / dy)
    elif dy < -1e-12:
        t = min(t, (lo[1] - py) / dy)
    if dz > 1e-12:
        t = min(t, (hi[2] - pz) / dz)
    elif dz < -1e-12:
        t = min(t, (lo[2] - pz) / dz)
    qx = px + t * dx - centre[0]
    qy = py + t * dy - centre[1]
    qz = pz + t * dz - centre[2]
    n = math.sqrt(qx * qx + qy * qy + qz * qz) + 1e-12
    return qx / n, qy / n, qz / n


@njit(cache=True, fastmath=True, inline="always")
def _equirect_level(flat, off, H, W, th, ph):
    """Bilinear lookup at polar angle th, azimuth ph in one level of a packed equirectangular pyramid."""
    x = ph / (2 * math.pi) * W - 0.5
    y = th / math.pi * H - 0.5
    if y < 0:
        y = 0.0
    if y > H - 1.001:
        y = H - 1.001
    x0 = math.floor(x)
    y0 = int(math.floor(y))
    fx = x - x0
    fy = y - y0
    xa = int(x0) % W
    xb = (xa + 1) % W
    y1 = min(y0 + 1, H - 1)
    w00 = (1 - fx) * (1 - fy)
    w01 = fx * (1 - fy)
    w10 = (1 - fx) * fy
    w11 = fx * fy
    a = off + y0 * W
    b = off + y1 * W
    r0 = flat[a + xa, 0] * w00 + flat[a + xb, 0] * w01 + flat[b + xa, 0] * w10 + flat[b + xb, 0] * w11
    r1 = flat[a + xa, 1] * w00 + flat[a + xb, 1] * w01 + flat[b + xa, 1] * w10 + flat[b + xb, 1] * w11
    r2 = flat[a + xa, 2] * w00 + flat[a + xb, 2] * w01 + flat[b + xa, 2] * w10 + flat[b + xb, 2] * w11
    return r0, r1, r2


@njit(cache=True, fastmath=True, inline="always")
def _room_radiance(levels, rlev, lo, hi, centre, px, py, pz, dx, dy, dz, rough):
    """Radiance from direction d at point p (base frame), trilinear over the prefiltered levels.

    levels = (flat (n, 3), offsets, heights, widths): blurrier levels are stored smaller.
    """
    flat, offs, hs, ws = levels
    ux, uy, uz = _room_dir(px, py, pz, dx, dy, dz, lo, hi, centre)
    th = math.acos(min(1.0, max(-1.0, uz)))
    ph = math.atan2(uy, ux)
    if ph < 0:
        ph += 2 * math.pi
    nl = rlev.shape[0]
    k = 0
    while k < nl - 2 and rough > rlev[k + 1]:
        k += 1
    f = (rough - rlev[k]) / (rlev[k + 1] - rlev[k])
    f = min(1.0, max(0.0, f))
    a0, a1, a2 = _equirect_level(flat, offs[k], hs[k], ws[k], th, ph)
    if f <= 0.0:
        return a0, a1, a2
    b0, b1, b2 = _equirect_level(flat, offs[k + 1], hs[k + 1], ws[k + 1], th, ph)
    return a0 * (1 - f) + b0 * f, a1 * (1 - f) + b1 * f, a2 * (1 - f) + b2 * f


@njit(cache=True, fastmath=True)
def room_radiance(levels, rlev, lo, hi, centre, P, D, rough):
    """(n, 3) room radiance for base-frame points P (n, 3), unit directions D (n, 3), roughness (n,)."""
    n = P.shape[0]
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        r = _room_radiance(levels, rlev, lo, hi, centre, P[i, 0], P[i, 1], P[i, 2], D[i, 0], D[i, 1], D[i, 2],
                           rough[i])
        out[i, 0], out[i, 1], out[i, 2] = r[0], r[1], r[2]
    return out


@njit(cache=True, fastmath=True)
def equirect_lookup(img, D):
    """(n, 3) bilinear lookups of an equirectangular map in unit directions D (n, 3)."""
    n = D.shape[0]
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        r = _equirect(img, D[i, 0], D[i, 1], D[i, 2])
        out[i, 0], out[i, 1], out[i, 2] = r[0], r[1], r[2]
    return out


@njit(cache=True, fastmath=True)
def sample_mip(flat, offs, hs, ws, wrap_u, u, v, texels_per_u):
    """Trilinear mip-mapped lookup.

    Args:
        flat: (sum h·w, 3) float32 pyramid levels, row-major, concatenated; offs/hs/ws: per level.
        u, v: (n,) texture coordinates in [0, 1] (v down); texels_per_u: (n,) pixel footprint in
            level-0 texels (chooses the level).
    """
    n = u.shape[0]
    nl = offs.shape[0]
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        lod = math.log2(max(texels_per_u[i], 1e-6))
        lod = min(max(lod, 0.0), nl - 1.0)
        l0 = int(math.floor(lod))
        fr = lod - l0
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        for which in range(2):
            lv = min(l0 + which, nl - 1)
            wgt = (1 - fr) if which == 0 else fr
            if wgt <= 0:
                continue
            h = hs[lv]
            w = ws[lv]
            x = u[i] * w - 0.5
            y = v[i] * h - 0.5
            y = min(max(y, 0.0), h - 1.0)
            x0f = math.floor(x)
            y0 = int(math.floor(y))
            if y0 > h - 2:
                y0 = max(h - 2, 0)
            fx = x - x0f
            fy = y - y0
            x0 = int(x0f)
            if wrap_u:
                xa = x0 % w
                xb = (x0 + 1) % w
            else:
                xa = min(max(x0, 0), w - 1)
                xb = min(max(x0 + 1, 0), w - 1)
            y1 = min(y0 + 1, h - 1)
            base = offs[lv]
            for c in range(3):
                t = flat[base + y0 * w + xa, c] * (1 - fx) + flat[base + y0 * w + xb, c] * fx
                b = flat[base + y1 * w + xa, c] * (1 - fx) + flat[base + y1 * w + xb, c] * fx
                val = wgt * (t * (1 - fy) + b * fy)
                if c == 0:
                    acc0 += val
                elif c == 1:
                    acc1 += val
                else:
                    acc2 += val
        out[i, 0], out[i, 1], out[i, 2] = acc0, acc1, acc2
    return out


@njit(cache=True, fastmath=True)
def interpolate_normals(Nv, F, tri, uv, hit, Ng, D, Ns_out):
    """Shading normals from barycentrics; Ng and Ns turned to face the ray origin (in place)."""
    n = tri.shape[0]
    for i in range(n):
        if not hit[i]:
            Ns_out[i, 0] = 0.0
            Ns_out[i, 1] = 0.0
            Ns_out[i, 2] = 1.0
            continue
        a, b = uv[i, 0], uv[i, 1]
        w0 = 1.0 - a - b
        f0, f1, f2 = F[tri[i], 0], F[tri[i], 1], F[tri[i], 2]
        nx = w0 * Nv[f0, 0] + a * Nv[f1, 0] + b * Nv[f2, 0]
        ny = w0 * Nv[f0, 1] + a * Nv[f1, 1] + b * Nv[f2, 1]
        nz = w0 * Nv[f0, 2] + a * Nv[f1, 2] + b * Nv[f2, 2]
        ln = math.sqrt(nx * nx + ny * ny + nz * nz) + 1e-12
        nx, ny, nz = nx / ln, ny / ln, nz / ln
        if Ng[i, 0] * D[i, 0] + Ng[i, 1] * D[i, 1] + Ng[i, 2] * D[i, 2] > 0:
            Ng[i, 0], Ng[i, 1], Ng[i, 2] = -Ng[i, 0], -Ng[i, 1], -Ng[i, 2]
            nx, ny, nz = -nx, -ny, -nz
        ld = math.sqrt(D[i, 0] ** 2 + D[i, 1] ** 2 + D[i, 2] ** 2) + 1e-12
        vx, vy, vz = -D[i, 0] / ld, -D[i, 1] / ld, -D[i, 2] / ld
        nv = nx * vx + ny * vy + nz * vz
        if nv < 0.02:  # interpolated normals can turn away at grazing silhouettes: bend them back
            nx += (0.02 - nv) * vx
            ny += (0.02 - nv) * vy
            nz += (0.02 - nv) * vz
            ln = math.sqrt(nx * nx + ny * ny + nz * nz) + 1e-12
            nx, ny, nz = nx / ln, ny / ln, nz / ln
        Ns_out[i, 0], Ns_out[i, 1], Ns_out[i, 2] = nx, ny, nz


@njit(cache=True, fastmath=True, inline="always")
def _ggx_d(ndh, a):
    a2 = a * a
    d = ndh * ndh * (a2 - 1.0) + 1.0
    return a2 / (math.pi * d * d + 1e-12)


@njit(cache=True, fastmath=True, inline="always")
def _smith_vis(ndv, ndl, a):
    a2 = a * a
    gv = ndl * math.sqrt(ndv * ndv * (1 - a2) + a2)
    gl = ndv * math.sqrt(ndl * ndl * (1 - a2) + a2)
    return 0.5 / (gv + gl + 1e-7)


@njit(cache=True, fastmath=True, inline="always")
def _env_brdf_ab(rough, ndv):
    """Karis' analytic fit of the split-sum DFG term: (A, B) with F_env = F0·A + B."""
    r0 = rough * -1.0 + 1.0
    r1 = rough * -0.0275 + 0.0425
    r2 = rough * -0.572 + 1.04
    r3 = rough * 0.022 - 0.04
    a004 = min(r0 * r0, math.exp(-6.4324 * ndv)) * r0 + r1  # exp2(-9.28 x) = exp(-6.4324 x)
    return -1.04 * a004 + r2, 1.04 * a004 + r3


@njit(cache=True, fastmath=True)
def shade_kernel(P, N, V, alb, rough, metal, spec, cc, ccr, vis, ao,
                 light_pos, light_rgb, light_radius, R_cb, t_cb,
                 levels, rlev, irr, lo, hi, centre, refl, refl_base_ok, refl_cc_ok, ambient_gain):
    """Radiance (n, 3) of surface samples (see render.shade for the model).

    All geometry in the centre-camera frame; R_cb, t_cb take it to the base frame of the room.
    refl (n, 3) holds ray-traced reflected radiance, used where refl_base_ok / refl_cc_ok.
    """
    n = P.shape[0]
    L = light_pos.shape[0]
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        nx, ny, nz = N[i, 0], N[i, 1], N[i, 2]
        vx, vy, vz = V[i, 0], V[i, 1], V[i, 2]
        ndv = max(nx * vx + ny * vy + nz * vz, 1e-4)
        m = metal[i]
        a_b = max(rough[i] * rough[i], 2e-3)
        a_c = max(ccr[i] * ccr[i], 2e-3)
        f0d = 0.08 * spec[i]
        # Metals reflect at least ~30 %: foil and metallic paint stay bright where the print is dark.
        f00 = f0d * (1 - m) + (0.3 + 0.7 * alb[i, 0]) * m
        f01 = f0d * (1 - m) + (0.3 + 0.7 * alb[i, 1]) * m
        f02 = f0d * (1 - m) + (0.3 + 0.7 * alb[i, 2]) * m
        kd0 = (1 - m) * alb[i, 0] / math.pi
        kd1 = (1 - m) * alb[i, 1] / math.pi
        kd2 = (1 - m) * alb[i, 2] / math.pi
        r0 = 0.0
        r1 = 0.0
        r2 = 0.0
        for li in range(L):
            lx = light_pos[li, 0] - P[i, 0]
            ly = light_pos[li, 1] - P[i, 1]
            lz = light_pos[li, 2] - P[i, 2]
            dist = math.sqrt(lx * lx + ly * ly + lz * lz) + 1e-12
            lx, ly, lz = lx / dist, ly / dist, lz / dist
            ndl = nx * lx + ny * ly + nz * lz
            if ndl <= 0 or vis[i, li] <= 0:
                continue
            hx, hy, hz = lx + vx, ly + vy, lz + vz
            hl = math.sqrt(hx * hx + hy * hy + hz * hz) + 1e-12
            hx, hy, hz = hx / hl, hy / hl, hz / hl
            ndh = max(nx * hx + ny * hy + nz * hz, 0.0)
            vdh = max(vx * hx + vy * hy + vz * hz, 0.0)
            widen = light_radius[li] / (2 * dist)  # a disk light widens the lobe
            om = 1 - vdh
            om2 = om * om
            fm = om2 * om2 * om
            dv = _ggx_d(ndh, min(a_b + widen, 1.0)) * _smith_vis(ndv, ndl, a_b)
            fcc = cc[i] * (0.04 + 0.96 * fm)
            coat = fcc * _ggx_d(ndh, min(a_c + widen, 1.0)) * _smith_vis(ndv, ndl, a_c)
            e = ndl * vis[i, li] / (dist * dist)
            s0 = (kd0 + dv * (f00 + (1 - f00) * fm)) * (1 - fcc) + coat
            s1 = (kd1 + dv * (f01 + (1 - f01) * fm)) * (1 - fcc) + coat
            s2 = (kd2 + dv * (f02 + (1 - f02) * fm)) * (1 - fcc) + coat
            r0 += light_rgb[li, 0] * e * s0
            r1 += light_rgb[li, 1] * e * s1
            r2 += light_rgb[li, 2] * e * s2
        # Base-frame normal, point and reflection direction.
        nbx = R_cb[0, 0] * nx + R_cb[0, 1] * ny + R_cb[0, 2] * nz
        nby = R_cb[1, 0] * nx + R_cb[1, 1] * ny + R_cb[1, 2] * nz
        nbz = R_cb[2, 0] * nx + R_cb[2, 1] * ny + R_cb[2, 2] * nz
        amb = _equirect(irr, nbx, nby, nbz)
        g = ambient_gain * ao[i] * math.pi
        r0 += kd0 * amb[0] * g
        r1 += kd1 * amb[1] * g
        r2 += kd2 * amb[2] * g
        k = 2 * (nx * vx + ny * vy + nz * vz)
        rx, ry, rz = k * nx - vx, k * ny - vy, k * nz - vz
        rbx = R_cb[0, 0] * rx + R_cb[0, 1] * ry + R_cb[0, 2] * rz
        rby = R_cb[1, 0] * rx + R_cb[1, 1] * ry + R_cb[1, 2] * rz
        rbz = R_cb[2, 0] * rx + R_cb[2, 1] * ry + R_cb[2, 2] * rz
        pbx = R_cb[0, 0] * P[i, 0] + R_cb[0, 1] * P[i, 1] + R_cb[0, 2] * P[i, 2] + t_cb[0]
        pby = R_cb[1, 0] * P[i, 0] + R_cb[1, 1] * P[i, 1] + R_cb[1, 2] * P[i, 2] + t_cb[1]
        pbz = R_cb[2, 0] * P[i, 0] + R_cb[2, 1] * P[i, 1] + R_cb[2, 2] * P[i, 2] + t_cb[2]
        if refl_base_ok[i]:
            eb0, eb1, eb2 = refl[i, 0], refl[i, 1], refl[i, 2]
        else:
            e = _room_radiance(levels, rlev, lo, hi, centre, pbx, pby, pbz, rbx, rby, rbz, rough[i])
            eb0, eb1, eb2 = e[0] * ambient_gain, e[1] * ambient_gain, e[2] * ambient_gain
        fcc_env = 0.0
        ec0 = 0.0
        ec1 = 0.0
        ec2 = 0.0
        if cc[i] > 0:
            ca, cb = _env_brdf_ab(ccr[i], ndv)
            fcc_env = cc[i] * (0.04 * ca + cb)
            if refl_cc_ok[i]:
                ec0, ec1, ec2 = refl[i, 0], refl[i, 1], refl[i, 2]
            else:
                e = _room_radiance(levels, rlev, lo, hi, centre, pbx, pby, pbz, rbx, rby, rbz, ccr[i])
                ec0, ec1, ec2 = e[0] * ambient_gain, e[1] * ambient_gain, e[2] * ambient_gain
        so = 0.4 + 0.6 * ao[i]
        ea, eb = _env_brdf_ab(rough[i], ndv)
        r0 += so * (eb0 * (f00 * ea + eb) * (1 - fcc_env) + ec0 * fcc_env)
        r1 += so * (eb1 * (f01 * ea + eb) * (1 - fcc_env) + ec1 * fcc_env)
        r2 += so * (eb2 * (f02 * ea + eb) * (1 - fcc_env) + ec2 * fcc_env)
        out[i, 0], out[i, 1], out[i, 2] = r0, r1, r2
    return out


@njit(cache=True, fastmath=True)
def simple_kernel(P, N, alb, hit, D, light_pos, light_rgb, light_w, R_cb, t_cb, levels, rlev, irr, lo, hi, centre,
                  ambient_gain):
    """Radiance of reflected rays: Lambert under unshadowed lights (weights light_w (n, L)) + ambient on
    hits, the sharp room on misses (P are the ray origins there)."""
    n = P.shape[0]
    L = light_pos.shape[0]
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        if not hit[i]:
            dx, dy, dz = D[i, 0], D[i, 1], D[i, 2]
            ld = math.sqrt(dx * dx + dy * dy + dz * dz) + 1e-12
            dx, dy, dz = dx / ld, dy / ld, dz / ld
            rbx = R_cb[0, 0] * dx + R_cb[0, 1] * dy + R_cb[0, 2] * dz
            rby = R_cb[1, 0] * dx + R_cb[1, 1] * dy + R_cb[1, 2] * dz
            rbz = R_cb[2, 0] * dx + R_cb[2, 1] * dy + R_cb[2, 2] * dz
            pbx = R_cb[0, 0] * P[i, 0] + R_cb[0, 1] * P[i, 1] + R_cb[0, 2] * P[i, 2] + t_cb[0]
            pby = R_cb[1, 0] * P[i, 0] + R_cb[1, 1] * P[i, 1] + R_cb[1, 2] * P[i, 2] + t_cb[1]
            pbz = R_cb[2, 0] * P[i, 0] + R_cb[2, 1] * P[i, 1] + R_cb[2, 2] * P[i, 2] + t_cb[2]
            e = _room_radiance(levels, rlev, lo, hi, centre, pbx, pby, pbz, rbx, rby, rbz, 0.0)
            out[i, 0], out[i, 1], out[i, 2] = e[0] * ambient_gain, e[1] * ambient_gain, e[2] * ambient_gain
            continue
        nx, ny, nz = N[i, 0], N[i, 1], N[i, 2]
        nbx = R_cb[0, 0] * nx + R_cb[0, 1] * ny + R_cb[0, 2] * nz
        nby = R_cb[1, 0] * nx + R_cb[1, 1] * ny + R_cb[1, 2] * nz
        nbz = R_cb[2, 0] * nx + R_cb[2, 1] * ny + R_cb[2, 2] * nz
        amb = _equirect(irr, nbx, nby, nbz)
        e0 = amb[0] * ambient_gain
        e1 = amb[1] * ambient_gain
        e2 = amb[2] * ambient_gain
        for li in range(L):
            lx = light_pos[li, 0] - P[i, 0]
            ly = light_pos[li, 1] - P[i, 1]
            lz = light_pos[li, 2] - P[i, 2]
            d2 = lx * lx + ly * ly + lz * lz
            ndl = (nx * lx + ny * ly + nz * lz) / math.sqrt(d2)
            if ndl > 0:
                w = light_w[i, li] * ndl / d2 / math.pi
                e0 += light_rgb[li, 0] * w
                e1 += light_rgb[li, 1] * w
                e2 += light_rgb[li, 2] * w
        out[i, 0], out[i, 1], out[i, 2] = alb[i, 0] * e0, alb[i, 1] * e1, alb[i, 2] * e2
    return out


@njit(cache=True, fastmath=True)
def cache_lookup(Pq, geom_q, hit_q, fx, fy, cx, cy, W, H, Pc, geom_c, vis_c, ao_c, found, vis, ao):
    """Re-project query points into the centre view; copy its visibility/AO where it sees the same surface.

    The nearest centre pixel is tried first, then the rest of the 2x2 block around the projection, so
    samples right at a silhouette still find their own side of it.
    """
    n = Pq.shape[0]
    L = vis_c.shape[1]
    for i in range(n):
        found[i] = False
        for li in range(L):
            vis[i, li] = 1.0
        ao[i] = 1.0
        if not hit_q[i]:
            continue
        Z = Pq[i, 2]
        if Z <= 0:
            continue
        xf = fx * Pq[i, 0] / Z + cx
        yf = fy * Pq[i, 1] / Z + cy
        xr = int(round(xf))
        yr = int(round(yf))
        x0 = int(math.floor(xf))
        y0 = int(math.floor(yf))
        tol = 3.0 * Z / fx + 5e-4
        for k in range(5):
            if k == 0:
                x, y = xr, yr
            else:
                x = x0 + (k - 1) % 2
                y = y0 + (k - 1) // 2
            if x < 0 or x >= W or y < 0 or y >= H:
                continue
            j = y * W + x
            if geom_c[j] != geom_q[i]:
                continue
            dx = Pc[j, 0] - Pq[i, 0]
            dy = Pc[j, 1] - Pq[i, 1]
            dz = Pc[j, 2] - Pq[i, 2]
            if math.sqrt(dx * dx + dy * dy + dz * dz) >= tol:
                continue
            found[i] = True
            for li in range(L):
                vis[i, li] = vis_c[j, li]
            ao[i] = ao_c[j]
            break


@njit(cache=True, fastmath=True)
def disk_sample_rays(offs, axes, ang, centre, origins, out):
    """Shadow-ray directions to k disk samples per point: out[k, i] = centre + rot(axes[i], ang[i])·offs[k] − origins[i].

    Rotating the shared stratified samples about each point's line of sight by its own angle avoids
    both banding and a repeated pattern in the penumbra.
    """
    K = offs.shape[0]
    n = axes.shape[0]
    for i in range(n):
        kx, ky, kz = axes[i, 0], axes[i, 1], axes[i, 2]
        c = math.cos(ang[i])
        s = math.sin(ang[i])
        for k in range(K):
            ox, oy, oz = offs[k, 0], offs[k, 1], offs[k, 2]
            kd = kx * ox + ky * oy + kz * oz
            cx = ky * oz - kz * oy
            cy = kz * ox - kx * oz
            cz = kx * oy - ky * ox
            out[k, i, 0] = centre[0] + ox * c + cx * s + kx * kd * (1 - c) - origins[i, 0]
            out[k, i, 1] = centre[1] + oy * c + cy * s + ky * kd * (1 - c) - origins[i, 1]
            out[k, i, 2] = centre[2] + oz * c + cz * s + kz * kd * (1 - c) - origins[i, 2]
