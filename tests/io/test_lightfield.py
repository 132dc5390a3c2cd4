import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.lightfield import LightField, ideal_rig_poses
from lift_nb.synthetic.procedural import ProceduralScene, procedural_lightfield


def _lf(S=3, T=5, H=8, W=10, rng=None):
    rng = rng or np.random.default_rng(0)
    K = np.array([[50.0, 0, 4.5], [0, 50.0, 3.5], [0, 0, 1]])
    return LightField(rng.random((S, T, H, W, 3), dtype=np.float32), K, 0.005)


def test_indices_and_offsets():
    lf = _lf()
    assert lf.centre_index == (1, 2)
    assert lf.flat_index(2, 3) == 13
    assert np.array_equal(lf.flat_images()[13], lf.subview(2, 3))
    off = lf.view_offsets()
    assert off.shape == (3, 5, 2) and tuple(off[0, 0]) == (-1, -2) and tuple(off[1, 2]) == (0, 0)


def test_ideal_rig_poses_put_views_right_and_down():
    P = ideal_rig_poses(3, 3, 0.005)
    assert np.allclose(P[1, 1], np.eye(4))
    assert np.allclose(P[1, 2, :3, 3], [0.005, 0, 0])  # larger t -> camera further right (+x)
    assert np.allclose(P[2, 1, :3, 3], [0, 0.005, 0])  # larger s -> camera further down (+y)


def test_epis_are_slices_of_the_array():
    lf = _lf()
    assert np.array_equal(lf.epi_horizontal(3)[:, 4], lf.images[1, :, 3, 4])
    assert np.array_equal(lf.epi_vertical(6, t=0)[:, 2], lf.images[:, 0, 2, 6])


def test_crop_moves_principal_point_and_keeps_projection():
    lf = _lf()
    c = lf.crop(2, 1, 6, 5)
    assert c.images.shape == (3, 5, 5, 6, 3)
    assert np.array_equal(c.images, lf.images[:, :, 1:6, 2:8])
    X = np.array([0.01, -0.02, 0.4])
    u = lf.K @ X / X[2]
    uc = c.K @ X / X[2]
    assert np.allclose(uc[:2], u[:2] - [2, 1])
    with pytest.raises(LiftDataError):
        lf.crop(5, 0, 10, 2)


def test_a_crop_without_copy_shares_the_views_and_equals_the_copy():
    lf = _lf()
    lf.masks = np.random.default_rng(1).random(lf.images.shape[:4]) > 0.5
    lf.depth = np.random.default_rng(2).random(lf.images.shape[2:4]).astype(np.float32)
    kept, shared = lf.crop(2, 1, 6, 5), lf.crop(2, 1, 6, 5, copy=False)
    for a, b in ((kept.images, shared.images), (kept.masks, shared.masks), (kept.depth, shared.depth)):
        assert np.array_equal(a, b)
    assert np.array_equal(kept.K, shared.K)
    assert np.shares_memory(shared.images, lf.images) and not np.shares_memory(kept.images, lf.images)
    assert not np.shares_memory(kept.depth, lf.depth)


def test_resize_keeps_pixel_centre_geometry():
    lf = procedural_lightfield(ProceduralScene(size=(96, 72), views=(3, 3)))
    small = lf.resize(48, 36)
    # A 3D point projects, in the half-size image, to the half-size pixel-centre coordinate.
    X = np.array([0.02, 0.01, 0.5])
    u = lf.K @ X / X[2]
    us = small.K @ X / X[2]
    assert np.allclose(us[:2], (u[:2] + 0.5) / 2 - 0.5)
    # Area averaging: the mean colour is preserved.
    assert abs(small.images.mean() - lf.images.mean()) < 2e-3
    assert small.masks.shape == (3, 3, 36, 48) and small.depth.shape == (36, 48)


def test_bad_shapes_are_refused():
    K = np.eye(3)
    with pytest.raises(LiftDataError, match="S, T, H, W, 3"):
        LightField(np.zeros((3, 3, 4, 4)), K, 0.005)
    with pytest.raises(LiftDataError, match="masks"):
        LightField(np.zeros((3, 3, 4, 4, 3)), K, 0.005, masks=np.zeros((3, 3, 4, 5)))


def test_disparity_depth_round_trip():
    lf = _lf()
    Z = np.array([0.3, 0.5, 0.0])
    d = lf.depth_to_disparity(Z)
    assert np.allclose(d[:2], 50.0 * 0.005 / Z[:2]) and d[2] == 0
    assert np.allclose(lf.disparity_to_depth(d)[:2], Z[:2])


def test_procedural_disparity_convention_matches_the_rendered_views():
    """A pixel of the centre view reappears at x − (t − t_c)·d in view (s, t), d = f·b/Z."""
    lf = procedural_lightfield(ProceduralScene(size=(96, 72), views=(5, 5), supersample=1))
    d = lf.depth_to_disparity(lf.depth)
    c = lf.centre_view()
    ys, xs = np.nonzero(lf.centre_mask())
    errs_right, errs_wrong = [], []
    for (s, t) in [(2, 4), (0, 2), (4, 0)]:
        ds, dt = s - 2, t - 2
        for sign, errs in ((1, errs_right), (-1, errs_wrong)):
            xx = np.rint(xs - sign * dt * d[ys, xs]).astype(int)
            yy = np.rint(ys - sign * ds * d[ys, xs]).astype(int)
            ok = (xx >= 0) & (xx < lf.W) & (yy >= 0) & (yy < lf.H)
            errs.append(np.abs(lf.images[s, t, yy[ok], xx[ok]] - c[ys[ok], xs[ok]]).mean())
    assert np.mean(errs_right) < 0.5 * np.mean(errs_wrong)
