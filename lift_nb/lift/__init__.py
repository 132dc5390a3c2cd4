"""The LiFT-6DoF method: per-frame light-field Gaussians registered frame to frame."""

from .config import DEPTHS, MODES, PRESETS, SEGMENTATIONS, LiftConfig
from .tracker import (FrameModel, LiftTracker, build_frame_model, coarse_motion, motion_hypotheses, motion_views,
                      refine_motion)

__all__ = ["LiftConfig", "LiftTracker", "FrameModel", "build_frame_model", "coarse_motion", "motion_hypotheses",
           "motion_views", "refine_motion", "MODES", "PRESETS", "SEGMENTATIONS", "DEPTHS"]
