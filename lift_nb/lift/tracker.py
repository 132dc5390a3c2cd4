"""The LiFT-6DoF tracker: per frame masks → point cloud → Gaussians, then registration of consecutive
Gaussian sets (FPFH + RANSAC + colored ICP) and photometric refinement; poses chained from the
ground-truth first pose (paper §3, Fig. 2).

`LiftTracker` is stateful and small: `init(frame0, pose0)`, then `step(frame) -> (pose, info)` per
frame. The pure pieces (`build_frame_model`, `coarse_motion`, `refine_motion`) are usable on their
own from the notebooks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from ..errors import LiftDataError
from ..geometry import rotation_angle_deg
from ..gaussians import Gaussians, sh_dc_to_rgb
from ..lightfield import LightField
from ..refine import joint_loss, refine_relative_pose
from ..register import RegistrationResult, register_point_clouds
from ..splat.points import PointCloud
from ..views import ViewSet, object_box
from .config import LiftConfig

FITNESS_WARNING = 0.5  # registration fitness under this is logged as a failure sign
LOSS_JUMP = 1.5  # refinement loss above this × the previous frame's is logged as a failure sign


@dataclass
class FrameModel:
    """One frame as the tracker sees it.

    lf: the light field with the masks used; cloud: the object's coloured point cloud (centre camera
    frame); gaussians: its Gaussians (None in icp-only mode); info: timings and stage reports.
    """

    lf: LightField
    cloud: PointCloud
    gaussians: Gaussians | None
    info: dict = field(default_factory=dict)
    initial: Gaussians | None = None  # the SH-initialised Gaussians, before training

    @property
    def masks(self) -> np.ndarray:
        return self.lf.masks

    def registration_points(self, which: str = "trained") -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) points and (N, 3) RGB used for registration: Gaussian centres with their ambient
        (DC) colour — of the trained Gaussians, or of the SH-initialised ones (`which="initial"`) —
        or the raw cloud in icp-only mode."""
        if self.gaussians is None:
            colors = self.cloud.colors if self.cloud.colors is not None else np.full_like(self.cloud.points, 0.5)
            return self.cloud.points.astype(np.float64), colors.astype(np.float64)
        g = (self.initial if which == "initial" and self.initial is not None else self.gaussians).detach()
        rgb = sh_dc_to_rgb(g.sh[:, 0]).clamp(0, 1)
        return g.means.double().numpy(), rgb.double().numpy()


def _segment(lf: LightField, cfg: LiftConfig, previous: np.ndarray | None) -> np.ndarray:
    if cfg.segmentation == "gt":
        if lf.masks is None:
            raise LiftDataError("segmentation 'gt' needs the sequence's masks/ (none for this frame)",
                                lf.meta.get("path"))
        return lf.masks
    from ..segment import segment_lightfield

    models = None
    if cfg.segmentation == "foundation":
        models = cfg.model_dir
    res = segment_lightfield(lf, backend=cfg.segmentation, prompt=cfg.prompt, previous=previous,
                             **({"models": models} if models is not None else {}))
    return res.masks


def _point_cloud(lf: LightField, cfg: LiftConfig) -> tuple[PointCloud, dict]:
    mask = lf.masks[lf.centre_index]
    if cfg.depth == "sensor":
        from ..splat.points import depth_point_cloud

        if lf.depth is None:
            raise LiftDataError(f"depth 'sensor' needs the sequence's depth maps ({cfg.depth_source})",
                                lf.meta.get("path"))
        return depth_point_cloud(lf, mask), {"source": f"sensor:{cfg.depth_source}"}
    from ..disparity import object_point_cloud

    res = object_point_cloud(lf, mask, cfg.points)
    info = {"source": "lightfield", "alpha": res.alpha, "beta": res.beta, "fit_residual": res.residual,
            "fit_inlier_share": res.inlier_share, "flags": list(res.flags)}
    return PointCloud(res.points, res.colors, res.pixels, "disparity"), info


