"""`foundation`: text prompt → Grounding DINO box in the centre view → SAM2 masks in every subview.

* Detection: `transformers.GroundingDinoForObjectDetection` and its processor on the centre view;
  the best-scoring box is kept, and no box raises a LiftDataError (the reference code keeps the first
  box of the top-left view and crashes). Why: lift_nb/segment/design.md#foundation-backend-detection.
* Segmentation: `transformers.Sam2Model` prompted with a box in every subview. The centre view gets
  the detector's box; every other view gets the box of the centre mask moved by the object's median
  disparity d: by (−(t − t_c)·d, −(s − s_c)·d) (docs/conventions.md). On later frames each view is
  prompted with its own previous mask's box, grown by a margin, so no detection is needed.
* No torchvision: `Sam2Processor` needs it and fails here, so pre- and post-processing are written
  out (`sam_preprocess`, `sam_scale_boxes`, `sam_postprocess`): resize to the model's square input,
  ImageNet normalisation, box coordinates scaled per axis, low-resolution logits upsampled to the
  view with `F.interpolate`, the mask with the best predicted IoU kept.
* Weights are read from local folders or the Hugging Face cache only (`local_files_only=True`); no
  download is ever attempted.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import ConfigNode, one_of
from ..errors import LiftDataError
from .prompts import clip_box, dilate_box, mask_to_box, view_boxes
from .propagate import grid_offsets, region_disparity_by_matching

DEFAULT_DETECTOR = "IDEA-Research/grounding-dino-tiny"
DEFAULT_SEGMENTER = "facebook/sam2.1-hiera-tiny"
DETECTOR_SUBDIR = "grounding-dino"
SEGMENTER_SUBDIR = "sam2"
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass
class FoundationConfig(ConfigNode):
    """Settings of the foundation backend.

    Attributes:
        model_dir: folder holding `grounding-dino/` and `sam2/` (each saved with `save_pretrained`).
        detector, segmenter: a local folder or a Hugging Face id already in the local cache; they
            override model_dir. Defaults: IDEA-Research/grounding-dino-tiny, facebook/sam2.1-hiera-tiny.
        box_threshold, text_threshold: Grounding DINO post-processing thresholds.
        device: "auto" (CUDA when present), "cpu" or "cuda".
        batch_size: views per SAM2 forward pass.
        seed_margin_px, seed_margin_frac: growth of the previous frame's boxes when seeding.
        disparity_source: "auto", "estimate", "depth" or "match" (one disparity for the object by
            matching the centre view against its neighbours, `propagate.region_disparity_by_matching`).
    """

    model_dir: str | None = None
    detector: str | None = None
    segmenter: str | None = None
    box_threshold: float = 0.25
    text_threshold: float = 0.25
    device: str = "auto"
    batch_size: int = 9
    seed_margin_px: float = 4.0
    seed_margin_frac: float = 0.1
    disparity_source: str = "auto"

    def check(self) -> None:
        one_of("foundation.device", self.device, ("auto", "cpu", "cuda"))
        one_of("foundation.disparity_source", self.disparity_source, ("auto", "estimate", "depth", "match"))
        if not (0 <= self.box_threshold <= 1 and 0 <= self.text_threshold <= 1):
            raise LiftDataError("foundation box_threshold and text_threshold must be in [0, 1]")
        if self.batch_size < 1:
            raise LiftDataError(f"foundation.batch_size must be >= 1, got {self.batch_size}")


# --- model loading -------------------------------------------------------------------------------
def _resolve(explicit: str | None, model_dir: str | None, subdir: str, default: str, what: str) -> str:
    if explicit:
        return str(explicit)
    if model_dir:
        root = Path(model_dir)
        if not root.is_dir():
            raise LiftDataError("model folder does not exist", root)
        if not (root / subdir).is_dir():
            raise LiftDataError(f"model folder has no {subdir}/ subfolder for {what}", root)
        return str(root / subdir)
    return default


def pick_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise LiftDataError(f"device must be 'auto', 'cpu' or 'cuda', got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise LiftDataError(f"device {device!r} asked for but CUDA is not available")
    return device


def _not_found(what: str, where: str, exc: Exception) -> LiftDataError:
    return LiftDataError(f"cannot load {what} from {where!r} without downloading ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}). Save the model with save_pretrained "
                         f"into a folder and pass it (--model-dir DIR with {DETECTOR_SUBDIR}/ and "
                         f"{SEGMENTER_SUBDIR}/), "
                         "or put it in the Hugging Face cache")


@dataclass
class FoundationModels:
    """Loaded detector and segmenter.

    Attributes:
        detector: GroundingDinoForObjectDetection (eval mode).
        processor: its processor (tokenizer + image processor).
        sam: Sam2Model (eval mode).
        sam_size: SAM2's square input size, pixels.
        sam_mean, sam_std: (3,) normalisation of RGB in [0, 1].
        device: torch device string.
        sources: where each model came from.
    """

    detector: object
    processor: object
    sam: object
    sam_size: int
    sam_mean: tuple[float, float, float]
    sam_std: tuple[float, float, float]
    device: str
    sources: dict


_CACHE: dict = {}


def _sam_preprocessor_settings(source: str, sam_size: int):
    """(size, mean, std) from a saved preprocessor_config.json when there is one, else SAM2's defaults."""
    path = Path(source) / "preprocessor_config.json"
    if not path.is_file():
        try:
            from huggingface_hub import try_to_load_from_cache

            cached = try_to_load_from_cache(source, "preprocessor_config.json")
            path = Path(cached) if isinstance(cached, str) else None
        except Exception:  # not an id, or no cache: fall back to the defaults below
            path = None
    mean, std, size = IMAGENET_MEAN, IMAGENET_STD, sam_size
    if path is not None and path.is_file():
        cfg = json.loads(path.read_text())
        mean = tuple(cfg.get("image_mean", mean))
        std = tuple(cfg.get("image_std", std))
    return size, mean, std


