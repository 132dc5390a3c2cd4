"""The joint objective: the admissibility rule and the depth from geometry along the ray."""

import numpy as np

from lift_nb.method.objective import MotionObjective, ObjectiveConfig, split_selection, spread_rows


def _box(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    half = np.array([0.05, 0.035, 0.025])
    face = rng.integers(0, 6, n)
    p = rng.uniform(-1, 1, (n, 3)) * half
    axis = face % 3
    p[np.arange(n), axis] = np.where(face < 3, -1, 1) * half[axis]
    return p + [0.02, -0.01, 0.5]


def _shift(t):
    M = np.eye(4)
    M[:3, 3] = t
    return M


def test_along_ray_recovers_a_depth_offset_and_keeps_the_rest():
    P = _box()
    obj = MotionObjective(P, _box(seed=1), ObjectiveConfig())
    ray = P.mean(0) / np.linalg.norm(P.mean(0))
    lateral = np.cross(ray, [0, 1, 0])
    lateral /= np.linalg.norm(lateral)
    start = _shift(0.003 * ray + 0.001 * lateral)
    moved, shift = obj.along_ray(start)
    assert abs(shift + 0.003) < 2e-4  # the 3 mm along the ray is taken out ...
    left = moved[:3, 3]
    assert abs(left @ ray) < 2e-4 and abs(left @ lateral - 0.001) < 2e-4  # ... the lateral 1 mm stays
    np.testing.assert_array_equal(moved[:3, :3], start[:3, :3])


def test_rank_without_photometry_takes_the_lowest_residual_and_flags_admissibility():
    P = _box()
    obj = MotionObjective(P, P, ObjectiveConfig(geometric_tolerance=0.5))
    best, terms = obj.rank({"exact": np.eye(4), "off": _shift([0, 0, 0.004])})
    assert best == "exact" and terms["exact"]["admissible"] and not terms["off"]["admissible"]
    assert terms["exact"]["geometric"] < 1e-9 < terms["off"]["geometric"]


def test_selection_views_are_spread_and_disjoint():
    rows = spread_rows(81, 8)
    assert len(rows) == 8 and rows[0] == 0 and rows[-1] == 80

    class Views:  # the two methods split_selection uses
        def __init__(self, idx):
            self.idx = np.asarray(idx)

        def __len__(self):
            return len(self.idx)

        def subset(self, rows):
            return Views(self.idx[np.asarray(rows)])

    pool, sel = split_selection(Views(np.arange(25)), 8)
    assert len(sel) == 8 and len(pool) == 17 and not set(pool.idx) & set(sel.idx)
    pool, sel = split_selection(Views(np.arange(10)), 8)
    assert sel is None and len(pool) == 10


def _rot_z(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    M = np.eye(4)
    M[:2, :2] = [[c, -s], [s, c]]
    return M


def test_blend_weights_are_the_gap_in_standard_errors_of_the_per_view_difference():
    import statistics

    from lift_nb.method.objective import blend_weights

    rng = np.random.default_rng(3)
    base = rng.uniform(0.03, 0.05, 8)
    near = base + 0.001 + rng.normal(0, 0.002, 8)  # within the views' spread of the best
    far = base + 0.02 + rng.normal(0, 0.002, 8)  # many standard errors worse
    losses = {"a": base.mean(), "b": near.mean(), "c": far.mean()}
    w = blend_weights(losses, {"a": base, "b": near, "c": far})
    for name, v in (("b", near), ("c", far)):
        se = statistics.stdev(list(v - base)) / 8 ** 0.5
        assert np.isclose(w[name], np.exp(-0.5 * ((v.mean() - base.mean()) / se) ** 2))
    assert w["a"] == 1.0 and 0.05 < w["b"] <= 1.0 and w["c"] < 1e-6
    # no per-view values: the lowest loss alone
    assert blend_weights(losses, {"a": None, "b": None, "c": None}) == {"a": 1.0, "b": 0.0, "c": 0.0}


def test_blend_poses_averages_rotation_and_translation_and_skips_zero_weights():
    from lift_nb.method.objective import blend_poses

    A, B, C = _rot_z(4) @ _shift([0.01, 0, 0]), _rot_z(-4) @ _shift([-0.01, 0, 0]), _rot_z(60)
    A[:3, 3], B[:3, 3] = [0.01, 0.0, 0.5], [-0.01, 0.0, 0.5]
    M = blend_poses({"a": A, "b": B, "c": C}, {"a": 1.0, "b": 1.0, "c": 0.0})
    np.testing.assert_allclose(M[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(M[:3, 3], [0.0, 0.0, 0.5], atol=1e-12)
    R = blend_poses({"a": A, "b": B}, {"a": 3.0, "b": 1.0})[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    angle = np.degrees(np.arctan2(R[1, 0], R[0, 0]))
    assert 1.9 < angle < 2.1  # 3:1 between +4° and −4°: +2° (the chordal mean, to second order)


def test_a_blended_decision_moves_continuously_where_the_lowest_loss_flips():
    """Two candidates whose losses cross: argmin jumps from one to the other, the blend moves a little."""
    P = _box()
    a, b = _shift([0.0005, 0, 0]), _shift([-0.0005, 0, 0])
    views_a = 0.04 + np.random.default_rng(0).normal(0, 0.003, 8)
    spread = 0.001 * (np.arange(8) - 3.5)  # the views disagree on the difference: it has a standard error

    def decided(eps, consensus):
        def photometric(rel):
            v = views_a if rel[0, 3] > 0 else views_a + eps + spread
            return float(v.mean()), v

        obj = MotionObjective(P, P, ObjectiveConfig(consensus=consensus), photometric_fn=photometric)
        return obj.decide({"a": a, "b": b})[0][0, 3]

    lo, hi = decided(-1e-5, "argmin"), decided(1e-5, "argmin")
    assert abs(lo - hi) > 9e-4  # the winner flipped: a 1 mm jump
    lo, hi = decided(-1e-5, "blend"), decided(1e-5, "blend")
    assert abs(lo - hi) < 2e-5 and abs(lo) < 1e-4  # both weigh about 1: the middle, both times


def _turn_about(centre, axis, deg):
    from lift_nb.geometry import rotvec_to_matrix

    M = np.eye(4)
    M[:3, :3] = rotvec_to_matrix(np.radians(deg) * np.asarray(axis, dtype=np.float64))
    M[:3, 3] = centre - M[:3, :3] @ centre
    return M


def test_a_tied_flip_is_not_blended_with_the_winner():
    """A near-symmetric object's flip ties with the winner on the image and the points: blending the
    two would give a pose half-way, which is neither; it is left out, and the near candidate blended."""
    from lift_nb.geometry import rotation_angle_deg

    P, Q = _box(), _box(seed=1)  # two samplings of one box: no candidate fits exactly
    centre = np.array([0.02, -0.01, 0.5])
    candidates = {"a": np.eye(4), "near": _turn_about(centre, [0, 1, 0], 0.4),
                  "flip": _turn_about(centre, [0, 0, 1], 180.0)}  # the box onto itself
    views = 0.04 + 0.002 * np.sin(np.arange(8.0))

    def photometric(rel):
        turned = float(rotation_angle_deg(rel[:3, :3])) > 0.1  # a's loss, plus a tie within the views' spread
        wobble = np.cos(np.arange(8.0))
        v = views + turned * (1e-6 + 1e-4 * (wobble - wobble.mean()))
        return float(v.mean()), v

    def decide(cfg):
        return MotionObjective(P, Q, cfg, photometric_fn=photometric).decide(candidates)

    pose, best, terms = decide(ObjectiveConfig())
    assert best == "a" and terms["flip"]["admissible"] and terms["flip"]["weight"] == 0.0
    assert terms["flip"]["blend_excluded_deg"] > 179 and terms["near"]["weight"] > 0.9, terms
    assert 0.1 < rotation_angle_deg(pose[:3, :3]) < 0.3  # a and near averaged: about 0.2 degrees

    def moved_mm(M):
        return 1000 * np.linalg.norm(P @ M[:3, :3].T + M[:3, 3] - P, axis=1).mean()

    assert moved_mm(pose) < 0.5
    # blended in, the flip's rotation is outvoted (the chordal mean of I, I and a half-turn is I) but
    # a third of its translation (the half-turn about the box's centre moves the origin 45 mm) stays
    mixed, _, _ = decide(ObjectiveConfig(blend_max_deg=180.0))
    assert moved_mm(mixed) > 10


def test_per_view_losses_are_each_views_own_loss():
    import torch

    from lift_nb.refine.pose import masked_l1_dice, masked_l1_dice_per_view
    from lift_nb.views import ViewSet

    g = torch.Generator().manual_seed(0)
    V, H, W = 3, 6, 5
    views = ViewSet(torch.rand(V, H, W, 3, generator=g), torch.rand(V, H, W, generator=g) > 0.5,
                    torch.eye(4).repeat(V, 1, 1), torch.eye(3), np.arange(V))

    class Out:
        rgb = torch.rand(V, H, W, 3, generator=g)
        alpha = torch.rand(V, H, W, generator=g)

    per = masked_l1_dice_per_view(Out, views, 0.5)
    for v in range(V):
        one = views.subset(np.array([v]))

        class OutV:
            rgb, alpha = Out.rgb[v:v + 1], Out.alpha[v:v + 1]

        assert torch.isclose(per[v], masked_l1_dice(OutV, one, 0.5))


def test_the_objective_scores_two_frames_gaussians_by_the_render_it_is_told(monkeypatch):
    """objective.render picks the photometric term of two Gaussian sets: "apart" (each set alone in
    the other frame's views, the default) or "union" (the refinement's joint render)."""
    import pytest

    import lift_nb.method.objective as objective
    from lift_nb.errors import LiftDataError

    calls = []
    for name in ("apart_loss", "joint_loss"):
        monkeypatch.setattr(objective, name, lambda *a, _n=name, **k: calls.append(_n) or (0.1, np.ones(2)))
    P = _box()
    for render, expected in (("apart", "apart_loss"), ("union", "joint_loss"), (None, "apart_loss")):
        cfg = ObjectiveConfig() if render is None else ObjectiveConfig(render=render)
        obj = MotionObjective(P, P, cfg, ref_gaussians=object(), curr_gaussians=object(), selection=(None, None))
        assert obj.terms(np.eye(4))["photometric"] == 0.1 and calls[-1] == expected
    with pytest.raises(LiftDataError, match="objective.render"):
        ObjectiveConfig(render="magic").check()
