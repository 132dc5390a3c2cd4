import numpy as np
import pytest
import torch

from lift_nb.errors import LiftDataError
from lift_nb.geometry import make_pose, rotvec_to_matrix
from lift_nb.gaussians import Gaussians
from lift_nb.synthetic.procedural import ProceduralScene, default_pose
from lift_nb.refine import RefineConfig, refine_relative_pose, se3_exp, se3_log, so3_exp
from lift_nb.views import ViewSet, object_box


def test_se3_exp_matches_kornia_and_log_inverts_it():
    from kornia.geometry.liegroup import Se3

    rng = np.random.default_rng(0)
    xi = torch.tensor(rng.normal(0, 0.7, (16, 6)), dtype=torch.float64)
    xi[0] = 0
    xi[1, 3:] = 1e-6
    T = se3_exp(xi)
    assert torch.allclose(T, Se3.exp(xi).matrix(), atol=1e-10)
    assert torch.allclose(se3_log(T), xi, atol=1e-7)
    R = so3_exp(xi[:, 3:])
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(16, 3, 3), atol=1e-12)


@pytest.mark.parametrize("at_zero", [False, True])
def test_se3_exp_gradcheck(at_zero):
    xi = torch.zeros(2, 6, dtype=torch.float64) if at_zero else torch.randn(2, 6, dtype=torch.float64)
    xi.requires_grad_(True)
    assert torch.autograd.gradcheck(se3_exp, (xi,), eps=1e-6, atol=1e-6)


def _surfel_gaussians(lf):
    m = lf.centre_mask()
    ys, xs = np.nonzero(m)
    Z = lf.depth[ys, xs]
    X = np.stack([(xs - lf.K[0, 2]) / lf.K[0, 0] * Z, (ys - lf.K[1, 2]) / lf.K[1, 1] * Z, Z], 1)
    return Gaussians.from_points(torch.tensor(X, dtype=torch.float32), torch.tensor(lf.centre_view()[ys, xs]),
                                 scale=torch.tensor(0.8 * Z / lf.K[0, 0], dtype=torch.float32), opacity=0.9,
                                 sh_degree=0)


@pytest.fixture(scope="module")
def two_frames():
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    P0 = default_pose()
    rel_true = make_pose(rotvec_to_matrix([0.0, 0.05, 0.02]), [0.004, 0.0, 0.002])
    lf0, lf1 = scene.render(P0), scene.render(rel_true @ P0)
    box = object_box([lf0.masks, lf1.masks])
    return (_surfel_gaussians(lf0), _surfel_gaussians(lf1), ViewSet.from_lightfield(lf0, box),
            ViewSet.from_lightfield(lf1, box), rel_true)


def _add_mm(rel, rel_true, X):
    a = X @ rel[:3, :3].T + rel[:3, 3]
    b = X @ rel_true[:3, :3].T + rel_true[:3, 3]
    return 1000 * np.linalg.norm(a - b, axis=1).mean()


@pytest.mark.parametrize("appearance", [False, True])
def test_refinement_reduces_a_known_pose_error(two_frames, appearance):
    g0, g1, v0, v1, rel_true = two_frames
    rel_init = make_pose(rotvec_to_matrix([0.0, 0.0, np.radians(1.0)]), [0.0015, -0.001, 0.0]) @ rel_true
    X = g0.means.double().numpy()
    cfg = RefineConfig(steps=24, views_per_step=6, supervision="both", optimise_appearance=appearance)
    r = refine_relative_pose(g0, g1, v0, v1, rel_init, cfg)
    before, after = _add_mm(rel_init, rel_true, X), _add_mm(r.rel, rel_true, X)
    assert after < 0.7 * before, (before, after)
    # The kept pose is the one of the minimum-loss step.
    assert r.best_loss == min(r.losses) and np.array_equal(r.rel, r.rel_history[r.best_step])
    assert len(r.losses) == cfg.steps + 1 and r.losses[0] == r.initial_loss


