"""One frame through the method, as in the paper's Fig. 2: segment → points → Gaussians, and one
motion between two frames: coarse → refine.

Every stage is a function returning ``(result, info)`` (info: JSON-able). A :class:`FrameContext`
carries one frame's light field, the resolved config tree and the products that several stages use
(the centre-view dense disparity, the disparity range), so nothing is computed twice. ``lift segment``,
``lift disparity``, ``lift splat``, the tracker and the notebooks call these same functions, so a
frame debugged with ``lift splat`` is the frame the tracker builds.

    ctx = FrameContext(lf, config.resolved())
    masks, info = segment_frame(ctx)            # sets ctx.lf's masks
    cloud, info = frame_points(ctx)             # PointCloud, centre camera frame
    fit, info = frame_gaussians(ctx, cloud)     # GaussianFit: initial and trained Gaussians
    model = build_frame_model(lf, config)       # all three, as a FrameModel

    motion, info = coarse_motion(prev, curr, prediction, config)
    motion, info = refine_motion(prev, curr, motion, config)
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from ..errors import LiftDataError, ObjectNotVisible
from ..fitting.points import PointCloud
from ..gaussians import Gaussians, sh_dc_to_rgb
from ..geometry import rotation_angle_deg
from ..lightfield import LightField
from ..refine import joint_loss, refine_relative_pose
from ..register import RegistrationResult, register_point_clouds
from ..timing import stage, timed
from ..views import ViewSet, object_box
from .config import LiftConfig
from .objective import spread_rows


# --- one frame ----------------------------------------------------------------------------------------
@dataclass
class FrameContext:
    """One frame's light field, the (resolved) config tree, and the products stages share.

    Attributes:
        lf: the frame's LightField, each view's black level removed as ``config.response`` says
            (lift_nb.response; done once, here, so every stage reads the same views);
            :func:`segment_frame` replaces it by a copy with the masks used.
        config: the resolved LiftConfig (see :meth:`LiftConfig.resolved`).
        cache: shared products by name ("dense_disparity", "disparity_range", "segment_backend").
        step_bar: optional ``step_bar(desc, total)`` returning a progress bar (``update()``,
            ``close()``) for the training steps, or None (``lift track --verbose``).
    """

    lf: LightField
    config: LiftConfig
    cache: dict = field(default_factory=dict)
    step_bar: object = None

    def __post_init__(self):
        from ..response import align_view_response

        self.lf = align_view_response(self.lf, self.config.response)

    def disparity_range(self) -> tuple[float, float]:
        """The light field's disparity search range (px per view step), estimated once."""
        if "disparity_range" not in self.cache:
            from ..disparity.structure_tensor import estimate_disparity_range

            sparse = self.config.points.lightfield.sparse
            self.cache["disparity_range"] = tuple(sparse.disparity_range or estimate_disparity_range(self.lf))
        return self.cache["disparity_range"]

    def dense_disparity(self):
        """The centre view's full-image plane-sweep disparity (DisparityResult), computed once: the
        weight-free segmentation works on it and the light-field points reuse it as their prior."""
        if "dense_disparity" not in self.cache:
            from ..disparity.prior import dense_prior

            ps = self.config.points.lightfield.plane_sweep
            ps = replace(ps, disparity_range=ps.disparity_range or self.disparity_range())
            self.cache["dense_disparity"] = dense_prior(self.lf, "plane-sweep", plane_sweep=ps)
        return self.cache["dense_disparity"]


@functools.lru_cache(maxsize=2)
def _foundation_models(model_dir, detector, segmenter, device):
    from ..segment.foundation import FoundationConfig, load_foundation_models

    return load_foundation_models(FoundationConfig(model_dir=model_dir, detector=detector, segmenter=segmenter,
                                                   device=device))


def _is_plain(v) -> bool:
    """Whether a value can go into a frame's JSON log as it is."""
    if isinstance(v, (str, int, float, bool)) or v is None:
        return True
    return isinstance(v, (list, tuple)) and len(v) <= 256 and all(_is_plain(x) for x in v)


