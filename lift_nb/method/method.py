"""`lift track SEQ --method lift`: the LiFT tracker behind the shared run loop (lift_nb.harness).

Options are the config tree's dotted paths (``{"refine.steps": 5}``), plus ``preset`` and
``ablation`` (rows of lift_nb.method.presets). The ablations are also registered as the variants
``lift-<ablation>``, so ``lift bench --methods lift,lift-icp-only`` runs them side by side. The
command-line shortcuts below (``--segmentation``, ``--depth``, ...) are names for dotted paths;
``--set PATH=VALUE`` reaches every other setting.
"""

from __future__ import annotations

import numpy as np

from ..errors import LiftDataError
from ..harness.base import Frame, Method, Option
from ..harness.registry import register_method, register_variant
from .config import SEGMENTATIONS, LiftConfig
from .presets import ABLATION_HELP, ABLATIONS, PRESETS, build_config
from .tracker import LiftTracker

# Command-line shortcut -> (dotted path, argparse keyword arguments).
SHORTCUTS: dict[str, tuple[str, dict]] = {
    "--segmentation": ("segment.backend", {"choices": SEGMENTATIONS, "help": "subview masks (segment.backend)"}),
    "--prompt": ("segment.prompt", {"help": "segmentation prompt of frame 0 (segment.prompt)"}),
    "--model-dir": ("segment.foundation.model_dir",
                    {"help": "local weights of the foundation backend (segment.foundation.model_dir)"}),
    "--depth": ("points.source", {"choices": ("lightfield", "sensor"),
                                  "help": "points from the light field (default) or the depth maps chosen by "
                                          "--depth-source (points.source)"}),
    "--train-steps": ("gaussians.train.steps", {"type": int, "help": "training steps (gaussians.train.steps)"}),
    "--refine-steps": ("refine.steps", {"type": int, "help": "refinement steps (refine.steps)"}),
    "--max-gaussians": ("gaussians.init.max_gaussians", {"type": int, "help": "gaussians.init.max_gaussians"}),
    "--coarse-selection": ("coarse.selection", {"choices": ("objective", "photometric", "fitness", "global"),
                                                   "help": "coarse.selection"}),
    "--seed": ("seed", {"type": int, "help": "the root seed (seed)"}),
}


def lift_config(options: dict | None = None) -> tuple[LiftConfig, dict]:
    """(resolved tree, {"preset", "ablation", "overrides"}) from method options."""
    options = dict(options or {})
    preset = options.pop("preset", None) or "fast"
    ablation = options.pop("ablation", None) or "full"
    cfg = build_config(preset, ablation, options).resolved()
    # Only the overrides that change something are recorded, so that a run asked for with the preset's
    # own values (`points.source=lightfield`) is the same run, resumed and reused, as one asked without.
    base, ours = build_config(preset, ablation, {}).resolved().flat(), cfg.flat()
    changed = {k: str(v) for k, v in options.items() if ours.get(k) != base.get(k)}
    return cfg, {"preset": preset, "ablation": ablation, "overrides": changed}


@register_method
class LiftMethod(Method):
    name = "lift"
    help = "LiFT-6DoF: light-field Gaussians registered frame to frame, refined photometrically (no depth sensor)"
    config_class = LiftConfig
    options = (
        Option(("--preset",), {"choices": tuple(PRESETS), "help": "fast (CPU default) or paper"}),
        Option(("--ablation",), {"choices": tuple(ABLATIONS), "help": "full, or one of the paper's ablations"}),
        *(Option((flag,), {"dest": path, **kw}) for flag, (path, kw) in SHORTCUTS.items()),
    )
    needs = ()  # the light field itself; masks and depth only for the settings that use them
    defines_object_frame = True  # without a first pose: origin at the object's centroid, camera axes
    step_bar = None  # progress-bar factory for the training / refinement steps (lift track --verbose)

    def __init__(self, config: LiftConfig | None = None, labels: dict | None = None):
        super().__init__((config or LiftConfig()).resolved())
        self.labels = labels or {"preset": "fast", "ablation": "full", "overrides": {}}

    @classmethod
    def from_options(cls, options: dict | None = None) -> "LiftMethod":
        try:
            return cls(*lift_config(options))
        except LiftDataError as exc:
            raise LiftDataError(f"method 'lift': {exc}") from None

    @classmethod
    def knows(cls, path: str) -> bool:
        return path in ("preset", "ablation") or super().knows(path)

    def describe(self) -> dict:
        return {"method": self.name, **self.labels, "config": self.config.to_dict()}

    def reads_depth(self) -> bool:
        """The depth maps are read for sensor points, or for a segmentation told to take its
        disparity from them."""
        seg = self.config.segment
        return (self.config.points.source == "sensor"
                or (seg.backend in ("auto", "lf-grabcut") and seg.lf_grabcut.disparity_source == "depth")
                or (seg.backend == "foundation" and seg.foundation.disparity_source == "depth"))

    def init(self, frame: Frame, pose0: np.ndarray) -> dict:
        self.tracker = LiftTracker(self.config, step_bar=self.step_bar)
        return self.tracker.init(frame.lightfield(), pose0)

    def step(self, frame: Frame) -> tuple[np.ndarray, dict]:
        return self.tracker.step(frame.lightfield())

    def set_velocity(self, rel: np.ndarray) -> None:
        self.tracker.last_rel = np.asarray(rel, dtype=np.float64)

    def checkpoint(self) -> bytes:
        from .state import dumps

        return dumps(self.tracker.state)

    def restore(self, frame: Frame, blob: bytes) -> None:
        from .state import loads

        self.tracker = LiftTracker(self.config, step_bar=self.step_bar)
        self.tracker.state = loads(blob, frame.lightfield())


for _ablation in ABLATIONS:
    if _ablation != "full":
        register_variant(f"lift-{_ablation}", "lift", {"ablation": _ablation}, ABLATION_HELP[_ablation])
register_variant("lift-frame-to-frame", "lift", {"tracking.mode": "frame"},
                 "LiFT with every frame's own Gaussians registered and refined frame to frame, then checked "
                 "against the keyframes' model (the tracker before tracking against the model)")
register_variant("lift-no-reflection-weights", "lift", {"points.lightfield.depth_band": 0.0},
                 "LiFT without its reflection handling: the light-field points at a reflection's virtual depth are "
                 "kept (points.lightfield.depth_band = 0; lift_nb/disparity/design.md#reflection-depth-band)")
register_variant("lift+depth", "lift", {"points.source": "sensor"},
                 "LiFT on a depth sensor's points: the full method (Gaussians, refinement, keyframes) on the "
                 "depth maps of --depth-source (the RGB-D setting of the peers)")

__all__ = ["LiftMethod", "SHORTCUTS", "lift_config"]
