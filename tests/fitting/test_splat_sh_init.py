"""SH initialisation (paper eq. 2): ray association, visibility and the ridge fit."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians.sh import C0, eval_sh, num_sh_bases
from lift_nb.geometry import invert_rigid, make_pose, rotvec_to_matrix
from lift_nb.lightfield import LightField, ideal_rig_poses
from lift_nb.synthetic.procedural import ProceduralScene, default_pose
from lift_nb.testing import small_procedural_lightfield
from lift_nb.fitting import (
    SHInitConfig,
    bilinear_sample,
    build_gaussians,
    fit_diagnostics,
    fit_sh_coefficients,
    init_gaussians,
    point_zbuffers,
    predicted_colors,
    project_to_views,
)

F, SIZE = 40.0, 32


def _K(f=F, size=SIZE):
    return np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])


def _random_sh(rng, n, degree=2, scale=0.15):
    c = scale * rng.normal(size=(n, num_sh_bases(degree), 3))
    c[:, 0] = (rng.uniform(0.3, 0.7, size=(n, 3)) - 0.5) / C0
    return c


def _radiance(coeffs, dirs):
    """0.5 + Σ c·Y(d) through the gaussians package (the renderer's colour model)."""
    c = torch.as_tensor(coeffs, dtype=torch.float64)
    return (eval_sh(2, c[:, None], torch.as_tensor(dirs, dtype=torch.float64)) + 0.5).numpy()


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _constant_view_lf(poses, colours, masks=None, K=None):
    """A light field whose view v is the constant colour colours[v] (so any sampling position works)."""
    S, T = poses.shape[:2]
    images = np.broadcast_to(colours.reshape(S, T, 1, 1, 3), (S, T, SIZE, SIZE, 3)).astype(np.float32)
    masks = np.ones((S, T, SIZE, SIZE), bool) if masks is None else masks
    return LightField(images=images, K=_K() if K is None else K, baseline=0.005, poses=poses, masks=masks)


def _jittered_rig(rng, S=9, T=9, b=0.005, rot_deg=1.0, jitter=0.0005):
    poses = ideal_rig_poses(S, T, b)
    for s in range(S):
        for t in range(T):
            R = rotvec_to_matrix(np.radians(rot_deg) * rng.normal(size=3))
            poses[s, t, :3, :3] = R
            poses[s, t, :3, 3] += jitter * rng.normal(size=3)
    poses[S // 2, T // 2] = np.eye(4)
    return poses


def _look_at_pose(centre, target):
    """Camera-to-centre pose at `centre` whose optical axis (+z) points at `target` (OpenCV axes)."""
    z = _unit(target - centre)
    x = _unit(np.cross([0.0, 1.0, 0.0], z))
    y = np.cross(z, x)
    return make_pose(np.stack([x, y, z], axis=1), centre)


# ---- ray geometry -------------------------------------------------------------------------------
def test_projection_follows_the_disparity_convention():
    """A centre-view point (x, y) at depth Z appears at (x − (t − t_c)·d, y − (s − s_c)·d), d = f·b/Z."""
    lf = small_procedural_lightfield(size=(48, 36), views=(5, 5))
    ys, xs = np.nonzero(lf.centre_mask())
    Z = lf.depth[ys, xs].astype(np.float64)
    X = np.stack([(xs - lf.K[0, 2]) / lf.K[0, 0] * Z, (ys - lf.K[1, 2]) / lf.K[1, 1] * Z, Z], -1)
    pix, z = project_to_views(X, lf.poses.reshape(-1, 4, 4), lf.K)
    d = lf.focal * lf.baseline / Z
    for k, (ds, dt) in enumerate(lf.view_offsets().reshape(-1, 2)):
        np.testing.assert_allclose(pix[k, :, 0], xs - dt * d, atol=1e-9)
        np.testing.assert_allclose(pix[k, :, 1], ys - ds * d, atol=1e-9)
        np.testing.assert_allclose(z[k], Z, atol=1e-12)


def test_bilinear_sampling_matches_opencv_remap(rng):
    images = rng.uniform(size=(3, 20, 24, 3)).astype(np.float32)
    pix = np.stack([rng.uniform(0, 23, (3, 50)), rng.uniform(0, 19, (3, 50))], -1)
    ours = bilinear_sample(images, pix)
    for v in range(3):
        ref = cv2.remap(images[v], pix[v, :, 0].astype(np.float32)[None], pix[v, :, 1].astype(np.float32)[None],
                        cv2.INTER_LINEAR)[0]
        np.testing.assert_allclose(ours[v], ref, atol=2e-3)  # OpenCV interpolates with 5-bit weights


def test_zbuffer_keeps_the_nearest_point_and_covers_the_footprint():
    K = _K()
    near = np.array([[0.0, 0.0, 0.4]])
    far = np.array([[0.0, 0.0, 0.8]])
    pts = np.concatenate([far, near])
    foot = np.array([0.8 / F, 3 * 0.4 / F])  # the near point's disc has a 3 px radius
    zb = point_zbuffers(pts, foot, np.eye(4)[None], K, SIZE, SIZE, radius_scale=1.0)[0]
    c = (SIZE - 1) / 2  # 15.5: the points project between four pixel centres
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    inside = (xx - c) ** 2 + (yy - c) ** 2 <= 9.0
    np.testing.assert_allclose(zb[inside], 0.4)
    assert np.isinf(zb[~inside]).all()


def test_compiled_zbuffer_equals_the_numpy_reference(rng):
    """The numba kernel gives the numpy / torch formulation's z-buffers bit for bit: points behind a
    view, off the image, sub-pixel and capped discs, and projections halfway between pixel centres."""
    from lift_nb.fitting.sh_init import point_zbuffers_numpy

    K = _K()
    n = 600
    pts = np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.2, 1.0, n)])
    # through the first (identity) view these land exactly halfway between pixel centres (c = 15.5): rint's ties
    pts[:20, 2] = 0.5
    pts[:20, :2] = rng.integers(-10, 10, (20, 2)) * 0.5 / F
    foot = rng.uniform(0.0, 0.02, n)
    poses = np.stack([np.eye(4)] + [make_pose(rotvec_to_matrix(rng.normal(0, 0.05, 3)), rng.normal(0, 0.01, 3))
                                    for _ in range(4)])
    for scale, cap in ((1.0, 6), (2.5, 3), (0.1, 6)):
        got = point_zbuffers(pts, foot, poses, K, SIZE, SIZE + 3, radius_scale=scale, max_radius_px=cap)
        want = point_zbuffers_numpy(pts, foot, poses, K, SIZE, SIZE + 3, radius_scale=scale, max_radius_px=cap)
        assert got.shape == want.shape == (5, SIZE + 3, SIZE) and np.isfinite(got).any() and np.isinf(got).any()
        np.testing.assert_array_equal(got, want)