def load_foundation_models(cfg: FoundationConfig) -> FoundationModels:
    """Load Grounding DINO and SAM2 from local files only (cached per source and device).

    Raises:
        LiftDataError: when a model is not in the given folder or the local cache.
    """
    det_src = _resolve(cfg.detector, cfg.model_dir, DETECTOR_SUBDIR, DEFAULT_DETECTOR, "Grounding DINO")
    sam_src = _resolve(cfg.segmenter, cfg.model_dir, SEGMENTER_SUBDIR, DEFAULT_SEGMENTER, "SAM2")
    device = pick_device(cfg.device)
    key = (det_src, sam_src, device)
    if key in _CACHE:
        return _CACHE[key]
    from transformers import AutoProcessor, GroundingDinoForObjectDetection, Sam2Model
    from transformers.utils import logging as hf_logging

    hf_logging.disable_progress_bar()
    try:
        processor = AutoProcessor.from_pretrained(det_src, local_files_only=True)
        detector = GroundingDinoForObjectDetection.from_pretrained(det_src, local_files_only=True)
    except (OSError, ValueError) as exc:
        raise _not_found("Grounding DINO", det_src, exc) from None
    try:
        sam = Sam2Model.from_pretrained(sam_src, local_files_only=True)
    except (OSError, ValueError) as exc:
        raise _not_found("SAM2", sam_src, exc) from None
    size, mean, std = _sam_preprocessor_settings(sam_src, int(sam.config.prompt_encoder_config.image_size))
    models = FoundationModels(detector.to(device).eval(), processor, sam.to(device).eval(), size, mean, std, device,
                              {"detector": det_src, "segmenter": sam_src})
    _CACHE[key] = models
    return models


# --- SAM2 pre / post-processing without torchvision ---------------------------------------------
def sam_preprocess(images: np.ndarray, size: int, mean=IMAGENET_MEAN, std=IMAGENET_STD, device: str = "cpu"):
    """RGB views → SAM2 pixel values.

    Args:
        images: (B, H, W, 3) float RGB in [0, 1].
        size: SAM2's square input side, pixels.
        mean, std: per-channel normalisation.

    Returns:
        (B, 3, size, size) float32 tensor: bilinear resize (antialiased when shrinking), then
        (x − mean) / std.
    """
    import torch
    import torch.nn.functional as F

    x = torch.as_tensor(np.ascontiguousarray(images), dtype=torch.float32, device=device).permute(0, 3, 1, 2)
    shrink = x.shape[-1] > size or x.shape[-2] > size
    x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=shrink)
    m = torch.tensor(mean, dtype=torch.float32, device=device).view(1, 3, 1, 1)
    s = torch.tensor(std, dtype=torch.float32, device=device).view(1, 3, 1, 1)
    return (x - m) / s


def sam_scale_boxes(boxes: np.ndarray, height: int, width: int, size: int) -> np.ndarray:
    """(B, 4) boxes in view pixels → SAM2 input coordinates (each axis scaled by size / side)."""
    b = np.asarray(boxes, dtype=np.float64).copy()
    b[..., [0, 2]] *= size / width
    b[..., [1, 3]] *= size / height
    return b


