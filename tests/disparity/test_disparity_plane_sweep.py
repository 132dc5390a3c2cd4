"""Plane-sweep dense disparity: planes of known disparity, guided filter and WTA building blocks, HCI cotton."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.disparity import PlaneSweepConfig, dense_disparity, plane_sweep_disparity
from lift_nb.disparity.plane_sweep import GuidedFilter, box_mean, estimate_noise_sigma, winner_take_all
from lift_nb.errors import LiftDataError


@pytest.mark.parametrize("d", [-2.3, 0.37, 1.7])
def test_plane_disparity(make_plane, d):
    r = dense_disparity(make_plane(d))
    err = (r.disparity - d)[6:-6, 6:-6]
    assert abs(np.median(err)) < 0.01
    assert np.percentile(np.abs(err), 95) < 0.03
    assert r.info["disparity_range"][0] < d < r.info["disparity_range"][1]


def test_views_cross_and_no_aggregation_still_work(make_plane):
    lf = make_plane(-0.8)
    for cfg in (PlaneSweepConfig(views="cross", view_stride=1), PlaneSweepConfig(aggregation="none", occlusion="none"),
                PlaneSweepConfig(aggregation="box")):
        r = plane_sweep_disparity(lf, cfg)
        assert abs(np.median(r.disparity[6:-6, 6:-6]) + 0.8) < 0.02


@pytest.mark.parametrize("rows_cols", [(3, 3), (3, 5)])
def test_a_light_field_smaller_than_the_view_stride_still_finds_the_plane(make_plane, rows_cols):
    """At the default stride 2 a 3×3 rig would keep only the centre: the sweep then compares every view
    (a 3×3 capture is a valid light field, not an error). A 3×5 rig keeps views at stride 2 along
    its rows (the centre row's outer views) and must still find the plane."""
    S, T = rows_cols
    r = plane_sweep_disparity(make_plane(0.9, S=S, T=T), PlaneSweepConfig(view_stride=2))
    assert abs(np.median(r.disparity[6:-6, 6:-6]) - 0.9) < 0.02


def test_occluding_square_boundary_with_halves(make_plane_views):
    """A nearer square pasted over a plane: 'halves' keeps the background right next to the square."""
    S = T = 9
    back = make_plane_views(0.2, H=56, W=56, seed=1)
    front = make_plane_views(1.6, H=56, W=56, seed=2)
    views = back.copy()
    # Exact composite: a centre pixel (x, y) of the square [20, 36)² appears shifted by −(t − t_c)·1.6.
    y, x = np.mgrid[0:56, 0:56].astype(np.float64)
    for s in range(S):
        for t in range(T):
            xc, yc = x + (t - 4) * 1.6, y + (s - 4) * 1.6   # centre coordinates seen at (x, y) if on the square
            inside = (xc >= 20) & (xc < 36) & (yc >= 20) & (yc < 36)
            views[s, t][inside] = front[s, t][inside]
    from lift_nb.lightfield import LightField

    lf = LightField(views, np.eye(3), 0.005)
    r = plane_sweep_disparity(lf, PlaneSweepConfig(disparity_range=(-0.5, 2.5)))
    sq = np.zeros((56, 56), bool)
    sq[20:36, 20:36] = True
    ring = np.zeros_like(sq)
    ring[19:37, 19:37] = True
    ring &= ~sq                                   # the background pixels touching the square
    assert np.median(np.abs(r.disparity[sq] - 1.6)) < 0.02
    bg_ok = np.mean(np.abs(r.disparity[ring] - 0.2) < 0.1)
    assert bg_ok > 0.8                            # 0.85 here; averaging all views ("none") gives 0.74


def test_guided_filter_matches_bruteforce(rng):
    H, W, r, eps = 12, 14, 2, 1e-2
    I = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    p = rng.uniform(0, 1, (H, W)).astype(np.float32)
    q = GuidedFilter(I, r, eps)(p)

    def win(a, y, x):  # mirror ('reflect', edge repeated) window, as cv2.BORDER_REFLECT
        idx_y = [min(max(yy, -1 - yy), 2 * H - 1 - yy) for yy in range(y - r, y + r + 1)]
        idx_x = [min(max(xx, -1 - xx), 2 * W - 1 - xx) for xx in range(x - r, x + r + 1)]
        return a[np.ix_(idx_y, idx_x)]

    A = np.zeros((H, W, 3))
    B = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            Iw = win(I, y, x).reshape(-1, 3).astype(np.float64)
            pw = win(p, y, x).ravel().astype(np.float64)
            mu = Iw.mean(0)
            cov = (Iw - mu).T @ (Iw - mu) / len(pw)
            a = np.linalg.solve(cov + eps * np.eye(3), ((Iw - mu) * (pw - pw.mean())[:, None]).mean(0))
            A[y, x], B[y, x] = a, pw.mean() - a @ mu
    expect = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            expect[y, x] = win(A, y, x).reshape(-1, 3).mean(0) @ I[y, x] + win(B, y, x).mean()
    assert np.allclose(q, expect, atol=2e-4)
    assert np.allclose(box_mean(p, 0), p)


def test_winner_take_all_parabola_is_exact_on_quadratic_costs():
    cands = np.linspace(-1, 1, 21)
    true = np.array([[0.133, -0.472], [0.9, -0.05]])
    vol = (cands[None, None, :] - true[..., None]) ** 2 + 0.01
    d, conf = winner_take_all(vol.astype(np.float32), cands, "parabola")
    assert np.allclose(d, true, atol=1e-4)
    assert (conf > 0).all() and (conf <= 1).all()


def test_noise_sigma_estimate(rng):
    clean = np.tile(np.linspace(0, 1, 200, dtype=np.float32), (150, 1))[..., None].repeat(3, -1)
    for sigma in (0.005, 0.02):
        noisy = clean + rng.normal(0, sigma, clean.shape[:2])[..., None].astype(np.float32)
        assert estimate_noise_sigma(noisy) == pytest.approx(sigma, rel=0.15)
    assert estimate_noise_sigma(clean) < 1e-4


def test_bad_config(make_plane):
    with pytest.raises(LiftDataError, match="occlusion"):
        plane_sweep_disparity(make_plane(0.0), PlaneSweepConfig(occlusion="magic"))
    with pytest.raises(LiftDataError, match="disparity_range"):
        plane_sweep_disparity(make_plane(0.0), PlaneSweepConfig(disparity_range=(1.0, float("nan"))))


@pytest.mark.real_data
def test_cotton_dense_badpix(cotton_path):
    from lift_nb.disparity import badpix, mse_x100
    from lift_nb.io import read_hci_scene

    lf = read_hci_scene(cotton_path).crop(128, 128, 256, 256)   # the statue's face and its outline
    gt = lf.meta["gt_disparity"][128:384, 128:384]
    r = dense_disparity(lf, PlaneSweepConfig(disparity_range=(-1.6, 1.5)))
    assert badpix(r.disparity, gt) < 0.05
    assert mse_x100(r.disparity, gt) < 3.0


def test_equiangular_fit_is_exact_on_v_shaped_costs():
    cands = np.linspace(-1, 1, 21)
    true = np.array([[0.133, -0.472], [0.9, -0.07]])
    vol = np.abs(cands[None, None, :] - true[..., None]) + 0.01
    d, _ = winner_take_all(vol.astype(np.float32), cands, "equiangular")
    assert np.allclose(d, true, atol=1e-4)
    d_none, _ = winner_take_all(vol.astype(np.float32), cands, "none")
    assert np.allclose(d_none, np.round(true * 10) / 10, atol=1e-6)


@pytest.mark.parametrize("aggregation", ["guided", "box", "none"])
def test_a_sweep_box_gives_the_whole_images_values_where_it_is_read(make_plane_views, aggregation):
    """The costs of a box are sampled from the whole views, so inside the pixels sweep_box was made
    for the disparity and confidence equal the whole image's (to float32 rounding of the filter's
    running sums); outside the box there is no estimate."""
    from lift_nb.disparity.plane_sweep import sweep_box
    from lift_nb.lightfield import LightField

    rng = np.random.default_rng(3)
    views = make_plane_views(0.7, H=48, W=60, seed=4) + rng.normal(0, 0.01, (9, 9, 48, 60, 3)).astype(np.float32)
    lf = LightField(views, np.eye(3), 0.005)
    cfg = PlaneSweepConfig(disparity_range=(-0.5, 2.0), aggregation=aggregation)
    whole = plane_sweep_disparity(lf, cfg)
    read = np.zeros((48, 60), bool)
    read[15:30, 22:41] = True
    box = sweep_box(read, cfg)
    reach = 0 if aggregation == "none" else 2 * cfg.radius + 1
    assert box == (22 - reach, 15 - reach, 19 + 2 * reach, 15 + 2 * reach)
    part = plane_sweep_disparity(lf, cfg, box)
    np.testing.assert_allclose(part.disparity[read], whole.disparity[read], rtol=0, atol=1e-5)
    np.testing.assert_allclose(part.confidence[read], whole.confidence[read], rtol=0, atol=1e-5)
    x0, y0, w, h = box
    outside = np.ones((48, 60), bool)
    outside[y0:y0 + h, x0:x0 + w] = False
    assert np.isnan(part.disparity[outside]).all() and (part.confidence[outside] == 0).all()
    # a box that is too small to hold the filter's reach does differ near its edges (the test can fail)
    if aggregation != "none":
        tight = plane_sweep_disparity(lf, cfg, (22, 15, 19, 15))
        assert np.abs(tight.disparity[read] - whole.disparity[read]).max() > 1e-4


def test_a_sweep_box_outside_the_views_is_refused(make_plane):
    lf = make_plane(0.3)
    with pytest.raises(LiftDataError, match="does not fit"):
        plane_sweep_disparity(lf, PlaneSweepConfig(disparity_range=(0.0, 1.0)), (lf.W - 4, 0, 10, 10))
