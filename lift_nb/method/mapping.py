"""Mapping at keyframes: what a keyframe adds to the object model, and the model's optimisation on a
small window of keyframes' views (the mapping half of Gaussian-splatting SLAM: SplaTAM, MonoGS).

With ``tracking.mode = "model"`` a frame gets Gaussians only when it becomes a keyframe: the SH
initialisation (eq. 2) and online training of the paper, on that frame's subviews. The model is then
fused from the keyframes (keyframes.ObjectModel: per voxel the most frontal sample) and its Gaussians
are optimised on the views of the last ``mapping.window`` keyframes, each rendered at its keyframe's
pose, so that the fused set, not only each keyframe's own, reproduces what the rig saw. Only the
model's appearance and shape are optimised; the keyframe poses stay as tracked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..config import ConfigNode, check_number, seed_of
from ..errors import LiftDataError
from ..gaussians import Gaussians
from ..refine.model_pose import render_loss
from ..timing import timed
from ..views import ViewSet, object_box
from .objective import spread_rows


@dataclass
class MappingConfig(ConfigNode):
    """The model's optimisation at keyframes (node ``mapping``; module docstring).

    Attributes:
        window: keyframes whose views the model is optimised on (the newest ones).
        steps: optimisation steps per new keyframe (0: the fused model as it is).
        views: subviews kept per keyframe for the window (evenly spread over the grid).
        max_side: longest side of those views' object crops, pixels.
        lr: learning rate of the colour (DC), opacity and scale; the means move at lr / 10 (metres).
        mask_weight: weight of the coverage term (1 − soft Dice).
        seed: seeds the view order (None: the root seed).
        keyframe_train_steps: training steps of a keyframe's own Gaussians on the model route,
            before they are fused into the model and optimised with it (None: gaussians.train.steps,
            as every frame of the paper's route gets).
        keyframe_views_per_step: views rendered per training step of those Gaussians (None:
            gaussians.train.views_per_step, 8). 4 halves a keyframe's training and lost nothing
            measurable (lift_nb/method/design.md#keyframe-training).
    """

    window: int = 3
    steps: int = 20
    views: int = 8
    max_side: int = 96
    lr: float = 5e-3
    mask_weight: float = 0.5
    seed: int | None = None
    keyframe_train_steps: int | None = None
    keyframe_views_per_step: int | None = 4

    def check(self) -> None:
        if self.window < 1 or self.steps < 0 or self.views < 1 or self.max_side < 8:
            raise LiftDataError("mapping.window and views must be >= 1, steps >= 0, max_side >= 8")
        if self.keyframe_train_steps is not None and self.keyframe_train_steps < 0:
            raise LiftDataError(f"mapping.keyframe_train_steps must be >= 0 or None, got {self.keyframe_train_steps}")
        if self.keyframe_views_per_step is not None and self.keyframe_views_per_step < 1:
            raise LiftDataError("mapping.keyframe_views_per_step must be >= 1 or None, "
                                f"got {self.keyframe_views_per_step}")
        check_number("mapping.lr", self.lr)
        check_number("mapping.mask_weight", self.mask_weight, positive=False)


def keyframe_views(lf, n: int, max_side: int) -> ViewSet:
    """`n` evenly spread subviews of a frame, cropped to its object's box and shrunk to `max_side`."""
    return ViewSet.from_lightfield(lf, object_box([lf.masks]), max_side, views=spread_rows(lf.n_views, n))


@timed("map_optimise")
def optimise_model(model: Gaussians, window: list[tuple[np.ndarray, ViewSet]], config: MappingConfig) -> tuple[Gaussians, dict]:
    """Optimise the model's Gaussians (object frame) on the window's views.

    Args:
        model: the fused model's Gaussians, object frame.
        window: (pose obj_to_cam (4, 4), that keyframe's views) per keyframe of the window.
        config: settings.

    Returns:
        (the optimised Gaussians, detached; info with "steps", "loss_before", "loss_after": the
        mean loss over the window's keyframes before and after).
    """
    if config.steps == 0 or not window or len(model) == 0:
        return model, {"steps": 0}
    from ..fitting.threads import torch_threads

    g = model.detach().to(dtype=torch.float32).clone()
    poses = [torch.as_tensor(P, dtype=torch.float32) for P, _ in window]
    params = {"means": g.means.clone().requires_grad_(True), "dc": g.sh[:, :1].clone().requires_grad_(True),
              "log_scales": g.log_scales.clone().requires_grad_(True),
              "opacity_logits": g.opacity_logits.clone().requires_grad_(True)}
    rest = g.sh[:, 1:]
    opt = torch.optim.Adam([{"params": [params["means"]], "lr": config.lr / 10},
                            {"params": [params["dc"], params["log_scales"], params["opacity_logits"]], "lr": config.lr}])
    order = torch.randperm(config.steps, generator=torch.Generator().manual_seed(seed_of(config.seed))) % len(window)

    def current() -> Gaussians:
        return Gaussians(params["means"], g.quats, params["log_scales"], params["opacity_logits"],
                         torch.cat([params["dc"], rest], 1))

    def window_loss() -> float:
        with torch.no_grad():
            return float(np.mean([float(render_loss(current(), P, v, config.mask_weight)) for P, (_, v) in zip(poses, window)]))

    with torch_threads(1):
        before = window_loss()
        for k in order.tolist():
            loss = render_loss(current(), poses[k], window[k][1], config.mask_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        after = window_loss()
    out = current().detach()
    if not after < before:  # the fused model was better: keep it
        return model, {"steps": config.steps, "loss_before": before, "loss_after": after, "kept": False}
    return out, {"steps": config.steps, "loss_before": before, "loss_after": after, "kept": True}


__all__ = ["MappingConfig", "keyframe_views", "optimise_model"]