@timed("segment")
def segment_frame(ctx: FrameContext, previous_masks: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Masks in every subview (node ``segment``); ``ctx.lf`` then carries them.

    Backend "auto" takes the frame's own masks (the dataset's) when it has them, else "lf-grabcut".

    Args:
        ctx: the frame.
        previous_masks: (S, T, H, W) bool masks of the previous frame (they seed lf-grabcut and
            foundation from frame 1 on), or None.

    Returns:
        ((S, T, H, W) bool masks, info with "backend" and "seconds").

    Raises:
        LiftDataError: "gt" without the dataset's masks, or the backend's own errors.
        ObjectNotVisible: "gt" with an empty centre mask (the object out of sight).
    """
    cfg, lf = ctx.config.segment, ctx.lf
    t0 = time.perf_counter()
    backend = cfg.backend if cfg.backend != "auto" else ("gt" if lf.masks is not None else "lf-grabcut")
    info: dict = {"backend": backend}
    if backend == "gt":
        if lf.masks is None:
            raise LiftDataError("segmentation 'gt' needs the sequence's masks/ (none for this frame)",
                                lf.meta.get("path"))
        if not lf.centre_mask().any():
            raise ObjectNotVisible("the object's mask is empty in the centre view: it is out of sight",
                                   lf.meta.get("path"))
        masks = lf.masks
    else:
        from ..segment import segment_lightfield

        if backend == "foundation":
            f = cfg.foundation
            models = _foundation_models(f.model_dir, f.detector, f.segmenter, f.device)
            backend_cfg, extra = f, {"models": models}
            disparity = ctx.dense_disparity() if f.disparity_source in ("auto", "estimate") else None
        else:
            backend_cfg, extra = cfg.lf_grabcut, {}
            disparity = ctx.dense_disparity() if cfg.lf_grabcut.disparity_source in ("auto", "estimate") else None
        res = segment_lightfield(lf, backend=backend, prompt=cfg.prompt, config=backend_cfg,
                                 previous=previous_masks, disparity=disparity, **extra)
        masks = res.masks
        info.update({k: v for k, v in res.info.items() if _is_plain(v)})
        info["foreground_share"] = float(masks.mean())
        ctx.lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
    info["seconds"] = time.perf_counter() - t0
    ctx.cache["segment_backend"] = backend
    return masks, info


@timed("points")
def frame_points(ctx: FrameContext) -> tuple[PointCloud, dict]:
    """The object's coloured point cloud in the centre camera frame (node ``points``).

    Returns:
        (PointCloud, info with "source", the affine fit (α, β, residual, inlier share) and "flags").

    Raises:
        LiftDataError: no masks yet, "sensor" without depth maps, or the disparity stage's errors.
    """
    cfg, lf = ctx.config.points, ctx.lf
    if lf.masks is None:
        raise LiftDataError("frame_points needs the frame's masks: run segment_frame first")
    mask = lf.masks[lf.centre_index]
    t0 = time.perf_counter()
    if cfg.source == "sensor":
        from ..fitting.points import depth_point_cloud

        if lf.depth is None:
            raise LiftDataError(f"points 'sensor' needs the sequence's depth maps ({lf.meta.get('depth_source')})",
                                lf.meta.get("path"))
        cloud = depth_point_cloud(lf, mask)
        info = {"source": f"sensor:{lf.meta.get('depth_source', 'sensor')}", "flags": []}
        # a depth sensor triangulates a mirror's reflections at their virtual depth as well: the
        # light field's band applies (lift_nb/disparity/design.md#reflection-depth-band)
        from ..disparity import reflection_depth_band

        keep, info["depth_band"] = reflection_depth_band(cloud.points, mask, lf.focal, _depth_band(ctx),
                                                         cfg.lightfield.band_min_keep)
        if not keep.all():
            cloud = cloud.subset(keep)
    else:
        from ..disparity import object_point_cloud

        pc = replace(cfg.lightfield, depth_band=_depth_band(ctx))
        dense = ctx.cache.get("dense_disparity") if pc.prior == "plane-sweep" else None
        window = ctx.cache.get("disparity_window") if pc.sparse.disparity_range is None else None
        res, window_report = None, None
        if window is not None:  # where the tracker expects the object (design.md#disparity-window)
            res = object_point_cloud(lf, mask, _with_range(pc, window, keep_prior=dense is not None))
            window_report = {"range": [round(float(v), 4) for v in window], "edge_share": _edge_share(res, window)}
            if window_report["edge_share"] > WINDOW_EDGE_SHARE:
                window_report["missed"], res = True, None
        if res is None:
            if "disparity_range" in ctx.cache and pc.sparse.disparity_range is None:  # estimated for segmentation
                pc = replace(pc, sparse=replace(pc.sparse, disparity_range=ctx.cache["disparity_range"]))
            res = object_point_cloud(lf, mask, pc, dense=dense)
        cloud = res.cloud
        info = {"source": "lightfield", "alpha": res.alpha, "beta": res.beta, "fit_residual": res.residual,
                "fit_inlier_share": res.inlier_share, "flags": list(res.flags),
                "depth_band": res.info.get("depth_band")}
        if window_report is not None:
            info["window"] = window_report
    info["n"] = len(cloud)
    info["seconds"] = time.perf_counter() - t0
    return cloud, info


# a disparity window is missed when more than this share of the object's confident sparse estimates sit
# on its edges (the search clips there): the object is not where the prediction put it
WINDOW_EDGE_SHARE = 0.1


def disparity_window(lf: LightField, depth: tuple[float, float]) -> tuple[float, float] | None:
    """The disparity range (px per view step) of camera depths `depth` (z_min, z_max, metres), padded
    by a quarter pixel as the whole-field estimate is; None when the depths are not usable."""
    from ..disparity.prior import disparity_offset

    lo, hi = depth
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        return None
    fb, off = lf.focal * lf.baseline, disparity_offset(lf)
    return fb / hi - off - 0.25, fb / lo - off + 0.25


def _depth_band(ctx: FrameContext) -> float:
    """The reflection depth band for this frame's points: off when the masks are the tracker's own
    (lf-grabcut, foundation). A computed segmentation is checked against the model's projected
    footprint, which the band's cut leaves without the mirror's regions: the prior shrinks, the next
    segmentation is judged implausible against it, and the fallback shrinks it again
    (lift_nb/disparity/design.md#reflection-depth-band, "With computed masks")."""
    return ctx.config.points.lightfield.depth_band if ctx.cache.get("segment_backend", "gt") == "gt" else 0.0


def _with_range(pc, window: tuple[float, float], keep_prior: bool):
    """The point-cloud config searching `window`; the plane sweep too unless its map is reused."""
    pc = replace(pc, sparse=replace(pc.sparse, disparity_range=tuple(window)))
    return pc if keep_prior else replace(pc, plane_sweep=replace(pc.plane_sweep, disparity_range=tuple(window)))


def _edge_share(res, window: tuple[float, float]) -> float:
    """Share of the mask's confident sparse disparities within 0.05 px of the window's edges (of its
    plane-sweep disparities where D_s was not computed: both searches clip to the window)."""
    sparse, mask = res.info.get("sparse"), res.info.get("mask")
    searched = sparse if sparse is not None else res.info.get("dense")
    if searched is None or mask is None:
        return 0.0
    confident = searched.confidence >= 0.5 if sparse is not None else True
    d = searched.disparity[mask & confident & np.isfinite(searched.disparity)]
    if d.size == 0:
        return 1.0
    return float(np.mean((d <= window[0] + 0.05) | (d >= window[1] - 0.05)))


@dataclass
class GaussianFit:
    """initial: the SH-initialised Gaussians; trained: after online training (the same object when
    there were no steps)."""

    initial: Gaussians
    trained: Gaussians


def frame_gaussians(ctx: FrameContext, cloud: PointCloud) -> tuple[GaussianFit, dict]:
    """SH initialisation (eq. 2) and online training of one frame's Gaussians (node ``gaussians``).

    With ``gaussians.train.n_heldout > 0`` those views are left out of the SH fit and of training,
    and the info reports their PSNR before and after training (a fair test of unseen directions).

    Returns:
        (GaussianFit, info with "n_points", "n_gaussians_init", "n_gaussians", "train" (final loss;
        held-out PSNRs), seconds "init" / "train", and with held-out views "dc_share_median" and
        "visible_views_median" of the SH fit).
    """
    from ..fitting.sh_init import init_gaussians
    from ..fitting.train import train_gaussians
    from ..fitting.views import split_views

    cfg, lf = ctx.config.gaussians, ctx.lf
    if not cfg.enabled:
        raise LiftDataError("gaussians.enabled is false: this configuration builds no Gaussians")
    t0 = time.perf_counter()
    train_views, held = split_views(lf, cfg.train.n_heldout)
    with stage("sh_init"):
        init = init_gaussians(lf, lf.masks[lf.centre_index], cloud, cfg.init, views=train_views if len(held) else None)
    g = init.gaussians
    if not cfg.sh_init:  # colourless, also for registration on the initial centres (no SH-fit colour leaks)
        g = Gaussians(g.means, g.quats, g.log_scales, g.opacity_logits, torch.zeros_like(g.sh))
    initial = g
    t1 = time.perf_counter()
    info: dict = {"seconds": {"init": t1 - t0}, "n_points": len(init.cloud), "n_gaussians_init": len(g),
                  "heldout_views": held.tolist()}
    if len(held):  # an evaluation run: the SH fit's diagnostics too (not needed, so not paid, when tracking)
        info.update(dc_share_median=float(np.median(init.diagnostics()["dc_share"])),
                    visible_views_median=float(np.median(init.rays.n_visible)))
    if cfg.train.steps > 0:
        bar = ctx.step_bar("training", cfg.train.steps) if ctx.step_bar is not None else None
        try:
            with stage("train"):
                res = train_gaussians(lf, g, cfg.train, callback=None if bar is None else lambda *_: bar.update(1))
        finally:
            if bar is not None:
                bar.close()
        g = res.gaussians
        info["train"] = {"final_loss": float(res.history["loss"][-1]) if res.history.get("loss") else None}
        if len(held):
            info["train"].update(heldout_psnr_init=float(res.heldout_psnr_init), heldout_psnr=float(res.heldout_psnr),
                                 heldout_psnr_native=float(res.heldout_psnr_native))
    info["seconds"]["train"] = time.perf_counter() - t1
    info["n_gaussians"] = len(g)
    return GaussianFit(initial.detach(), g.detach()), info


@dataclass
class FrameModel:
    """One frame as the tracker sees it.

    Attributes:
        lf: the light field with the masks used.
        cloud: the object's coloured point cloud (centre camera frame).
        gaussians: its trained Gaussians (None when ``gaussians.enabled`` is false).
        info: per-stage reports and "seconds".
        initial: the SH-initialised Gaussians, before training.
    """

    lf: LightField
    cloud: PointCloud
    gaussians: Gaussians | None
    info: dict = field(default_factory=dict)
    initial: Gaussians | None = None
    cache: dict = field(default_factory=dict, repr=False)  # downsampled clouds of the dense ICP

    @property
    def masks(self) -> np.ndarray:
        return self.lf.masks

    @property
    def size(self) -> float:
        """The object's size: the diagonal of its cloud's 5–95 % percentile box, metres."""
        if "size" not in self.cache:
            from ..geometry import bounding_box_diagonal

            pts = self.cloud.points
            self.cache["size"] = bounding_box_diagonal(pts, trim_percent=5) if len(pts) >= 10 else 0.1
        return self.cache["size"]

    def registration_points(self, which: str = "trained", colour: str = "rgb") -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) float64 points and (N, 3) float64 colour features used for registration.

        Args:
            which: Gaussian centres of the "trained" Gaussians or of the SH-initialised ones
                ("initial"); without Gaussians, the raw coloured cloud.
            colour: "rgb" (the ambient colour rendered from the DC coefficient, clamped to [0, 1])
                or "dc-minmax" (the DC coefficient itself, min-max normalised over this cloud, as the
                authors' code feeds colored ICP). The raw cloud always gives its RGB.
        """
        if self.gaussians is None:
            return self.cloud.points.astype(np.float64), self.cloud.colors.astype(np.float64)
        g = (self.initial if which == "initial" and self.initial is not None else self.gaussians).detach()
        if colour == "dc-minmax":
            dc = g.sh[:, 0].double()
            features = (dc - dc.min()) / (dc.max() - dc.min() + 1e-8)
        else:
            features = sh_dc_to_rgb(g.sh[:, 0]).clamp(0, 1).double()
        return g.means.double().numpy(), features.numpy()


def _plausibility(ctx: FrameContext, masks: np.ndarray, prior: np.ndarray) -> dict:
    """`segment.quality.plausibility` of a frame's masks against the tracker's prior (JSON-plain)."""
    from ..segment.api import resolve_disparity
    from ..segment.quality import plausibility

    # The cross-view check reuses the disparity the segmentation worked on (filled where unknown).
    disparity = resolve_disparity(ctx.lf, ctx.cache["dense_disparity"])[0] if "dense_disparity" in ctx.cache else None
    check = plausibility(masks, prior, disparity=disparity)
    return {k: v for k, v in check.items() if _is_plain(v)}


def build_frame_model(lf: LightField, config: LiftConfig, previous_masks: np.ndarray | None = None,
                      context: FrameContext | None = None, step_bar=None,
                      fallback_masks: np.ndarray | None = None,
                      fallback_depth: tuple[float, float] | None = None,
                      expected_depth: tuple[float, float] | None = None) -> FrameModel:
    """segment → points → Gaussians for one frame.

    Args:
        lf: the frame's light field.
        config: the config tree (resolved here).
        previous_masks: the prior masks that seed the segmentation (the previous frame's, or the
            tracker's predicted silhouette), or None.
        context: an existing FrameContext of this frame (its cached products are reused).
        step_bar: progress-bar factory for the training steps (see FrameContext), or None.
        fallback_masks: (S, T, H, W) masks used instead when the segmentation fails or, with
            ``segment.plausibility``, looks implausible against them (then info["segment"]
            ["fallback"] is True and ["error"] says why), or None (a failure is raised).
        fallback_depth: (z_min, z_max) metres, centre camera: where the object is expected. A
            silhouette is not a segmentation: with fallback masks, the points outside this range
            (the background its closed footprint takes in) are dropped.
        expected_depth: (z_min, z_max) metres, centre camera: the depths the light-field disparity is
            searched in (``tracking.disparity_window``; searched again over the whole range when
            missed), or None (the whole light field's range).
    """
    ctx = context or FrameContext(lf, config.resolved(), step_bar=step_bar)
    if expected_depth is not None:
        window = disparity_window(lf, expected_depth)
        if window is not None:
            ctx.cache["disparity_window"] = window
    info: dict = {"seconds": {}}
    has_fallback = fallback_masks is not None and bool(np.any(fallback_masks))
    try:
        masks, info["segment"] = segment_frame(ctx, previous_masks)
    except LiftDataError as exc:
        if not has_fallback or isinstance(exc, ObjectNotVisible):  # no object: a prior would make one up
            raise
        info["segment"] = {"backend": "fallback", "fallback": True, "error": str(exc), "seconds": 0.0}
        ctx.cache["segment_backend"] = "fallback"
    else:
        if has_fallback and ctx.config.segment.plausibility and info["segment"]["backend"] != "gt":
            check = _plausibility(ctx, masks, fallback_masks)
            info["segment"]["plausibility"] = check
            if not check["ok"]:
                info["segment"].update(fallback=True, error="implausible segmentation: " + ", ".join(check["flags"]))
    if info["segment"].get("fallback"):
        ctx.lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=fallback_masks, depth=lf.depth, meta=lf.meta)
    cloud, info["points"] = frame_points(ctx)
    if info["segment"].get("fallback") and fallback_depth is not None:
        z = cloud.points[:, 2]
        inside = np.flatnonzero((z >= fallback_depth[0]) & (z <= fallback_depth[1]))
        if len(inside) >= 10:
            info["points"].update(n_before_depth_trim=len(cloud), n=len(inside))
            cloud = cloud.subset(inside)
    info["seconds"].update(segment=info["segment"].pop("seconds"), points=info["points"].pop("seconds"))
    if not ctx.config.gaussians.enabled:
        return FrameModel(ctx.lf, cloud, None, info)
    fit, g_info = frame_gaussians(ctx, cloud)
    info["seconds"].update(g_info.pop("seconds"))
    info.update(g_info)
    return FrameModel(ctx.lf, cloud, fit.trained, info, initial=fit.initial)


# --- one motion ------------------------------------------------------------------------------------------
@timed("views")
def motion_views(prev: FrameModel, curr: FrameModel, config: LiftConfig) -> tuple[ViewSet, ViewSet]:
    """Both frames' subviews cropped to the union of the two object boxes, at ``refine.max_side``."""
    box = object_box([prev.masks, curr.masks])
    side = config.refine.max_side
    return ViewSet.from_lightfield(prev.lf, box, side), ViewSet.from_lightfield(curr.lf, box, side)


def _spread_subset(views: ViewSet, n: int | None) -> ViewSet:
    """n views evenly spread over the flat view order (all when n is None or ≥ the count)."""
    return views if n is None or n >= len(views) else views.subset(spread_rows(len(views), n))


def _better(a: RegistrationResult, b: RegistrationResult) -> bool:
    """Whether a is a better registration than b: higher fitness, then lower inlier RMSE."""
    if abs(a.fitness - b.fitness) > 1e-3:
        return a.fitness > b.fitness
    return a.inlier_rmse <= b.inlier_rmse


def motion_hypotheses(prev: FrameModel, curr: FrameModel, prediction: np.ndarray,
                      config: LiftConfig) -> tuple[dict, RegistrationResult | None, RegistrationResult]:
    """The coarse hypotheses of :func:`coarse_motion` and the registrations behind them.

    "dense" is multi-scale point-to-plane ICP from the prediction on the frames' full-density clouds
    (lift_nb.register.dense), the same registration as the ``icp`` peer, so the tracker always has
    what plain ICP on its own points gets.

    Returns:
        ({name: (4, 4) motion} for the names in ``coarse.hypotheses``, the local registration (None
        with ``coarse.selection == "global"``, which runs only the paper's global one), the global one).
    """
    config = config.resolved()
    cfg = config.coarse
    src, cs = _registration_points(prev, config)
    tgt, ct = _registration_points(curr, config)
    local, prepared = None, {}  # the two registrations share the clouds' normals
    if cfg.selection != "global":
        local = register_point_clouds(src, tgt, cs, ct, cfg.registration, init=prediction, global_stage=False,
                                      prepared=prepared)
    glob = register_point_clouds(src, tgt, cs, ct, cfg.registration, init=prediction, global_stage=True,
                                 prepared=prepared)
    if local is None:
        return {"global": glob.transform}, None, glob
    pred = np.asarray(prediction, dtype=np.float64)
    centroid = pred.copy()
    centroid[:3, 3] = tgt.mean(0) - pred[:3, :3] @ src.mean(0)
    every = {"prediction": pred, "centroid": centroid, "local": local.transform, "global": glob.transform}
    if "dense" in cfg.hypotheses:
        every["dense"] = dense_motion(prev, curr, pred, config)
    return {name: every[name] for name in cfg.hypotheses}, local, glob


def _registration_points(frame: FrameModel, config: LiftConfig) -> tuple[np.ndarray, np.ndarray]:
    """frame.registration_points, or for a frame without Gaussians under ``coarse.cloud_as_centres``
    a stratified subsample of its cloud, drawn as its SH initialisation draws its centres."""
    cfg = config.coarse
    if frame.gaussians is not None or not cfg.cloud_as_centres:
        return frame.registration_points(cfg.register_on, cfg.colour)
    if "centres" not in frame.cache:
        from ..config import seed_of
        from ..fitting.points import centre_pixels, stratified_indices

        init = config.gaussians.init
        frame.cache["centres"] = stratified_indices(centre_pixels(frame.cloud, frame.lf.K), init.max_gaussians,
                                                    seed_of(init.seed))
    keep = frame.cache["centres"]
    return frame.cloud.points[keep].astype(np.float64), frame.cloud.colors[keep].astype(np.float64)


def dense_motion(ref: FrameModel, curr: FrameModel, init: np.ndarray, config: LiftConfig) -> np.ndarray:
    """Multi-scale point-to-plane ICP of ref's full cloud onto curr's, from `init` (4, 4)."""
    return register_to_reference(curr, ref.cloud.points, init, config, ref.cache.setdefault("icp", {}), ref.size)[0]


@timed("icp")
def register_to_reference(curr: FrameModel, reference_points: np.ndarray, init: np.ndarray, config: LiftConfig,
                          reference_cache: dict | None = None, size: float | None = None) -> tuple[np.ndarray, dict]:
    """A reference's points registered onto the frame's full-density cloud from `init`: the one ICP of
    the tracker (multi-scale point-to-plane, lift_nb.register.dense, node ``coarse.dense``).

    Args:
        curr: the frame.
        reference_points: (N, 3) float64 points of the reference (the model in the object frame, a
            keyframe's or the previous frame's cloud in its camera frame), metres.
        init: (4, 4) reference → frame camera to start from: for the model, a pose (obj_to_cam).
        config: the config tree.
        reference_cache: the reference's dict for its downsampled clouds (kept between calls), or None.
        size: the object's size (sets the voxels; default: the frame's).

    Returns:
        ((4, 4) reference → frame camera, info with "fitness", "inlier_rmse", "ok").
    """
    from ..register.dense import multiscale_icp

    return multiscale_icp(reference_points, curr.cloud.points, init, curr.size if size is None else size,
                          config.coarse.dense, caches=(reference_cache, curr.cache.setdefault("icp", {})))


def motion_objective(ref: FrameModel, curr: FrameModel, config: LiftConfig,
                     views: tuple[ViewSet, ViewSet] | None = None):
    """The joint objective (lift_nb.method.objective) of motions ref → curr, on the fixed selection
    views of `views` (from :func:`motion_views`; built here when None and both frames have Gaussians)."""
    from .objective import MotionObjective, split_selection

    config = config.resolved()
    with_g = ref.gaussians is not None and curr.gaussians is not None and config.objective.selection_views > 0
    selection = None
    if with_g:
        v_ref, v_curr = views if views is not None else motion_views(ref, curr, config)
        sel_ref, sel_curr = (split_selection(v, config.objective.selection_views)[1] for v in (v_ref, v_curr))
        selection = None if sel_ref is None or sel_curr is None else (sel_ref, sel_curr)
    return MotionObjective(ref.cloud.points, curr.cloud.points, config.objective,
                           ref.gaussians if with_g else None, curr.gaussians if with_g else None,
                           selection, config.refine)


@timed("register")
def coarse_motion(prev: FrameModel, curr: FrameModel, prediction: np.ndarray, config: LiftConfig,
                  views: tuple[ViewSet, ViewSet] | None = None, objective=None) -> tuple[np.ndarray, dict]:
    """Frame-t → t+1 motion from registering the two frames' points, checked photometrically (node ``coarse``).

    ``coarse.selection == "global"`` is the paper: FPFH + RANSAC then colored ICP, nothing else.
    ``"objective"`` (the default) ranks every hypothesis of ``coarse.hypotheses`` by the joint
    objective (lift_nb.method.objective: point-to-plane residual on all points plus, below
    ``coarse.photometric_max_deg`` of predicted rotation, the refinement loss on fixed selection
    views). Otherwise two registrations start from the prediction: colored ICP alone ("local"), and FPFH +
    RANSAC then colored ICP ("global"). With ``"photometric"``, when both frames have Gaussians and
    the predicted rotation is below ``coarse.photometric_max_deg``, the prediction itself and the
    prediction's rotation with a centroid shift join them, and the hypothesis with the lowest
    refinement objective on ``coarse.selection_views`` fixed subviews wins. Otherwise (and with
    ``"fitness"``) the registration with the higher fitness (then lower inlier RMSE) wins. Why:
    lift_nb/method/design.md#coarse-hypotheses and the two sections after it.

    Args:
        prev, curr: the two frames' models.
        prediction: (4, 4) predicted motion (centre camera frame).
        config: the config tree.
        views: (frame t, frame t+1) views from :func:`motion_views`; built here when needed and None.
        objective: the MotionObjective of the two frames (:func:`motion_objective`), or None.

    Returns:
        ((4, 4) motion, info with "chosen", the chosen registration's fitness and inlier RMSE, each
        registration's fitness, "candidate_losses" when ranked photometrically, "candidates" (each
        one's objective terms and J) when ranked by the objective, and "seconds").
    """
    t0 = time.perf_counter()
    config = config.resolved()
    cfg = config.coarse
    candidates, local, glob = motion_hypotheses(prev, curr, prediction, config)
    if local is None:
        best_reg, best_name = glob, "global"
    else:
        best_reg, best_name = (local, "local") if _better(local, glob) else (glob, "global")
    info = {"chosen": best_name, "fitness": best_reg.fitness, "inlier_rmse": best_reg.inlier_rmse,
            "local_fitness": None if local is None else local.fitness, "global_fitness": glob.fitness,
            "ransac_fitness": glob.ransac_fitness}
    motion = best_reg.transform
    predicted_deg = rotation_angle_deg(np.asarray(prediction, dtype=np.float64)[:3, :3])
    if cfg.selection == "objective":
        obj = objective or motion_objective(prev, curr, config, views)
        motion, info["chosen"], info["candidates"] = obj.decide(candidates,
                                                                photometric=predicted_deg < cfg.photometric_max_deg)
    photometric = (cfg.selection == "photometric" and prev.gaussians is not None
                   and curr.gaussians is not None and predicted_deg < cfg.photometric_max_deg)
    if photometric:
        v_prev, v_curr = views if views is not None else motion_views(prev, curr, config)
        v_prev, v_curr = _spread_subset(v_prev, cfg.selection_views), _spread_subset(v_curr, cfg.selection_views)
        losses = {name: joint_loss(prev.gaussians, curr.gaussians, v_prev, v_curr, rel, config.refine)
                  for name, rel in candidates.items()}
        name = min(losses, key=losses.get)
        motion, info["chosen"], info["candidate_losses"] = candidates[name], name, losses
    info["seconds"] = time.perf_counter() - t0
    return motion, info


@timed("refine")
def refine_motion(prev: FrameModel, curr: FrameModel, rel_coarse: np.ndarray, config: LiftConfig,
                  views: tuple[ViewSet, ViewSet] | None = None, step_bar=None,
                  objective=None) -> tuple[np.ndarray, dict]:
    """Photometric refinement of the coarse motion on object crops of both frames' subviews (node
    ``refine``; `views` from :func:`motion_views`, built here when None; `step_bar` as in
    FrameContext).

    With ``objective.selection_views > 0`` the refinement optimises on the other views only, keeps
    the step scoring lowest on the fixed selection views and stops on convergence
    (lift_nb.refine.refine_relative_pose). With ``objective.gate_refinement`` the refined motion
    then replaces the coarse one only when it lowers the joint objective (geometry on all points and
    photometry on the selection views); otherwise the coarse motion is returned.

    Returns:
        ((4, 4) motion, info with "initial_loss", "best_loss", "best_step", "steps", "stopped",
        "seconds" and, when gated, "gate": the two motions' objective terms and "accepted").
    """
    from .objective import split_selection

    config = config.resolved()
    v_prev, v_curr = views if views is not None else motion_views(prev, curr, config)
    n_sel = config.objective.selection_views
    (pool_prev, sel_prev), (pool_curr, sel_curr) = split_selection(v_prev, n_sel), split_selection(v_curr, n_sel)
    selection = None if sel_prev is None or sel_curr is None else (sel_prev, sel_curr)
    bar = step_bar("refinement", config.refine.steps + 1) if step_bar is not None else None
    try:
        r = refine_relative_pose(prev.gaussians, curr.gaussians, pool_prev, pool_curr, rel_coarse, config.refine,
                                 callback=None if bar is None else lambda *_: bar.update(1), selection=selection)
    finally:
        if bar is not None:
            bar.close()
    info = {"initial_loss": r.initial_loss, "best_loss": r.best_loss, "best_step": r.best_step,
            "steps": len(r.losses) - 1, "stopped": r.stopped, "seconds": r.seconds}
    motion = r.rel
    if config.objective.gate_refinement:
        t0 = time.perf_counter()
        obj = objective or motion_objective(prev, curr, config, views)
        best, terms = obj.rank({"coarse": np.asarray(rel_coarse, dtype=np.float64), "refined": r.rel})
        info["gate"] = {**terms, "accepted": best == "refined"}
        motion = r.rel if best == "refined" else np.asarray(rel_coarse, dtype=np.float64)
        info["seconds"] += time.perf_counter() - t0
    return motion, info


__all__ = ["FrameContext", "FrameModel", "GaussianFit", "segment_frame", "frame_points", "frame_gaussians",
           "build_frame_model", "motion_views", "motion_hypotheses", "coarse_motion", "refine_motion", "dense_motion",
           "motion_objective", "register_to_reference"]