# ---- the fit ----------------------------------------------------------------------------------
def test_known_sh_radiance_is_reproduced_over_the_81_true_directions(rng):
    """Random degree-2 radiance, seen through a 9×9 rig with jittered, rotated cameras: the fitted
    colour along every ray matches the true radiance (the coefficients themselves are not identifiable
    from a ±2.5° cone)."""
    poses = _jittered_rig(rng)
    X = np.array([0.012, -0.008, 0.5], dtype=np.float32).astype(np.float64)  # points are stored as float32
    coeffs = _random_sh(rng, 1)
    centres = poses.reshape(-1, 4, 4)[:, :3, 3]
    true_dirs = _unit(X - centres)
    colours = _radiance(coeffs, true_dirs[None])[0]
    lf = _constant_view_lf(poses, colours)
    res = init_gaussians(lf, points=X[None], config=SHInitConfig(fit_degree=2, ridge_lambda=1e-4))
    np.testing.assert_allclose(res.rays.dirs[0], true_dirs, atol=1e-12)
    assert res.rays.weights.sum() == 81
    np.testing.assert_allclose(res.fitted_colors()[0], colours, atol=2e-3)
    # Directions between the rig's rays (half-step offsets) are predicted too.
    between = _unit(X - (centres + np.array([0.0025, 0.0025, 0.0])))
    np.testing.assert_allclose(predicted_colors(res.coeffs, between[None])[0], _radiance(coeffs, between[None])[0],
                               atol=2e-3)
    # ... although the normal equations are numerically singular without the ridge.
    assert fit_diagnostics(res.rays.dirs, res.rays.weights, 2, 0.0, 0.0)["cond_gram"][0] > 1e10


