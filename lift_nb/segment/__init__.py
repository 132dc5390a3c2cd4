"""Object segmentation in every subview of a light field (paper §3.1).

    from lift_nb.segment import segment_lightfield, segment_sequence
    res = segment_lightfield(lf, backend="lf-grabcut", prompt=(x0, y0, x1, y1))
    res.masks            # (S, T, H, W) bool
    for res in segment_sequence(seq, prompt="jug", backend="foundation"): ...

Backends: "gt" (dataset masks), "lf-grabcut" (weight-free: GrabCut in the centre view, propagated
through the light-field disparity, refined per view) and "foundation" (Grounding DINO + SAM2 from
local weights). Quality measures live in `lift_nb.segment.quality`.
"""

from .api import (BACKENDS, DISPARITY_SOURCES, SegmentationResult, disparity_from_depth, resolve_disparity,
                  segment_lightfield, segment_sequence)
from .auto import AutoPromptConfig, nearest_compact_layer
from .foundation import FoundationConfig, FoundationModels, load_foundation_models
from .lf_grabcut import LFGrabCutConfig
from .prompts import Prompt, mask_to_box, parse_prompt, view_boxes
from .propagate import forward_warp_labels, grid_offsets, harmonise_disparity, propagate_mask, warp_to_centre
from .quality import Consistency, cross_view_consistency, iou_per_view, summarise

__all__ = [
    "BACKENDS", "DISPARITY_SOURCES", "SegmentationResult", "segment_lightfield", "segment_sequence",
    "resolve_disparity", "disparity_from_depth", "LFGrabCutConfig", "FoundationConfig", "FoundationModels",
    "load_foundation_models", "AutoPromptConfig", "nearest_compact_layer", "Prompt", "parse_prompt",
    "mask_to_box", "view_boxes", "forward_warp_labels", "grid_offsets", "propagate_mask", "warp_to_centre",
    "harmonise_disparity", "iou_per_view", "summarise", "cross_view_consistency", "Consistency",
]
