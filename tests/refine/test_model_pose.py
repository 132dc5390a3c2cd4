"""Pose-only refinement against a fixed model (lift_nb.refine.model_pose): a known pose recovered from
a perturbed start by both solvers, the depth left alone across the ray, the loss an independent computation agrees with, bad input."""

import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.gaussians import transform
from lift_nb.geometry import rotation_angle_deg, rotvec_to_matrix
from lift_nb.refine.model_pose import TrackRefineConfig, model_loss, refine_pose_against_model
from lift_nb.render import render
from lift_nb.testing import object_gaussians, pinhole, rig_poses
from lift_nb.views import ViewSet


def _pose(rotvec, t) -> np.ndarray:
    P = np.eye(4)
    P[:3, :3] = rotvec_to_matrix(np.asarray(rotvec, dtype=np.float64))
    P[:3, 3] = t
    return P


@pytest.fixture(scope="module")
def scene():
    """A textured blob (object frame, centred) seen by a 3×3 rig at a known pose, 64×48 views."""
    g_cam = object_gaussians(600, sh_degree=0, distance=0.0, seed=1)  # centred at the origin: the object frame
    truth = _pose([0.1, -0.2, 0.05], [0.01, -0.005, 0.45])
    poses, K = rig_poses(3, 3, baseline=0.01), pinhole(70.0, 64, 48)
    with torch.no_grad():
        out = render(transform(g_cam, torch.as_tensor(truth, dtype=torch.float32)), poses, K, 64, 48, sh_degree=0)
    masks = out.alpha > 0.5
    views = ViewSet(out.rgb * masks[..., None], masks, poses, K, np.arange(9))
    return g_cam, truth, views


def _err(P, T):
    d = np.linalg.inv(T) @ P
    return rotation_angle_deg(d[:3, :3]), 1000 * float(np.linalg.norm(d[:3, 3]))


@pytest.mark.parametrize("solver", ["adam", "lm"])
def test_a_perturbed_pose_is_pulled_back_to_the_truth(scene, solver):
    g, truth, views = scene
    start = truth @ _pose([0, 0.012, 0.004], [0.0015, -0.001, 0.0])  # 0.7° about the object's centre, 1.8 mm
    cfg = TrackRefineConfig(solver=solver, iterations=40 if solver == "adam" else 8, along_ray=True)
    r = refine_pose_against_model(g, views, start, cfg)
    deg0, mm0 = _err(start, truth)
    deg, mm = _err(r.pose, truth)
    assert r.best_loss < r.initial_loss
    assert deg < deg0 / 2, (solver, deg0, mm0, deg, mm, r.losses)
    # the losses reported are those of the poses (LM takes them from its residuals' renders)
    assert r.initial_loss == model_loss(g, start, views) and r.best_loss == model_loss(g, r.pose, views)
    if solver == "adam":
        assert mm < mm0 / 2, (deg0, mm0, deg, mm, r.losses)
    # LM free in all six directions lowers its least-squares cost and the rotation error, but slides
    # along the depth, where the small rig's parallax barely constrains it: measured 1.8 -> 3.9-4.1 mm
    # over 4-20 iterations (why the tracker's LM solves across the ray only: the next test)


def _centre_moves(g, truth, start, pose):
    """(the move of the object's centre along the starting viewing ray, its lateral error before, after)."""
    centre = g.means.double().mean(0).numpy()
    c0, c1, ct = (P[:3, :3] @ centre + P[:3, 3] for P in (start, pose, truth))
    ray = c0 / np.linalg.norm(c0)
    return abs((c1 - c0) @ ray), np.linalg.norm(c1 - c0), np.linalg.norm(np.cross(c0 - ct, ray)), \
        np.linalg.norm(np.cross(c1 - ct, ray))