def test_exact_start_is_a_fixed_point_of_the_min_loss_choice(two_frames):
    g0, g1, v0, v1, rel_true = two_frames
    r = refine_relative_pose(g0, g1, v0, v1, rel_true, RefineConfig(steps=4, views_per_step=4))
    X = g0.means.double().numpy()
    assert _add_mm(r.rel, rel_true, X) < 0.5  # starting at the truth, refinement stays there


def test_bad_input(two_frames):
    g0, g1, v0, v1, rel_true = two_frames
    with pytest.raises(LiftDataError, match="supervision"):
        refine_relative_pose(g0, g1, v0, v1, rel_true, RefineConfig(supervision="bogus"))
    with pytest.raises(LiftDataError, match="current frame's views"):
        refine_relative_pose(g0, g1, v0, None, rel_true, RefineConfig(supervision="both"))
    with pytest.raises(LiftDataError, match="non-empty"):
        refine_relative_pose(g0[:0], g1, v0, v1, rel_true, RefineConfig(steps=1))


def test_joint_loss_is_the_refinement_objective_and_ranks_motions(two_frames):
    from lift_nb.refine import joint_loss

    g0, g1, v0, v1, rel_true = two_frames
    for sup in ("t", "t+1", "both"):
        cfg = RefineConfig(steps=0, supervision=sup)  # all views: the same views as joint_loss
        r = refine_relative_pose(g0, g1, v0, v1, rel_true, cfg)
        assert joint_loss(g0, g1, v0, v1, rel_true, cfg) == pytest.approx(r.losses[0], rel=1e-5)
    off = make_pose(rotvec_to_matrix([0.0, np.radians(3.0), 0.0]), [0.003, 0.0, 0.0]) @ rel_true
    assert joint_loss(g0, g1, v0, v1, rel_true) < joint_loss(g0, g1, v0, v1, off)
    with pytest.raises(LiftDataError, match="views"):
        joint_loss(g0, g1, v0, None, rel_true, RefineConfig(supervision="both"))
    with pytest.raises(LiftDataError, match="finite"):
        joint_loss(g0, g1, v0, v1, np.full((4, 4), np.nan))


def test_per_view_losses_are_on_the_scale_of_the_summed_loss(two_frames):
    """Each view's loss is scaled by the number of supervised frames: frame t's views under "both"
    are exactly twice their values under "t", so the views' mean tracks the summed loss whether one
    frame or two are supervised (the blend weights divide a gap of summed losses by its spread)."""
    from lift_nb.refine import joint_loss

    g0, g1, v0, v1, rel_true = two_frames
    one = {sup: joint_loss(g0, g1, v0, v1, rel_true, RefineConfig(supervision=sup), per_view=True)
           for sup in ("t", "t+1", "both")}
    both = one["both"][1]
    assert len(both) == len(v0) + len(v1)
    np.testing.assert_allclose(both[:len(v0)], 2 * one["t"][1], rtol=1e-6)
    np.testing.assert_allclose(both[len(v0):], 2 * one["t+1"][1], rtol=1e-6)
    assert one["both"][0] == pytest.approx(one["t"][0] + one["t+1"][0], rel=1e-6)
    # the loss pools L1 and Dice over the views, not the mean of the views' own: on this fixture the
    # mean is 0.99995 of the loss for each supervision; 1e-3 keeps 20x headroom
    for loss, per_view in one.values():
        assert abs(per_view.mean() - loss) < 1e-3 * loss, (loss, per_view.mean())


