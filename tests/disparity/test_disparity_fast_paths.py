"""The compiled disparity kernels against straightforward numpy/OpenCV implementations.

Each reference below is the plain formulation (one OpenCV warp per view, the readable numpy
structure tensor of :func:`epi_structure_tensor`, per-pixel numpy algebra); the fast paths must
agree with them to float32 rounding. Bounds: the largest differences measured on these inputs are
quoted next to each assertion; the bounds leave about 10× room for other CPUs and compilers, far
below any effect on a disparity (BadPix counts errors > 0.07 px).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lift_nb.disparity.plane_sweep import (
    GuidedFilter,
    PlaneSweepConfig,
    _features,
    _selected_views,
    _truncations,
    box_mean,
    candidate_disparities,
    matching_cost_volume,
    unit_disparity_shifts,
    winner_take_all,
)
from lift_nb.disparity.structure_tensor import (
    StructureTensorConfig,
    epi_structure_tensor,
    fuse_by_confidence,
    shear_views,
    single_shear_estimate,
    tensor_orientation,
)


# ---- structure tensor ------------------------------------------------------------------------------
def _sample_along(J, offset, axis):
    """Linear resampling of (H, W, K) maps at y + offset (axis 0) or x + offset (axis 1), clamped."""
    H, W = J.shape[:2]
    n = H if axis == 0 else W
    base = np.arange(n, dtype=np.float32)[:, None] if axis == 0 else np.arange(n, dtype=np.float32)[None, :]
    pos = np.clip(base + offset, 0, n - 1)
    i0 = np.floor(pos).astype(np.int64)
    i1 = np.minimum(i0 + 1, n - 1)
    f = (pos - i0)[..., None].astype(np.float32)
    if axis == 0:
        cols = np.arange(W)[None, :]
        return J[i0, cols] * (1 - f) + J[i1, cols] * f
    rows = np.arange(H)[:, None]
    return J[rows, i0] * (1 - f) + J[rows, i1] * f


def _fused(Jh, Jv, cfg, tau, ratio):
    dh, ch = tensor_orientation(Jh, cfg.min_energy)
    dv, cv_ = tensor_orientation(Jv, cfg.min_energy)
    dv = (dv / np.float32(ratio)).astype(np.float32)
    d, c = fuse_by_confidence(np.concatenate([dh, dv], -1), np.concatenate([ch, cv_], -1), -1, tau)
    return d, c, fuse_by_confidence(dh, ch, -1, tau), fuse_by_confidence(dv, cv_, -1, tau)


def reference_single_shear(images, d0, cfg, ratio=1.0):
    """One shear of the structure tensor, step by step with the numpy/OpenCV building blocks."""
    S, T, H, W, C = images.shape
    sc, tc = S // 2, T // 2
    L = shear_views(images, d0, ratio)
    si, so = cfg.inner_sigma, cfg.outer_sigma
    if cfg.views == "cross":
        Jh = epi_structure_tensor(L[sc], 2, tc, si, so)[0]
        Jv = epi_structure_tensor(L[:, tc], 1, sc, si, so)[0]
    else:
        rows = [epi_structure_tensor(L[s], 2, tc, si, so)[0].reshape(H, W, -1) for s in range(S)]
        cols = [epi_structure_tensor(L[:, t], 1, sc, si, so)[0].reshape(H, W, -1) for t in range(T)]
        r0 = _fused(rows[sc].reshape(H, W, C, 3), cols[tc].reshape(H, W, C, 3), cfg, None, ratio)[0]
        r0 = np.where(np.isfinite(r0), np.clip(r0, -2 * cfg.validity, 2 * cfg.validity), 0).astype(np.float32)
        Jh = sum(rows[s] if s == sc else _sample_along(rows[s], np.float32(-(s - sc) * ratio) * r0, 0)
                 for s in range(S)) / S
        Jv = sum(cols[t] if t == tc else _sample_along(cols[t], np.float32(-(t - tc)) * r0, 1)
                 for t in range(T)) / T
        Jh, Jv = Jh.reshape(H, W, C, 3), Jv.reshape(H, W, C, 3)
    d, c, (dh, ch), (dv, cv_) = _fused(Jh, Jv, cfg, cfg.agreement_scale, ratio)
    return {"residual": d, "confidence_raw": c, "h": (dh, ch), "v": (dv, cv_)}


@pytest.mark.parametrize("views", ["cross", "all"])
@pytest.mark.parametrize("rig", [(9, 9, 1.0), (5, 7, 1.3), (4, 6, 0.8)])
def test_structure_tensor_kernel_matches_reference(make_plane_views, views, rig):
    S, T, ratio = rig
    imgs = make_plane_views(0.6, S=S, T=T, H=30, W=38, seed=3)
    imgs = imgs + np.random.default_rng(1).normal(0, 0.005, imgs.shape).astype(np.float32)  # not a perfect plane
    cfg = StructureTensorConfig(views=views).validate()
    compared = 0
    for d0 in (0.0, 0.5, -1.0, 1.5):
        ref = reference_single_shear(imgs, d0, cfg, ratio)
        fast = single_shear_estimate(imgs, d0, cfg, ratio)
        inside = fast["confidence"] > 0      # the border band a shear pushes outside has confidence 0
        # Confidences: measured ≤ 1.2e-5. Disparities where the tensor is oriented (confidence > 0.5):
        # measured ≤ 1.9e-6 px. Where it is nearly isotropic the slope is ill-conditioned and rounding
        # moves it by up to 1.5e-4 px here (3e-3 px with 4× the noise), at pixels of (almost) no weight.
        assert np.abs(fast["confidence"] - ref["confidence_raw"])[inside].max() < 1e-4
        oriented = inside & (ref["confidence_raw"] > 0.5)
        compared += oriented.sum()
        assert np.abs(fast["residual"] - ref["residual"])[oriented].max(initial=0.0) < 2e-5
        for part in ("h", "v"):
            d_fast, c_fast = fast[part]
            d_ref, c_ref = ref[part]
            assert np.abs(c_fast - c_ref)[inside].max() < 1e-4
            ok = inside & (c_ref > 0.5)
            assert np.abs(d_fast - d0 - d_ref)[ok].max(initial=0.0) < 2e-5
    assert compared > 0.25 * imgs.shape[2] * imgs.shape[3]


# ---- plane sweep -----------------------------------------------------------------------------------
def reference_cost_volume(images, candidates, cfg, unit):
    """The plane-sweep cost with one cv2.warpAffine (bilinear) per view, feature and candidate."""
    S, T, H, W = images.shape[:4]
    sc, tc = S // 2, T // 2
    ref = _features(images[sc, tc])
    views = _selected_views(S, T, cfg.views, cfg.view_stride)
    feats = {v: _features(images[v]) for v in views}
    lam = cfg.gradient_weight
    tau_c, tau_g = _truncations(images[sc, tc], cfg)
    worst = (1 - lam) * tau_c + lam * tau_g
    halves = np.array([[t < tc, t > tc, s < sc, s > sc] for s, t in views]) if cfg.occlusion == "halves" \
        else np.ones((len(views), 1), bool)
    volume = np.empty((H, W, len(candidates)), np.float32)
    for k, d in enumerate(candidates):
        acc = np.zeros((halves.shape[1], H, W), np.float32)
        cnt = np.zeros((halves.shape[1], H, W), np.float32)
        for i, v in enumerate(views):
            dy, dx = d * unit[v]
            M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
            diff = [np.abs(cv2.warpAffine(feats[v][c], M, (W, H), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                          borderMode=cv2.BORDER_REPLICATE) - ref[c]) for c in range(5)]
            cost = (1 - lam) / 3 * np.minimum(diff[0] + diff[1] + diff[2], 3 * tau_c) \
                + lam * np.minimum(diff[3] + diff[4], tau_g)
            x0, x1 = int(np.ceil(max(0.0, -dx))), int(np.floor(min(W - 1.0, W - 1 - dx))) + 1
            y0, y1 = int(np.ceil(max(0.0, -dy))), int(np.floor(min(H - 1.0, H - 1 - dy))) + 1
            if x1 <= x0 or y1 <= y0:
                continue
            for h in np.flatnonzero(halves[i]):
                acc[h, y0:y1, x0:x1] += cost[y0:y1, x0:x1]
                cnt[h, y0:y1, x0:x1] += 1
        with np.errstate(divide="ignore", invalid="ignore"):
            mean = np.where(cnt > 0, acc / np.maximum(cnt, 1e-9), np.inf)
        best = mean.min(axis=0)
        volume[..., k] = np.where(np.isfinite(best), best, worst)
    return volume


@pytest.mark.parametrize("rig", [(9, 9, 1.0), (5, 7, 1.3), (4, 6, 0.8)])
@pytest.mark.parametrize("cfg", [PlaneSweepConfig(), PlaneSweepConfig(occlusion="none", view_stride=1),
                                 PlaneSweepConfig(views="cross")], ids=["default", "all-none", "cross"])
def test_cost_volume_kernel_matches_reference(make_plane_views, rig, cfg):
    S, T, ratio = rig
    imgs = make_plane_views(0.7, S=S, T=T, H=26, W=34, seed=4)
    cfg = cfg.validate()
    cands = candidate_disparities((-1.3, 2.1), 0.1, 64)
    unit = unit_disparity_shifts(S, T, ratio)
    fast = matching_cost_volume(imgs, cands, cfg, unit)
    ref = reference_cost_volume(imgs, cands, cfg, unit)
    assert np.abs(fast - ref).max() < 1e-6  # measured ≤ 3e-8 (costs are ≤ 0.01 here)


def test_box_mean_equals_opencv(rng):
    for shape, r in [((40, 52, 24), 3), ((12, 14), 2), ((5, 4, 2), 3)]:
        x = rng.uniform(0, 1, shape).astype(np.float32)
        expect = cv2.boxFilter(x, -1, (2 * r + 1, 2 * r + 1), normalize=True, borderType=cv2.BORDER_REFLECT)
        assert np.abs(box_mean(x, r) - expect.reshape(shape)).max() < 1e-6  # measured 0 (both sum in float64)


def test_guided_filter_slices_are_independent(rng):
    """Filtering K slices at once (in place, as the sweep does) equals filtering each alone."""
    I = rng.uniform(0, 1, (20, 24, 3)).astype(np.float32)
    p = rng.uniform(0, 1, (20, 24, 5)).astype(np.float32)
    gf = GuidedFilter(I, 2, 1e-3)
    alone = np.stack([gf(p[..., k]) for k in range(5)], -1)
    q = p.copy()
    gf(q, out=q)
    assert np.abs(q - alone).max() < 1e-6
    # radius 0: one-pixel windows have no covariance, so a = 0 and the filter returns its input
    assert np.abs(GuidedFilter(I, 0, 1e-3)(p) - p).max() < 1e-6


def _reference_wta(volume, candidates, subpixel):
    K = volume.shape[-1]
    k = np.argmin(volume, axis=-1)
    c0 = np.take_along_axis(volume, k[..., None], -1)[..., 0]
    d = candidates[k].astype(np.float64)
    if subpixel != "none":
        cm = np.take_along_axis(volume, np.clip(k - 1, 0, K - 1)[..., None], -1)[..., 0]
        cp = np.take_along_axis(volume, np.clip(k + 1, 0, K - 1)[..., None], -1)[..., 0]
        inner = (k > 0) & (k < K - 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            if subpixel == "parabola":
                curv = cm - 2 * c0 + cp
                delta = np.where(inner & (curv > 1e-12), 0.5 * (cm - cp) / curv, 0.0)
            else:
                rise = np.maximum(cm, cp) - c0
                delta = np.where(inner & (rise > 1e-12), 0.5 * (cm - cp) / rise, 0.0)
        d = d + np.clip(delta, -0.5, 0.5) * (candidates[-1] - candidates[0]) / (K - 1)
    far = np.abs(np.arange(K)[None, None] - k[..., None]) > 2
    c2 = np.where(far, volume, np.inf).min(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        conf = np.where(np.isfinite(c2) & (c2 > 0), 1.0 - np.maximum(c0, 0) / c2, 0.0)
    return d.astype(np.float32), np.clip(conf, 0, 1).astype(np.float32)


@pytest.mark.parametrize("subpixel", ["equiangular", "parabola", "none"])
def test_winner_take_all_matches_reference(rng, subpixel):
    vol = rng.uniform(0, 1, (9, 11, 17)).astype(np.float32)
    vol[0, 0] = 0.5  # flat costs: no sub-pixel step, confidence 0
    cands = np.linspace(-1.0, 1.4, 17)
    d, c = winner_take_all(vol, cands, subpixel)
    d_ref, c_ref = _reference_wta(vol, cands, subpixel)
    assert np.abs(d - d_ref).max() < 1e-6 and np.abs(c - c_ref).max() < 1e-6  # measured 0