def build_frame_model(lf: LightField, config: LiftConfig, previous_masks: np.ndarray | None = None) -> FrameModel:
    """Masks, point cloud and (unless icp-only) trained Gaussians of one frame."""
    from ..splat.sh_init import init_gaussians
    from ..splat.train import train_gaussians

    cfg = config
    info: dict = {"seconds": {}}
    t0 = time.perf_counter()
    masks = _segment(lf, cfg, previous_masks)
    lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
    t1 = time.perf_counter()
    cloud, info["points"] = _point_cloud(lf, cfg)
    info["points"]["n"] = len(cloud)
    t2 = time.perf_counter()
    info["seconds"].update(segment=t1 - t0, points=t2 - t1)
    if cfg.mode == "icp-only":
        return FrameModel(lf, cloud, None, info)
    init_cfg = replace(cfg.splat.init, seed=cfg.seed)
    init = init_gaussians(lf, lf.masks[lf.centre_index], cloud, init_cfg)
    g = init.gaussians
    if cfg.mode == "no-sh-init":
        g = Gaussians(g.means, g.quats, g.log_scales, g.opacity_logits, torch.zeros_like(g.sh))  # colourless
    t3 = time.perf_counter()
    info["seconds"]["init"] = t3 - t2
    train_cfg = replace(cfg.splat.train, seed=cfg.seed)
    if cfg.mode == "no-online-training":
        train_cfg = replace(train_cfg, steps=0)
    if train_cfg.steps > 0:
        res = train_gaussians(lf, g, train_cfg)
        g = res.gaussians
        info["train"] = {"final_loss": float(res.history["loss"][-1]) if res.history.get("loss") else None}
    info["seconds"]["train"] = time.perf_counter() - t3
    info["n_gaussians"] = len(g)
    return FrameModel(lf, cloud, g.detach(), info, initial=init.gaussians.detach())


def _better(a: RegistrationResult, b: RegistrationResult) -> bool:
    """Whether a is a better registration than b: higher fitness, then lower inlier RMSE."""
    if abs(a.fitness - b.fitness) > 1e-3:
        return a.fitness > b.fitness
    return a.inlier_rmse <= b.inlier_rmse


def motion_views(prev: FrameModel, curr: FrameModel, config: LiftConfig) -> tuple[ViewSet, ViewSet]:
    """Both frames' subviews cropped to the union of the two object boxes, at the refinement size."""
    box = object_box([prev.masks, curr.masks])
    return (ViewSet.from_lightfield(prev.lf, box, config.refine_max_side),
            ViewSet.from_lightfield(curr.lf, box, config.refine_max_side))


def _spread_subset(views: ViewSet, n: int | None) -> ViewSet:
    """n views evenly spread over the flat view order (all when n is None or ≥ the count)."""
    if n is None or n >= len(views):
        return views
    return views.subset(np.unique(np.linspace(0, len(views) - 1, n).round().astype(np.int64)))


def motion_hypotheses(prev: FrameModel, curr: FrameModel, prediction: np.ndarray,
                      config: LiftConfig) -> tuple[dict, RegistrationResult, RegistrationResult]:
    """The coarse hypotheses of :func:`coarse_motion` and the two registrations behind them.

    Returns:
        ({name: (4, 4) motion} for the names in ``config.hypotheses``, the local registration, the
        global one).
    """
    src, cs = prev.registration_points(config.register_on)
    tgt, ct = curr.registration_points(config.register_on)
    cfg = replace(config.registration, seed=config.seed)
    local = register_point_clouds(src, tgt, cs, ct, cfg, init=prediction, global_stage=False)
    glob = register_point_clouds(src, tgt, cs, ct, cfg, init=prediction, global_stage=True)
    pred = np.asarray(prediction, dtype=np.float64)
    centroid = pred.copy()
    centroid[:3, 3] = tgt.mean(0) - pred[:3, :3] @ src.mean(0)
    every = {"prediction": pred, "centroid": centroid, "local": local.transform, "global": glob.transform}
    return {name: every[name] for name in config.hypotheses}, local, glob