def sam_postprocess(pred_masks, iou_scores, height: int, width: int):
    """SAM2 low-resolution logits → one mask per view.

    Args:
        pred_masks: (B, 1, M, h, w) logits (M candidate masks per prompt).
        iou_scores: (B, 1, M) predicted IoUs.
        height, width: view size.

    Returns:
        masks: (B, H, W) bool, the candidate with the highest predicted IoU, upsampled bilinearly
            and thresholded at logit 0.
        chosen: (B,) int index of the chosen candidate; scores: (B,) its predicted IoU.
    """
    import torch
    import torch.nn.functional as F

    logits = pred_masks[:, 0]
    scores = iou_scores[:, 0]
    chosen = torch.argmax(scores, dim=-1)
    idx = torch.arange(logits.shape[0], device=logits.device)
    best = logits[idx, chosen][:, None].float()
    up = F.interpolate(best, size=(height, width), mode="bilinear", align_corners=False)[:, 0]
    return (up > 0).cpu().numpy(), chosen.cpu().numpy(), scores[idx, chosen].float().cpu().numpy()


def run_sam(models: FoundationModels, images: np.ndarray, boxes: np.ndarray, batch_size: int = 9):
    """SAM2 with one box per image.

    Args:
        images: (B, H, W, 3) float RGB in [0, 1].
        boxes: (B, 4) boxes (x0, y0, x1, y1) in view pixels.

    Returns:
        masks (B, H, W) bool, predicted IoU (B,), object score logits (B,).
    """
    import torch

    B, H, W = images.shape[:3]
    masks = np.zeros((B, H, W), bool)
    ious = np.zeros(B, np.float32)
    obj = np.zeros(B, np.float32)
    sam_boxes = sam_scale_boxes(boxes, H, W, models.sam_size)
    for i in range(0, B, max(int(batch_size), 1)):
        sl = slice(i, min(i + batch_size, B))
        px = sam_preprocess(images[sl], models.sam_size, models.sam_mean, models.sam_std, models.device)
        bx = torch.as_tensor(sam_boxes[sl], dtype=torch.float32, device=models.device)[:, None, :]
        with torch.no_grad():
            out = models.sam(pixel_values=px, input_boxes=bx, multimask_output=True)
        m, _, sc = sam_postprocess(out.pred_masks, out.iou_scores, H, W)
        masks[sl], ious[sl] = m, sc
        obj[sl] = out.object_score_logits.reshape(-1).float().cpu().numpy()
    return masks, ious, obj


# --- detection -----------------------------------------------------------------------------------
def detector_text(text: str) -> str:
    """Grounding DINO wants lower case with a final period ("a red mug.")."""
    t = " ".join(text.strip().lower().split())
    return t if t.endswith(".") else t + "."


def detect_box(models: FoundationModels, image: np.ndarray, text: str, cfg: FoundationConfig):
    """The best-scoring Grounding DINO box for `text` in one view.

    Args:
        image: (H, W, 3) float RGB in [0, 1].
        text: object name.

    Returns:
        box (x0, y0, x1, y1) in view pixels (OpenCV pixel centres, clipped), score, number of boxes.

    Raises:
        LiftDataError: when no box passes the thresholds.
    """
    import torch

    H, W = image.shape[:2]
    u8 = np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)
    inputs = models.processor(images=u8, text=detector_text(text), return_tensors="pt")
    inputs = {k: v.to(models.device) for k, v in inputs.items()}
    with torch.no_grad():
        outputs = models.detector(**inputs)
    res = models.processor.post_process_grounded_object_detection(
        outputs, inputs["input_ids"], threshold=cfg.box_threshold, text_threshold=cfg.text_threshold,
        target_sizes=[(H, W)])[0]
    scores = res["scores"].float().cpu().numpy()
    if scores.size == 0:
        raise LiftDataError(f"Grounding DINO found no {text!r} in the centre view "
                            f"(box threshold {cfg.box_threshold}, text threshold {cfg.text_threshold})")
    k = int(np.argmax(scores))
    # Detector boxes are continuous image coordinates (image = [0, W] × [0, H]); pixel centres are
    # half a pixel in, so shift to the OpenCV convention.
    x0, y0, x1, y1 = (res["boxes"][k].float().cpu().numpy() - 0.5).tolist()
    box = clip_box((x0, y0, x1, y1), W, H)
    if box is None:
        raise LiftDataError(f"Grounding DINO's best box for {text!r} lies outside the image")
    return box, float(scores[k]), int(scores.size)


