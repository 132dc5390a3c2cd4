"""The registration figures (lift_nb.register.plots, notebook 05) draw what they are given: counts,
positions and colours of their artists are checked against independent computations."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import LineCollection, PathCollection  # noqa: E402

from lift_nb.register import plots  # noqa: E402
from lift_nb.errors import LiftDataError  # noqa: E402
from lift_nb.geometry import make_pose, rotvec_to_matrix  # noqa: E402

K = np.array([[100.0, 0.0, 40.0], [0.0, 100.0, 30.0], [0.0, 0.0, 1.0]])


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _cloud(n, seed=0):
    r = np.random.default_rng(seed)
    return np.column_stack([r.uniform(-0.05, 0.05, n), r.uniform(-0.04, 0.04, n), r.uniform(0.45, 0.55, n)])


def _pixels(P):
    return np.column_stack([K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2], K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]])


def _scatters(ax):
    return [c for c in ax.collections if isinstance(c, PathCollection)]


def _lines(ax):
    return [c for c in ax.collections if isinstance(c, LineCollection)]


def test_downsample_figure_draws_every_point_and_normal_where_the_camera_sees_it():
    full, down = [_cloud(50, 0), _cloud(60, 1)], [_cloud(7, 2), _cloud(9, 3)]
    normals = [np.tile([0.0, 0.0, -1.0], (7, 1)), np.tile([1.0, 0.0, 0.0], (9, 1))]
    fig = plots.downsample_figure(full, down, normals, K=K, names=["a", "b"], normal_length=0.01)
    axes = fig.axes
    assert len(axes) == 2 and [ax.get_title() for ax in axes] == ["a", "b"]
    for ax, F, D, N in zip(axes, full, down, normals):
        grey, coloured = _scatters(ax)
        np.testing.assert_allclose(grey.get_offsets(), _pixels(F))
        np.testing.assert_allclose(coloured.get_offsets(), _pixels(D))
        (segments,) = _lines(ax)
        segs = np.asarray(segments.get_segments())
        assert segs.shape == (len(D), 2, 2)
        np.testing.assert_allclose(segs[:, 1], _pixels(D + 0.01 * N))
        assert ax.yaxis_inverted()  # image y points down
    # Without K: camera x/y in millimetres, and no normals drawn.
    fig = plots.downsample_figure(full[:1], down[:1])
    assert not _lines(fig.axes[0])
    np.testing.assert_allclose(_scatters(fig.axes[0])[1].get_offsets(), 1000 * down[0][:, :2])


def test_fpfh_matches_figure_counts_mutual_matches_and_judges_them_by_the_true_motion():
    rng = np.random.default_rng(0)
    n = 30
    src = _cloud(n, 4)
    rel = make_pose(rotvec_to_matrix([0.0, 0.05, 0.0]), [0.004, 0.0, 0.001])
    perm = rng.permutation(n)
    tgt = (src @ rel[:3, :3].T + rel[:3, 3])[perm]  # target point j is source point perm[j], moved
    f_src = rng.normal(size=(n, 33))
    f_tgt = f_src[perm] + 1e-3 * rng.normal(size=(n, 33))
    # Break 4 matches: swap the descriptors of two target pairs, so those links join wrong points.
    f_tgt[[0, 1, 2, 3]] = f_tgt[[1, 0, 3, 2]]
    fig = plots.fpfh_matches_figure(src, tgt, f_src, f_tgt, K=K, true_transform=rel, inlier_distance=1e-4)
    ax = fig.axes[0]
    (lines,) = _lines(ax)
    segs = np.asarray(lines.get_segments())
    assert len(segs) == n
    colours = lines.get_colors()
    green = colours[:, 1] > colours[:, 0]
    assert green.sum() == n - 4
    assert f"{n} mutual nearest-neighbour FPFH matches: {n - 4} correct" in ax.get_title()
    # Line starts sit on the projected source points.
    s2 = _pixels(src)
    assert all(np.min(np.linalg.norm(s2 - p, axis=1)) < 1e-9 for p in segs[:, 0])

    # Two source descriptors next to one target descriptor: plain nearest neighbours keep both, the
    # mutual filter keeps one.
    f_src2 = np.vstack([f_src, f_src[perm[5]] + 1e-4])
    src2 = np.vstack([src, src[perm[5]] + 0.001])
    plain = plots.fpfh_matches_figure(src2, tgt, f_src2, f_tgt, mutual=False)
    mutual = plots.fpfh_matches_figure(src2, tgt, f_src2, f_tgt, mutual=True)
    assert len(_lines(plain.axes[0])[0].get_segments()) == n + 1
    assert len(_lines(mutual.axes[0])[0].get_segments()) == n
    # A subset is drawn when there are too many matches; the title still counts all of them.
    few = plots.fpfh_matches_figure(src, tgt, f_src, f_tgt, max_lines=10)
    assert len(_lines(few.axes[0])[0].get_segments()) == 10 and f"{n} mutual" in few.axes[0].get_title()


def test_fpfh_matches_figure_rejects_bad_input():
    src, tgt = _cloud(5), _cloud(6)
    with pytest.raises(LiftDataError, match="features"):
        plots.fpfh_matches_figure(src, tgt, np.zeros((4, 33)), np.zeros((6, 33)))
    with pytest.raises(LiftDataError, match="inlier_distance"):
        plots.fpfh_matches_figure(src, tgt, np.zeros((5, 33)), np.zeros((6, 33)), true_transform=np.eye(4))
    with pytest.raises(LiftDataError, match=r"\(N, 3\)"):
        plots.fpfh_matches_figure(src[:, :2], tgt, np.zeros((5, 33)), np.zeros((6, 33)))


def test_registration_overlay_moves_the_source_by_each_stage():
    src, tgt = _cloud(40, 5), _cloud(45, 6)
    T = make_pose(rotvec_to_matrix([0.02, -0.03, 0.01]), [0.01, -0.005, 0.02])
    fig = plots.registration_overlay_figure(src, tgt, {"start": np.eye(4), "moved": T}, K=K)
    assert len(fig.axes) == 4
    top_start, top_moved, top_view_start, top_view_moved = fig.axes
    assert top_start.get_title() == "start" and top_moved.get_title() == "moved"
    moved = src @ T[:3, :3].T + T[:3, 3]
    target_img, source_img = _scatters(top_moved)
    np.testing.assert_allclose(target_img.get_offsets(), _pixels(tgt))
    np.testing.assert_allclose(source_img.get_offsets(), _pixels(moved))
    np.testing.assert_allclose(_scatters(top_start)[1].get_offsets(), _pixels(src))
    # Bottom row: top view, camera x against depth, millimetres.
    np.testing.assert_allclose(_scatters(top_view_moved)[1].get_offsets(), 1000 * moved[:, [0, 2]])
    # Subsampling keeps the requested number of points.
    fig = plots.registration_overlay_figure(src, tgt, {"start": np.eye(4)}, max_points=10)
    assert [len(c.get_offsets()) for c in _scatters(fig.axes[0])] == [10, 10]
    with pytest.raises(LiftDataError, match="empty"):
        plots.registration_overlay_figure(src, tgt, {})
