"""Foundation backend plumbing with tiny randomly initialised Grounding DINO and SAM2 models.

The models are saved with save_pretrained and loaded back through from_pretrained(local_files_only=True),
so the real loading path runs. With random weights only the plumbing is checked: shapes and dtypes,
the torchvision-free pre/post-processing against independent computations, the box → prompt mapping,
and that a given model gives a deterministic mask equal to a direct call of the model.
"""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.segment import FoundationConfig, mask_to_box, segment_lightfield, view_boxes
from lift_nb.segment.foundation import (
    detect_box,
    detector_text,
    load_foundation_models,
    sam_postprocess,
    sam_preprocess,
    sam_scale_boxes,
)
from lift_nb.segment.prompts import clip_box, dilate_box
from lift_nb.segment.propagate import grid_offsets

torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def models(tiny_model_dir):
    return load_foundation_models(FoundationConfig(model_dir=str(tiny_model_dir), device="cpu"))


def test_sam_preprocess_matches_opencv_and_normalises():
    import cv2

    rng = np.random.default_rng(1)
    img = rng.random((2, 12, 16, 3)).astype(np.float32)
    mean, std = (0.4, 0.5, 0.6), (0.2, 0.25, 0.3)
    px = sam_preprocess(img, 64, mean, std).numpy()
    assert px.shape == (2, 3, 64, 64) and px.dtype == np.float32
    for b in range(2):
        up = cv2.resize(img[b], (64, 64), interpolation=cv2.INTER_LINEAR)  # half-pixel centres, like torch
        ref = (up - np.array(mean, np.float32)) / np.array(std, np.float32)
        np.testing.assert_allclose(px[b].transpose(1, 2, 0), ref, atol=2e-5)


def test_sam_box_scaling():
    b = sam_scale_boxes(np.array([[10.0, 20.0, 30.0, 40.0]]), height=50, width=100, size=64)
    np.testing.assert_allclose(b, [[6.4, 25.6, 19.2, 51.2]])


def test_sam_postprocess_picks_the_best_candidate_and_upsamples():
    import cv2

    low = torch.full((1, 1, 3, 8, 8), -5.0)
    low[0, 0, 1, 2:6, 3:7] = 5.0         # candidate 1: a square
    low[0, 0, 0] = 5.0                   # candidate 0: everything, lower predicted IoU
    iou = torch.tensor([[[0.2, 0.9, 0.1]]])
    masks, chosen, scores = sam_postprocess(low, iou, 24, 32)
    assert masks.shape == (1, 24, 32) and masks.dtype == bool
    assert chosen.tolist() == [1] and scores[0] == pytest.approx(0.9)
    ref = cv2.resize(low[0, 0, 1].numpy(), (32, 24), interpolation=cv2.INTER_LINEAR) > 0
    np.testing.assert_array_equal(masks[0], ref)


def test_detector_text():
    assert detector_text("  A Red   Mug ") == "a red mug."
    assert detector_text("box.") == "box."


def test_models_load_from_a_local_folder(models, tiny_model_dir):
    assert models.sources["detector"].endswith("grounding-dino")
    assert models.sam_size == 64 and models.device == "cpu"
    assert not models.detector.training and not models.sam.training


def test_missing_weights_fail_clearly(tmp_path):
    with pytest.raises(LiftDataError, match="does not exist"):
        load_foundation_models(FoundationConfig(model_dir=str(tmp_path / "nope")))
    (tmp_path / "m").mkdir()
    with pytest.raises(LiftDataError, match="no grounding-dino/ subfolder"):
        load_foundation_models(FoundationConfig(model_dir=str(tmp_path / "m")))
    (tmp_path / "m" / "grounding-dino").mkdir()
    (tmp_path / "m" / "sam2").mkdir()
    with pytest.raises(LiftDataError, match="without downloading"):
        load_foundation_models(FoundationConfig(model_dir=str(tmp_path / "m")))


def test_detection_gives_the_best_box_or_a_clear_error(models, small_lf):
    cfg = FoundationConfig(box_threshold=0.0, text_threshold=0.0)
    box, score, n = detect_box(models, small_lf.centre_view(), "box", cfg)
    assert n >= 1 and 0 <= score <= 1
    x0, y0, x1, y1 = box
    assert -0.5 <= x0 <= x1 <= small_lf.W - 0.5 and -0.5 <= y0 <= y1 <= small_lf.H - 0.5
    with pytest.raises(LiftDataError, match="found no 'box'"):
        detect_box(models, small_lf.centre_view(), "box", FoundationConfig(box_threshold=1.01))


def _direct_sam(models, image, box):
    """Independent path: the model called on one view with the expected scaled box."""
    H, W = image.shape[:2]
    px = sam_preprocess(image[None], models.sam_size, models.sam_mean, models.sam_std)
    bx = torch.tensor(sam_scale_boxes(np.asarray(box)[None], H, W, models.sam_size), dtype=torch.float32)[:, None]
    with torch.no_grad():
        out = models.sam(pixel_values=px, input_boxes=bx, multimask_output=True)
    return sam_postprocess(out.pred_masks, out.iou_scores, H, W)[0][0]


