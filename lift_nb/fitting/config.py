"""Typed configuration of the per-frame Gaussian fit: SH initialisation (paper eq. 2) and online training.

These are the nodes ``gaussians``, ``gaussians.init`` and ``gaussians.train`` of the method's config
tree (:class:`lift_nb.method.LiftConfig`); the tree's defaults and the ``fast`` / ``paper`` presets
are in :mod:`lift_nb.method.presets`. The class defaults here are each stage's standalone defaults.
Where a default departs from the paper or the authors' code, the field's description says so in a few
words; the reasons and the measured numbers are in lift_nb/fitting/design.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..config import ConfigNode
from ..errors import LiftDataError

POINT_SOURCES = ("auto", "depth", "disparity")
MASK_LOSSES = ("dice", "bce")
LR_SCHEDULES = ("constant", "cosine")


@dataclass
class SHInitConfig(ConfigNode):
    """Gaussian initialisation from a centre-view point cloud (paper §3.2, eq. 2).

    Why each default: lift_nb/fitting/design.md#sh-initialisation.

    Attributes:
        fit_degree: SH degree of the least-squares fit (paper: 2; the authors' code fits 3).
        sh_degree: SH degree the Gaussians hold and render with, independent of `fit_degree`;
            coefficients above `fit_degree` start at zero (supplementary and code: 3).
        ridge_lambda: λ of the ridge term λ·W in (YᵀW_vY + λW)c = YᵀW_vΠ(X) (code: 1e-4; why 1e-2:
            design.md#ridge-lambda).
        dc_ridge_weight: W's entry for the DC coefficient; degrees l ≥ 1 get e^l. 0 (default, a
            departure): DC unpenalised; 1: the paper's W = diag(e^l) (why: design.md#dc-weight).
        max_gaussians: cap on the number of Gaussians (the authors' 15 000 cap is never applied by
            their code; design.md#point-cap-and-subsampling).
        subsample: how a larger cloud is cut to the cap: "stratified" keeps one point per square
            cell of the centre image (cell side sqrt(N / cap) px, seeded random pick inside the
            cell), so the kept points cover the surface evenly; "random" is a seeded uniform draw
            without replacement. Either way the kept points stay in the cloud's order.
        init_opacity: opacity of every initial Gaussian, in (0, 1) (code: 0.1; why 0.7:
            design.md#initial-opacity).
        footprint_scale: initial isotropic scale = footprint_scale · Z/f (the back-projected pixel
            footprint) · sqrt(N_cloud / N_kept), metres; identity orientations (design.md#initial-shape).
        occlusion_rel_tol, occlusion_abs_tol: a ray (point, view) is occluded when the view's
            z-buffer of the point cloud is nearer than the point's depth by more than
            max(abs_tol, rel_tol · z) (metres).
        zbuffer_radius: radius of each point's disc in the z-buffer, in units of its projected
            footprint (f·σ/z pixels); 1 closes the gaps of a one-point-per-pixel cloud.
        soft_visibility: False: ray weights are 0/1 (in bounds, inside the view's mask, not
            occluded); True: the mask term is the bilinearly interpolated mask value.
        depth_outlier_k: drop points whose depth is more than k robust σ (1.4826·MAD) from the
            median depth, before anything else; 0 disables (code: one-sided z < mean + 2·std).
        drop_unseen: drop points that no ray sees (all views occluded or outside the masks):
            typically mask-edge pixels whose depth is the background's.
        point_source: where points come from when none are given: "depth" unprojects `lf.depth`
            (exact for procedural/synthetic data); "disparity" calls
            `lift_nb.disparity.object_point_cloud`; "auto" uses disparity when that package is
            installed and falls back to depth.
        torch_threads: torch intra-op threads during the fit (restored afterwards; None: leave
            torch's setting alone); why 1: design.md#threads.
        seed: seed of the subsampling draw.
    """

    fit_degree: int = 2
    sh_degree: int = 3
    ridge_lambda: float = 1e-2
    dc_ridge_weight: float = 0.0
    max_gaussians: int = 4096
    subsample: str = "stratified"
    init_opacity: float = 0.7
    footprint_scale: float = 1.0
    occlusion_rel_tol: float = 0.02
    occlusion_abs_tol: float = 1e-3
    zbuffer_radius: float = 1.0
    soft_visibility: bool = False
    depth_outlier_k: float = 4.0
    drop_unseen: bool = True
    point_source: str = "auto"
    torch_threads: int | None = 1
    seed: int | None = None

    def check(self) -> None:
        if not 0 <= self.fit_degree <= 3 or not 0 <= self.sh_degree <= 3:
            raise LiftDataError(f"fit_degree and sh_degree must be in 0..3, got {self.fit_degree}, {self.sh_degree}")
        if self.fit_degree > self.sh_degree:
            raise LiftDataError(f"fit_degree {self.fit_degree} exceeds sh_degree {self.sh_degree} (the degree held)")
        if self.ridge_lambda < 0 or self.dc_ridge_weight < 0:
            raise LiftDataError(f"ridge_lambda and dc_ridge_weight must be >= 0, got {self.ridge_lambda}, "
                                f"{self.dc_ridge_weight}")
        if self.subsample not in ("stratified", "random"):
            raise LiftDataError(f"subsample must be 'stratified' or 'random', got {self.subsample!r}")
        if self.max_gaussians < 1:
            raise LiftDataError(f"max_gaussians must be >= 1, got {self.max_gaussians}")
        if not 0 < self.init_opacity < 1:
            raise LiftDataError(f"init_opacity must be in (0, 1), got {self.init_opacity}")
        if self.footprint_scale <= 0 or self.zbuffer_radius <= 0:
            raise LiftDataError("footprint_scale and zbuffer_radius must be positive")
        if self.point_source not in POINT_SOURCES:
            raise LiftDataError(f"point_source must be one of {POINT_SOURCES}, got {self.point_source!r}")


@dataclass
class TrainConfig(ConfigNode):
    """Online training of one frame's Gaussians against its subviews (paper §3.2 + supplementary).

    Loss: ``l1_weight · L1 + mask_weight · mask term``; L1 is the mean absolute colour error over
    the object pixels (all channels) of the rendered (black-background) views; the mask term is a
    soft Dice 1 − 2Σ(αM)/(Σα + ΣM) ("dice", as in the authors' code) or the binary cross-entropy
    of the rendered alpha against the mask ("bce"). Optimiser: AdamW, betas (0.9, 0.99), weight
    decay 0, one parameter group per field and per SH degree. Why each default:
    lift_nb/fitting/design.md#training.

    Attributes:
        steps: optimisation steps.
        views_per_step: random training views rendered per step; None: all training views (paper)
            (why 8: design.md#views-per-step).
        n_heldout: views held out for evaluation, spread over the grid (:func:`heldout_views`);
            they are used neither for SH initialisation nor for training. 0: train on all views.
        crop_to_object: crop every view to the bounding box of the union of the object masks.
        crop_margin: margin added around that box, pixels (native resolution).
        max_side: longest side of the training views after cropping (downscale only); None: keep.
        lr_means: means, metres per step scale (paper: 1e-3).
        lr_log_scales: log-scales (3DGS's 5e-3; the code's 1e-3 was on linear scales in metres).
        lr_quats: quaternions (3DGS and code: 1e-3).
        lr_opacity: opacity logits (paper: 0.5 × lr_means).
        lr_sh_dc, lr_sh_rest: DC and degree ≥ 1 coefficients once unfrozen (3DGS: 2.5e-3 and
            2.5e-3 / 20; code: 1e-4 for all; why 1e-2 / 5e-4: design.md#learning-rates).
        sh_unfreeze_every: SH degree l is trained from step (l + 1)·every on (degree 0 first);
            before that the coefficients keep their initial values (and still render).
        lr_schedule: learning rate of the means: "constant" (paper) or "cosine" (lr_means to 1 % of
            it over the run); the others stay constant (code: warm-up + cosine on all; design.md#schedule).
        l1_weight, mask_weight: loss weights (code: 0.5, 0.5).
        mask_loss: "dice" or "bce".
        scale_bounds: after every step the scales are clamped to [lo·d, hi·d], d = diagonal of the
            initial means' bounding box (paper: 1e-3, 1e-2; the code's lower bound is 0).
        prune_every: every this many steps (0: never) Gaussians with opacity < prune_opacity are
            removed and the optimiser state is rebuilt for the survivors. No densification.
        prune_opacity: opacity threshold of pruning (gsplat default 0.005).
        eval_every: held-out PSNR is measured every this many steps (0: only at the end); the
            evaluation time is excluded from the training seconds.
        early_stop_window: 0 (default): always run `steps`. W > 0: stop once the mean training loss
            of the last W steps improved on that of the W steps before by less than
            `early_stop_rel_tol` of it; only counted once the SH schedule of the run is complete (the
            last degree that opens within `steps` is open) and since the last pruning, so a stop never
            skips an SH degree (:func:`lift_nb.fitting.train.loss_converged`; why off:
            design.md#early-stopping).
        early_stop_rel_tol: the relative improvement between the two windows below which training
            stops.
        backend: renderer backend ("auto": gsplat on CUDA, numba "cpu" otherwise).
        torch_threads: torch intra-op threads while training on the CPU (restored afterwards);
            None leaves torch's setting alone (why 1: design.md#threads).
        device: "auto" (CUDA when available), "cpu" or "cuda".
        seed: seed of the view sampling.
    """

    steps: int = 200
    views_per_step: int | None = 8
    n_heldout: int = 8
    crop_to_object: bool = True
    crop_margin: int = 6
    max_side: int | None = 128
    lr_means: float = 1e-3
    lr_log_scales: float = 5e-3
    lr_quats: float = 1e-3
    lr_opacity: float = 5e-4
    lr_sh_dc: float = 1e-2
    lr_sh_rest: float = 5e-4
    betas: tuple[float, float] = (0.9, 0.99)
    weight_decay: float = 0.0
    sh_unfreeze_every: int = 50
    lr_schedule: str = "constant"
    l1_weight: float = 0.5
    mask_weight: float = 0.5
    mask_loss: str = "dice"
    scale_bounds: tuple[float, float] = (1e-3, 1e-2)
    prune_every: int = 100
    prune_opacity: float = 0.005
    eval_every: int = 25
    early_stop_window: int = 0
    early_stop_rel_tol: float = 0.01
    backend: str = "auto"
    torch_threads: int | None = 1
    device: str = "auto"
    seed: int | None = None

    def check(self) -> None:
        if self.steps < 0:
            raise LiftDataError(f"steps must be >= 0, got {self.steps}")
        if self.views_per_step is not None and self.views_per_step < 1:
            raise LiftDataError(f"views_per_step must be >= 1 or None, got {self.views_per_step}")
        if self.n_heldout < 0:
            raise LiftDataError(f"n_heldout must be >= 0, got {self.n_heldout}")
        if self.max_side is not None and self.max_side < 8:
            raise LiftDataError(f"max_side must be >= 8 or None, got {self.max_side}")
        if self.mask_loss not in MASK_LOSSES:
            raise LiftDataError(f"mask_loss must be one of {MASK_LOSSES}, got {self.mask_loss!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise LiftDataError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        lo, hi = self.scale_bounds
        if not 0 < lo < hi:
            raise LiftDataError(f"scale_bounds must satisfy 0 < lo < hi, got {self.scale_bounds}")
        if self.sh_unfreeze_every < 1:
            raise LiftDataError(f"sh_unfreeze_every must be >= 1, got {self.sh_unfreeze_every}")
        if self.torch_threads is not None and self.torch_threads < 1:
            raise LiftDataError(f"torch_threads must be >= 1 or None, got {self.torch_threads}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise LiftDataError(f"device must be 'auto', 'cpu' or 'cuda', got {self.device!r}")
        if self.early_stop_window < 0 or self.early_stop_rel_tol < 0:
            raise LiftDataError(f"early_stop_window and early_stop_rel_tol must be >= 0, got "
                                f"{self.early_stop_window}, {self.early_stop_rel_tol}")


@dataclass
class WarmStartConfig(ConfigNode):
    """Frame t+1's Gaussians from frame t's trained ones, moved by a motion, then a short update
    (:func:`lift_nb.fitting.warm_start.warm_start_gaussians` and
    :func:`lift_nb.fitting.warm_start.warm_train_config`). Why and the measured numbers:
    lift_nb/fitting/design.md#warm-start.

    Attributes:
        enabled: False (default): every frame's Gaussians are SH-initialised and trained from scratch.
            The tracker decides where a warm start applies; this node holds its settings.
        steps: training steps of the short update (replaces ``train.steps``); 40 rather than 20: robust
            to a motion that is off by 0.5° / 2 mm, or by the 6° of a reversing motion (design.md#warm-start).
        sh_unfreeze_every: SH schedule of the short update (replaces ``train.sh_unfreeze_every``): the
            moved Gaussians' colours are trained already, so every degree opens early (1: degree l
            from step l + 1).
        prune_outside_mask: drop moved Gaussians whose centre falls outside the new frame's
            centre-view mask dilated by `mask_margin` px (or behind the camera, or outside the image).
        mask_margin: dilation of that mask, pixels.
        add_new_points: add a Gaussian for new-frame cloud points that no moved Gaussian covers
            (surface that came into view): points farther than `add_distance` × the median
            nearest-neighbour spacing of the moved centres from every one of them, subsampled to the
            moved set's density, with SH-initialisation scales and opacity and the cloud's colour as DC.
        add_distance: that distance, in units of the median spacing of the moved centres.
    """

    enabled: bool = False
    steps: int = 40
    sh_unfreeze_every: int = 1
    prune_outside_mask: bool = True
    mask_margin: int = 2
    add_new_points: bool = True
    add_distance: float = 2.0

    def check(self) -> None:
        if self.steps < 0:
            raise LiftDataError(f"warm_start.steps must be >= 0, got {self.steps}")
        if self.sh_unfreeze_every < 1:
            raise LiftDataError(f"warm_start.sh_unfreeze_every must be >= 1, got {self.sh_unfreeze_every}")
        if self.mask_margin < 0 or not self.add_distance > 0:
            raise LiftDataError(f"warm_start.mask_margin must be >= 0 and add_distance > 0, got "
                                f"{self.mask_margin}, {self.add_distance}")


@dataclass
class GaussiansConfig(ConfigNode):
    """One frame's Gaussians: SH initialisation (eq. 2), then online training.

    Attributes:
        enabled: build Gaussians at all (False: the frame is its coloured point cloud only, as in the
            "icp-only" ablation; no photometric stage can run then).
        sh_init: keep the SH colours fitted to the rays (False: the "no-sh-init" ablation, colourless
            Gaussians that training must colour from scratch).
        init: :class:`SHInitConfig`.
        train: :class:`TrainConfig` (steps 0: the "no-online-training" ablation).
        warm_start: :class:`WarmStartConfig` (off by default).
    """

    enabled: bool = True
    sh_init: bool = True
    init: SHInitConfig = field(default_factory=SHInitConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    warm_start: WarmStartConfig = field(default_factory=WarmStartConfig)
