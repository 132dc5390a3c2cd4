"""IoU per subview and cross-view consistency against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.segment import cross_view_consistency, iou_per_view, propagate_mask, summarise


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