def test_text_prompt_to_masks_in_every_view(models, small_lf):
    cfg = FoundationConfig(box_threshold=0.0, text_threshold=0.0, device="cpu")
    disp = small_lf.depth_to_disparity(small_lf.depth)
    res = segment_lightfield(small_lf, "foundation", prompt="box", config=cfg, disparity=disp, models=models)
    S, T, H, W = small_lf.S, small_lf.T, small_lf.H, small_lf.W
    assert res.masks.shape == (S, T, H, W) and res.masks.dtype == bool
    assert res.info["seed"] == "text" and res.info["disparity_from"] == "map"
    # The centre view is prompted with the detector's box.
    det_box, _, _ = detect_box(models, small_lf.centre_view(), "box", cfg)
    np.testing.assert_allclose(res.info["centre_box"], det_box, atol=1e-4)
    # Every other view: the centre mask's tight box moved by the median disparity, clipped.
    d_med = float(np.median(disp[res.centre_mask]))
    assert res.info["median_disparity"] == pytest.approx(d_med)
    moved = view_boxes(mask_to_box(res.centre_mask), grid_offsets(S, T), d_med)
    for s in range(S):
        for t in range(T):
            if (s, t) == small_lf.centre_index:
                continue
            expected = clip_box(moved[s, t], W, H)
            np.testing.assert_allclose(res.info["view_boxes"][s, t], expected)
            # Batched masks equal a direct single-view call of the model with that box.
            np.testing.assert_array_equal(res.masks[s, t], _direct_sam(models, small_lf.images[s, t], expected))
    # Deterministic for a given model.
    again = segment_lightfield(small_lf, "foundation", prompt="box", config=cfg, disparity=disp, models=models)
    np.testing.assert_array_equal(again.masks, res.masks)


def test_box_prompt_and_previous_seeding(models, small_lf):
    cfg = FoundationConfig(device="cpu", disparity_source="match")
    S, T, H, W = small_lf.S, small_lf.T, small_lf.H, small_lf.W
    first = segment_lightfield(small_lf, "foundation", prompt=(8, 6, 40, 30), config=cfg, models=models)
    assert first.info["seed"] == "box" and first.info["disparity_from"] == "matching"
    np.testing.assert_allclose(first.info["centre_box"], (8, 6, 40, 30))
    # Previous masks: each view is prompted with its own previous box grown by the margin.
    prev = small_lf.masks
    res = segment_lightfield(small_lf, "foundation", config=cfg, previous=prev, models=models)
    assert res.info["seed"] == "previous"
    for s in range(S):
        for t in range(T):
            expected = dilate_box(mask_to_box(prev[s, t]), cfg.seed_margin_px, cfg.seed_margin_frac, W, H)
            np.testing.assert_allclose(res.info["view_boxes"][s, t], expected)


def test_foundation_needs_text_or_box(models, small_lf):
    with pytest.raises(LiftDataError, match="text prompt or a box"):
        segment_lightfield(small_lf, "foundation", prompt=(10, 10), config=FoundationConfig(device="cpu"),
                           models=models)
    with pytest.raises(LiftDataError, match="text prompt or a box"):
        segment_lightfield(small_lf, "foundation", config=FoundationConfig(device="cpu"), models=models)


def test_lift_track_runs_the_foundation_backend_from_a_model_dir(tiny_model_dir, tmp_path, capsys):
    """`lift track --segmentation foundation --model-dir DIR` loads the models once from the folder
    and segments every frame with them (the tiny random models: the masks are arbitrary, so only the
    plumbing is checked; icp-only keeps it cheap)."""
    import json

    from lift_nb.cli import main
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    seq = write_procedural_sequence(tmp_path / "seq", 2, ProceduralScene(size=(48, 36), views=(5, 5)),
                                    procedural_trajectory(2))
    out = tmp_path / "run"
    rc = main(["track", str(seq), "--out", str(out), "--method", "lift-icp-only", "--depth", "sensor",
               "--depth-source", "gt", "--segmentation", "foundation", "--model-dir", str(tiny_model_dir),
               "--prompt", "box", "--set", "segment.foundation.device=cpu",
               "--set", "segment.foundation.box_threshold=0", "--set", "segment.foundation.text_threshold=0"])
    err = capsys.readouterr().err
    assert "Traceback" not in err and "AttributeError" not in err
    assert rc == 0, err
    records = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert [r["info"]["segment"]["backend"] for r in records] == ["foundation", "foundation"]
    assert records[0]["info"]["segment"]["seed"] == "text" and records[1]["info"]["segment"]["seed"] == "previous"
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["segment"]["foundation"]["model_dir"] == str(tiny_model_dir)
