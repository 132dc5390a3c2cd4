"""The explorer's pure functions against independent computations: refocus (shift-and-add) against a
per-pixel numpy bilinear sampler, EPI-slope disparity against planes of known disparity and a
brute-force line search in the EPI; plus the figures and widgets it builds."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.lightfield import LightField
from lift_nb.lightfield_plots import aperture_views, epi_slope_disparity, refocus, scene_points


def _texture(rng, H, W, blur=1.5):
    from scipy.ndimage import gaussian_filter

    img = np.stack([gaussian_filter(rng.random((H, W)), blur) for _ in range(3)], -1)
    img = (img - img.min()) / (img.max() - img.min())
    return img.astype(np.float32)


def _plane_lightfield(d: float, S=7, T=7, H=64, W=80, seed=0) -> LightField:
    """A fronto-parallel textured plane of disparity d: view (s, t) is the texture shifted by
    (−(t − t_c)·d, −(s − s_c)·d) px (scipy.ndimage.shift, cubic spline), cropped to the middle."""
    from scipy.ndimage import shift

    rng = np.random.default_rng(seed)
    pad = int(np.ceil(abs(d) * max(S, T))) + 4
    tex = _texture(rng, H + 2 * pad, W + 2 * pad)
    sc, tc = S // 2, T // 2
    images = np.zeros((S, T, H, W, 3), np.float32)
    for s in range(S):
        for t in range(T):
            # view(x, y) = tex(x + (t − t_c)·d, y + (s − s_c)·d): a point at x_c appears at x_c − (t − t_c)·d
            sh = shift(tex, (-(s - sc) * d, -(t - tc) * d, 0), order=3, mode="nearest")
            images[s, t] = sh[pad:pad + H, pad:pad + W]
    K = np.array([[100.0, 0, (W - 1) / 2], [0, 100.0, (H - 1) / 2], [0, 0, 1]])
    return LightField(images=np.clip(images, 0, 1), K=K, baseline=0.01)


def _bilinear_reference(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """img sampled at (x, y) with bilinear weights, coordinates clamped to the image (replicate)."""
    H, W = img.shape[:2]
    x = np.clip(x, 0, W - 1)
    y = np.clip(y, 0, H - 1)
    x0 = np.floor(x).astype(int)
    y0 = np.floor(y).astype(int)
    x1 = np.minimum(x0 + 1, W - 1)
    y1 = np.minimum(y0 + 1, H - 1)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    return ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x1]
            + (1 - fx) * fy * img[y1, x0] + fx * fy * img[y1, x1])


def _refocus_reference(images: np.ndarray, d: float, views) -> np.ndarray:
    S, T, H, W = images.shape[:4]
    sc, tc = S // 2, T // 2
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    acc = np.zeros((H, W, images.shape[-1]))
    for s, t in views:
        acc += _bilinear_reference(images[s, t].astype(np.float64), xs - (t - tc) * d, ys - (s - sc) * d)
    return acc / len(views)


@pytest.mark.parametrize("d", [0.0, 1.0, -2.0, 0.37, -1.25])
@pytest.mark.parametrize("aperture", [None, 0.0, 1.0, 2.5])
def test_refocus_matches_a_per_pixel_bilinear_sum(d, aperture, rng):
    images = rng.random((5, 7, 20, 24, 3)).astype(np.float32)
    views = [tuple(v) for v in aperture_views(5, 7, aperture)]
    out = refocus(images, d, aperture)
    ref = _refocus_reference(images, d, views)
    # float32 rounding: at most 5e-8 measured over the parametrised shifts and apertures; 1e-5 = 200x headroom
    assert np.abs(out - ref).max() < 1e-5


def test_aperture_views():
    assert aperture_views(9, 9, 0).tolist() == [[4, 4]]
    assert len(aperture_views(9, 9, 1)) == 5 and len(aperture_views(9, 9, 1.5)) == 9
    assert len(aperture_views(9, 9, None)) == 81 and len(aperture_views(4, 6, 100)) == 24
    assert len(aperture_views(4, 6, 0)) == 1  # even grids: the centre is (S//2, T//2)


def test_refocus_on_a_plane_is_sharp_at_its_disparity():
    lf = _plane_lightfield(1.3)
    centre = lf.centre_view()
    inner = (slice(12, -12), slice(12, -12))
    err = {d: float(np.abs(refocus(lf, d)[inner] - centre[inner]).mean()) for d in (1.3, 0.8, 0.0, 1.8)}
    assert err[1.3] < 0.01
    assert min(err[0.8], err[1.8], err[0.0]) > 4 * err[1.3]
    # a smaller aperture blurs less when out of focus
    assert np.abs(refocus(lf, 0.0, 1.0)[inner] - centre[inner]).mean() < err[0.0]
    np.testing.assert_array_equal(refocus(lf, 0.7, 0), centre)


def _brute_force_slope(lf: LightField, x: int, y: int, candidates: np.ndarray) -> float:
    """The slope d whose line x(t) = x − (t − t_c)·d through (x, y) in the horizontal EPI, and
    y(s) = y − (s − s_c)·d in the vertical one, has the least colour variance (no structure tensor)."""
    sc, tc = lf.centre_index
    best, best_cost = None, np.inf
    t = np.arange(lf.T)
    s = np.arange(lf.S)
    for d in candidates:
        cost = 0.0
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                h = _bilinear_reference(lf.epi_horizontal(y + dy).astype(np.float64), x + dx - (t - tc) * d,
                                        t.astype(np.float64))
                v = _bilinear_reference(np.swapaxes(lf.epi_vertical(x + dx), 0, 1).astype(np.float64),
                                        s.astype(np.float64), y + dy - (s - sc) * d)
                cost += h.var(0).sum() + v.var(0).sum()
        if cost < best_cost:
            best, best_cost = d, cost
    return float(best)


@pytest.mark.parametrize("d", [-1.4, -0.35, 0.0, 0.6, 1.9])
def test_epi_slope_disparity_on_planes(d):
    lf = _plane_lightfield(d, seed=1)
    est = epi_slope_disparity(lf, 40, 32, disparity_range=(-3.0, 3.0))
    brute = _brute_force_slope(lf, 40, 32, np.round(np.arange(-3.0, 3.0001, 0.05), 3))
    assert abs(brute - d) <= 0.05  # the independent search finds the plane
    assert abs(est["disparity"] - d) < 0.02, est  # measured |error| <= 0.0016 over 3 seeds x 5 disparities
    assert abs(est["disparity"] - brute) < 0.08
    assert est["confidence"] > 0.5
    assert abs(est["horizontal"] - d) < 0.1 and abs(est["vertical"] - d) < 0.1


def test_epi_slope_disparity_matches_the_procedural_ground_truth():
    from lift_nb.lightfield_plots import ground_truth_disparity
    from lift_nb.synthetic.procedural import procedural_lightfield

    lf = procedural_lightfield()
    gt = ground_truth_disparity(lf)
    ys, xs = np.nonzero(lf.centre_mask())
    y, x = int(np.median(ys)), int(np.median(xs))
    est = epi_slope_disparity(lf, x, y)
    assert abs(est["disparity"] - gt[y, x]) < 0.1, (est, gt[y, x])
    flat = LightField(images=np.full((5, 5, 32, 32, 3), 0.5, np.float32), K=lf.K, baseline=0.01)
    assert np.isnan(epi_slope_disparity(flat, 16, 16)["disparity"])


def test_scene_points_unproject_the_depth():
    from lift_nb.synthetic.procedural import procedural_lightfield

    lf = procedural_lightfield()
    pts, cols = scene_points(lf, max_points=10**9)
    assert len(pts) == lf.centre_mask().sum() and cols.shape == pts.shape
    ys, xs = np.nonzero(lf.centre_mask())
    uv = pts @ lf.K.T
    np.testing.assert_allclose(uv[:, :2] / uv[:, 2:], np.stack([xs, ys], -1), atol=1e-9)
    np.testing.assert_allclose(pts[:, 2], lf.depth[ys, xs], rtol=1e-6)
    assert len(scene_points(lf, max_points=50)[0]) == 50


def test_figures_and_widgets_build(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from lift_nb import lightfield_plots as lp
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_lightfield

    lf = procedural_lightfield(ProceduralScene(size=(48, 36), views=(5, 5)))
    for fig in (lp.refocus_figure(lf), lp.epi_pick_figure(lf, 20, 18, 0.5, 0.4)):
        fig.savefig(tmp_path / "f.png")
    pytest.importorskip("ipywidgets")
    for w in (lp.subview_widget(lf), lp.epi_widget(lf), lp.refocus_widget(lf)):
        assert w is not None and w.children
    # a slider move redraws the image
    w = lp.subview_widget(lf)
    image = w.children[-1]
    before = image.value
    w.children[0].children[1].value = 0
    assert image.value != before


def test_tracking_viewer_on_a_run(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from lift_nb.harness import track_sequence
    from lift_nb.harness.plots import RunView, tracking_viewer, tracking_viewer_figure
    from lift_nb.synthetic.procedural import ProceduralScene, write_procedural_sequence

    write_procedural_sequence(tmp_path / "seq", n_frames=3, scene=ProceduralScene(size=(48, 36), views=(3, 3)))
    track_sequence(tmp_path / "seq", tmp_path / "run", "icp", {})
    view = RunView(tmp_path / "run")
    assert len(view) == 3 and view.gt.shape == (3, 4, 4) and "ADD_m" in view.errors
    tracking_viewer_figure(view, 1).savefig(tmp_path / "t.png")
    pytest.importorskip("ipywidgets")
    w = tracking_viewer(view)
    image = w.children[-1]
    before = image.value
    w.children[0].children[1].value = 2
    assert image.value != before
