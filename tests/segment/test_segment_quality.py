"""IoU per subview and cross-view consistency against independent computations; the plausibility check
on a consistent step and on planted jumps."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.segment import cross_view_consistency, iou_per_view, propagate_mask, summarise
from lift_nb.segment.quality import AREA_RATIO_MAX, CONSISTENCY_MIN, PRIOR_IOU_MIN, plausibility


def test_iou_matches_a_direct_count(rng):
    a = rng.random((3, 4, 20, 30)) > 0.5
    b = rng.random((3, 4, 20, 30)) > 0.6
    iou = iou_per_view(a, b)
    for s in range(3):
        for t in range(4):
            inter = np.logical_and(a[s, t], b[s, t]).sum()
            union = np.logical_or(a[s, t], b[s, t]).sum()
            assert iou[s, t] == pytest.approx(inter / union)


def test_iou_edge_cases():
    z = np.zeros((2, 5, 5), bool)
    o = np.ones((2, 5, 5), bool)
    np.testing.assert_array_equal(iou_per_view(z, z), [1.0, 1.0])
    np.testing.assert_array_equal(iou_per_view(z, o), [0.0, 0.0])
    with pytest.raises(LiftDataError, match="shape"):
        iou_per_view(z, o[:, :4])


def test_summarise_finds_the_worst_view():
    v = np.ones((3, 3))
    v[2, 0] = 0.4
    s = summarise(v)
    assert s["min"] == 0.4 and s["argmin"] == (2, 0) and s["mean"] == pytest.approx((8 + 0.4) / 9)


def test_consistent_masks_score_one_and_a_shifted_view_scores_its_overlap():
    H, W = 50, 60
    centre = np.zeros((H, W), bool)
    centre[15:35, 20:40] = True               # 20 × 20 square
    d = np.where(centre, 1.0, 0.25)
    masks = propagate_mask(centre, d, (3, 3), close_px=1)
    c = cross_view_consistency(masks, d)
    np.testing.assert_allclose(c.iou, 1.0)
    # A fronto-parallel scene (one disparity): moving view (0, 2)'s mask 3 px right moves its pull-back
    # 3 px right too, so against the centre its IoU is 20·17 / (20·23).
    d = np.full((H, W), 1.0)
    masks = propagate_mask(centre, d, (3, 3), close_px=1)
    bad = masks.copy()
    bad[0, 2] = np.roll(masks[0, 2], 3, axis=1)
    c2 = cross_view_consistency(bad, d)
    assert c2.iou[0, 2] == pytest.approx(17 / 23)
    others = np.ones((3, 3), bool)
    others[0, 2] = False
    np.testing.assert_allclose(c2.iou[others], 1.0)
    assert c2.min == pytest.approx(17 / 23) and 0 < c2.visible_fraction.min() <= 1


def test_ground_truth_masks_are_consistent(procedural_lf, exact_disparity):
    c = cross_view_consistency(procedural_lf.masks, exact_disparity)
    # Exact masks of a real 3D box agree up to anti-aliased edges and uncovered side faces.
    assert c.mean > 0.95 and c.min > 0.93
    assert c.iou[procedural_lf.centre_index] == 1.0


# --- plausibility -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_frames():
    """Two frames of the procedural box, one step of `procedural_trajectory` apart (4 mm, 1.7°),
    with exact masks and the second frame's exact disparity."""
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory

    scene = ProceduralScene()
    poses = procedural_trajectory(2)
    a, b = scene.render(poses[0]), scene.render(poses[1])
    return a.masks, b.masks, b.depth_to_disparity(b.depth)


def test_plausibility_passes_a_consistent_step(two_frames):
    prev, cur, d = two_frames
    q = plausibility(cur, prev, d)
    # Measured: area ratio 1.004, prior IoU 0.92, consistency 0.973 (exact masks of a real box).
    assert q["ok"] and q["flags"] == [], q
    assert 1 / AREA_RATIO_MAX < q["area_ratio"] < AREA_RATIO_MAX
    assert q["prior_iou"] > PRIOR_IOU_MIN and q["consistency_mean"] > CONSISTENCY_MIN
    assert q["empty_views"] == 0


def test_plausibility_flags_a_planted_area_jump(two_frames):
    import cv2

    prev, cur, d = two_frames
    k = np.ones((15, 15), np.uint8)
    grown = np.stack([[cv2.dilate(m.astype(np.uint8), k).astype(bool) for m in row] for row in cur])
    q = plausibility(grown, prev, d)
    assert q["area_ratio"] > AREA_RATIO_MAX and "area_jump" in q["flags"] and not q["ok"]
    # Shrunk to a sliver: the same flag from below, and the centre no longer overlaps the prior.
    sliver = np.zeros_like(cur)
    sliver[:, :, 30:34, 40:50] = True
    q = plausibility(sliver, prev)
    assert q["area_ratio"] < 1 / AREA_RATIO_MAX and {"area_jump", "low_prior_iou"} <= set(q["flags"])
    assert q["consistency_mean"] is None  # no disparity, no consistency check


def test_plausibility_flags_a_jump_away_and_inconsistent_views(two_frames, rng):
    prev, cur, d = two_frames
    moved = np.roll(cur, 40, axis=3)  # the same masks 40 px to the right: same area, another place
    q = plausibility(moved, prev)
    assert q["flags"] == ["low_prior_iou"] and q["prior_iou"] < PRIOR_IOU_MIN
    scrambled = cur.copy()
    for s in range(9):
        for t in range(9):
            if (s, t) != (4, 4):
                scrambled[s, t] = np.roll(cur[s, t], tuple(rng.integers(-12, 13, 2)), axis=(0, 1))
    q = plausibility(scrambled, prev, d)
    assert "low_consistency" in q["flags"] and q["consistency_mean"] < CONSISTENCY_MIN
    empty = cur.copy()
    empty[0, 0] = False
    assert "empty_views" in plausibility(empty, prev)["flags"]
    # A centre-view prior works too.
    assert plausibility(cur, prev[4, 4])["ok"]
    with pytest.raises(LiftDataError, match="prior masks must have shape"):
        plausibility(cur, prev[:, :, :10])