@pytest.mark.parametrize("solver", ["adam", "lm"])
def test_without_along_ray_the_depth_is_left_alone(scene, solver):
    """Without along_ray (the default) the pose moves only across the viewing ray through the object:
    the object's centre keeps its distance along that ray, and the lateral and rotation errors fall."""
    g, truth, views = scene
    start = truth @ _pose([0, 0.012, 0.004], [0.0015, -0.001, 0.0])
    cfg = TrackRefineConfig(solver=solver, iterations=40 if solver == "adam" else None, along_ray=False)
    r = refine_pose_against_model(g, views, start, cfg)
    along, moved, lateral0, lateral1 = _centre_moves(g, truth, start, r.pose)
    # ρ is kept across the ray; exp(ξ) couples it with the rotation (V(ω)ρ), so the centre moves along
    # the ray only to second order: measured 0.01 mm against a lateral correction of ~1.8 mm
    assert along < moved / 50
    assert lateral1 < lateral0 / 2 and _err(r.pose, truth)[0] < _err(start, truth)[0] / 2, (solver, r.losses)
    if solver == "lm":
        assert r.iterations <= 3  # the solver's own default: LM 3 iterations
        assert len(r.losses) == 2 and r.best_loss == min(r.losses)  # the start and the end, scored on L1 + Dice


def test_lm_is_the_default_and_each_solver_keeps_its_own_iteration_count():
    from lift_nb.refine.model_pose import DEFAULT_ITERATIONS, _iterations

    assert TrackRefineConfig().solver == "lm" and TrackRefineConfig().iterations is None
    assert _iterations(TrackRefineConfig()) == DEFAULT_ITERATIONS["lm"]
    assert _iterations(TrackRefineConfig(solver="adam")) == DEFAULT_ITERATIONS["adam"]
    assert _iterations(TrackRefineConfig(solver="adam", iterations=7)) == 7


def test_the_lm_basis_spans_the_rotations_and_the_plane_across_the_ray():
    from lift_nb.refine.model_pose import _ray_basis

    pose0, centre = _pose([0.2, -0.1, 0.3], [0.05, -0.02, 0.6]), np.array([0.01, 0.02, -0.03])
    ray = pose0[:3, :3] @ centre + pose0[:3, 3]
    ray /= np.linalg.norm(ray)
    B = _ray_basis(pose0, centre, along_ray=False).numpy()
    assert B.shape == (6, 5)
    np.testing.assert_allclose(B.T @ B, np.eye(5), atol=1e-12)  # orthonormal columns
    np.testing.assert_allclose(B[:3].T @ ray, 0, atol=1e-12)  # no translation along the ray
    np.testing.assert_allclose(B[3:, 2:], np.eye(3))  # every rotation
    assert np.array_equal(_ray_basis(pose0, centre, along_ray=True).numpy(), np.eye(6))


def test_the_truth_is_a_minimum_of_the_loss(scene):
    g, truth, views = scene
    at_truth = model_loss(g, truth, views)
    for d in ([0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]):
        assert model_loss(g, _pose(d, [0, 0, 0]) @ truth, views) > at_truth
        assert model_loss(g, _pose([0, 0, 0], np.asarray(d) / 5) @ truth, views) > at_truth


def test_the_loss_is_l1_plus_the_weighted_dice_of_an_independent_render(scene):
    g, truth, views = scene
    P = _pose([0, 0.02, 0], [0.002, 0, 0]) @ truth
    with torch.no_grad():
        out = render(transform(g, torch.as_tensor(P, dtype=torch.float32)), views.cam_to_centre, views.K, 64, 48,
                     sh_degree=0)
    rgb, alpha = out.rgb.double().numpy(), out.alpha.double().numpy()
    m = views.masks.numpy()
    l1 = np.abs(rgb - views.images.double().numpy() * m[..., None]).mean()
    dice = 1 - 2 * (alpha * m).sum() / (alpha.sum() + m.sum() + 1e-6)
    assert model_loss(g, P, views, mask_weight=0.3) == pytest.approx(l1 + 0.3 * dice, rel=1e-5)


def test_bad_input_is_refused(scene):
    g, truth, views = scene
    with pytest.raises(LiftDataError, match="finite"):
        refine_pose_against_model(g, views, np.full((4, 4), np.nan))
    with pytest.raises(LiftDataError, match="non-empty"):
        refine_pose_against_model(g[torch.zeros(0, dtype=torch.long)], views, truth)
    for bad in ({"solver": "newton"}, {"lr": float("nan")}, {"iterations": -1}, {"step_mm": 0.0}):
        with pytest.raises(LiftDataError):
            TrackRefineConfig(**bad).check()