def test_refinement_stops_when_the_schedule_cannot_move_the_pose(two_frames):
    """With the paper's StepLR the pose stops moving long before the last step: stopping once the
    remaining learning rates bound every update below 1e-6 keeps the same pose (to 1e-6) for a
    fraction of the rasterizer calls. All views every step, as the paper does (with random view
    subsets every step is run); the decay is every 4 steps here to keep the test small."""
    from lift_nb.refine.pose import remaining_pose_update

    g0, g1, v0, v1, rel_true = two_frames
    rel_init = make_pose(rotvec_to_matrix([0.0, 0.0, np.radians(1.0)]), [0.0015, -0.001, 0.0]) @ rel_true
    base = dict(steps=80, views_per_step=None, decay_every=4, decay_gamma=0.1, supervision="t")
    full = refine_relative_pose(g0, g1, v0, v1, rel_init, RefineConfig(**base, stop_below=None))
    short = refine_relative_pose(g0, g1, v0, v1, rel_init, RefineConfig(**base, stop_below=1e-6))
    assert len(full.losses) == 81 and len(short.losses) < 81 / 3
    assert remaining_pose_update(len(short.losses) - 1, RefineConfig(**base)) < 1e-6
    np.testing.assert_allclose(short.rel, full.rel, atol=1e-6)
    # every later pose of the full run is within the bound of the last pose the short run evaluated
    last = short.rel_history[-1]
    assert max(np.abs(h - last).max() for h in full.rel_history[len(short.losses):]) < 1e-6
    # random view subsets: no early stop
    sampled = refine_relative_pose(g0, g1, v0, v1, rel_init, RefineConfig(**{**base, "views_per_step": 4}))
    assert len(sampled.losses) == 81


def test_apart_loss_is_each_set_alone_in_the_other_frames_views(two_frames):
    """apart_loss against an independent numpy computation of its definition: frame t+1's set moved
    by inv(rel) into frame t's views (and frame t's by rel into t+1's), L1 over the object where the
    moved set lands, Σ M·|rgb − alpha·L| / Σ alpha·M per view; the truth scores below a motion 3°
    and 3 mm off; a motion that moves the set out of every view scores 1 per view; bad input."""
    from lift_nb.gaussians import transform
    from lift_nb.refine import apart_loss
    from lift_nb.render import render

    g0, g1, v0, v1, rel_true = two_frames

    def by_hand(g, A, v):
        with torch.no_grad():
            out = render(transform(g, torch.as_tensor(A, dtype=torch.float32)), v.cam_to_centre, v.K, v.width,
                         v.height, sh_degree=0)
        rgb, a = out.rgb.double().numpy(), out.alpha.double().numpy()
        m, img = v.masks.double().numpy(), v.images.double().numpy()
        err = np.abs(rgb - a[..., None] * img).mean(-1)
        return (m * err).sum((1, 2)) / (a * m).sum((1, 2))

    t = by_hand(g1, np.linalg.inv(rel_true), v0)
    t1 = by_hand(g0, rel_true, v1)
    loss, per_view = apart_loss(g0, g1, v0, v1, rel_true, RefineConfig(supervision="both"), per_view=True)
    assert loss == pytest.approx(t.mean() + t1.mean(), rel=1e-5)
    np.testing.assert_allclose(per_view, 2 * np.concatenate([t, t1]), rtol=1e-5)
    assert apart_loss(g0, g1, v0, v1, rel_true, RefineConfig(supervision="t")) == pytest.approx(t.mean(), rel=1e-5)
    off = make_pose(rotvec_to_matrix([0.0, np.radians(3.0), 0.0]), [0.003, 0.0, 0.0]) @ rel_true
    assert apart_loss(g0, g1, v0, v1, rel_true) < apart_loss(g0, g1, v0, v1, off)
    away = make_pose(np.eye(3), [5.0, 0.0, 0.0]) @ rel_true  # five metres aside: no view sees the set
    _, missed = apart_loss(g0, g1, v0, v1, away, RefineConfig(supervision="t"), per_view=True)
    np.testing.assert_array_equal(missed, np.ones(len(v0)))
    with pytest.raises(LiftDataError, match="views"):
        apart_loss(g0, g1, v0, None, rel_true, RefineConfig(supervision="both"))
    with pytest.raises(LiftDataError, match="finite"):
        apart_loss(g0, g1, v0, v1, np.full((4, 4), np.nan))
