"""Orbit cameras and mesh ray casting for the reference-model figure."""

import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import Gaussians
from lift_nb.geometry import make_pose, rotvec_to_matrix
from lift_nb.render.mesh_view import orbit_poses, render_mesh
from lift_nb.fitting.analysis import reference_model_renders

K = np.array([[120.0, 0, 47.5], [0, 120.0, 35.5], [0, 0, 1]])
W, H = 96, 72


def _cube(half=0.04):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box(2 * half, 2 * half, 2 * half)
    m.translate((-half, -half, -half))
    return np.asarray(m.vertices), np.asarray(m.triangles)


def _sphere(radius=0.05, resolution=40):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_sphere(radius, resolution)
    return np.asarray(m.vertices), np.asarray(m.triangles)


def test_orbit_poses_fix_the_centre_and_keep_the_distance():
    c = np.array([0.02, -0.01, 0.5])
    P = orbit_poses(c, [-30, 0, 15, 90])
    assert P.shape == (4, 4, 4)
    np.testing.assert_allclose(P[1], np.eye(4), atol=1e-12)
    for T in P:
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(T[:3, :3] @ c + T[:3, 3], c, atol=1e-12)  # the centre stays put
        np.testing.assert_allclose(np.linalg.norm(T[:3, 3] - c), np.linalg.norm(c), atol=1e-12)
    # the camera turned by +90° about y: its optical axis is the original one turned the same way
    np.testing.assert_allclose(P[3, :3, 2], rotvec_to_matrix([0, np.pi / 2, 0]) @ [0, 0, 1], atol=1e-12)


def test_orbit_poses_bad_input():
    with pytest.raises(LiftDataError):
        orbit_poses([0, 0], [0])
    with pytest.raises(LiftDataError):
        orbit_poses([0, 0, 1], [0], axis=(0, 0, 0))


def test_render_mesh_depth_and_silhouette_match_the_pinhole_model():
    V, F = _cube(0.04)
    z = 0.5
    out = render_mesh(V, F, K, W, H, np.eye(4), obj_to_cam=make_pose(t=[0, 0, z]))
    assert out["rgb"].shape == (1, H, W, 3) and out["depth"].shape == (1, H, W)
    # the front face is at z − half, seen head-on
    assert out["depth"][0, 35, 47] == pytest.approx(z - 0.04, abs=1e-5)
    # silhouette of the front face: side f·0.08/0.46 px, the back edges hide behind it
    half_px = K[0, 0] * 0.04 / (z - 0.04)
    cols = np.sum(np.abs(np.arange(W) - K[0, 2]) < half_px)
    rows = np.sum(np.abs(np.arange(H) - K[1, 2]) < half_px)
    assert out["mask"][0].sum() == cols * rows
    assert out["rgb"][0][~out["mask"][0]].max() == 0


def test_render_mesh_colours_and_a_moved_camera():
    V, F = _cube(0.04)
    colors = np.tile([[0.2, 0.6, 1.0]], (len(V), 1))
    T = make_pose(t=[0.0, 0.0, 0.5])
    a = render_mesh(V, F, K, W, H, np.eye(4), vertex_colors=colors, obj_to_cam=T)
    rgb = a["rgb"][0][a["mask"][0]]
    np.testing.assert_allclose(rgb / rgb[:, 2:3], np.tile([0.2, 0.6, 1.0], (len(rgb), 1)), atol=1e-5)  # hue kept
    # moving the camera by +x is the same image as moving the object by −x
    b = render_mesh(V, F, K, W, H, make_pose(t=[0.03, 0, 0]), obj_to_cam=T)
    c = render_mesh(V, F, K, W, H, np.eye(4), obj_to_cam=make_pose(t=[-0.03, 0.0, 0.5]))
    np.testing.assert_allclose(b["depth"], c["depth"], atol=1e-5)


def test_render_mesh_bad_input():
    V, F = _cube()
    with pytest.raises(LiftDataError):
        render_mesh(V[:, :2], F, K, W, H, np.eye(4))
    with pytest.raises(LiftDataError):
        render_mesh(V, F, K, W, H, np.eye(4), vertex_colors=np.ones((3, 3)))
    with pytest.raises(LiftDataError):
        render_mesh(V, F, K, W, H, np.full((4, 4), np.nan))


def _sphere_points(centre, radius, n, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * radius + centre


def _sphere_gaussians(centre, radius=0.05, n=6000, seed=0):
    return Gaussians.from_points(torch.tensor(_sphere_points(centre, radius, n, seed), dtype=torch.float32),
                                 scale=0.003, opacity=0.9)


def _snowman():
    """A big and a small sphere side by side (object frame): no view of it looks like another."""
    import open3d as o3d

    big = o3d.geometry.TriangleMesh.create_sphere(0.04, 30)
    small = o3d.geometry.TriangleMesh.create_sphere(0.02, 20).translate((0.06, 0.0, 0.0))
    m = big + small
    return np.asarray(m.vertices), np.asarray(m.triangles)


def test_reference_model_renders_align_gaussians_and_mesh_in_every_orbit_view():
    V, F = _snowman()
    T = make_pose(rotvec_to_matrix([0.3, -0.2, 0.1]), [0.02, 0.01, 0.45])  # off-axis, rotated object
    surface = np.vstack([_sphere_points([0, 0, 0], 0.04, 5000), _sphere_points([0.06, 0, 0], 0.02, 1500, 1)])
    g = Gaussians.from_points(torch.tensor(surface @ T[:3, :3].T + T[:3, 3], dtype=torch.float32), scale=0.003,
                              opacity=0.9)
    r = reference_model_renders(g, V, F, T, K, W, H, angles_deg=(-40, 0, 40), backend="cpu")
    assert r["gaussians"].shape == (3, H, W, 3) and r["mesh"].shape == (3, H, W, 3)
    for k in range(3):  # same place in every view (splats overhang the silhouette by ~2 px: compare centroids)
        covered = np.argwhere(r["alpha"][k] > 0.5).mean(0)
        np.testing.assert_allclose(covered, np.argwhere(r["mesh_mask"][k]).mean(0), atol=0.7)
    assert np.all(r["coverage"] > 0.95)
    # the views really differ (the small sphere swings round the big one), so a wrong orbit would show
    m0, m2 = r["mesh_mask"][0], r["mesh_mask"][2]
    assert (m0 & m2).sum() / (m0 | m2).sum() < 0.9
    # Gaussians of the wrong place are caught: shifted by one big radius, the coverage drops
    off = Gaussians.from_points(g.means + torch.tensor([0.04, 0.0, 0.0]), scale=0.003, opacity=0.9)
    r_off = reference_model_renders(off, V, F, T, K, W, H, angles_deg=(0,), backend="cpu")
    assert r_off["coverage"][0] < 0.7


def test_reference_model_figure_draws():
    import matplotlib

    matplotlib.use("Agg")
    from lift_nb.fitting.plots import reference_model_figure

    V, F = _sphere(0.05)
    T = make_pose(t=[0, 0, 0.45])
    r = reference_model_renders(_sphere_gaussians(T[:3, 3]), V, F, T, K, W, H, angles_deg=(-20, 20), backend="cpu")
    fig = reference_model_figure(r, title="sphere")
    assert len(fig.axes) == 4
