"""The method's one config tree: `LiftConfig` and its nodes, in the order of the paper's Fig. 2.

    response    → each subview's black level, removed before any stage reads the views
    segment     → masks in every subview (backend and its settings)
    points      → the object's point cloud (light field: D_s, D_d, fusion; or a depth sensor)
    gaussians   → SH initialisation (eq. 2) and online training
    coarse      → FPFH + RANSAC + colored ICP, and the motion hypotheses ranked against each other
    refine      → photometric pose refinement in se(3)
    objective   → the joint objective that chooses between motions (and gates the refinement)
    track       → pose-only refinement of a frame against the object model (tracking.mode "model")
    mapping     → what a keyframe adds to the object model and how the model is optimised
    tracking    → what carries over between frames: the reference a frame is tracked against, the
                  motion prior, keyframes, the object model, the pose graph and the recovery

The defaults of this tree are the ``fast`` preset; ``paper`` and the ablations are rows of overrides
in :mod:`lift_nb.method.presets`. Every setting has a dotted path (``refine.views_per_step``), shown
with its default and description by ``lift config --show``. The root ``seed`` seeds every node whose
own ``seed`` is None; :meth:`LiftConfig.resolved` fills them in, and run.json records that tree.

Why the ``fast`` defaults and the tracker's choices (registered centres, hypotheses, photometric
ranking and its gate), with the measured numbers: lift_nb/method/design.md.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

from ..config import ConfigNode, check_number, one_of, resolve_seeds
from ..disparity import PointCloudConfig, StructureTensorConfig
from ..errors import LiftDataError
from ..fitting.config import GaussiansConfig, SHInitConfig, TrainConfig
from ..refine import RefineConfig
from ..refine.model_pose import TrackRefineConfig
from ..register import RegistrationConfig
from ..register.dense import DenseIcpConfig
from ..response import ResponseConfig
from ..segment.foundation import FoundationConfig
from ..segment.lf_grabcut import LFGrabCutConfig
from .mapping import MappingConfig
from .objective import ObjectiveConfig

HYPOTHESES = ("prediction", "centroid", "local", "global", "dense")  # coarse motion hypotheses (pipeline.coarse_motion)
SEGMENTATIONS = ("auto", "gt", "lf-grabcut", "foundation")
TRACKING_MODES = ("model", "frame")  # tracker.py: against the object model, or frame-to-frame splats
POINT_SOURCES = ("lightfield", "sensor")


@dataclass
class SegmentConfig(ConfigNode):
    """Masks in every subview (paper §3.1, first step).

    Attributes:
        backend: "auto" (the dataset's masks when the frame has them, else "lf-grabcut"), "gt" (the
            dataset's masks), "lf-grabcut" (weight-free; frame 0 from the prompt or the nearest
            compact disparity layer, later frames seeded by the previous masks) or "foundation"
            (Grounding DINO + SAM2 from local weights, see foundation.model_dir).
        prompt: centre-view prompt of frame 0: "x0,y0,x1,y1" (a box, pixels), "x,y" (a point), text
            (foundation), or None (automatic; foundation: the sequence's gdino_prompt.txt).
        lf_grabcut: settings of the weight-free backend.
        foundation: settings of the foundation backend (model_dir, device, thresholds).
        plausibility: when tracking, check a computed segmentation against the tracker's prior
            (the predicted silhouette): an area jump, a low IoU with it, empty views or low
            cross-view consistency (`lift_nb.segment.quality.plausibility`) make the frame fall
            back to the prior, as a failed segmentation does. Never applied to the dataset's masks.
    """

    backend: str = "auto"
    prompt: str | None = None
    plausibility: bool = True
    lf_grabcut: LFGrabCutConfig = field(default_factory=LFGrabCutConfig)
    foundation: FoundationConfig = field(default_factory=FoundationConfig)

    def check(self) -> None:
        one_of("segment.backend", self.backend, SEGMENTATIONS)


def _fast_light_field_points() -> PointCloudConfig:
    # D_s on the central cross of views; a failed affine fit falls back instead of ending a sequence.
    # Why: lift_nb/method/design.md#fast-preset.
    return PointCloudConfig(sparse=StructureTensorConfig(views="cross"), on_bad_fit="fallback")


@dataclass
class PointsConfig(ConfigNode):
    """The object's point cloud in the centre camera frame.

    Attributes:
        source: "lightfield" (structure tensor + dense prior + affine fit; the paper's setting, no
            depth sensor) or "sensor" (unproject the sequence's depth maps, chosen by the run's
            depth source: depth/ or depth_gt/).
        lightfield: the light-field point cloud (D_s, D_d, fusion, outlier removal).
    """

    source: str = "lightfield"
    lightfield: PointCloudConfig = field(default_factory=_fast_light_field_points)

    def check(self) -> None:
        one_of("points.source", self.source, POINT_SOURCES)


def _fast_gaussians() -> GaussiansConfig:
    # Every frame is fitted from scratch, so fewer, smaller and shorter than a one-off reconstruction
    # (lift_nb/method/design.md#fast-preset).
    return GaussiansConfig(init=SHInitConfig(max_gaussians=2048),
                           train=TrainConfig(steps=100, views_per_step=8, n_heldout=0, max_side=96))


@dataclass
class CoarseConfig(ConfigNode):
    """Coarse frame-to-frame motion (paper §3.3, first step) and the hypotheses it is chosen from.

    Why each default: lift_nb/method/design.md (sections "Registered centres" to "Large-motion gate").

    Attributes:
        registration: FPFH + RANSAC + colored ICP settings.
        register_on: which Gaussian centres are registered: "initial" (the SH-initialised ones, with
            their fitted ambient colour; a departure) or "trained" (the paper; design.md#registered-centres).
        colour: colour features of colored ICP: "rgb" (ambient colour rendered from the DC
            coefficient; a departure) or "dc-minmax" (the DC coefficient min-max normalised per cloud,
            the authors' code).
        selection: "objective" (rank the hypotheses by the joint objective: point-to-plane
            residual on all points plus the refinement loss on the fixed selection views; see
            lift_nb/method/objective.py), "photometric" (by the refinement loss alone on
            ``selection_views`` fixed views), "fitness" (the registration with the higher point
            fitness) or "global" (the paper: FPFH + RANSAC + colored ICP only).
        selection_views: subviews per frame used by the photometric ranking (evenly spread; None: all).
        photometric_max_deg: the photometric ranking is used only while the predicted rotation per
            frame is below this (degrees); above it, by fitness (design.md#large-motion-gate). 180
            (the default): always, since the objective's render (``objective.render = "apart"``)
            is not biased by the surface a fast turn brings into view (design.md#fast-tumbles).
        hypotheses: which hypotheses are ranked (subset of HYPOTHESES; "dense" is point-to-plane ICP
            on the full-density clouds, lift_nb.register.dense).
        dense: the schedule of the "dense" hypothesis.
        cloud_as_centres: a frame without Gaussians (tracked against the model, not a keyframe)
            registers a stratified subsample of its cloud of ``gaussians.init.max_gaussians`` points,
            drawn as its SH initialisation draws its centres, as a frame with Gaussians registers
            those centres (True; design.md#registered-centres), or its whole cloud (False).
    """

    registration: RegistrationConfig = field(default_factory=lambda: RegistrationConfig(scale_to_object=True,
                                                                                        icp_max_iterations=30))
    register_on: str = "initial"
    colour: str = "rgb"
    selection: str = "objective"
    selection_views: int | None = 16
    photometric_max_deg: float = 180.0
    hypotheses: tuple[str, ...] = HYPOTHESES
    dense: DenseIcpConfig = field(default_factory=DenseIcpConfig)
    cloud_as_centres: bool = False

    def check(self) -> None:
        one_of("coarse.register_on", self.register_on, ("initial", "trained"))
        one_of("coarse.colour", self.colour, ("rgb", "dc-minmax"))
        one_of("coarse.selection", self.selection, ("objective", "photometric", "fitness", "global"))
        bad = [h for h in self.hypotheses if h not in HYPOTHESES]
        if bad or not self.hypotheses:
            raise LiftDataError(f"coarse.hypotheses must be a non-empty subset of {HYPOTHESES}, got {self.hypotheses!r}")
        if self.selection_views is not None and self.selection_views < 1:
            raise LiftDataError(f"coarse.selection_views must be >= 1 or None, got {self.selection_views}")


def _fast_refine() -> RefineConfig:
    # At most 40 steps of 6 views on 96-px object crops, stopped on convergence; translation at 0.3x the
    # rotation rate (paper 0.1x), none along the viewing ray (the depth is the coarse pose's).
    # Why: lift_nb/method/design.md#fast-preset and lift_nb/refine/design.md#depth-along-the-ray.
    return RefineConfig(steps=40, views_per_step=6, translation_lr_scale=0.3, max_side=96, ray_translation_scale=0.0)


@dataclass
class TrackingConfig(ConfigNode):
    """What carries over from frame to frame (lift_nb/method/tracker.py, keyframes.py).

    Attributes:
        mode: "model" (each frame's pose is tracked against the object model: registration of its
            points and a pose-only render of the model's Gaussians into its views; Gaussians are
            trained only at keyframes) or "frame" (every frame gets its own Gaussians, registered
            and refined frame to frame, then checked against the model: the tracker of the paper,
            with keyframes on top when ``keyframes``). Why: design.md#tracking-and-mapping.
        constant_velocity: predict each frame's motion from the previous ones (the start of the
            registrations and one of the hypotheses); False: predict no motion.
        velocity_frames: the prediction is the mean motion (in se(3)) of this many last frames.
        keyframes: keep keyframes and an object model, register each frame to the model too, and
            optimise the keyframe poses in a pose graph; False: frame to frame only (the paper).
        keyframe_deg: a frame whose view differs from every keyframe's by more than this (degrees)
            becomes a keyframe ...
        keyframe_coverage: ... or one with more than this share of its points on new surface ...
        keyframe_loss_ratio: ... or, in mode "model", one on which the model's render loss is more
            than this × its loss on the first frame after the latest keyframe (0: not used).
        max_keyframes: most keyframes kept (the first is always kept; then the oldest goes).
        model_points: most points of the fused object model.
        model_gaussians: most Gaussians of the fused object model.
        pose_graph: loop edges between keyframes (full-density ICP) and the pose-graph optimisation
            of the keyframe poses: "auto" (on a depth sensor's points only), "always" or "never".
        loop_min_overlap: a loop edge is added when the direct registration overlaps at least this.
        revisit_deg: a frame within this view change (degrees) of a keyframe other than the latest is
            registered to that keyframe directly and its candidates ranked against it, not the model
            (0: never).
        recover: re-register suspect frames globally against the keyframes, and mark frames lost.
        recovery_seeds: RANSAC seeds per keyframe in the re-registration.
        suspect_deg: a motion differing from the prediction by more than this (degrees) ...
        suspect_translation: ... or by more than this share of the object size is suspect.
        suspect_fitness: a coarse registration with less fitness than this is suspect.
        lost_overlap: a frame whose best pose overlaps the model less than this is lost.
        lost_loss_ratio: ... and so is one whose best pose the model does not explain: its
            photometric loss against the model above this × the median of the last three tracked
            frames' (same route), while a failure sign is up (the segmentation fell back to the
            prior, a low fitness, a jump from the prediction). 4: above the largest ratio of 605
            tracked suite frames (2.9, a throw), below those of frames without the object (6.3, 17);
            design.md#lost-frames. 0: never.
        silhouette_prompt: from frame 1 on, the segmentation's prior is the model's silhouette
            rendered at the predicted pose (not the previous frame's masks).
        disparity_window: from frame 1 on, the light-field disparity is searched only where the
            prediction puts the object: its depth span at the predicted pose, widened on each side by
            this share of the object's size plus the depth the prediction moves its centre by; a frame whose
            disparities pile up at the window's edges is searched again over the whole light field's
            range (0: always the whole range, estimated per frame). Why 0.25: measured over three
            noise seeds it saved 0.2–1.1 CPU s per frame on the six slow sequences, with no
            sequence's ADD AUC below its spread (design.md#disparity-window).
        rotation_sweep_deg: the first step and a step after a lost frame have no motion to predict
            from, so in mode "model" the model's points are also registered from the prediction
            turned by each of these angles about 14 axes (a cube's face and corner directions),
            about the object's centre, and every result joins the candidates. The default, (),
            sweeps nothing: (15, 30) was measured and did not pay (design.md#first-step).
    """

    mode: str = "model"
    constant_velocity: bool = True
    velocity_frames: int = 1
    keyframes: bool = True
    keyframe_deg: float = 10.0
    keyframe_coverage: float = 0.2
    keyframe_loss_ratio: float = 1.3
    max_keyframes: int = 12
    model_points: int = 20000
    model_gaussians: int = 8192
    pose_graph: str = "auto"
    loop_min_overlap: float = 0.5
    revisit_deg: float = 5.0
    recover: bool = True
    recovery_seeds: int = 3
    suspect_deg: float = 30.0
    suspect_translation: float = 0.5
    suspect_fitness: float = 0.5
    lost_overlap: float = 0.3
    lost_loss_ratio: float = 4.0
    silhouette_prompt: bool = True
    disparity_window: float = 0.25
    rotation_sweep_deg: tuple[float, ...] = ()

    def check(self) -> None:
        one_of("tracking.mode", self.mode, TRACKING_MODES)
        if any(not 0 < a < 180 for a in self.rotation_sweep_deg):
            raise LiftDataError(f"tracking.rotation_sweep_deg must hold angles in (0, 180), got {self.rotation_sweep_deg}")
        check_number("tracking.disparity_window", self.disparity_window, positive=False)
        if self.mode == "model" and not self.keyframes:
            raise LiftDataError("tracking.mode 'model' tracks against the keyframes' model and needs tracking.keyframes; "
                                "for frame to frame without keyframes set tracking.mode=frame as well")
        one_of("tracking.pose_graph", self.pose_graph, ("auto", "always", "never"))
        if self.velocity_frames < 1 or self.max_keyframes < 2 or self.recovery_seeds < 1:
            raise LiftDataError("tracking.velocity_frames and recovery_seeds must be >= 1, max_keyframes >= 2")
        check_number("tracking.keyframe_loss_ratio", self.keyframe_loss_ratio, positive=False)
        if not 0 <= self.keyframe_coverage <= 1 or not 0 <= self.lost_overlap <= 1:
            raise LiftDataError("tracking.keyframe_coverage and lost_overlap must be in [0, 1]")


@dataclass
class LiftConfig(ConfigNode):
    """The LiFT-6DoF method, one node per stage (see the module docstring).

    Attributes:
        seed: seeds every node whose own seed is None (segmentation, subsampling, training, RANSAC,
            refinement).
        response: :class:`lift_nb.response.ResponseConfig`.
        segment: :class:`SegmentConfig`.
        points: :class:`PointsConfig`.
        gaussians: :class:`lift_nb.fitting.GaussiansConfig`.
        coarse: :class:`CoarseConfig`.
        refine: :class:`lift_nb.refine.RefineConfig`.
        objective: :class:`lift_nb.method.objective.ObjectiveConfig`.
        track: :class:`lift_nb.refine.model_pose.TrackRefineConfig`.
        mapping: :class:`lift_nb.method.mapping.MappingConfig`.
        tracking: :class:`TrackingConfig`.
    """

    seed: int = 0
    response: ResponseConfig = field(default_factory=ResponseConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    points: PointsConfig = field(default_factory=PointsConfig)
    gaussians: GaussiansConfig = field(default_factory=_fast_gaussians)
    coarse: CoarseConfig = field(default_factory=CoarseConfig)
    refine: RefineConfig = field(default_factory=_fast_refine)
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    track: TrackRefineConfig = field(default_factory=TrackRefineConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    _resolved: bool = field(default=False, repr=False, compare=False)  # runtime state, not a setting

    def resolved(self) -> "LiftConfig":
        """A validated copy with every unset node seed replaced by the root seed and the dense prior
        "auto" replaced by the one used."""
        if self._resolved:  # the stages call this on every use; a resolved tree is returned as it is
            return self
        out = copy.deepcopy(self)
        resolve_seeds(out, self.seed)
        out.points.lightfield.prior = out.points.lightfield.concrete_prior()  # run.json states the prior used
        out.validate()
        out._resolved = True
        return out


__all__ = ["LiftConfig", "SegmentConfig", "PointsConfig", "CoarseConfig", "TrackingConfig", "HYPOTHESES",
           "SEGMENTATIONS", "POINT_SOURCES", "TRACKING_MODES"]