def coarse_motion(prev: FrameModel, curr: FrameModel, prediction: np.ndarray, config: LiftConfig,
                  views: tuple[ViewSet, ViewSet] | None = None) -> tuple[np.ndarray, dict]:
    """Frame-t → t+1 motion from registration of the two frames' points, checked photometrically.

    Two registrations start from the constant-velocity prediction: colored ICP alone ("local"), and
    FPFH + RANSAC then colored ICP ("global", the paper's pipeline). With
    ``config.coarse_selection == "photometric"`` (default, when both frames have Gaussians) two more
    hypotheses join them: the prediction itself, and the prediction's rotation with the translation
    that maps the frame-t centroid of the registration points onto the frame-t+1 centroid
    ("centroid": the first frame has no velocity, and a centroid shift is accurate where noisy
    clouds make ICP slip); the one with the lowest refinement objective
    (:func:`lift_nb.refine.joint_loss` on ``config.selection_views`` fixed subviews per frame) wins:
    point fitness cannot tell a good motion from a 5° slip on noisy light-field clouds of a glossy,
    near-symmetric object (all score ≈ 1.0), the joint render can. The ranking is used only while the
    predicted rotation is below ``config.photometric_max_deg``: under large motion much of G_{t+1}
    was unseen at t and the joint render is biased — on the thrown car (20° per frame) it scores a
    prediction 4.4° off below the true motion — and a prediction that wins once is the next frame's
    prediction again, so its error would be locked in (on the car, 4.4° per frame: 22° after 7 frames). Otherwise (and with "fitness", and always in icp-only mode) the registration with the
    higher fitness wins, then the lower inlier RMSE.

    Args:
        views: (frame t, frame t+1) views from :func:`motion_views`; built here when needed and None.

    Returns:
        ((4, 4) motion, info with "chosen", the fitness and inlier RMSE of the better registration,
        both candidates' fitness, "candidate_losses" when ranked photometrically, and seconds).
    """
    t0 = time.perf_counter()
    candidates, local, glob = motion_hypotheses(prev, curr, prediction, config)
    best_reg, best_name = (local, "local") if _better(local, glob) else (glob, "global")
    info = {"chosen": best_name, "fitness": best_reg.fitness, "inlier_rmse": best_reg.inlier_rmse,
            "local_fitness": local.fitness, "global_fitness": glob.fitness,
            "ransac_fitness": glob.ransac_fitness}
    motion = best_reg.transform
    predicted_deg = rotation_angle_deg(np.asarray(prediction, dtype=np.float64)[:3, :3])
    photometric = (config.coarse_selection == "photometric" and prev.gaussians is not None
                   and curr.gaussians is not None and predicted_deg < config.photometric_max_deg)
    if photometric:
        v_prev, v_curr = views if views is not None else motion_views(prev, curr, config)
        v_prev, v_curr = _spread_subset(v_prev, config.selection_views), _spread_subset(v_curr, config.selection_views)
        losses = {name: joint_loss(prev.gaussians, curr.gaussians, v_prev, v_curr, rel, config.refine)
                  for name, rel in candidates.items()}
        name = min(losses, key=losses.get)
        motion, info["chosen"], info["candidate_losses"] = candidates[name], name, losses
    info["seconds"] = time.perf_counter() - t0
    return motion, info


def refine_motion(prev: FrameModel, curr: FrameModel, rel_coarse: np.ndarray, config: LiftConfig,
                  views: tuple[ViewSet, ViewSet] | None = None) -> tuple[np.ndarray, dict]:
    """Photometric refinement of the coarse motion on object crops of both frames' subviews
    (`views` from :func:`motion_views`, built here when None)."""
    v_prev, v_curr = views if views is not None else motion_views(prev, curr, config)
    rcfg = replace(config.refine, seed=config.seed)
    r = refine_relative_pose(prev.gaussians, curr.gaussians, v_prev, v_curr, rel_coarse, rcfg)
    return r.rel, {"initial_loss": r.initial_loss, "best_loss": r.best_loss, "best_step": r.best_step,
                   "steps": len(r.losses) - 1, "seconds": r.seconds}


class LiftTracker:
    """Frame-to-frame LiFT tracking. `init(lf0, pose0)`, then `step(lf)` for every later frame."""

    name = "lift"

    def __init__(self, config: LiftConfig | None = None):
        self.config = (config or LiftConfig()).validate()
        self.prev: FrameModel | None = None
        self.pose: np.ndarray | None = None
        self.last_rel = np.eye(4)
        self.last_loss: float | None = None

    def init(self, lf: LightField, pose0: np.ndarray) -> dict:
        t0 = time.perf_counter()
        self.prev = build_frame_model(lf, self.config)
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
        curr = build_frame_model(lf, cfg, previous_masks=self.prev.masks)
        info = {**curr.info, "seconds": dict(curr.info["seconds"])}
        prediction = self.last_rel if cfg.constant_velocity else np.eye(4)
        uses_views = cfg.mode != "icp-only" and (cfg.refine.steps > 0 or cfg.coarse_selection == "photometric")
        views = motion_views(self.prev, curr, cfg) if uses_views else None
        rel, info["registration"] = coarse_motion(self.prev, curr, prediction, cfg, views)
        info["seconds"]["register"] = info["registration"]["seconds"]
        flags = [f"points:{f}" for f in info.get("points", {}).get("flags", []) if f.startswith("fit_fallback")]
        if info["registration"]["fitness"] < FITNESS_WARNING:
            flags.append("low_registration_fitness")
        if cfg.mode != "icp-only" and cfg.refine.steps > 0:
            rel, info["refine"] = refine_motion(self.prev, curr, rel, cfg, views)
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
