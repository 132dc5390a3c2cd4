"""Early stopping of the training loop and the warm start of a frame's Gaussians from the previous
frame's (lift_nb.fitting.train.loss_converged, lift_nb.fitting.warm_start)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import lift_nb.fitting.train as train_mod
from lift_nb.errors import LiftDataError
from lift_nb.fitting import SHInitConfig, TrainConfig, build_gaussians
from lift_nb.fitting.config import GaussiansConfig, WarmStartConfig
from lift_nb.fitting.sh_init import project_to_views
from lift_nb.fitting.train import loss_converged, train_gaussians
from lift_nb.fitting.warm_start import (
    inside_mask,
    move_gaussians,
    uncovered_points,
    warm_start_gaussians,
    warm_train_config,
)
from lift_nb.gaussians.quaternion import normalize_quat
from lift_nb.gaussians.sh import rgb_to_sh_dc
from lift_nb.pointcloud import PointCloud
from lift_nb.render import render
from lift_nb.testing import object_gaussians, pinhole


def _rotation(axis, deg) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    a = math.radians(deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def _motion(deg=25.0, axis=(0.3, 1.0, 0.2), shift=(0.01, -0.005, 0.02), about=(0.0, 0.0, 0.5)) -> np.ndarray:
    """A rigid motion rotating about the point `about` (the object's centre), then shifting."""
    R = _rotation(axis, deg)
    c = np.asarray(about)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = c - R @ c + np.asarray(shift)
    return T


# ---- early stopping ----------------------------------------------------------------------------
def test_loss_converged_rule():
    assert not loss_converged([1.0] * 9, 5, 0.01)  # fewer than 2W losses: never
    assert loss_converged([1.0] * 10, 5, 0.01)
    assert not loss_converged([1.0] * 5 + [0.9] * 5, 5, 0.01)  # a 10 % improvement
    assert loss_converged([1.0] * 5 + [0.995] * 5, 5, 0.01)  # 0.5 % < 1 %
    assert loss_converged([1.0] * 5 + [1.2] * 5, 5, 0.01)  # getting worse counts as converged
    assert not loss_converged([1.0] * 20, 0, 0.01)  # window 0: off


def _tiny(**kw) -> TrainConfig:
    base = {"steps": 40, "views_per_step": 3, "n_heldout": 0, "eval_every": 0, "prune_every": 0,
            "sh_unfreeze_every": 100, "backend": "cpu", "device": "cpu", "seed": 0}
    return TrainConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def init_g(small_lf):
    return build_gaussians(small_lf, config=SHInitConfig(point_source="depth", max_gaussians=300))


def _plant(monkeypatch, values):
    """Make the training loss report `values[step]` (keeping the real loss's graph, times zero)."""
    real = train_mod.training_loss
    calls = {"n": 0}

    def planted(rgb, alpha, target, mask, config):
        v = values[min(calls["n"], len(values) - 1)]
        calls["n"] += 1
        return real(rgb, alpha, target, mask, config) * 0.0 + v

    monkeypatch.setattr(train_mod, "training_loss", planted)


def test_early_stop_on_a_planted_plateau_and_not_before(small_lf, init_g, monkeypatch):
    F, W = 10, 3  # the loss falls by 0.05 per step until step F, then is flat
    values = [0.5 + 0.05 * max(F - s, 0) for s in range(40)]
    _plant(monkeypatch, values)
    res = train_gaussians(small_lf, init_g, _tiny(early_stop_window=W, early_stop_rel_tol=0.01))
    # the first window pair that is all plateau ends at step F + 2W − 1; one step earlier the older
    # window still holds 0.55, a 3 % improvement
    assert res.steps_run == F + 2 * W
    assert len(res.history["loss"]) == F + 2 * W
    assert res.history["loss"][-1] == pytest.approx(0.5)


def test_no_early_stop_while_the_loss_keeps_falling(small_lf, init_g, monkeypatch):
    _plant(monkeypatch, [0.97**s for s in range(40)])  # ~9 % better per 3-step window
    res = train_gaussians(small_lf, init_g, _tiny(early_stop_window=3, early_stop_rel_tol=0.01))
    assert res.steps_run == 40


def test_early_stop_waits_for_the_last_sh_degree(small_lf, init_g, monkeypatch):
    _plant(monkeypatch, [0.3] * 40)  # converged from the start
    # degree 3 (the last) opens at step (3 + 1) · 4 = 16: the plateau counts from there
    res = train_gaussians(small_lf, init_g, _tiny(early_stop_window=2, sh_unfreeze_every=4))
    assert res.steps_run == 16 + 2 * 2
    # off by default: the full run
    res = train_gaussians(small_lf, init_g, _tiny(steps=12))
    assert res.steps_run == 12


def test_early_stop_config_is_validated():
    with pytest.raises(LiftDataError):
        TrainConfig(early_stop_window=-1).validate()
    assert TrainConfig().early_stop_window == 0  # off by default


# ---- moving Gaussians ----------------------------------------------------------------------------
def _sh_rich(n=200, seed=0):
    g = object_gaussians(n, sh_degree=3, seed=seed)
    sh = g.sh.clone()
    sh[:, 1:] *= 6.0  # a strong view-dependent colour, so a wrong SH rotation shows
    return type(g)(g.means, g.quats, g.log_scales, g.opacity_logits, sh)


def test_move_then_move_back_is_the_identity():
    g = _sh_rich()
    T = _motion()
    back = move_gaussians(move_gaussians(g, T), np.linalg.inv(T))
    assert torch.allclose(back.means, g.means, atol=1e-6)
    q0, q1 = normalize_quat(g.quats), normalize_quat(back.quats)
    assert torch.allclose((q0 * q1).sum(-1).abs(), torch.ones(len(g)), atol=1e-5)  # same rotation (±q)
    assert torch.allclose(back.sh, g.sh, atol=1e-5)
    assert torch.equal(back.log_scales, g.log_scales) and torch.equal(back.opacity_logits, g.opacity_logits)
    moved = move_gaussians(g, T)
    assert torch.allclose(moved.sh[:, 0], g.sh[:, 0])  # DC does not rotate
    assert not torch.allclose(moved.sh[:, 1:], g.sh[:, 1:], atol=1e-3)  # the rest does


def test_moved_gaussians_render_as_the_moved_object():
    """Moving the object by T and looking from camera C is looking at the unmoved object from T⁻¹·C:
    the same image, view-dependent colour included, only when the SH rotate with the object."""
    g = _sh_rich(300)
    T = _motion(deg=30.0)
    W, H = 48, 40
    K = pinhole(70.0, W, H)
    cams = torch.eye(4).repeat(3, 1, 1)
    cams[1, 0, 3], cams[2, 1, 3] = 0.02, -0.02
    moved = render(move_gaussians(g, T), cams, K, W, H, backend="cpu")
    Tinv = torch.as_tensor(np.linalg.inv(T), dtype=torch.float32)
    seen = render(g, Tinv @ cams, K, W, H, backend="cpu")
    assert float(moved.alpha.max()) > 0.5
    assert torch.allclose(moved.rgb, seen.rgb, atol=2e-4)
    assert torch.allclose(moved.alpha, seen.alpha, atol=2e-4)
    # the same check fails when the SH are left unrotated (means and orientations moved only)
    m = move_gaussians(g, T)
    stale = type(g)(m.means, m.quats, m.log_scales, m.opacity_logits, g.sh)
    wrong = render(stale, cams, K, W, H, backend="cpu")
    assert float((wrong.rgb - seen.rgb).abs().max()) > 1e-2


def test_move_rejects_non_rigid_motion():
    g = _sh_rich(10)
    with pytest.raises(LiftDataError):
        move_gaussians(g, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(LiftDataError):
        move_gaussians(g, np.full((4, 4), np.nan))


# ---- pruning and completing against the new frame ---------------------------------------------------
def _centre_mask(lf):
    return lf.masks[lf.centre_index]


def test_warm_start_without_prune_or_add_is_the_moved_set(small_lf, init_g):
    T = _motion(deg=3.0, about=init_g.means.double().mean(0).numpy(), shift=(0.0, 0.0, 0.0))
    cfg = WarmStartConfig(prune_outside_mask=False, add_new_points=False)
    out = warm_start_gaussians(init_g, T, small_lf, None, None, cfg)
    ref = move_gaussians(init_g, T)
    assert len(out) == len(init_g)
    assert torch.equal(out.means, ref.means) and torch.equal(out.sh, ref.sh)


def test_prune_drops_the_centres_that_leave_the_mask(small_lf, init_g):
    mask = _centre_mask(small_lf)
    centre = init_g.means.double().mean(0).numpy()
    T = _motion(deg=0.0, shift=(0.015, 0.0, 0.0), about=centre)  # slides partly off the old silhouette
    cfg = WarmStartConfig(prune_outside_mask=True, mask_margin=0, add_new_points=False)
    out = warm_start_gaussians(init_g, T, small_lf, mask, None, cfg)
    moved = move_gaussians(init_g, T)
    px, z = project_to_views(moved.means.double().numpy(), np.eye(4)[None], small_lf.K)
    x, y = np.rint(px[0]).astype(int).T
    ok = (z[0] > 0) & (x >= 0) & (x < small_lf.W) & (y >= 0) & (y < small_lf.H)
    inside = np.zeros(len(moved), bool)
    inside[ok] = mask[y[ok], x[ok]]
    assert 0 < inside.sum() < len(moved)  # the motion really moves some out
    assert len(out) == int(inside.sum())
    assert torch.equal(out.means, moved.means[torch.from_numpy(inside)])
    # a margin keeps more
    wide = warm_start_gaussians(init_g, T, small_lf, mask, None, WarmStartConfig(mask_margin=3, add_new_points=False))
    assert len(wide) > len(out)


def test_add_new_points_fills_only_uncovered_surface(small_lf, init_g):
    T = np.eye(4)
    pts = init_g.means.double().numpy()
    # the new frame's cloud: the old surface, densely, plus a patch 3 cm beside it
    rng = np.random.default_rng(0)
    dense = np.repeat(pts, 4, axis=0) + rng.normal(0, 1e-4, (4 * len(pts), 3))
    patch = pts[:200] + np.array([0.03, 0.0, 0.0])
    cloud_pts = np.concatenate([dense, patch])
    colours = np.full((len(cloud_pts), 3), 0.2, np.float32)
    colours[len(dense):] = (0.9, 0.1, 0.4)
    cloud = PointCloud(cloud_pts, colours)
    init = SHInitConfig(max_gaussians=100_000, depth_outlier_k=0.0)
    cfg = WarmStartConfig(prune_outside_mask=False, add_new_points=True, add_distance=2.0)
    out = warm_start_gaussians(init_g, T, small_lf, None, cloud, cfg, init)
    added = out[len(init_g):]
    assert len(added) > 0
    # only patch points are added (the old surface is covered), at about the old density (1 in 4.x)
    d = np.linalg.norm(added.means.double().numpy()[:, None] - patch[None], axis=-1).min(1)
    assert float(d.max()) < 1e-6
    assert len(added) <= len(patch)
    assert torch.allclose(added.sh[:, 0], rgb_to_sh_dc(torch.tensor([0.9, 0.1, 0.4])).expand(len(added), 3), atol=1e-5)
    assert torch.all(added.sh[:, 1:] == 0)
    assert torch.allclose(torch.sigmoid(added.opacity_logits), torch.full((len(added),), init.init_opacity), atol=1e-6)
    # the cap holds
    capped = warm_start_gaussians(init_g, T, small_lf, None, cloud, cfg, SHInitConfig(max_gaussians=len(init_g) + 5,
                                                                                        depth_outlier_k=0.0))
    assert len(capped) == len(init_g) + 5
    # a cloud that is the old surface adds nothing
    same = warm_start_gaussians(init_g, T, small_lf, None, PointCloud(pts, None), cfg, init)
    assert len(same) == len(init_g)


def test_uncovered_points_and_inside_mask_helpers(small_lf):
    centres = np.array([[0.0, 0.0, 0.5], [0.01, 0.0, 0.5], [0.02, 0.0, 0.5]])
    idx, spacing = uncovered_points(centres, np.array([[0.0, 0.001, 0.5], [0.1, 0.0, 0.5]]), 2.0)
    assert spacing == pytest.approx(0.01) and idx.tolist() == [1]
    mask = np.zeros((small_lf.H, small_lf.W), bool)
    mask[: small_lf.H // 2] = True
    K = small_lf.K
    top = np.array([[(0 - K[0, 2]) / K[0, 0] * 0.5 + 1e-3, (2 - K[1, 2]) / K[1, 1] * 0.5, 0.5]])
    assert inside_mask(top, small_lf, mask, 0).tolist() == [True]
    assert inside_mask(top * np.array([1, 1, -1]), small_lf, mask, 0).tolist() == [False]  # behind the camera


def test_short_update_from_a_warm_start_beats_the_moved_start(small_lf, init_g):
    trained = train_gaussians(small_lf, init_g, _tiny(steps=30)).gaussians
    cfg = WarmStartConfig(steps=8, prune_outside_mask=False, add_new_points=False)
    short = warm_train_config(_tiny(), cfg)
    assert short.steps == 8 and short.sh_unfreeze_every == 1 and short.views_per_step == 3
    res = train_gaussians(small_lf, warm_start_gaussians(trained, np.eye(4), small_lf, None, None, cfg), short)
    assert res.history["loss"][-1] <= res.history["loss"][0]


def test_warm_start_config_node():
    assert GaussiansConfig().warm_start.enabled is False
    with pytest.raises(LiftDataError):
        WarmStartConfig(steps=-1).validate()
    with pytest.raises(LiftDataError):
        warm_start_gaussians(_sh_rich(2)[:0], np.eye(4), None, None, None)
