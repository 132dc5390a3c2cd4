"""The LiFT-6DoF method: one config tree, one per-frame pipeline, the tracker that chains it.

    from lift_nb.method import LiftConfig, build_config, build_frame_model, LiftTracker
    cfg = build_config("fast", overrides={"refine.views_per_step": 4})
"""

from .config import HYPOTHESES, POINT_SOURCES, SEGMENTATIONS, CoarseConfig, LiftConfig, PointsConfig, SegmentConfig, TrackingConfig
from .pipeline import (FrameContext, FrameModel, GaussianFit, build_frame_model, coarse_motion, frame_gaussians,
                       frame_points, motion_hypotheses, motion_views, refine_motion, segment_frame)
from .presets import ABLATIONS, PRESETS, build_config
from .tracker import LiftTracker

__all__ = ["LiftConfig", "SegmentConfig", "PointsConfig", "CoarseConfig", "TrackingConfig", "build_config",
           "PRESETS", "ABLATIONS", "LiftTracker", "FrameContext", "FrameModel", "GaussianFit", "segment_frame",
           "frame_points", "frame_gaussians", "build_frame_model", "coarse_motion", "motion_hypotheses",
           "motion_views", "refine_motion", "HYPOTHESES", "SEGMENTATIONS", "POINT_SOURCES"]
