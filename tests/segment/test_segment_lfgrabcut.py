"""lf-grabcut on the procedural light field, against its exact masks, and the sequence driver."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.segment import (
    LFGrabCutConfig,
    iou_per_view,
    mask_to_box,
    nearest_compact_layer,
    segment_lightfield,
    segment_sequence,
)
from lift_nb.segment.prompts import dilate_box


@pytest.mark.parametrize("prompt", [None, (25, 15, 70, 55), (48, 36)], ids=["auto", "box", "point"])
def test_lf_grabcut_matches_exact_masks_in_every_view(procedural_lf, exact_disparity, prompt):
    res = segment_lightfield(procedural_lf, "lf-grabcut", prompt=prompt, disparity=exact_disparity)
    assert res.masks.shape == procedural_lf.masks.shape and res.masks.dtype == bool
    iou = iou_per_view(res.masks, procedural_lf.masks)
    # Measured 0.960 mean / 0.935 min (0.967 / 0.954 with refine="none"); propagating the exact
    # centre mask alone reaches 0.973 / 0.959, the limit set by anti-aliased edges and uncovered sides.
    assert iou.mean() > 0.94, iou
    assert iou.min() > 0.92, iou
    assert res.info["disparity_source"] == "given" and res.ok


@pytest.mark.parametrize("refine", ["frozen", "grabcut"])
def test_refinement_modes_stay_accurate(procedural_lf, exact_disparity, refine):
    res = segment_lightfield(procedural_lf, "lf-grabcut", prompt=(25, 15, 70, 55),
                             config=LFGrabCutConfig(refine=refine), disparity=exact_disparity)
    iou = iou_per_view(res.masks, procedural_lf.masks)
    assert iou.mean() > 0.93 and iou.min() > 0.9, iou
    assert res.info["refine"] == refine


def test_disparity_object_is_accepted(procedural_lf, exact_disparity):
    class Estimate:  # the lift_nb.disparity.dense_disparity contract: .disparity and .confidence
        disparity = exact_disparity.astype(np.float32)
        confidence = np.ones_like(exact_disparity)

    res = segment_lightfield(procedural_lf, "lf-grabcut", disparity=Estimate())
    assert iou_per_view(res.masks, procedural_lf.masks).mean() > 0.94


def test_depth_disparity_source(procedural_lf):
    res = segment_lightfield(procedural_lf, "lf-grabcut", config=LFGrabCutConfig(disparity_source="depth"))
    assert res.info["disparity_source"] == "depth"
    assert iou_per_view(res.masks, procedural_lf.masks).mean() > 0.94


def test_nearest_compact_layer_is_the_object(procedural_lf, exact_disparity):
    gt = procedural_lf.masks[procedural_lf.centre_index]
    region, info = nearest_compact_layer(exact_disparity)
    precision = (region & gt).sum() / region.sum()
    recall = (region & gt).sum() / gt.sum()
    assert precision > 0.98 and recall > 0.7, (precision, recall, info)
    assert info["edge_contrast"] > 0.3


def test_nearest_layer_skips_a_nearer_floor():
    # A floor strip along the bottom edge is nearer than the object: it touches the border and must
    # not be chosen.
    H, W = 60, 80
    d = np.full((H, W), 1.0)
    d[20:35, 30:50] = 2.0     # object
    d[50:, :] = 3.0           # floor, nearest of all
    region, _ = nearest_compact_layer(d)
    assert region[25, 40] and not region[55, 40]
    assert region.sum() == 15 * 20


def test_nearest_layer_fails_clearly_on_a_flat_scene():
    with pytest.raises(LiftDataError, match="no compact near region"):
        nearest_compact_layer(np.full((40, 50), 1.0))


def test_sequence_seeds_each_frame_from_the_previous(tmp_path):
    from lift_nb.io import LiftSequence
    from lift_nb.synthetic.procedural import write_procedural_sequence

    write_procedural_sequence(tmp_path / "seq", n_frames=3)
    seq = LiftSequence(tmp_path / "seq", depth_source="gt")
    results = list(segment_sequence(seq, "lf-grabcut", prompt=(25, 15, 70, 55),
                                    disparity=lambda lf: lf.depth_to_disparity(lf.depth)))
    assert [r.info["frame"] for r in results] == [0, 1, 2]
    assert [r.info["seed"] for r in results] == ["box", "previous", "previous"]
    for k, res in enumerate(results):
        gt = seq.read_masks(k)
        iou = iou_per_view(res.masks, gt)
        assert iou.mean() > 0.93 and iou.min() > 0.9, (k, iou.mean(), iou.min())
    # Frame k+1's probable region holds frame k's centre mask grown by the motion band
    # (prior_band_px + prior_band_frac · larger box side), clipped to the image.
    cfg = LFGrabCutConfig()
    for prev, cur in itertools.pairwise(results):
        x0, y0, x1, y1 = mask_to_box(prev.centre_mask)
        band = round(cfg.prior_band_px + cfg.prior_band_frac * max(x1 - x0 + 1, y1 - y0 + 1))
        assert cur.info["prior_band_px"] == band
        grown = dilate_box((x0, y0, x1, y1), band, 0.0, 96, 72)
        box = cur.info["centre_box"]
        assert box[0] <= grown[0] and box[1] <= grown[1] and box[2] >= grown[2] and box[3] >= grown[3], (box, grown)


def test_sequence_is_lazy():
    class Frames:
        def __init__(self, lf):
            self.lf, self.loaded = lf, []

        def __len__(self):
            return 3

        def __getitem__(self, i):
            self.loaded.append(i)
            return self.lf

    from lift_nb.testing import small_procedural_lightfield

    frames = Frames(small_procedural_lightfield(size=(48, 36), views=(3, 3), supersample=1))
    it = segment_sequence(frames, "gt")
    assert frames.loaded == []
    next(it)
    assert frames.loaded == [0]


def test_gt_backend_returns_the_dataset_masks(procedural_lf):
    res = segment_lightfield(procedural_lf, "gt")
    np.testing.assert_array_equal(res.masks, procedural_lf.masks)
    assert res.masks is not procedural_lf.masks and res.info["seed"] == "gt"