def test_coefficients_are_recovered_on_a_wide_rig_as_lambda_goes_to_zero(rng):
    """Cameras spread over ±60° around the point (a 'wide rig'), λ → 0: the fit is exact."""
    X = np.array([0.0, 0.0, 0.5])
    S = T = 5
    poses = np.zeros((S, T, 4, 4))
    for s in range(S):
        for t in range(T):
            el, az = np.radians(-50 + 25 * s), np.radians(-60 + 30 * t)
            centre = X - 0.4 * np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
            poses[s, t] = _look_at_pose(centre, X)
    poses = np.linalg.inv(poses[S // 2, T // 2])[None, None] @ poses  # centre camera = identity
    Xc = (np.linalg.inv(_look_at_pose(X - 0.4 * np.array([0, 0, 1.0]), X)) @ np.append(X, 1))[:3]
    coeffs = _random_sh(rng, 1, scale=0.3)
    dirs = _unit(Xc - poses.reshape(-1, 4, 4)[:, :3, 3])
    lf = _constant_view_lf(poses, _radiance(coeffs, dirs[None])[0])
    res = init_gaussians(lf, points=Xc[None], config=SHInitConfig(fit_degree=2, ridge_lambda=1e-12))
    assert res.rays.weights.sum() == 25
    np.testing.assert_allclose(res.coeffs.numpy(), coeffs, atol=1e-6)
    # Well conditioned here; the 9×9 rig's ±2.5° cone is not (see the next test).
    assert fit_diagnostics(res.rays.dirs, res.rays.weights, 2, 0.0, 0.0)["cond_gram"][0] < 1e4


def test_lambertian_colour_goes_into_the_dc_term(rng):
    """Same colour from every ray: the DC-only colour is that colour (the reference code keeps ~1/3)."""
    poses = ideal_rig_poses(9, 9, 0.005)
    rgb = np.array([0.7, 0.25, 0.55])
    lf = _constant_view_lf(poses, np.tile(rgb, (81, 1)))
    X = np.array([[0.03, 0.02, 0.5], [0.0, 0.0, 0.45], [-0.05, 0.04, 0.6]])
    for degree in (1, 2, 3):
        res = init_gaussians(lf, points=X, config=SHInitConfig(fit_degree=degree))
        dc_rgb = 0.5 + C0 * res.coeffs[:, 0].numpy()
        np.testing.assert_allclose(dc_rgb, np.tile(rgb, (3, 1)), atol=1e-3)
        assert np.all(fit_diagnostics(res.rays.dirs, res.rays.weights, degree, 1e-2, 0.0)["dc_share"] > 0.999)
    # The paper's W = diag(e^l) (DC weight e^0 = 1) splits the constant among nearly collinear columns.
    paper = init_gaussians(lf, points=X, config=SHInitConfig(fit_degree=3, ridge_lambda=1e-4, dc_ridge_weight=1.0))
    share = (C0 * paper.coeffs[:, 0].numpy()) / (rgb - 0.5)
    assert np.all(share < 0.5)
    # ... while its full render along the rays is still right: only the DC-only colour suffers.
    np.testing.assert_allclose(paper.fitted_colors(), np.broadcast_to(rgb, (3, 81, 3)), atol=5e-3)


def test_ridge_solve_matches_a_direct_least_squares(rng):
    """fit_sh_coefficients solves (YᵀW_vY + λW)c = YᵀW_v(rgb − 0.5) exactly (independent numpy solve)."""
    n, V, degree, lam = 4, 30, 2, 0.05
    dirs = _unit(rng.normal(size=(n, V, 3)))
    colours = rng.uniform(size=(n, V, 3))
    w = (rng.uniform(size=(n, V)) > 0.3).astype(float)
    ours = fit_sh_coefficients(dirs, colours, w, degree, lam, dc_weight=0.0).numpy()
    from lift_nb.gaussians.sh import sh_basis

    Wd = np.exp(np.concatenate([[0.0]] + [[l] * (2 * l + 1) for l in range(1, degree + 1)]))
    Wd[0] = 0.0
    for i in range(n):
        Y = sh_basis(degree, torch.as_tensor(dirs[i])).numpy()
        # Ridge as an augmented least-squares problem: rows sqrt(w)·Y over rows sqrt(λW).
        A = np.concatenate([np.sqrt(w[i])[:, None] * Y, np.diag(np.sqrt(lam * Wd))])
        b = np.concatenate([np.sqrt(w[i])[:, None] * (colours[i] - 0.5), np.zeros((len(Wd), 3))])
        ref = np.linalg.lstsq(A, b, rcond=None)[0]
        np.testing.assert_allclose(ours[i], ref, atol=1e-8)


# ---- visibility ----------------------------------------------------------------------------------
def test_occluded_views_get_zero_weight():
    """A point at 0.7 m behind a dense patch at 0.4 m: the views whose ray to it crosses the patch
    get weight 0, the views that clearly miss the patch weight 1."""
    poses = ideal_rig_poses(9, 9, 0.005)
    K = _K(f=400.0)  # 1 mm pixel footprint at 0.4 m
    lf = _constant_view_lf(poses, np.full((81, 3), 0.5), K=K)
    target = np.array([0.0, 0.0, 0.7])
    # Patch x ∈ [4, 30] mm at z = 0.4 m, 0.5 mm spacing (finer than the footprint, so no holes).
    gx, gy = np.meshgrid(np.arange(0.004, 0.0301, 0.0005), np.arange(-0.02, 0.0201, 0.0005))
    patch = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 0.4)], -1)
    pts = np.concatenate([target[None], patch])
    res = init_gaussians(lf, points=pts, config=SHInitConfig(max_gaussians=len(pts), depth_outlier_k=0,
                                                             drop_unseen=False))
    w = res.rays.weights[0]
    centres = poses.reshape(-1, 4, 4)[:, :3, 3]
    # Where the ray from each camera centre to the target crosses z = 0.4.
    lam = (0.4 - centres[:, 2]) / (target[2] - centres[:, 2])
    cross_x = centres[:, 0] + lam * (target[0] - centres[:, 0])
    blocked = cross_x > 0.004 + 0.002  # clear of the patch edge by two pixel footprints
    free = cross_x < 0.004 - 0.002
    assert blocked.sum() >= 18 and free.sum() >= 18
    assert np.all(w[blocked] == 0) and np.all(res.rays.occluded[0, blocked])
    assert np.all(w[free] == 1) and not np.any(res.rays.occluded[0, free])


