"""Object segmentation in every subview of a light field (paper §3.1).

    from lift_nb.segment import segment_lightfield, segment_sequence
    res = segment_lightfield(lf, backend="lf-grabcut", prompt=(x0, y0, x1, y1))
    res.masks            # (S, T, H, W) bool
    for res in segment_sequence(seq, prompt="jug", backend="foundation"): ...

Backends: "gt" (dataset masks), "lf-grabcut" (weight-free: GrabCut in the centre view, propagated
through the light-field disparity, refined per view) and "foundation" (Grounding DINO + SAM2 from
local weights). Quality measures live in `lift_nb.segment.quality`, with `plausibility`: new masks
against the prior (previous or rendered) masks, for the tracker.
"""

from .api import (
                  BACKENDS,
                  DISPARITY_SOURCES,
                  SegmentationResult,
                  disparity_from_depth,
                  resolve_disparity,
                  segment_lightfield,
                  segment_sequence,
)
from .auto import (
                  AutoPromptConfig,
                  SupportConfig,
                  SupportPlane,
                  fit_support_plane,
                  nearest_compact_layer,
                  support_suppressed,
)
from .foundation import FoundationConfig, FoundationModels, load_foundation_models
from .lf_grabcut import LFGrabCutConfig
from .prompts import Prompt, mask_to_box, parse_prompt, view_boxes
from .propagate import (
                  fill_object_disparity,
                  forward_warp_labels,
                  grid_offsets,
                  harmonise_disparity,
                  propagate_mask,
                  warp_to_centre,
)
from .quality import Consistency, cross_view_consistency, iou_per_view, plausibility, summarise

__all__ = [
                  "BACKENDS",
                  "DISPARITY_SOURCES",
                  "AutoPromptConfig",
                  "Consistency",
                  "FoundationConfig",
                  "FoundationModels",
                  "LFGrabCutConfig",
                  "Prompt",
                  "SegmentationResult",
                  "SupportConfig",
                  "SupportPlane",
                  "cross_view_consistency",
                  "disparity_from_depth",
                  "fill_object_disparity",
                  "fit_support_plane",
                  "forward_warp_labels",
                  "grid_offsets",
                  "harmonise_disparity",
                  "iou_per_view",
                  "load_foundation_models",
                  "mask_to_box",
                  "nearest_compact_layer",
                  "parse_prompt",
                  "plausibility",
                  "propagate_mask",
                  "resolve_disparity",
                  "segment_lightfield",
                  "segment_sequence",
                  "summarise",
                  "support_suppressed",
                  "view_boxes",
                  "warp_to_centre",
]
