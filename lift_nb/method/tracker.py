"""The LiFT-6DoF tracker: the per-frame pipeline (lift_nb.method.pipeline) run frame to frame, poses
chained from the ground-truth first pose (paper §3, Fig. 2).

`LiftTracker` is stateful and small: `init(frame0, pose0)`, then `step(frame) -> (pose, info)` per
frame. Everything it computes is done by the pipeline's pure functions.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import LiftDataError
from ..lightfield import LightField
from .config import LiftConfig
from .pipeline import FrameModel, build_frame_model, coarse_motion, motion_views, refine_motion

# Failure signs, logged as flags only (heuristics, see lift_nb/method/design.md#failure-flags):
FITNESS_WARNING = 0.5  # registration fitness under this is logged as a failure sign
LOSS_JUMP = 1.5  # refinement loss above this × the previous frame's is logged as a failure sign


class LiftTracker:
    """Frame-to-frame LiFT tracking. `init(lf0, pose0)`, then `step(lf)` for every later frame."""

    name = "lift"

    def __init__(self, config: LiftConfig | None = None, step_bar=None):
        """`step_bar`: optional progress-bar factory ``step_bar(desc, total)`` for the training and
        refinement steps (see lift_nb.method.pipeline.FrameContext)."""
        self.config = (config or LiftConfig()).resolved()
        self.step_bar = step_bar
        self.prev: FrameModel | None = None
        self.pose: np.ndarray | None = None
        self.last_rel = np.eye(4)
        self.last_loss: float | None = None

    def init(self, lf: LightField, pose0: np.ndarray) -> dict:
        t0 = time.perf_counter()
        self.prev = build_frame_model(lf, self.config, step_bar=self.step_bar)
        self.pose = np.asarray(pose0, dtype=np.float64)
        self.last_rel = np.eye(4)
        info = {**self.prev.info, "seconds": dict(self.prev.info["seconds"])}  # not the model's own dict
        info["seconds"]["total"] = time.perf_counter() - t0
        return info

    def step(self, lf: LightField) -> tuple[np.ndarray, dict]:
        if self.prev is None:
            raise LiftDataError("LiftTracker.step called before init")
        cfg = self.config
        t0 = time.perf_counter()
        curr = build_frame_model(lf, cfg, previous_masks=self.prev.masks, step_bar=self.step_bar)
        info = {**curr.info, "seconds": dict(curr.info["seconds"])}
        prediction = self.last_rel if cfg.tracking.constant_velocity else np.eye(4)
        uses_views = cfg.gaussians.enabled and (cfg.refine.steps > 0 or cfg.coarse.selection == "photometric")
        views = motion_views(self.prev, curr, cfg) if uses_views else None
        rel, info["registration"] = coarse_motion(self.prev, curr, prediction, cfg, views)
        info["seconds"]["register"] = info["registration"]["seconds"]
        flags = [f"points:{f}" for f in info.get("points", {}).get("flags", []) if f.startswith("fit_fallback")]
        if info["registration"]["fitness"] < FITNESS_WARNING:
            flags.append("low_registration_fitness")
        if cfg.gaussians.enabled and cfg.refine.steps > 0:
            rel, info["refine"] = refine_motion(self.prev, curr, rel, cfg, views, step_bar=self.step_bar)
            info["seconds"]["refine"] = info["refine"]["seconds"]
            if self.last_loss is not None and info["refine"]["best_loss"] > LOSS_JUMP * self.last_loss:
                flags.append("refinement_loss_jump")
            self.last_loss = info["refine"]["best_loss"]
        self.pose = rel @ self.pose
        self.last_rel = rel
        self.prev = curr
        info["flags"] = flags
        info["rel"] = rel.tolist()
        info["seconds"]["total"] = time.perf_counter() - t0
        return self.pose.copy(), info
