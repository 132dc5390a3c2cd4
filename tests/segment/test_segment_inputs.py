"""Bad input: a clear LiftDataError or an explicit flag, never a traceback from deep inside numpy."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.lightfield import LightField
from lift_nb.segment import FoundationConfig, LFGrabCutConfig, parse_prompt, segment_lightfield


@pytest.mark.parametrize("prompt, match", [
    ((10, 10, 200, 20), "outside"),
    ((-5, 10, 20, 20), "outside"),
    ((30, 10, 20, 20), "degenerate"),
    ((100, 10), "outside"),
    ((10, -3), "outside"),
    ((1, 2, 3), "neither a box"),
    ((1, np.nan), "NaN"),
    ("   ", "empty"),
    ({"box": (1, 2, 3, 4), "point": (1, 2)}, "exactly one"),
    (object(), "cannot read"),
])
def test_bad_prompts(prompt, match):
    with pytest.raises(LiftDataError, match=match):
        parse_prompt(prompt, 96, 72)


def test_good_prompts():
    assert parse_prompt(None, 96, 72).kind == "auto"
    assert parse_prompt("A Mug", 96, 72).text == "A Mug"
    assert parse_prompt((1, 2, 3, 4), 96, 72).box == (1.0, 2.0, 3.0, 4.0)
    assert parse_prompt({"point": (5, 6)}, 96, 72).point == (5.0, 6.0)
    assert parse_prompt((-0.5, -0.5, 95.5, 71.5), 96, 72).kind == "box"


def test_unknown_backend_and_wrong_config(procedural_lf, exact_disparity):
    with pytest.raises(LiftDataError, match="unknown segmentation backend"):
        segment_lightfield(procedural_lf, "sam3")
    with pytest.raises(LiftDataError, match="LFGrabCutConfig"):
        segment_lightfield(procedural_lf, "lf-grabcut", config=FoundationConfig(), disparity=exact_disparity)
    with pytest.raises(LiftDataError, match="refine"):
        LFGrabCutConfig(refine="magic").validate()


def test_text_prompt_is_not_for_lf_grabcut(procedural_lf, exact_disparity):
    with pytest.raises(LiftDataError, match="foundation"):
        segment_lightfield(procedural_lf, "lf-grabcut", prompt="box", disparity=exact_disparity)


def test_box_outside_the_image_is_rejected(procedural_lf, exact_disparity):
    with pytest.raises(LiftDataError, match="outside the 96x72 image"):
        segment_lightfield(procedural_lf, "lf-grabcut", prompt=(50, 10, 120, 40), disparity=exact_disparity)


def test_wrong_disparity(procedural_lf):
    with pytest.raises(LiftDataError, match=r"shape \(H, W\)"):
        segment_lightfield(procedural_lf, "lf-grabcut", disparity=np.zeros((10, 10)))
    with pytest.raises(LiftDataError, match="no finite value"):
        segment_lightfield(procedural_lf, "lf-grabcut", disparity=np.full((72, 96), np.nan))


def test_depth_source_without_depth(procedural_lf):
    lf = LightField(images=procedural_lf.images, K=procedural_lf.K, baseline=procedural_lf.baseline)
    with pytest.raises(LiftDataError, match="depth"):
        segment_lightfield(lf, "lf-grabcut", config=LFGrabCutConfig(disparity_source="depth"))
    with pytest.raises(LiftDataError, match="needs a per-pixel disparity"):
        segment_lightfield(lf, "lf-grabcut", config=LFGrabCutConfig(disparity_source="match"))


def test_previous_masks_checked(procedural_lf, exact_disparity):
    with pytest.raises(LiftDataError, match="previous masks must have shape"):
        segment_lightfield(procedural_lf, "lf-grabcut", previous=np.zeros((9, 9, 10, 10), bool),
                           disparity=exact_disparity)
    with pytest.raises(LiftDataError, match="centre mask is empty"):
        segment_lightfield(procedural_lf, "lf-grabcut", previous=np.zeros((9, 9, 72, 96), bool),
                           disparity=exact_disparity)


def test_gt_backend_errors_and_flags(procedural_lf):
    lf = LightField(images=procedural_lf.images, K=procedural_lf.K, baseline=procedural_lf.baseline)
    with pytest.raises(LiftDataError, match="ground-truth masks"):
        segment_lightfield(lf, "gt")
    lf.masks = np.zeros(lf.images.shape[:4], bool)
    with pytest.raises(LiftDataError, match="empty in every view"):
        segment_lightfield(lf, "gt")
    masks = procedural_lf.masks.copy()
    masks[0, 3] = False
    masks[8, 8] = True
    lf.masks = masks
    res = segment_lightfield(lf, "gt")
    assert res.info["empty_views"] == [(0, 3)] and res.info["full_views"] == [(8, 8)]
    assert not res.ok


def test_no_object_to_find():
    # A flat, textureless scene at one depth: the automatic prompt has nothing to offer.
    lf = LightField(images=np.full((3, 3, 30, 40, 3), 0.5, np.float32), K=np.eye(3), baseline=0.005)
    with pytest.raises(LiftDataError, match="no compact near region"):
        segment_lightfield(lf, "lf-grabcut", disparity=np.ones((30, 40)))


def test_grabcut_cannot_find_an_object_in_a_flat_image():
    lf = LightField(images=np.full((3, 3, 30, 40, 3), 0.5, np.float32), K=np.eye(3), baseline=0.005)
    with pytest.raises(LiftDataError, match="GrabCut"):
        segment_lightfield(lf, "lf-grabcut", prompt=(10, 10, 20, 20), disparity=np.ones((30, 40)))


@pytest.mark.parametrize("prompt, match", [
    ("10,20,30,4O", "'4O' is not a number"),
    ("10, 20, x", "neither a box 'x0,y0,x1,y1' nor a point 'x,y'"),
    ("1,2,3", "not 3 values"),
    ("10,20,300,40", "outside the 96x72 image"),
])
def test_malformed_box_strings_give_one_line(prompt, match):
    with pytest.raises(LiftDataError, match=match) as exc:
        parse_prompt(prompt, 96, 72)
    assert "\n" not in str(exc.value)


def test_text_with_commas_is_still_text():
    assert parse_prompt("a red mug, on the left", 96, 72).kind == "text"


@pytest.mark.parametrize("point, match", [
    ((48, 20), "is on the background"),                  # the wall behind the box
    ((48, 68), "is on the supporting surface"),          # the table in front of it
])
def test_a_point_off_the_object_gives_one_line(tabletop_lf, point, match):
    d = tabletop_lf.depth_to_disparity(tabletop_lf.depth)
    with pytest.raises(LiftDataError, match=match) as exc:
        segment_lightfield(tabletop_lf, "lf-grabcut", prompt=point, disparity=d)
    assert "\n" not in str(exc.value) and f"({point[0]}, {point[1]})" in str(exc.value)


@pytest.mark.parametrize("point", [(45, 50), (52, 58)], ids=["face", "contact band"])
def test_a_point_on_the_object_works(tabletop_lf, point):
    from lift_nb.segment import iou_per_view
    from lift_nb.segment.lf_grabcut import LFGrabCutConfig as Cfg
    from lift_nb.segment.lf_grabcut import SceneGeometry

    d = tabletop_lf.depth_to_disparity(tabletop_lf.depth)
    # (52, 58) is on the box but within above_tol of the table plane (the band an upright face keeps
    # near its contact line; a shiny face reads like that all over): it is taken through the
    # automatic region whose box holds it.
    on_support = not SceneGeometry.of(d, Cfg()).above[point[1], point[0]]
    assert tabletop_lf.masks[4, 4][point[1], point[0]] and on_support == (point == (52, 58))
    res = segment_lightfield(tabletop_lf, "lf-grabcut", prompt=point, disparity=d)
    # Measured 0.971 and 0.979 (the automatic prompt: 0.979).
    assert res.info["seed"] == "point" and iou_per_view(res.masks, tabletop_lf.masks).mean() > 0.95


@pytest.mark.parametrize("prompt", ["box", "a red mug, on the left"])
def test_text_for_lf_grabcut_gives_one_line(procedural_lf, exact_disparity, prompt):
    with pytest.raises(LiftDataError, match="text prompts need backend='foundation'") as exc:
        segment_lightfield(procedural_lf, "lf-grabcut", prompt=prompt, disparity=exact_disparity)
    assert "\n" not in str(exc.value)
