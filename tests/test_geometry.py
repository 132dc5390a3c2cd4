"""The shared geometry pieces: unprojection, the object-size helper, the one PointCloud type."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.geometry import bounding_box_diagonal, unproject
from lift_nb.pointcloud import PointCloud

K_SKEW = np.array([[520.0, 1.5, 319.2], [0, 515.0, 241.7], [0, 0, 1]])


def _project(X, K):
    """Independent pinhole projection (x, y) = (K X)[:2] / (K X)[2]."""
    uvw = X @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def test_unproject_inverts_projection(rng):
    X = np.column_stack([rng.uniform(-0.3, 0.3, (500, 2)), rng.uniform(0.2, 3.0, 500)])
    for K in (K_SKEW, np.array([[120.0, 0, 47.5], [0, 110.0, 35.5], [0, 0, 1]])):
        P = unproject(_project(X, K), X[:, 2], K)
        assert P.dtype == np.float64 and P.shape == X.shape
        np.testing.assert_allclose(P, X, rtol=0, atol=1e-12)
        assert np.array_equal(P[:, 2], X[:, 2])  # z is the depth exactly


def test_unproject_pixel_centre_convention_and_shapes():
    K = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])  # principal point at the image centre
    # The principal point is on the optical axis; integer pixel (x, y) is that pixel's centre.
    np.testing.assert_array_equal(unproject([[31.5, 23.5]], [2.0], K), [[0.0, 0.0, 2.0]])
    np.testing.assert_allclose(unproject([[32, 23]], [1.0], K), [[0.005, -0.005, 1.0]], atol=1e-15)
    # (..., 2) pixels with a scalar depth: the unit-z rays.
    v, u = np.mgrid[0:4, 0:5].astype(np.float64)
    rays = unproject(np.stack([u, v], -1), 1.0, K)
    assert rays.shape == (4, 5, 3) and np.all(rays[..., 2] == 1.0)
    np.testing.assert_array_equal(rays[..., 0], (u - K[0, 2]) / K[0, 0])  # bit-for-bit the hand-written rays


def test_unproject_refuses_bad_input():
    with pytest.raises(LiftDataError, match="pinhole"):
        unproject(np.zeros((3, 2)), np.ones(3), np.ones((3, 3)))
    with pytest.raises(LiftDataError, match="pinhole"):
        unproject(np.zeros((3, 2)), np.ones(3), np.eye(4))
    with pytest.raises(LiftDataError, match=r"\(\.\.\., 2\)"):
        unproject(np.zeros((3, 3)), np.ones(3), K_SKEW)
    with pytest.raises(LiftDataError, match="does not fit"):
        unproject(np.zeros((3, 2)), np.ones(4), K_SKEW)


def test_bounding_box_diagonal_of_a_known_box(rng):
    a, b, c = 0.1, 0.2, 0.2  # diagonal 0.3
    corners = np.array([[x, y, z] for x in (0, a) for y in (0, b) for z in (0, c)]) + [0.05, -0.1, 0.5]
    inside = corners.min(0) + rng.uniform(0, 1, (200, 3)) * [a, b, c]
    P = np.concatenate([inside, corners])
    assert bounding_box_diagonal(P) == pytest.approx(0.3, abs=1e-12)
    assert bounding_box_diagonal(torch.from_numpy(P).requires_grad_()) == pytest.approx(0.3, abs=1e-12)
    # Trimmed: a regular grid's 5-95 % box is 90 % of each edge, and a stray point does not move it.
    g = np.stack(np.meshgrid(*(np.linspace(0, e, 101) for e in (a, b, c)), indexing="ij"), -1).reshape(-1, 3)
    g = np.concatenate([g, [[5.0, 5.0, 5.0]]])
    assert bounding_box_diagonal(g) > 8.0
    assert bounding_box_diagonal(g, trim_percent=5) == pytest.approx(0.9 * 0.3, rel=1e-3)


def test_the_object_size_helpers_share_the_box(rng):
    from lift_nb.fitting.train import object_diagonal as gaussian_diagonal
    from lift_nb.peers.common import object_size
    from lift_nb.register.coarse import object_diagonal

    P = (rng.normal(size=(3000, 3)) * [0.05, 0.03, 0.02] + [0, 0, 0.5]).astype(np.float32)
    t = torch.from_numpy(P)
    assert object_diagonal(P) == bounding_box_diagonal(P) == float(np.linalg.norm(P.max(0) - P.min(0)))
    assert gaussian_diagonal(t) == bounding_box_diagonal(t) == float((t.amax(0) - t.amin(0)).norm())
    lo, hi = np.percentile(P.astype(np.float64), [5, 95], axis=0)
    assert object_size(P.astype(np.float64)) == float(np.linalg.norm(hi - lo))
    assert object_size(P[:5]) == 0.1  # the peers' policy for too few points
    for bad in (np.zeros((0, 3)), np.zeros((4, 2))):
        with pytest.raises(LiftDataError):
            bounding_box_diagonal(bad)


def test_point_cloud_validation(rng):
    P = rng.uniform(0, 1, (10, 3))
    c = PointCloud(P)
    assert c.points.dtype == np.float32 and np.all(c.colors == 0.5) and c.pixels is None and c.source == "given"
    assert np.array_equal(c.depth, c.points[:, 2]) and len(c) == 10
    for kw in ({"points": P[:, :2]}, {"points": P[0]}, {"colors": np.zeros((10, 4))},
               {"pixels": np.zeros((9, 2))}, {"disparity": np.zeros((10, 1))}):
        with pytest.raises(LiftDataError, match="shape"):
            PointCloud(**{"points": P, **kw})
    bad = P.copy()
    bad[3, 1] = np.nan
    with pytest.raises(LiftDataError, match="NaN"):
        PointCloud(bad)
    full = PointCloud(P, P, rng.integers(0, 50, (10, 2)), "depth", np.arange(10.0))
    sub = full.subset(np.arange(10) % 3 == 0)
    assert len(sub) == 4 and sub.source == "depth" and np.array_equal(sub.disparity, [0, 3, 6, 9])


def test_old_import_paths_name_the_same_type():
    from lift_nb.fitting import PointCloud as a
    from lift_nb.fitting.points import PointCloud as b
    from lift_nb.disparity import unproject as d

    assert a is b is PointCloud and d is unproject


@pytest.fixture(scope="module")
def procedural():
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_lightfield

    return procedural_lightfield(ProceduralScene())


def test_disparity_result_holds_the_cloud_it_reports(procedural):
    from lift_nb.disparity import PointCloudConfig, disparity_to_depth, object_point_cloud
    from lift_nb.disparity.prior import disparity_offset
    from lift_nb.fitting.points import as_point_cloud, depth_point_cloud

    lf = procedural
    r = object_point_cloud(lf, config=PointCloudConfig(prior="sensor"))
    assert isinstance(r.cloud, PointCloud) and r.cloud.source == "disparity" and len(r) == len(r.cloud) > 100
    for name in ("points", "colors", "pixels", "disparity", "depth"):
        assert getattr(r, name) is getattr(r.cloud, name) or np.array_equal(getattr(r, name), getattr(r.cloud, name))
    assert r.cloud.disparity.shape == (len(r),) and r.cloud.disparity.dtype == np.float32
    # depth = points[:, 2] is the depth of the reported disparity, and the points re-project to their pixels.
    Z = disparity_to_depth(r.disparity, lf.focal, lf.baseline, disparity_offset(lf)).astype(np.float32)
    np.testing.assert_array_equal(r.depth, Z)
    np.testing.assert_allclose(_project(r.points.astype(np.float64), lf.K), r.pixels, atol=1e-3)
    assert as_point_cloud(r) is r.cloud
    # The depth route unprojects with the same function: exact depth gives the same pixels' points.
    d = depth_point_cloud(lf)
    np.testing.assert_array_equal(d.points, unproject(d.pixels, lf.depth[d.pixels[:, 1], d.pixels[:, 0]], lf.K)
                                  .astype(np.float32))


def test_nearest_rigid_is_the_polar_factor_and_keeps_rigid_transforms():
    from scipy.linalg import sqrtm

    from lift_nb.geometry import nearest_rigid, rigid_error, rotvec_to_matrix

    rng = np.random.default_rng(3)
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(np.array([0.3, -0.2, 0.9]))
    T[:3, 3] = [0.1, -0.05, 0.6]
    np.testing.assert_allclose(nearest_rigid(T), T, atol=1e-14)  # rigid in, the same out
    M = T.copy()
    M[:3, :3] += 1e-4 * rng.standard_normal((3, 3))  # what a long float32 chain leaves
    out = nearest_rigid(M)
    assert rigid_error(M) > 1e-5 and rigid_error(out) < 1e-14
    A = M[:3, :3]
    polar = A @ np.linalg.inv(np.real(sqrtm(A.T @ A)))  # independent: A (AᵀA)^(-1/2)
    np.testing.assert_allclose(out[:3, :3], polar, atol=1e-12)
    np.testing.assert_array_equal(out[:3, 3], M[:3, 3])
    stack = nearest_rigid(np.stack([M, T]))
    assert stack.shape == (2, 4, 4) and rigid_error(stack) < 1e-14
    reflect = T.copy()
    reflect[:3, 2] *= -1  # det −1: the nearest rotation, not the reflection
    assert np.linalg.det(nearest_rigid(reflect)[:3, :3]) > 0
