"""The support plane, the suppressed disparity, grouping, and the object-disparity fill, on maps with
known answers; lf-grabcut on a box standing on a table (the case the plain nearest layer gets wrong)."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.segment import LFGrabCutConfig, iou_per_view, nearest_compact_layer, segment_lightfield
from lift_nb.segment.auto import AutoPromptConfig, SupportConfig, fit_support_plane, support_suppressed
from lift_nb.segment.propagate import fill_object_disparity


def floor_scene(noise: float = 0.02, seed: int = 0):
    """(60, 80) disparity: a wall (1.0) above row 25, a floor d = 0.05·(y − 25) + 1.0 below it, and a
    12 × 16 object standing on the floor (front face at the floor's disparity of its contact row 45),
    with Gaussian noise."""
    H, W = 60, 80
    ys = np.mgrid[0:H, 0:W][0].astype(np.float64)
    d = np.where(ys < 25, 1.0, 0.05 * (ys - 25) + 1.0)
    obj = np.zeros((H, W), bool)
    obj[34:46, 32:48] = True
    d[obj] = 0.05 * (45 - 25) + 1.0
    d += np.random.default_rng(seed).normal(0, noise, d.shape)
    return d, obj


def test_support_plane_is_recovered():
    d, obj = floor_scene()
    plane = fit_support_plane(d)
    assert plane is not None
    ys = np.mgrid[0:60, 0:80][0]
    floor = (ys >= 25) & ~obj
    # The wall rows just above the floor's far edge are within the inlier band too and tilt the fit
    # a little: over 20 noise draws the plane is off the true floor by at most 0.019 px/step (b 0.0492
    # to 0.0494 for 0.05). What matters is that it stays well inside `above_tol` (0.2).
    err = np.abs(plane.disparity(60, 80) - (0.05 * (ys - 25) + 1.0))[floor]
    assert err.max() < 0.05, err.max()
    assert abs(plane.coef[0]) < 1e-4
    assert plane.inlier_frac == pytest.approx(floor.mean(), abs=0.05)


def test_no_support_without_a_floor(procedural_lf, exact_disparity):
    # A box before a wall facing the camera: no plane recedes upwards (a slanted plane through the
    # wall and the box spans too little disparity and misses the bottom rows).
    assert fit_support_plane(exact_disparity) is None
    assert fit_support_plane(np.full((40, 50), 2.0)) is None
    assert fit_support_plane(floor_scene()[0], config=SupportConfig(enabled=False)) is None


def test_suppressed_disparity_leaves_the_object_nearest():
    d, obj = floor_scene(noise=0.0)
    plane = fit_support_plane(d)
    g, above = support_suppressed(d, plane, 0.2)
    floor_front = np.zeros_like(obj)
    floor_front[50:] = True  # the floor in front of the object, nearer than it
    assert d[floor_front].min() > d[obj].max()
    assert not above[floor_front].any()
    # An upright face meets the floor at its contact row (45) and stays within above_tol of it for
    # above_tol / slope = 4 rows above that: rows 34–40 stand above the floor, 41–45 count as floor
    # (give or take one row for the fit's tilt; lf_grabcut grows the box by these rows).
    rows_above = int(above[34:46, 40].sum())
    assert abs(rows_above - 7) <= 1, rows_above
    assert g[floor_front].max() < g[obj & above].min()
    # The nearest layer of the plain disparity is the floor, which touches the border; on the
    # suppressed map it is the object's part above the floor, exactly.
    region, _ = nearest_compact_layer(g)
    np.testing.assert_array_equal(region, obj & above)


def test_grouping_joins_a_nearby_piece_at_the_same_disparity():
    d = np.full((60, 80), 1.0)
    d[10:30, 10:40] = 3.0    # the object's top
    d[33:44, 12:38] = 3.1    # a patch of its front, 3 px below (reach: 0.15 · 30 = 4.5 px), same depth
    d[40:50, 60:70] = 3.0    # another object, far to the side
    region, info = nearest_compact_layer(d)
    assert info["grouped"] == 1
    assert region[20, 20] and region[40, 20] and not region[45, 65]
    assert info["core"].sum() == 20 * 30
    alone, info0 = nearest_compact_layer(d, config=AutoPromptConfig(group_disparity_tol=0.0))
    assert info0["grouped"] == 0 and not alone[40, 20]


def test_object_fill_lifts_a_reflection_and_keeps_the_rim():
    H, W = 40, 50
    xs = np.mgrid[0:H, 0:W][1].astype(np.float64)
    true = 4.0 + 0.02 * xs                       # a planar face
    mask = np.zeros((H, W), bool)
    mask[8:32, 10:40] = True
    d = np.where(mask, true, 1.0)
    dip = np.zeros_like(mask)
    dip[14:26, 18:32] = True
    d[dip] -= 1.0                                # a reflection reads 1 px/step too far
    out = fill_object_disparity(d, mask, ring_px=2)
    np.testing.assert_array_equal(out[~mask], d[~mask])
    rim = mask & ~np.pad(np.ones((20, 26), bool), ((10, 10), (12, 12)))
    np.testing.assert_array_equal(out[rim], d[rim])
    # The filled dip is smooth from the surrounding face: within 0.1 of the truth (the face is
    # linear, and the fill is harmonic where it lifts).
    assert np.abs(out[dip] - true[dip]).max() < 0.1
    assert np.abs(out[mask] - true[mask]).max() < 0.1


def test_object_fill_on_an_empty_mask_is_a_copy():
    d = np.random.default_rng(0).random((10, 12))
    out = fill_object_disparity(d, np.zeros((10, 12), bool))
    np.testing.assert_array_equal(out, d)


# --- lf-grabcut on the tabletop ---------------------------------------------------------------------
def test_tabletop_automatic_prompt(tabletop_lf):
    lf = tabletop_lf
    d = lf.depth_to_disparity(lf.depth)
    res = segment_lightfield(lf, "lf-grabcut", disparity=d)
    iou = iou_per_view(res.masks, lf.masks)
    # Measured 0.979 mean / 0.957 min here, 0.972–0.979 / 0.947–0.958 with the box moved by up to
    # ±2 cm; bounds ~0.02 under the lowest.
    assert iou.mean() > 0.95 and iou.min() > 0.93, (iou.mean(), iou.min())
    assert res.info["seed"] == "auto" and res.info["support"] is not None
    again = segment_lightfield(lf, "lf-grabcut", disparity=d)
    np.testing.assert_array_equal(again.masks, res.masks)  # GrabCut's k-means is seeded


def test_tabletop_needs_the_support_plane(tabletop_lf):
    # Without the support the table in front of the box is the nearest layer; it touches the border,
    # and the layer that holds the box merges with it, so there is nothing compact to find.
    lf = tabletop_lf
    cfg = LFGrabCutConfig()
    cfg.support.enabled = False
    with pytest.raises(LiftDataError, match="no compact near region"):
        segment_lightfield(lf, "lf-grabcut", disparity=lf.depth_to_disparity(lf.depth), config=cfg)


def test_tabletop_holds_when_the_box_moves(tabletop_lf, tabletop_renderer):
    lf0 = tabletop_lf
    d0 = lf0.depth_to_disparity(lf0.depth)
    first = segment_lightfield(lf0, "lf-grabcut", disparity=d0)
    for box_x in (0.02, -0.02):  # ±2 cm ≈ ±7 px in the centre view
        lf = tabletop_renderer(box_x=box_x)
        d = lf.depth_to_disparity(lf.depth)
        for prior in (first.masks, lf0.masks):   # own previous masks, the previous ground truth
            res = segment_lightfield(lf, "lf-grabcut", previous=prior, disparity=d)
            iou = iou_per_view(res.masks, lf.masks)
            assert res.info["seed"] == "previous"
            # Measured 0.959–0.979 mean / 0.934–0.957 min over box_x in ±1, ±2 cm, both priors. The
            # centre mask is then within 1 % of exact; the views are limited by the propagation
            # itself (the exact centre mask propagated: 0.966 / 0.933 at +1 cm): at 96×72 the box's
            # side faces that the centre view does not see are a large share of it.
            assert iou.mean() > 0.94 and iou.min() > 0.915, (box_x, iou.mean(), iou.min())


def test_tabletop_with_a_reflection_on_the_box(tabletop_lf):
    # A patch of the box's front face (128 of its 816 pixels) reads as far as the wall, as a
    # reflection does. GrabCut still finds the face by colour; the object-disparity fill keeps the
    # patch with the face in every view.
    import cv2

    lf = tabletop_lf
    d = lf.depth_to_disparity(lf.depth)
    m = lf.masks[4, 4]
    patch = np.zeros_like(m)
    patch[47:55, 40:56] = True
    patch &= cv2.erode(m.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    d[patch] = d[~m].min()
    filled = iou_per_view(segment_lightfield(lf, "lf-grabcut", disparity=d).masks, lf.masks)
    plain = iou_per_view(segment_lightfield(lf, "lf-grabcut", disparity=d,
                                            config=LFGrabCutConfig(fill_object=False)).masks, lf.masks)
    # Measured 0.971 / 0.953 with the fill, 0.956 / 0.915 without (the clean scene: 0.979 / 0.957).
    assert filled.mean() > 0.95 and filled.min() > 0.93, (filled.mean(), filled.min())
    assert filled.min() > plain.min() + 0.02
