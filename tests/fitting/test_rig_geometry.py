"""The Gaussian renderer, the SH initialisation and the view split on a 5×5 and a 7×9 rig (row spacing ≠
column spacing), against the pinhole model computed here: view (s, t) has its centre at
((t − T//2)·b_x, (s − S//2)·b_y, 0) in the centre camera frame and the centre camera's orientation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lift_nb.fitting.config import SHInitConfig
from lift_nb.fitting.sh_init import init_gaussians, observe_rays
from lift_nb.fitting.views import heldout_views
from lift_nb.gaussians.container import Gaussians
from lift_nb.gaussians.sh import num_sh_bases
from lift_nb.io import LiftSequence, write_lift_sequence
from lift_nb.render.api import render
from lift_nb.synthetic.procedural import ProceduralScene, default_pose
from lift_nb.testing import pinhole, rig_poses

RIGS = [(5, 5, 0.006, 0.004), (7, 9, 0.005, 0.008)]


def centres(S, T, bx, by):
    """(S·T, 3) view centres, row-major."""
    return np.array([[(t - T // 2) * bx, (s - S // 2) * by, 0.0] for s in range(S) for t in range(T)])


def pinhole_pixels(K, X, c):
    """(V, 2) pixel of point X (3,) in views with centres c (V, 3) and the centre camera's orientation."""
    P = X[None] - c
    return np.stack([K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2], K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]], 1)


def test_testing_rig_poses_follow_the_convention():
    for S, T, bx, by in RIGS + [(4, 6, 0.005, 0.007)]:
        P = rig_poses(S, T, bx, dtype=torch.float64, y_spacing=by).numpy()
        assert np.allclose(P[:, :3, 3], centres(S, T, bx, by)) and np.allclose(P[:, :3, :3], np.eye(3))
        assert np.allclose(P[(S // 2) * T + T // 2], np.eye(4))


@pytest.mark.parametrize("backend", ["torch", "cpu"])
@pytest.mark.parametrize("S,T,bx,by", RIGS)
def test_renderer_draws_a_point_where_the_pinhole_model_puts_it(S, T, bx, by, backend):
    """A small, opaque Gaussian at a known 3-D point: in every view its alpha-weighted image centroid
    is the point's pinhole projection (within 0.02 px)."""
    W, H, f = 64, 48, 90.0
    K = pinhole(f, W, H, dtype=torch.float64)
    X = np.array([0.011, -0.007, 0.45])
    g = Gaussians(means=torch.tensor(X[None]), quats=torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64),
                  log_scales=torch.full((1, 3), np.log(0.002), dtype=torch.float64),
                  opacity_logits=torch.tensor([2.0], dtype=torch.float64),
                  sh=torch.zeros(1, num_sh_bases(0), 3, dtype=torch.float64))
    cams = rig_poses(S, T, bx, dtype=torch.float64, y_spacing=by)
    out = render(g, cams, K, W, H, backend=backend)
    alpha = out.alpha.detach().numpy()  # (V, H, W)
    ys, xs = np.mgrid[0:H, 0:W]
    cx = (alpha * xs).sum((1, 2)) / alpha.sum((1, 2))
    cy = (alpha * ys).sum((1, 2)) / alpha.sum((1, 2))
    want = pinhole_pixels(K.numpy(), X, centres(S, T, bx, by))
    assert np.abs(cx - want[:, 0]).max() < 0.02 and np.abs(cy - want[:, 1]).max() < 0.02
    assert np.allclose(out.means2d.detach().numpy()[:, 0], want, atol=1e-9)
    # The row spacing matters: a square rig would put the outer rows ≥ 0.8 px (40× the tolerance) elsewhere.
    assert np.abs(want - pinhole_pixels(K.numpy(), X, centres(S, T, bx, bx)))[:, 1].max() > 0.79


@pytest.fixture(scope="module")
def read_back(tmp_path_factory):
    """7×9 procedural light field (rows 8 mm, columns 5 mm apart) written as a LiFT sequence and read."""
    scene = ProceduralScene(size=(48, 36), views=(7, 9), baseline=0.005, y_spacing=0.008, supersample=1)
    lf = scene.render(default_pose())
    root = tmp_path_factory.mktemp("rig") / "seq"
    write_lift_sequence(root, [lf], obj_to_cam=default_pose()[None])
    return LiftSequence(root)[0]


def test_sh_init_view_directions_match_the_rig(read_back):
    lf = read_back
    m = lf.centre_mask()
    ys, xs = np.nonzero(m)
    from lift_nb.geometry import unproject

    X = unproject(np.stack([xs, ys], 1).astype(np.float64)[::7], lf.depth[ys, xs][::7].astype(np.float64), lf.K)
    rays = observe_rays(lf, X, None, SHInitConfig())
    c = centres(7, 9, 0.005, 0.008)
    d = X[:, None] - c[None]
    assert np.allclose(rays.dirs, d / np.linalg.norm(d, axis=-1, keepdims=True), atol=1e-9)
    for n in range(0, len(X), 10):
        assert np.allclose(rays.pixels[n], pinhole_pixels(lf.K, X[n], c), atol=1e-9)
    # The whole initialisation runs on the rig, and its rays are the same.
    res = init_gaussians(lf, config=SHInitConfig(max_gaussians=200, point_source="depth"))
    assert len(res.gaussians) > 50
    dd = res.points[:, None] - c[None]
    assert np.allclose(res.rays.dirs, dd / np.linalg.norm(dd, axis=-1, keepdims=True), atol=1e-6)


@pytest.mark.parametrize("S,T", [(5, 5), (7, 9), (4, 6), (1, 5)])
def test_heldout_views_never_take_the_centre(S, T):
    for n in (1, 2, 4, 8):
        if S * T < n + 1:
            continue
        held = heldout_views(S, T, n)
        assert len(held) == n == len(set(held.tolist()))
        assert (S // 2) * T + T // 2 not in held
        assert held.min() >= 0 and held.max() < S * T
