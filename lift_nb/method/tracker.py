"""The LiFT-6DoF tracker: the per-frame pipeline (lift_nb.method.pipeline) run over a sequence, from
the given first pose (paper §3, Fig. 2), with what the paper leaves for future work on top.

Per frame:

1. **predict** the motion from the last ``tracking.velocity_frames`` motions (constant velocity);
2. **segment** with the model's silhouette at the predicted pose as the prior (silhouette.py); a
   segmentation that fails falls back to that silhouette;
3. **frame to frame**: coarse hypotheses (registrations, full-density ICP, the prediction) ranked by
   the joint objective (objective.py), then photometric refinement, kept only when it lowers the
   objective;
4. **against the model** (``tracking.keyframes``): the fused object model is registered onto the
   frame from that pose, and the joint objective against the model picks between the two poses;
   back within ``tracking.revisit_deg`` of an older keyframe's view, that keyframe is registered
   onto the frame too and the candidates are ranked against it instead (design.md#revisits);
5. **suspect frames** (low fitness, a loss jump, a motion far from the prediction) are re-registered
   globally (FPFH + RANSAC with several seeds) against the nearest keyframes and the model, the
   candidates ranked by the same objective; a frame still not overlapping the model is **lost**:
   its pose is the prediction, it is flagged ``lost`` and the next frame tries again against the
   model;
6. **keyframes**: a frame seen from a new view or showing new surface becomes one; a loop edge to
   the older keyframe nearest in view feeds the pose graph, whose optimised poses rebuild the model.

`LiftTracker` keeps the state; every computation is a function of pipeline.py, objective.py,
keyframes.py or silhouette.py. Why each step and its thresholds: lift_nb/method/design.md#keyframes.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch

from ..errors import LiftDataError
from ..geometry import nearest_rigid, rotation_angle_deg
from ..lightfield import LightField
from .config import LiftConfig
from .keyframes import Keyframe, ObjectModel, information_matrix, nearest_keyframe, needs_keyframe, \
    optimise_pose_graph, view_change_deg
from .objective import MotionObjective, split_selection
from .pipeline import FrameModel, build_frame_model, coarse_motion, motion_objective, motion_views, refine_motion
from .silhouette import project_silhouette

LOSS_JUMP = 1.5  # refinement loss above this × the previous frame's is a failure sign (design.md#failure-flags)


def mean_motion(motions: list[np.ndarray]) -> np.ndarray:
    """The mean of (4, 4) motions in se(3) (exp of the mean log); identity for none."""
    from ..refine.se3 import se3_exp, se3_log

    if not motions:
        return np.eye(4)
    if len(motions) == 1:
        return np.asarray(motions[0], dtype=np.float64).copy()
    logs = torch.stack([se3_log(torch.as_tensor(np.asarray(m), dtype=torch.float64)) for m in motions])
    return se3_exp(logs.mean(0)).numpy()


def _centroid_pose(cloud_points: np.ndarray) -> np.ndarray:
    """The object frame of a first frame without a given pose: origin at the cloud's centroid (median,
    robust to stray points), axes those of the centre camera."""
    P = np.eye(4)
    P[:3, 3] = np.median(np.asarray(cloud_points, dtype=np.float64), axis=0)
    return P


class LiftTracker:
    """LiFT tracking with keyframes. `init(lf0, pose0)`, then `step(lf)` for every later frame."""

    name = "lift"

    def __init__(self, config: LiftConfig | None = None, step_bar=None):
        """`step_bar`: optional progress-bar factory ``step_bar(desc, total)`` for the training and
        refinement steps (see lift_nb.method.pipeline.FrameContext)."""
        self.config = (config or LiftConfig()).resolved()
        self.step_bar = step_bar
        self.prev: FrameModel | None = None
        self.pose: np.ndarray | None = None
        self.motions: list[np.ndarray] = []
        self.last_loss: float | None = None
        self.keyframes: list[Keyframe] = []
        self.model: ObjectModel | None = None
        self.frame = 0
        self.lost = 0  # frames lost in a row
        self._no_training: LiftConfig | None = None

    # --- state ------------------------------------------------------------------------------------
    @property
    def last_rel(self) -> np.ndarray:
        return self.motions[-1] if self.motions else np.eye(4)

    @last_rel.setter
    def last_rel(self, rel: np.ndarray) -> None:  # the harness restores the velocity on resume
        self.motions = [np.asarray(rel, dtype=np.float64)]

    def prediction(self) -> np.ndarray:
        """The predicted motion into the next frame (centre camera frame)."""
        if not self.config.tracking.constant_velocity:
            return np.eye(4)
        return mean_motion(self.motions[-self.config.tracking.velocity_frames:])

    def init(self, lf: LightField, pose0: np.ndarray | None) -> dict:
        """Build frame 0. `pose0` (4, 4) obj_to_cam, or None: the first frame defines the object frame
        (origin at its centroid, camera axes; info["init_pose"] says which pose that is)."""
        t0 = time.perf_counter()
        self.prev = build_frame_model(lf, self.config, step_bar=self.step_bar)
        self.pose = _centroid_pose(self.prev.cloud.points) if pose0 is None else np.asarray(pose0, dtype=np.float64)
        self.motions, self.last_loss, self.frame, self.lost = [], None, 0, 0
        self.keyframes, self.model = [], None
        info = {**self.prev.info, "seconds": dict(self.prev.info["seconds"])}  # not the model's own dict
        if self.config.tracking.keyframes:
            self.keyframes = [Keyframe(0, self.pose.copy(), self.prev, fixed=True)]
            self._rebuild_model()
            info["keyframe"] = True
        info["init_pose"] = self.pose.tolist()
        info["seconds"]["total"] = time.perf_counter() - t0
        return info

    # --- one frame ----------------------------------------------------------------------------------
    def step(self, lf: LightField) -> tuple[np.ndarray, dict]:
        if self.prev is None:
            raise LiftDataError("LiftTracker.step called before init")
        cfg, tr = self.config, self.config.tracking
        t0 = time.perf_counter()
        self.frame += 1
        prediction = self.prediction()
        start_pose = self.pose.copy()
        predicted_pose = prediction @ start_pose
        flags: list[str] = []

        prior = self._silhouette(lf, prediction, predicted_pose) if tr.silhouette_prompt else self.prev.masks
        curr, seg_flag = self._build(lf, prior, self._depth_range(prediction, predicted_pose))
        if seg_flag:
            flags.append(seg_flag)
        info = {**curr.info, "seconds": dict(curr.info["seconds"])}
        flags += [f"points:{f}" for f in info.get("points", {}).get("flags", []) if f.startswith("fit_fallback")]

        # frame to frame
        uses_views = cfg.gaussians.enabled and (cfg.refine.steps > 0 or cfg.coarse.selection != "global")
        views = motion_views(self.prev, curr, cfg) if uses_views else None
        objective = motion_objective(self.prev, curr, cfg, views) if cfg.coarse.selection == "objective" \
            or cfg.objective.gate_refinement else None
        rel, info["registration"] = coarse_motion(self.prev, curr, prediction, cfg, views, objective)
        info["seconds"]["register"] = info["registration"]["seconds"]
        suspect = []
        if info["registration"]["fitness"] < tr.suspect_fitness:
            suspect.append("low_registration_fitness")
        if cfg.gaussians.enabled and cfg.refine.steps > 0:
            rel, info["refine"] = refine_motion(self.prev, curr, rel, cfg, views, step_bar=self.step_bar,
                                                objective=objective)
            info["seconds"]["refine"] = info["refine"]["seconds"]
            if self.last_loss is not None and info["refine"]["best_loss"] > LOSS_JUMP * self.last_loss:
                suspect.append("refinement_loss_jump")
            self.last_loss = info["refine"]["best_loss"]
        if cfg.refine.ray_translation_scale < 1 and objective is not None:
            # the depth the refinement left alone comes from the geometry (lift_nb/refine/design.md#depth-along-the-ray)
            rel, shift = objective.along_ray(rel)
            info["depth_from_geometry_mm"] = 1000 * shift
        if self._far_from(rel, prediction, curr):
            suspect.append("motion_far_from_prior")
        pose = rel @ self.pose
        chosen = "frame"

        # against the model, and recovery
        if self.model is not None:
            t1 = time.perf_counter()
            model_obj = self._model_objective(curr, views)
            candidates = {"frame": pose, "model": self._register_model(curr, pose)}
            if tr.recover and (suspect or self.lost):
                candidates.update(self._reregister(curr, predicted_pose))
            photometric = self._photometric_ok(prediction)
            # a suspect pose does not choose the reference: recovery is judged against the whole model
            older = None if (suspect or self.lost) else self._revisited(pose)
            if older is None:
                inv = {name: np.linalg.inv(P) for name, P in candidates.items()}
                chosen, terms = model_obj.rank(inv, photometric=photometric)
            else:
                # back at an older keyframe's view: that keyframe, seen the same way, is the reference
                # and its own registration joins the candidates. Seen from (nearly) the same view its
                # light-field depth errors are the frame's own, so geometry decides, as it does on exact
                # depth (design.md#revisits)
                kf = self.keyframes[older]
                candidates[f"keyframe{kf.frame}"] = self._register_keyframe(curr, kf, pose)
                ref_obj = self._objective_against(kf.model.cloud.points, None, curr, views)
                into_kf = {name: kf.pose @ np.linalg.inv(P) for name, P in candidates.items()}
                chosen, terms = ref_obj.rank(into_kf, photometric=False)
            pose = candidates[chosen]
            info["model"] = {"chosen": chosen, "candidates": terms,
                             "against": "model" if older is None else f"keyframe{self.keyframes[older].frame}"}
            if cfg.refine.ray_translation_scale < 1:
                # depth against the model, not the previous frame: no frame-to-frame accumulation along z
                centre = pose[:3, :3] @ self.model.points.mean(0) + pose[:3, 3]
                ray_obj = pose[:3, :3].T @ (centre / np.linalg.norm(centre))
                moved, shift = model_obj.along_ray(np.linalg.inv(pose), ray=ray_obj)
                pose = np.linalg.inv(moved)
                info["model"]["depth_from_model_mm"] = -1000 * shift
            overlap = terms[chosen]["overlap"]
            info["seconds"]["model"] = time.perf_counter() - t1
            if tr.recover and overlap < tr.lost_overlap:
                flags.append("lost")
                info["model"]["overlap"] = overlap
        flags += suspect
        pose = nearest_rigid(pose)  # float32 refinements would otherwise drift the chain off SO(3)
        if "lost" in flags:
            self.lost += 1
            pose = nearest_rigid(predicted_pose)
            self.motions.append(prediction)
            self.pose = pose
            # the last good frame stays the reference; the next frame tries again against the model
        else:
            if self.lost:
                flags.append("recovered")
            self.lost = 0
            rel = pose @ np.linalg.inv(self.pose)
            self.motions = (self.motions + [rel])[-max(tr.velocity_frames, 1):]
            self.pose = pose
            self.prev = curr
            if self.keyframes:
                info["keyframe"] = self._maybe_keyframe(curr, info)
                self.pose = self.keyframes[-1].pose.copy() if info["keyframe"] else self.pose
        info["chosen"] = chosen
        info["flags"] = flags
        info["rel"] = (self.pose @ np.linalg.inv(start_pose)).tolist()
        info["seconds"]["total"] = time.perf_counter() - t0
        return self.pose.copy(), info

    # --- pieces ------------------------------------------------------------------------------------
    def _build(self, lf: LightField, prior: np.ndarray | None,
               depth_range: tuple[float, float] | None = None) -> tuple[FrameModel, str | None]:
        """The frame's model; a failed or implausible segmentation falls back to the prior silhouette.
        With ``gaussians.warm_start.enabled`` its Gaussians start from the previous frame's, moved by
        the prediction, and get the short update instead of training from scratch."""
        warm = self._warm_start_applies()
        config = self._without_training() if warm else self.config
        model = build_frame_model(lf, config, previous_masks=prior, step_bar=self.step_bar, fallback_masks=prior,
                                  fallback_depth=depth_range)
        if warm and model.gaussians is not None:
            model = self._warm_started(model)
        return model, ("segmentation_fallback" if model.info["segment"].get("fallback") else None)

    def _warm_start_applies(self) -> bool:
        """Not on frame 1 (no velocity yet, so no prediction to move the Gaussians by) nor after a
        lost frame (the previous model is not the last frame's)."""
        return (self.config.gaussians.warm_start.enabled and self.config.gaussians.enabled and self.frame >= 2
                and not self.lost and self.prev is not None and self.prev.gaussians is not None)

    def _without_training(self) -> LiftConfig:
        """The config with no training steps (the warm start trains instead), built once."""
        if self._no_training is None:
            g = self.config.gaussians
            cfg = replace(self.config, gaussians=replace(g, train=replace(g.train, steps=0)))
            cfg._resolved = True  # a copy of a resolved tree with one count changed
            self._no_training = cfg
        return self._no_training

    def _warm_started(self, model: FrameModel) -> FrameModel:
        from ..fitting.train import train_gaussians
        from ..fitting.warm_start import warm_start_gaussians, warm_train_config

        t0 = time.perf_counter()
        g_cfg, lf = self.config.gaussians, model.lf
        g0 = warm_start_gaussians(self.prev.gaussians, self.prediction(), lf, lf.masks[lf.centre_index], model.cloud,
                                  g_cfg.warm_start, g_cfg.init)
        short = warm_train_config(g_cfg.train, g_cfg.warm_start)
        g = train_gaussians(lf, g0, short).gaussians.detach() if short.steps > 0 else g0
        info = {**model.info, "seconds": {**model.info["seconds"], "train": time.perf_counter() - t0},
                "warm_start": {"steps": short.steps, "n_gaussians": len(g)}, "n_gaussians": len(g)}
        return FrameModel(lf, model.cloud, g, info, initial=model.initial, cache=model.cache)

    def _expected_points(self, prediction: np.ndarray, predicted_pose: np.ndarray) -> np.ndarray:
        """(N, 3) the object's points where the prediction puts them, centre camera frame, metres."""
        if self.model is not None:
            return self.model.points @ predicted_pose[:3, :3].T + predicted_pose[:3, 3]
        return self.prev.cloud.points.astype(np.float64) @ prediction[:3, :3].T + prediction[:3, 3]

    def _depth_range(self, prediction: np.ndarray, predicted_pose: np.ndarray) -> tuple[float, float]:
        """Camera z the object's points should span at the prediction, widened by a quarter of its
        size (the prediction's own error) — what a fallback silhouette's points are trimmed to.
        Percentiles 5–95 (as the size is trimmed), not the extremes: a mask's edge pixels can carry
        the background's depth."""
        lo, hi = np.percentile(self._expected_points(prediction, predicted_pose)[:, 2], [5, 95])
        margin = 0.25 * self.prev.size
        return float(lo - margin), float(hi + margin)

    def _silhouette(self, lf: LightField, prediction: np.ndarray, predicted_pose: np.ndarray) -> np.ndarray | None:
        """The predicted footprint of the object in every view of `lf` (model, else previous cloud)."""
        masks = project_silhouette(self._expected_points(prediction, predicted_pose), lf)
        return masks if masks.any() else self.prev.masks

    def _far_from(self, rel: np.ndarray, prediction: np.ndarray, curr: FrameModel) -> bool:
        tr = self.config.tracking
        d = rel @ np.linalg.inv(prediction)
        centre = self.prev.cloud.points.astype(np.float64).mean(0)
        shift = np.linalg.norm(rel[:3, :3] @ centre + rel[:3, 3] - (prediction[:3, :3] @ centre + prediction[:3, 3]))
        return bool(rotation_angle_deg(d[:3, :3]) > tr.suspect_deg or shift > tr.suspect_translation * curr.size)

    def _photometric_ok(self, prediction: np.ndarray) -> bool:
        return bool(rotation_angle_deg(prediction[:3, :3]) < self.config.coarse.photometric_max_deg)

    def _model_objective(self, curr: FrameModel, views) -> MotionObjective:
        """Objective of motions curr-camera → object frame (candidates are inv(pose))."""
        return self._objective_against(self.model.points, self.model.gaussians, curr, views)

    def _objective_against(self, points: np.ndarray, gaussians, curr: FrameModel, views) -> MotionObjective:
        """Objective of motions from the current camera into a reference (the model's object frame, or
        a keyframe's camera) holding `points` and `gaussians`; the photometric term on the current
        frame's selection views."""
        cfg = self.config
        selection = None
        with_g = cfg.gaussians.enabled and gaussians is not None and curr.gaussians is not None \
            and views is not None and cfg.objective.selection_views > 0
        if with_g:
            sel = split_selection(views[1], cfg.objective.selection_views)[1]
            selection = None if sel is None else (sel, None)
        return MotionObjective(curr.cloud.points, points, cfg.objective,
                               curr.gaussians if selection else None, gaussians if selection else None,
                               selection, replace(cfg.refine, supervision="t"))

    def _register_model(self, curr: FrameModel, pose: np.ndarray) -> np.ndarray:
        """The model (object frame) registered onto the frame's full cloud from `pose`: a pose."""
        from ..register.dense import multiscale_icp

        T, _ = multiscale_icp(self.model.points, curr.cloud.points, pose, curr.size, self.config.coarse.dense,
                              caches=(self.model_cache, curr.cache.setdefault("icp", {})))
        return T

    def _nearest_older(self, pose: np.ndarray, within_deg: float) -> int | None:
        """Position of the keyframe, other than the latest, nearest in view to `pose` when its view
        differs by less than `within_deg`; else None. The latest is left out: it is where frame to
        frame already registers from. An older one within the bound counts even when the latest is
        nearer."""
        i = nearest_keyframe(pose, self.keyframes, exclude=(len(self.keyframes) - 1,))
        return i if i is not None and view_change_deg(pose, self.keyframes[i].pose) < within_deg else None

    def _revisited(self, pose: np.ndarray) -> int | None:
        """The older keyframe `pose` is back at (within ``tracking.revisit_deg``), or None."""
        deg = self.config.tracking.revisit_deg
        return self._nearest_older(pose, deg) if deg > 0 and len(self.keyframes) >= 2 else None

    def _icp(self, source: FrameModel, target: FrameModel, init: np.ndarray) -> tuple[np.ndarray, dict]:
        """Full-density ICP of one frame's cloud onto another's from `init` (source → target camera)."""
        from ..register.dense import multiscale_icp

        return multiscale_icp(source.cloud.points, target.cloud.points, init, target.size, self.config.coarse.dense,
                              caches=(source.cache.setdefault("icp", {}), target.cache.setdefault("icp", {})))

    def _register_keyframe(self, curr: FrameModel, kf: Keyframe, pose: np.ndarray) -> np.ndarray:
        """The keyframe's full cloud registered onto the frame's from `pose` (full-density ICP): a pose."""
        T, _ = self._icp(kf.model, curr, pose @ np.linalg.inv(kf.pose))
        return T @ kf.pose

    def _reregister(self, curr: FrameModel, predicted_pose: np.ndarray) -> dict:
        """Global re-registration of the nearest keyframes onto the frame, several RANSAC seeds each,
        every result refined by full-density ICP of the model: {name: pose}."""
        from ..register import register_point_clouds

        cfg, tr = self.config, self.config.tracking
        out = {}
        order = sorted(range(len(self.keyframes)), key=lambda i: view_change_deg(predicted_pose, self.keyframes[i].pose))
        tgt, ct = curr.registration_points(cfg.coarse.register_on, cfg.coarse.colour)
        for i in order[:2]:
            kf = self.keyframes[i]
            src, cs = kf.model.registration_points(cfg.coarse.register_on, cfg.coarse.colour)
            init = predicted_pose @ np.linalg.inv(kf.pose)
            for k in range(tr.recovery_seeds):
                reg_cfg = replace(cfg.coarse.registration, seed=int(cfg.seed) + 1000 * (k + 1) + i)
                try:
                    r = register_point_clouds(src, tgt, cs, ct, reg_cfg, init=init, global_stage=True)
                except LiftDataError:
                    continue
                out[f"keyframe{kf.frame}-seed{k}"] = self._register_model(curr, r.transform @ kf.pose)
        return out

    @property
    def model_cache(self) -> dict:
        if not hasattr(self, "_model_cache"):
            self._model_cache = {}
        return self._model_cache

    def _rebuild_model(self) -> None:
        tr = self.config.tracking
        size = self.keyframes[0].model.size
        self.model = ObjectModel.from_keyframes(self.keyframes, size, tr.model_points, tr.model_gaussians)
        self._model_cache = {}

    def _maybe_keyframe(self, curr: FrameModel, info: dict) -> bool:
        """Add `curr` (at self.pose) as a keyframe when it is new enough; close loops; rebuild the model."""
        tr = self.config.tracking
        add, why = needs_keyframe(self.pose, self.keyframes, curr.cloud.points, self.model, tr.keyframe_deg,
                                  tr.keyframe_coverage, curr.size)
        info["keyframe_test"] = why
        if not add:
            return False
        kf = Keyframe(self.frame, self.pose.copy(), self._slim(curr))
        older = self._nearest_older(kf.pose, 3 * tr.keyframe_deg) if self._loops else None
        if older is not None:
            loop = self._loop_edge(self.keyframes[older], kf)
            if loop is not None:
                kf.loops.append((self.keyframes[older].frame, loop))
        self.keyframes.append(kf)
        if len(self.keyframes) > tr.max_keyframes:
            del self.keyframes[1]  # the first keyframe holds the given pose; the oldest other one goes
        if self._loops and any(k.loops for k in self.keyframes):
            info["pose_graph"] = self._optimise()
        self._rebuild_model()
        return True

    @property
    def _loops(self) -> bool:
        """Loop edges and the pose graph: "auto" only on a depth sensor's points, whose full-density
        ICP between keyframes is trustworthy; on light-field points it is not (design.md#keyframes)."""
        mode = self.config.tracking.pose_graph
        return mode == "always" or (mode == "auto" and self.config.points.source == "sensor")

    def _slim(self, model: FrameModel) -> FrameModel:
        """A keyframe keeps its cloud and Gaussians, not its light field's images."""
        lf = model.lf
        small = LightField(lf.images[:1, :1], lf.K, lf.baseline, lf.poses[:1, :1], meta=lf.meta)
        return FrameModel(small, model.cloud, model.gaussians, {}, initial=model.initial, cache=model.cache)

    def _loop_edge(self, older: Keyframe, new: Keyframe) -> np.ndarray | None:
        """Direct registration older → new keyframe (full-density ICP from their current poses), kept
        when its fitness reaches tracking.loop_min_overlap."""
        T, reg = self._icp(older.model, new.model, new.pose @ np.linalg.inv(older.pose))
        return T if reg.get("ok") and reg.get("fitness", 0.0) >= self.config.tracking.loop_min_overlap else None

    def _optimise(self) -> dict:
        """Pose graph over the keyframes: odometry between neighbours, the loop edges; poses updated."""
        kfs = self.keyframes
        position = {kf.frame: i for i, kf in enumerate(kfs)}
        size = kfs[0].model.size
        dist = size / 25
        edges = []
        for i in range(1, len(kfs)):
            a, b = kfs[i - 1], kfs[i]
            motion = b.pose @ np.linalg.inv(a.pose)
            edges.append((i - 1, i, motion, information_matrix(a.model.cloud.points, b.model.cloud.points, motion, dist),
                          False))
        for j, kf in enumerate(kfs):
            for frame, motion in kf.loops:
                if frame in position and position[frame] != j - 1:
                    i = position[frame]
                    info = information_matrix(kfs[i].model.cloud.points, kf.model.cloud.points, motion, dist)
                    edges.append((i, j, motion, info, True))
        before = [kf.pose.copy() for kf in kfs]
        # the residual scale of the line process: loop corrections up to a fifth of the object's size
        # are taken, larger disagreements pruned as wrong loops (design.md#keyframes)
        after = optimise_pose_graph(before, edges, size / 5, fixed=0)
        for kf, P in zip(kfs, after):
            kf.pose = P
        moved = [view_change_deg(a, b) for a, b in zip(before, after)]
        shift = [float(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1000) for a, b in zip(before, after)]
        return {"edges": len(edges), "loops": sum(1 for e in edges if e[4]), "max_deg": max(moved), "max_mm": max(shift)}


__all__ = ["LiftTracker", "mean_motion"]