def test_pixels_outside_the_mask_get_zero_weight(rng):
    poses = ideal_rig_poses(9, 9, 0.005)
    X = np.array([0.01, 0.0, 0.5])
    pix, _ = project_to_views(X[None], poses.reshape(-1, 4, 4), _K())
    masks = np.ones((9, 9, SIZE, SIZE), bool)
    off = rng.choice(81, size=20, replace=False)
    off = off[off != 40]
    for k in off:
        x, y = np.rint(pix[k, 0]).astype(int)
        masks.reshape(81, SIZE, SIZE)[k, y - 1 : y + 2, x - 1 : x + 2] = False
    lf = _constant_view_lf(poses, np.full((81, 3), 0.6), masks)
    res = init_gaussians(lf, points=X[None], config=SHInitConfig())
    w = res.rays.weights[0]
    expected = np.ones(81)
    expected[off] = 0
    np.testing.assert_array_equal(w, expected)


def _box_visibility(P, poses, obj_to_cam, size):
    """Exact visibility by a slab test from every camera centre (independent of the package): P is
    hidden when the segment from the centre to P enters the box before reaching P."""
    cam_to_obj = invert_rigid(obj_to_cam)
    h = np.asarray(size) / 2
    vis = np.zeros((len(P), len(poses)), bool)
    P_obj = P @ cam_to_obj[:3, :3].T + cam_to_obj[:3, 3]
    for v, c2w in enumerate(poses):
        o = cam_to_obj[:3, :3] @ c2w[:3, 3] + cam_to_obj[:3, 3]
        d = P_obj - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-h - o) / d, (h - o) / d
        tnear = np.nanmax(np.minimum(t1, t2), axis=-1)
        tfar = np.nanmin(np.maximum(t1, t2), axis=-1)
        enters_before = (tnear <= tfar) & (tnear > 0) & (tnear < 1 - 1e-4)
        vis[:, v] = ~enters_before
    return vis


def test_occlusion_test_agrees_with_exact_ray_casting_on_the_procedural_box():
    """Mask-edge pixels whose centre ray misses the box carry the background's depth; the box hides
    them from some views. Outlier filtering is off so these points stay in the test."""
    scene = ProceduralScene(size=(96, 72), views=(9, 9))
    pose = default_pose()
    lf = scene.render(pose)
    res = init_gaussians(lf, config=SHInitConfig(point_source="depth", depth_outlier_k=0, drop_unseen=False))
    truth = _box_visibility(res.points, lf.poses.reshape(-1, 4, 4), pose, scene.box_size)
    rays = res.rays
    candidates = rays.in_bounds & (rays.mask_value > 0)
    truly_hidden = candidates & ~truth
    false_occlusion = (candidates & truth & rays.occluded).sum() / (candidates & truth).sum()
    missed = (truly_hidden & ~rays.occluded).sum() / truly_hidden.sum()
    assert truly_hidden.sum() > 300  # the scene really has occlusion
    assert false_occlusion < 0.002
    assert missed < 0.15


