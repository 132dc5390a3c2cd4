"""The numbers and figures notebooks 03/04 and the benchmark report."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lift_nb.lightfield import ideal_rig_poses
from lift_nb.fitting import SHInitConfig, init_gaussians, project_to_views
from lift_nb.fitting.analysis import SnapshotRecorder, ray_cone_half_angle_deg, ray_mean_colors, ridge_sweep


@pytest.fixture(scope="module")
def rays():
    """Rays of 5 points through a 9×9 rig whose views show per-view colour noise."""
    from lift_nb.lightfield import LightField

    rng = np.random.default_rng(3)
    poses = ideal_rig_poses(9, 9, 0.005)
    colours = np.clip(0.6 + 0.02 * rng.normal(size=(81, 3)), 0, 1)
    K = np.array([[40.0, 0, 15.5], [0, 40.0, 15.5], [0, 0, 1]])
    images = np.broadcast_to(colours.reshape(9, 9, 1, 1, 3), (9, 9, 32, 32, 3)).astype(np.float32)
    lf = LightField(images=images, K=K, baseline=0.005, poses=poses, masks=np.ones((9, 9, 32, 32), bool))
    X = np.array([[0.0, 0.0, 0.5], [0.1, 0.05, 0.5], [-0.12, 0.08, 0.55], [0.05, -0.1, 0.45], [-0.05, -0.09, 0.6]])
    return init_gaussians(lf, points=X, config=SHInitConfig(depth_outlier_k=0)).rays


def test_ray_mean_and_cone_angle(rays):
    assert np.all(rays.weights == 1)  # points several pixels apart: nothing occludes anything
    np.testing.assert_allclose(ray_mean_colors(rays), np.broadcast_to(rays.colors.mean(1), (5, 3)), atol=1e-12)
    # On-axis point at 0.5 m: the corner views are 4·√2·5 mm off axis.
    assert ray_cone_half_angle_deg(rays)[0] == pytest.approx(np.degrees(np.arctan(0.02 * np.sqrt(2) / 0.5)), rel=1e-3)


def test_ridge_sweep_trends(rays):
    rows = ridge_sweep(rays, degrees=(2,), lambdas=(1e-6, 1e-2, 1.0), dc_weights=(0.0, 1.0))
    ours = [r for r in rows if r["dc_weight"] == 0.0]
    paper = [r for r in rows if r["dc_weight"] == 1.0]
    assert all(r["dc_share"] == pytest.approx(1.0, abs=1e-6) for r in ours)
    assert all(r["dc_share"] < 0.9 for r in paper)
    # More ridge: a worse fit along the rays, a DC closer to the rays' mean, better conditioning.
    assert ours[0]["fit_rms"] <= ours[1]["fit_rms"] <= ours[2]["fit_rms"]
    assert ours[2]["dc_error"] < ours[1]["dc_error"] < ours[0]["dc_error"]
    assert ours[2]["cond"] < ours[1]["cond"] < ours[0]["cond"]


def test_snapshot_recorder(tmp_path):
    from lift_nb.testing import small_procedural_lightfield
    from lift_nb.fitting import build_gaussians

    lf = small_procedural_lightfield(size=(48, 36), views=(3, 3))
    g = build_gaussians(lf, config=SHInitConfig(point_source="depth"))
    rec = SnapshotRecorder.for_lightfield(lf, 0, steps=(2,))
    rec(0, g, {})
    assert rec.frames is None  # step 1 is not requested
    rec(1, g, {})
    frame = rec.frames[2]
    assert frame.shape == (1, rec.views.height, rec.views.width, 3)
    # The object is drawn where the mask is.
    m = rec.views.masks[0].numpy()
    assert frame[0][m].mean() > 5 * frame[0][~m].mean()
    pix, _ = project_to_views(g.means.double().numpy(), lf.poses.reshape(-1, 4, 4)[:1], lf.K)
    assert torch.isfinite(torch.as_tensor(pix)).all()
