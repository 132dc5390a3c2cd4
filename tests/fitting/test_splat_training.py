"""Online training: losses, AdamW, the per-step constraints through pruning, the SH schedule,
view selection and cropping, and that training improves the held-out views."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.fitting import SHInitConfig, TrainConfig, build_gaussians, heldout_views, train_gaussians
from lift_nb.fitting.sh_init import project_to_views
from lift_nb.fitting.train import (
    GaussianOptimizer,
    adamw_step_,
    alpha_bce_loss,
    apply_constraints_,
    log_scale_bounds,
    lr_factor,
    masked_l1,
    masked_psnr,
    object_diagonal,
    sh_degree_trained,
    soft_dice_loss,
)
from lift_nb.fitting.views import object_crop_box, prepare_views, split_views


@pytest.fixture(scope="module")
def init_g(small_lf):
    train, _ = split_views(small_lf, 8)
    return build_gaussians(small_lf, config=SHInitConfig(point_source="depth"), views=train)


def _tiny_config(**kw):
    base = dict(steps=12, views_per_step=4, n_heldout=8, eval_every=0, prune_every=0, sh_unfreeze_every=3,
                backend="cpu", device="cpu")
    base.update(kw)
    return TrainConfig(**base)


# ---- losses ---------------------------------------------------------------------------------------
def test_losses_match_direct_formulas(rng):
    rgb = rng.uniform(size=(2, 5, 6, 3))
    target = rng.uniform(size=(2, 5, 6, 3))
    mask = rng.uniform(size=(2, 5, 6)) > 0.4
    alpha = rng.uniform(0.01, 0.99, size=(2, 5, 6))
    t = lambda a: torch.as_tensor(a)  # noqa: E731
    assert float(masked_l1(t(rgb), t(target), t(mask))) == pytest.approx(np.abs(rgb - target)[mask].mean())
    dice = 1 - 2 * (alpha * mask).sum() / (alpha.sum() + mask.sum() + 1e-6)
    assert float(soft_dice_loss(t(alpha), t(mask))) == pytest.approx(dice)
    bce = -(mask * np.log(alpha) + (~mask) * np.log(1 - alpha)).mean()
    assert float(alpha_bce_loss(t(alpha), t(mask))) == pytest.approx(bce)
    mse = ((rgb - target) ** 2)[mask].mean()
    assert masked_psnr(t(rgb), t(target), t(mask)) == pytest.approx(-10 * np.log10(mse))


def test_loss_gradients_match_finite_differences(rng):
    alpha = torch.tensor(rng.uniform(0.05, 0.95, size=(2, 4, 4)), requires_grad=True)
    rgb = torch.tensor(rng.uniform(size=(2, 4, 4, 3)), requires_grad=True)
    target = torch.tensor(rng.uniform(size=(2, 4, 4, 3)))
    mask = torch.tensor(rng.uniform(size=(2, 4, 4)) > 0.5)
    assert torch.autograd.gradcheck(lambda a: soft_dice_loss(a, mask), (alpha,))
    assert torch.autograd.gradcheck(lambda a: alpha_bce_loss(a, mask), (alpha,))
    assert torch.autograd.gradcheck(lambda r: masked_l1(r, target, mask), (rgb,))


# ---- optimiser ------------------------------------------------------------------------------------
@pytest.mark.parametrize("weight_decay", [0.0, 0.05])
def test_adamw_step_matches_torch_optim(rng, weight_decay):
    p0 = torch.tensor(rng.normal(size=(7, 3)))
    grads = [torch.tensor(rng.normal(size=(7, 3))) for _ in range(5)]
    ours, state = p0.clone(), {}
    ref = p0.clone().requires_grad_()
    opt = torch.optim.AdamW([ref], lr=3e-3, betas=(0.9, 0.99), weight_decay=weight_decay)
    for g in grads:
        adamw_step_(ours, g, state, 3e-3, (0.9, 0.99), weight_decay=weight_decay)
        ref.grad = g.clone()
        opt.step()
    torch.testing.assert_close(ours, ref.detach(), rtol=1e-12, atol=1e-12)


def _fake_step(trainer, rng):
    for p in trainer.params.values():
        if p.requires_grad:
            p.grad = torch.as_tensor(rng.normal(size=p.shape), dtype=p.dtype)
    trainer.step()


def test_constraints_act_on_the_live_tensors_after_a_prune(init_g, rng):
    trainer = GaussianOptimizer(init_g, _tiny_config(), "cpu")
    lo, hi = log_scale_bounds(object_diagonal(trainer.params["means"]), (1e-3, 1e-2))
    for _ in range(3):
        _fake_step(trainer, rng)
    before = {k: {n: v.clone() for n, v in s.items() if torch.is_tensor(v)} for k, s in trainer.state.items()}
    keep = torch.as_tensor(rng.uniform(size=len(trainer)) > 0.3)
    removed = trainer.prune(keep)
    assert removed == int((~keep).sum()) and len(trainer) == int(keep.sum())
    for name, p in trainer.params.items():
        for moment in ("exp_avg", "exp_avg_sq"):
            if moment in before[name]:
                torch.testing.assert_close(trainer.state[name][moment], before[name][moment][keep])
                assert trainer.state[name][moment].shape == p.shape
    # Push the live tensors far outside the bounds, take an optimiser step, apply the constraints.
    with torch.no_grad():
        trainer.params["log_scales"][::2] = hi + 3.0
        trainer.params["log_scales"][1::2] = lo - 3.0
        trainer.params["quats"].mul_(5.0)
    _fake_step(trainer, rng)
    apply_constraints_(trainer.params, lo, hi)
    g = trainer.gaussians().detach()
    assert float(g.log_scales.max()) <= hi + 1e-6 and float(g.log_scales.min()) >= lo - 1e-6
    torch.testing.assert_close(g.quats.norm(dim=-1), torch.ones(len(g)), rtol=0, atol=1e-5)


def test_training_keeps_constraints_every_step_through_pruning(small_lf, init_g):
    """Every step ends with unit quaternions and scales in [1e-3·d, 1e-2·d], also after prunes."""
    g = init_g.clone()
    with torch.no_grad():
        g.opacity_logits[::3] = -8.0  # opacity 3e-4 < prune_opacity: these go at the first prune
    cfg = _tiny_config(steps=9, prune_every=4)
    d = object_diagonal(g.means)
    lo, hi = math.log(1e-3 * d), math.log(1e-2 * d)
    seen = []

    def check(step, gaussians, info):
        seen.append(len(gaussians))
        assert float(gaussians.log_scales.max()) <= hi + 1e-6
        assert float(gaussians.log_scales.min()) >= lo - 1e-6
        torch.testing.assert_close(gaussians.quats.norm(dim=-1), torch.ones(len(gaussians)), rtol=0, atol=1e-5)
        trainer = info["trainer"]
        assert all(trainer.state[n]["exp_avg"].shape == p.shape for n, p in trainer.params.items()
                   if "exp_avg" in trainer.state[n])

    res = train_gaussians(small_lf, g, cfg, callback=check)
    assert len(seen) == 9
    assert seen[0] == len(g) and seen[-1] < len(g)  # the prune at step 4 removed Gaussians
    assert res.n_pruned >= (len(g) + 2) // 3


def test_sh_degrees_unfreeze_one_by_one(small_lf, init_g):
    assert [sh_degree_trained(s, 50, 3) for s in (0, 49, 50, 99, 100, 150, 200, 999)] == [-1, -1, 0, 0, 1, 2, 3, 3]
    g = init_g.clone()
    snapshots = []
    train_gaussians(small_lf, g, _tiny_config(steps=10, sh_unfreeze_every=3),
                    callback=lambda step, gs, info: snapshots.append(gs.sh.clone()))
    start = g.sh
    # DC trains from step 3, degree 1 from step 6, degree 2 from step 9.
    assert torch.equal(snapshots[2], start)
    assert not torch.equal(snapshots[3][:, 0], start[:, 0]) and torch.equal(snapshots[3][:, 1:], start[:, 1:])
    assert torch.equal(snapshots[5][:, 1:4], start[:, 1:4]) and not torch.equal(snapshots[6][:, 1:4], start[:, 1:4])
    assert torch.equal(snapshots[8][:, 4:], start[:, 4:]) and not torch.equal(snapshots[9][:, 4:9], start[:, 4:9])


def test_cosine_schedule_endpoints():
    assert lr_factor(0, 100, "cosine") == pytest.approx(1.0)
    assert lr_factor(99, 100, "cosine") == pytest.approx(0.01)
    assert lr_factor(50, 100, "constant") == 1.0


# ---- views --------------------------------------------------------------------------------------
def test_heldout_views_are_spread_and_exclude_the_centre():
    held = heldout_views(9, 9, 8)
    assert held.tolist() == [10, 13, 16, 37, 43, 64, 67, 70]  # rows/cols {1, 4, 7} around the centre
    for S, T, n in [(5, 5, 8), (9, 9, 3), (3, 3, 8), (7, 9, 5)]:
        h = heldout_views(S, T, n)
        assert len(set(h.tolist())) == n and (S // 2) * T + T // 2 not in h
    with pytest.raises(LiftDataError):
        heldout_views(3, 3, 9)


def test_crop_and_resize_keep_the_rays(small_lf, rng):
    """A 3D point projects to the same place relative to the image content after prepare_views."""
    lf = small_lf
    vs = prepare_views(lf, np.arange(lf.n_views), crop=True, margin=3, max_side=20)
    x0, y0, w, h = object_crop_box(lf.masks, 3)
    assert max(vs.width, vs.height) == 20
    sx, sy = vs.width / w, vs.height / h
    X = np.array([[0.01, -0.005, 0.5], [-0.02, 0.01, 0.45]])
    p_full, _ = project_to_views(X, lf.poses.reshape(-1, 4, 4), lf.K)
    p_vs, _ = project_to_views(X, vs.cam_to_centre.double().numpy(), vs.K.double().numpy())
    np.testing.assert_allclose(p_vs[..., 0], (p_full[..., 0] - x0 + 0.5) * sx - 0.5, atol=1e-4)
    np.testing.assert_allclose(p_vs[..., 1], (p_full[..., 1] - y0 + 0.5) * sy - 0.5, atol=1e-4)
    assert vs.masks.any(dim=(1, 2)).all()  # the object is inside every cropped view


# ---- the loop -------------------------------------------------------------------------------------
def test_training_improves_the_held_out_views(small_lf, init_g):
    res = train_gaussians(small_lf, init_g, _tiny_config(steps=40, views_per_step=6, eval_every=20))
    assert res.heldout_psnr > res.heldout_psnr_init + 1.0
    assert res.history["eval_step"] == [0, 20, 40] and res.history["eval_psnr"][-1] == res.heldout_psnr
    assert len(res.history["loss"]) == 40 and np.mean(res.history["loss"][-5:]) < np.mean(res.history["loss"][:5])
    assert set(res.heldout_views.tolist()).isdisjoint(res.train_views.tolist())
    assert res.seconds > 0 and len(res.gaussians) == len(init_g)


def test_training_rejects_bad_input(small_lf, init_g):
    from lift_nb.lightfield import LightField

    no_masks = LightField(images=small_lf.images, K=small_lf.K, baseline=small_lf.baseline, poses=small_lf.poses)
    with pytest.raises(LiftDataError, match="masks"):
        train_gaussians(no_masks, init_g, _tiny_config())
    with pytest.raises(LiftDataError, match="mask_loss"):
        train_gaussians(small_lf, init_g, _tiny_config(mask_loss="l2"))
    with pytest.raises(LiftDataError, match="did you mean steps"):
        TrainConfig().with_overrides({"stepz": 3})


def test_heldout_psnr_at_training_and_native_resolution(small_lf, init_g):
    """With downscaled training views the two held-out scores differ, and each is what rendering the
    returned Gaussians into those views gives."""
    from lift_nb.render import render

    cfg = _tiny_config(steps=3, max_side=12)
    res = train_gaussians(small_lf, init_g, cfg)
    held = res.heldout_views
    for vs, value in ((prepare_views(small_lf, held, True, cfg.crop_margin, 12), res.heldout_psnr),
                      (prepare_views(small_lf, held, True, cfg.crop_margin, None), res.heldout_psnr_native)):
        with torch.no_grad():
            out = render(res.gaussians, vs.cam_to_centre, vs.K, vs.width, vs.height, backend="cpu")
        assert value == pytest.approx(masked_psnr(out.rgb, vs.images, vs.masks), abs=1e-4)
    assert abs(res.heldout_psnr - res.heldout_psnr_native) > 0.1
    assert len(res.history["eval_psnr_native"]) == len(res.history["eval_psnr"]) == 2
