"""`lift track SEQ --method lift`: the LiFT tracker behind the shared run loop (lift_nb.tracking)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..tracking.base import Frame, Method, Option
from ..tracking.registry import register_method
from .config import DEPTHS, MODES, PRESETS, SEGMENTATIONS, LiftConfig
from .tracker import LiftTracker


@dataclass
class LiftOptions:
    """Command-line options of the lift method (flat, JSON-able; recorded in run.json).

    preset/mode/segmentation/depth/coarse_selection: see LiftConfig. train_steps, refine_steps,
    max_gaussians, coarse_selection: None keeps the preset's value.
    """

    preset: str = "fast"
    mode: str = "full"
    segmentation: str = "gt"
    prompt: str | None = None
    model_dir: str | None = None
    depth: str = "lightfield"
    train_steps: int | None = None
    refine_steps: int | None = None
    max_gaussians: int | None = None
    coarse_selection: str | None = None
    seed: int = 0

    def to_config(self, depth_source: str) -> LiftConfig:
        cfg = LiftConfig.preset_config(self.preset, mode=self.mode, segmentation=self.segmentation,
                                       prompt=self.prompt, model_dir=self.model_dir, depth=self.depth,
                                       depth_source=depth_source, seed=self.seed)
        if self.train_steps is not None:
            cfg.splat.train = replace(cfg.splat.train, steps=int(self.train_steps))
        if self.max_gaussians is not None:
            cfg.splat.init = replace(cfg.splat.init, max_gaussians=int(self.max_gaussians))
        if self.refine_steps is not None:
            cfg.refine = replace(cfg.refine, steps=int(self.refine_steps))
        if self.coarse_selection is not None:
            cfg.coarse_selection = self.coarse_selection
        return cfg.validate()


@register_method
class LiftMethod(Method):
    name = "lift"
    help = "LiFT-6DoF: light-field Gaussians registered frame to frame, refined photometrically (no depth sensor)"
    config_class = LiftOptions
    options = (
        Option(("--preset",), {"choices": PRESETS, "help": "fast (CPU default) or paper"}),
        Option(("--mode",), {"choices": MODES, "help": "full, or an ablation"}),
        Option(("--segmentation",), {"choices": SEGMENTATIONS, "help": "subview masks: gt, lf-grabcut or foundation"}),
        Option(("--prompt",), {"help": "segmentation prompt (text for foundation)"}),
        Option(("--model-dir",), {"dest": "model_dir", "help": "local weights for the foundation backend"}),
        Option(("--depth",), {"choices": DEPTHS,
                              "help": "lightfield (default: no depth sensor) or sensor (the sequence's depth maps, "
                                      "chosen by --depth-source)"}),
        Option(("--train-steps",), {"dest": "train_steps", "type": int, "help": "override the preset's training steps"}),
        Option(("--refine-steps",), {"dest": "refine_steps", "type": int, "help": "override the refinement steps"}),
        Option(("--max-gaussians",), {"dest": "max_gaussians", "type": int, "help": "cap on Gaussians per frame"}),
        Option(("--coarse-selection",), {"dest": "coarse_selection", "choices": ("photometric", "fitness"),
                                         "help": "rank the coarse hypotheses by the joint render (default) or "
                                                 "take the registration with the higher fitness"}),
        Option(("--seed",), {"type": int}),
    )
    needs = ()  # the light field itself; masks and depth only for the options that use them

    def _tracker(self, frame: Frame) -> LiftTracker:
        return LiftTracker(self.config.to_config(frame.depth_source))

    def init(self, frame: Frame, pose0: np.ndarray) -> dict:
        self.tracker = self._tracker(frame)
        return self.tracker.init(frame.lightfield(), pose0)

    def step(self, frame: Frame) -> tuple[np.ndarray, dict]:
        return self.tracker.step(frame.lightfield())

    def set_velocity(self, rel: np.ndarray) -> None:
        self.tracker.last_rel = np.asarray(rel, dtype=np.float64)


def _ablation(mode: str, help_text: str) -> type[LiftMethod]:
    """A registered `lift-<mode>` method: the lift method with another default mode, so that
    `lift bench --methods lift,lift-icp-only,...` runs the paper's ablations side by side."""
    options_cls = dataclass(type(f"LiftOptions_{mode.replace('-', '_')}", (LiftOptions,),
                                 {"__annotations__": {"mode": str}, "mode": mode}))
    cls = type(f"LiftMethod_{mode.replace('-', '_')}", (LiftMethod,),
               {"name": f"lift-{mode}", "help": help_text, "config_class": options_cls})
    return register_method(cls)


LiftNoOnlineTraining = _ablation("no-online-training", "ablation: SH-initialised Gaussians without online training")
LiftNoShInit = _ablation("no-sh-init", "ablation: colourless Gaussians trained from scratch (no SH initialisation)")
LiftIcpOnly = _ablation("icp-only", "ablation: colored ICP on the raw light-field point clouds (no Gaussians)")
