"""One typed config for the LiFT tracker; `LiftConfig.preset_config(...)` builds the fast/paper variants."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

from ..disparity import PointCloudConfig, StructureTensorConfig
from ..errors import LiftDataError
from ..refine import RefineConfig
from ..register import RegistrationConfig
from ..splat.config import SplatConfig


def _fast_splat() -> SplatConfig:
    """Per-frame Gaussians for tracking on a CPU: fewer, smaller and shorter than a one-off splat
    (`lift splat`'s "fast"), since every frame is built from scratch."""
    cfg = SplatConfig.preset("fast", n_heldout=0, steps=100, views_per_step=8, max_side=96)
    cfg.init = replace(cfg.init, max_gaussians=2048)
    return cfg


def _fast_points() -> PointCloudConfig:
    """Structure tensor on the central cross of views: ~4× cheaper than all views (reports/disparity.md)."""
    return PointCloudConfig(sparse=StructureTensorConfig(views="cross"), on_bad_fit="fallback")


def _fast_refine() -> RefineConfig:
    """20 steps of 6 views per frame. Translation at 0.3× the rotation rate (paper: 0.1×): Adam moves
    each coordinate by about one learning rate per step, so 20 steps at 1e-4 m could correct at most
    2 mm; on jug_glossy_zmotion frame 0 → 1 (no velocity yet) 0.3× ends at 0.9 mm ADD instead of 2.1 mm
    from the centroid hypothesis, and 0.2 mm worse than 0.1× (0.51 vs 0.30 mm) where the start is already good."""
    return RefineConfig(steps=20, views_per_step=6, translation_lr_scale=0.3)


HYPOTHESES = ("prediction", "centroid", "local", "global")  # coarse motion hypotheses (tracker.coarse_motion)
MODES = ("full", "no-online-training", "no-sh-init", "icp-only")
SEGMENTATIONS = ("gt", "lf-grabcut", "foundation")
DEPTHS = ("lightfield", "sensor")
PRESETS = ("fast", "paper")


@dataclass
class LiftConfig:
    """The LiFT-6DoF tracker.

    Attributes:
        preset: "fast" (CPU default: object crops, view subsets, fewer steps) or "paper".
        mode: "full"; the paper's ablations "no-online-training" (SH-initialised Gaussians, no
            training), "no-sh-init" (colourless Gaussians trained from scratch), "icp-only" (colored
            ICP on the raw coloured point clouds, no Gaussians, no refinement).
        segmentation: where the per-subview masks come from: "gt" (the dataset's masks),
            "lf-grabcut" (weight-free; seeded from the previous frame) or "foundation".
        prompt: segmentation prompt (text for "foundation"; None: automatic / the sequence's prompt).
        model_dir: local weights folder for "foundation".
        depth: "lightfield" (structure tensor + dense prior from the light field; the paper's
            setting, no depth sensor) or "sensor" (the sequence's depth maps; see depth_source).
        depth_source: which depth maps "sensor" reads: "sensor" (`depth/`) or "gt" (`depth_gt/`).
        points: the light-field point cloud (structure tensor, dense prior, fusion) for depth "lightfield".
        splat: Gaussian initialisation + training (its preset follows `preset`).
        registration: FPFH + RANSAC + colored ICP.
        register_on: which Gaussian centres the coarse registration aligns: "initial" (the
            SH-initialised ones, i.e. the light-field point cloud with its fitted ambient colour;
            our default) or "trained" (after online training, as the paper describes). Training
            moves centres off the surface to explain the images, which costs registration accuracy:
            on the procedural box, 200 training steps raise the colored-ICP error from 0.13 mm to
            4.7 mm ADD (notebook 05); refinement still uses the trained Gaussians.
        coarse_selection: how the coarse motion is chosen among the hypotheses: "photometric"
            (default; the constant-velocity prediction, its rotation with a centroid shift, local and
            global registration ranked by the refinement objective, see :func:`coarse_motion`) or
            "fitness" (the better registration by point fitness; the others are not candidates).
        selection_views: subviews per frame used to rank the hypotheses (evenly spread; None: all).
        photometric_max_deg: the photometric ranking is used only while the predicted rotation per
            frame is below this (degrees); faster motion is chosen by fitness (see coarse_motion).
        hypotheses: which coarse hypotheses the photometric ranking compares (HYPOTHESES).
        refine: photometric pose refinement.
        refine_max_side: longest side of the refinement views (object crop), pixels; None: full size.
        constant_velocity: predict each frame's motion from the previous one (the start of both the
            local and the global registration candidates).
        seed: seeds segmentation, training, RANSAC and refinement.
    """

    preset: str = "fast"
    mode: str = "full"
    segmentation: str = "gt"
    prompt: str | None = None
    model_dir: str | None = None
    depth: str = "lightfield"
    depth_source: str = "sensor"
    points: PointCloudConfig = field(default_factory=_fast_points)
    splat: SplatConfig = field(default_factory=_fast_splat)
    registration: RegistrationConfig = field(default_factory=lambda: RegistrationConfig(scale_to_object=True))
    register_on: str = "initial"
    coarse_selection: str = "photometric"
    selection_views: int | None = 16
    photometric_max_deg: float = 5.0
    hypotheses: tuple = HYPOTHESES
    refine: RefineConfig = field(default_factory=_fast_refine)
    refine_max_side: int | None = 96
    constant_velocity: bool = True
    seed: int = 0

    @staticmethod
    def preset_config(preset: str = "fast", **overrides) -> "LiftConfig":
        """The named preset with field overrides (e.g. mode="icp-only", segmentation="lf-grabcut")."""
        if preset not in PRESETS:
            raise LiftDataError(f"preset must be one of {PRESETS}, got {preset!r}")
        if preset == "paper":
            base = LiftConfig(preset="paper", splat=SplatConfig.preset("paper", n_heldout=0),
                              points=PointCloudConfig(on_bad_fit="fallback"), selection_views=None,
                              refine=RefineConfig.paper(), refine_max_side=None,
                              registration=RegistrationConfig(scale_to_object=False))
        else:
            base = LiftConfig()
        bad = [k for k in overrides if k not in LiftConfig.__dataclass_fields__]
        if bad:
            raise LiftDataError(f"unknown LiftConfig fields {bad}")
        return replace(base, **overrides).validate()

    def validate(self) -> "LiftConfig":
        for name, value, allowed in (("mode", self.mode, MODES), ("segmentation", self.segmentation, SEGMENTATIONS),
                                     ("depth", self.depth, DEPTHS), ("preset", self.preset, PRESETS),
                                     ("depth_source", self.depth_source, ("sensor", "gt")),
                                     ("register_on", self.register_on, ("initial", "trained")),
                                     ("coarse_selection", self.coarse_selection, ("photometric", "fitness"))):
            if value not in allowed:
                raise LiftDataError(f"{name} must be one of {allowed}, got {value!r}")
        bad = [h for h in self.hypotheses if h not in HYPOTHESES]
        if bad or not self.hypotheses:
            raise LiftDataError(f"hypotheses must be a non-empty subset of {HYPOTHESES}, got {self.hypotheses!r}")
        if self.selection_views is not None and self.selection_views < 1:
            raise LiftDataError(f"selection_views must be >= 1 or None, got {self.selection_views}")
        self.splat.validate()
        return self

    def to_dict(self) -> dict:
        return asdict(self)