# ---- the Gaussians (small_lf: tests/fitting/conftest.py) ------------------------------------------
def test_build_gaussians_on_the_procedural_box(small_lf):
    lf = small_lf
    cfg = SHInitConfig(point_source="depth", init_opacity=0.5, fit_degree=2, sh_degree=3)
    res = init_gaussians(lf, config=cfg)
    g = res.gaussians
    assert len(g) == len(res.points) and g.sh.shape[1:] == (16, 3)
    assert torch.all(g.sh[:, 9:] == 0)  # above the fit degree
    np.testing.assert_allclose(g.opacities.numpy(), 0.5, atol=1e-6)
    np.testing.assert_allclose(g.quats.numpy(), np.tile([1.0, 0, 0, 0], (len(g), 1)))
    f = 0.5 * (lf.K[0, 0] + lf.K[1, 1])
    np.testing.assert_allclose(g.scales.numpy(), np.repeat(res.points[:, 2:3] / f * cfg.footprint_scale, 3, 1),
                               rtol=1e-5)
    # Lambertian scene: the DC colour is the colour the centre view shows at the point's pixel.
    dc = (0.5 + C0 * g.sh[:, 0]).numpy()
    assert np.median(np.abs(dc - res.cloud.colors[res.index])) < 0.02


def test_subsampling_cap_and_footprint_rescale(small_lf):
    full = init_gaussians(small_lf, config=SHInitConfig(point_source="depth", drop_unseen=False))
    for rule in ("stratified", "random"):
        cfg = SHInitConfig(point_source="depth", drop_unseen=False, max_gaussians=100, subsample=rule)
        capped = init_gaussians(small_lf, config=cfg)
        n = len(capped.gaussians)
        assert (n == 100) if rule == "random" else (85 <= n <= 100)
        assert np.all(np.diff(capped.index) > 0)
        np.testing.assert_allclose(capped.scales, full.scales[capped.index] * math.sqrt(len(full.cloud) / n),
                                   rtol=1e-9)
        again = init_gaussians(small_lf, config=cfg)
        np.testing.assert_array_equal(again.index, capped.index)  # seeded


def test_stratified_subsampling_covers_the_image_evenly():
    from lift_nb.fitting.points import stratified_indices, subsample_indices

    ys, xs = np.mgrid[0:100, 0:100]
    pixels = np.stack([xs.ravel(), ys.ravel()], -1)
    keep = stratified_indices(pixels, 400, seed=1)
    assert 360 <= len(keep) <= 400
    # One point per 5×5 cell: every 10×10 block holds at least 3 of the kept points.
    def min_block_count(idx):
        blocks = (pixels[idx] // 10) @ np.array([1, 10])
        return np.bincount(blocks, minlength=100).min()
    assert min_block_count(keep) >= 3
    assert min_block_count(keep) > min_block_count(subsample_indices(len(pixels), 400, seed=1))


def test_held_out_views_do_not_enter_the_fit(small_lf):
    res = init_gaussians(small_lf, config=SHInitConfig(point_source="depth"), views=[0, 4, 12, 20, 24])
    assert np.all(res.rays.weights[:, [1, 2, 3, 5, 6]] == 0)
    assert res.rays.weights[:, 12].sum() > 0


def test_bad_input_is_reported(small_lf):
    lf = small_lf
    no_masks = LightField(images=lf.images, K=lf.K, baseline=lf.baseline, poses=lf.poses, depth=lf.depth)
    with pytest.raises(LiftDataError, match="mask"):
        build_gaussians(no_masks, config=SHInitConfig(point_source="depth"))
    no_depth = LightField(images=lf.images, K=lf.K, baseline=lf.baseline, poses=lf.poses, masks=lf.masks)
    with pytest.raises(LiftDataError, match="depth"):
        build_gaussians(no_depth, config=SHInitConfig(point_source="depth"))
    with pytest.raises(LiftDataError, match="in front"):
        build_gaussians(lf, points=np.array([[0.0, 0.0, -1.0]]))
    with pytest.raises(LiftDataError, match=r"\(N, 3\)"):
        build_gaussians(lf, points=np.zeros((4, 2)))
    with pytest.raises(LiftDataError, match="fit_degree"):
        build_gaussians(lf, config=SHInitConfig(fit_degree=3, sh_degree=2))
    with pytest.raises(LiftDataError, match="view indices"):
        build_gaussians(lf, config=SHInitConfig(point_source="depth"), views=[99])