# --- the backend ---------------------------------------------------------------------------------
def segment_foundation(lf, text: str | None, cfg: FoundationConfig, disparity: np.ndarray | None = None,
                       previous: np.ndarray | None = None, box: tuple | None = None,
                       models: FoundationModels | None = None) -> tuple[np.ndarray, dict]:
    """Masks of the prompted object in every subview with Grounding DINO + SAM2.

    Args:
        lf: LightField.
        text: object name for the detector (needed unless `box` or `previous` is given).
        cfg: settings.
        disparity: optional (H, W) centre-view disparity (pixels per view step); without it one
            disparity for the object is found by matching views.
        previous: optional (S, T, H, W) bool masks of the previous frame (seed the boxes).
        box: optional centre-view box that replaces detection.
        models: loaded models (default: `load_foundation_models(cfg)`).

    Returns:
        masks (S, T, H, W) bool and info (seed, detector score, centre box, median disparity,
        per-view predicted IoU and object score logits, timings).
    """
    t0 = time.perf_counter()
    models = models or load_foundation_models(cfg)
    S, T, H, W = lf.S, lf.T, lf.H, lf.W
    sc, tc = lf.centre_index
    info: dict = {"sources": models.sources, "device": models.device}
    if previous is not None:
        pbox = mask_to_box(previous[sc, tc])
        if pbox is None:
            raise LiftDataError("the previous frame's masks are empty in the centre view: nothing to seed from")
        cbox = dilate_box(pbox, cfg.seed_margin_px, cfg.seed_margin_frac, W, H)
        info["seed"] = "previous"
    elif box is not None:
        cbox = tuple(float(v) for v in box)
        info["seed"] = "box"
    else:
        if not text:
            raise LiftDataError("the foundation backend needs a text prompt (or a box) for the first frame")
        cbox, score, n = detect_box(models, lf.images[sc, tc], text, cfg)
        info.update(seed="text", text=text, detector_score=score, detections=n)
    info["centre_box"] = tuple(float(v) for v in cbox)
    t1 = time.perf_counter()

    cmask, ciou, cobj = run_sam(models, lf.images[sc, tc][None], np.asarray(cbox)[None], 1)
    centre = cmask[0]
    if not centre.any():
        raise LiftDataError(f"SAM2 returned an empty mask for the centre view inside box {info['centre_box']}")
    if centre.all():
        raise LiftDataError("SAM2 labelled the whole centre view as the object")
    if disparity is not None:
        d_med = float(np.median(np.asarray(disparity)[centre]))
        info["disparity_from"] = "map"
    else:
        d_med = region_disparity_by_matching(lf, centre)
        info["disparity_from"] = "matching"
    info["median_disparity"] = d_med

    # Every other view: its own previous box when there is one, else the centre mask's tight box
    # moved by the object's median disparity.
    boxes = np.full((S, T, 4), np.nan)
    boxes[sc, tc] = cbox
    moved = view_boxes(mask_to_box(centre), grid_offsets(S, T), d_med)
    for s in range(S):
        for t in range(T):
            if (s, t) == (sc, tc):
                continue
            prev = None if previous is None else mask_to_box(previous[s, t])
            b = (dilate_box(prev, cfg.seed_margin_px, cfg.seed_margin_frac, W, H) if prev is not None
                 else clip_box(moved[s, t], W, H))
            if b is not None:
                boxes[s, t] = b
    masks = np.zeros((S, T, H, W), bool)
    ious = np.full((S, T), np.nan, np.float32)
    objs = np.full((S, T), np.nan, np.float32)
    masks[sc, tc], ious[sc, tc], objs[sc, tc] = centre, ciou[0], cobj[0]
    todo = [(s, t) for s in range(S) for t in range(T)
            if (s, t) != (sc, tc) and not np.isnan(boxes[s, t]).any()]
    if todo:
        idx = tuple(np.array(todo).T)
        m, iou, obj = run_sam(models, lf.images[idx], boxes[idx], cfg.batch_size)
        masks[idx], ious[idx], objs[idx] = m, iou, obj
    t2 = time.perf_counter()
    info.update(view_boxes=boxes, predicted_iou=ious, object_score_logits=objs,
                no_prompt_views=[(s, t) for s in range(S) for t in range(T) if np.isnan(boxes[s, t]).any()],
                time_detect_s=t1 - t0, time_sam_s=t2 - t1)
    return masks, info
