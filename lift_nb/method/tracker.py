"""The LiFT-6DoF tracker: the per-frame pipeline (lift_nb.method.pipeline) run over a sequence, from
the given first pose (paper §3, Fig. 2), with what the paper leaves for future work on top.

Every frame goes through five named phases (:meth:`LiftTracker.step`):

1. **predict** the motion from the last ``tracking.velocity_frames`` motions (constant velocity);
2. **observe**: segment (the model's silhouette at the predicted pose is the prior; a failed or
   implausible segmentation falls back to it) and the object's points; in ``tracking.mode "frame"``
   also the frame's own Gaussians;
3. **track**: candidate poses against the references —
   * ``"model"`` (the default): the object model registered onto the frame's points from the
     prediction, the previous frame's cloud registered likewise, and the prediction itself;
   * ``"frame"`` (the paper's route, with keyframes on top): coarse hypotheses ranked by the joint
     objective, then the photometric refinement of the two frames' splats; then the model
     registered onto the frame from that pose;
   * suspect frames (low fitness, a loss jump, a motion far from the prediction) add a global
     re-registration against the nearest keyframes;
4. **decide**: one objective (objective.py) ranks the candidates against the reference — the
   object model, or the older keyframe whose view the frame is back at (design.md#revisits); in
   mode "model" the winner is refined by rendering the model's Gaussians into the frame's views
   (pose only, lift_nb.refine.model_pose), kept only when the objective prefers it; the depth along
   the viewing ray is re-fitted against the model; a frame that does not overlap the model is
   **lost** (its pose is the prediction);
5. **map**: a frame seen from a new view or showing new surface becomes a keyframe; in mode
   "model" it is only then that it gets Gaussians (SH init + training), and the model is fused anew
   and optimised on a window of keyframes' views (mapping.py). A loop edge to the older keyframe
   nearest in view feeds the pose graph (sensor points).

The tracker's whole state is one :class:`TrackerState` (state.py saves and restores it, so that a
resumed run continues exactly as an uninterrupted one). Stage times come from lift_nb.timing.
Why each step and its thresholds: lift_nb/method/design.md#tracking-and-mapping and #keyframes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch

from ..errors import LiftDataError, ObjectNotVisible
from ..flags import LOST, NOT_VISIBLE
from ..geometry import make_pose, nearest_rigid, rotation_angle_deg
from ..lightfield import LightField
from ..timing import StageClock, stage
from ..views import ViewSet, object_box
from .config import LiftConfig
from .keyframes import Keyframe, ObjectModel, information_matrix, nearest_keyframe, needs_keyframe, \
    optimise_pose_graph, view_change_deg
from .objective import MotionObjective, split_selection
from .pipeline import FrameContext, FrameModel, build_frame_model, coarse_motion, frame_gaussians, motion_hypotheses, \
    motion_objective, motion_views, refine_motion, register_to_reference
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


def sweep_rotations(angles_deg) -> np.ndarray:
    """(14·len(angles), 3, 3) rotations by each angle about the 14 axes of a cube's faces (±x, ±y, ±z)
    and corners ((±1, ±1, ±1)/√3): seeds that cover the rotations up to the largest angle."""
    from ..geometry import rotvec_to_matrix

    faces = np.concatenate([np.eye(3), -np.eye(3)])
    corners = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)]) / np.sqrt(3.0)
    axes = np.concatenate([faces, corners])
    return np.array([rotvec_to_matrix(np.radians(a) * ax) for a in angles_deg for ax in axes]).reshape(-1, 3, 3)


def _centroid_pose(cloud_points: np.ndarray) -> np.ndarray:
    """The object frame of a first frame without a given pose: origin at the cloud's centroid (median,
    robust to stray points), axes those of the centre camera."""
    P = np.eye(4)
    P[:3, 3] = np.median(np.asarray(cloud_points, dtype=np.float64), axis=0)
    return P


@dataclass
class TrackerState:
    """Everything the tracker carries from one frame to the next (state.py saves it).

    Attributes:
        frame: index of the last frame done.
        pose: (4, 4) its obj_to_cam.
        motions: the last motions (centre camera frame), newest last: the velocity.
        last_loss: (route, loss) of the previous frame's refinement (the loss-jump sign), or None.
        lost: frames lost in a row.
        prev: the last frame that was tracked (its model: cloud, masks, Gaussians in mode "frame").
        keyframes: the keyframes, oldest first.
        model: the object model fused from them, or None.
        keyframe_loss: mode "model": the model's render loss on the first frame tracked after the
            latest keyframe (the reference of tracking.keyframe_loss_ratio), or None.
        model_losses: {route: the photometric losses against the model of the last tracked frames'
            chosen poses} (the reference of tracking.lost_loss_ratio).
    """

    frame: int = 0
    pose: np.ndarray | None = None
    motions: list = field(default_factory=list)
    last_loss: tuple | None = None
    lost: int = 0
    prev: FrameModel | None = None
    keyframes: list = field(default_factory=list)
    model: ObjectModel | None = None
    keyframe_loss: float | None = None
    model_losses: dict = field(default_factory=dict)


@dataclass
class Guess:
    """The prediction of a frame: motion (centre camera frame), the pose it gives, the pose before;
    `expected`: the object's points where it puts them (LiftTracker._expected_points, made once)."""

    motion: np.ndarray
    pose: np.ndarray
    start: np.ndarray
    expected: np.ndarray | None = field(default=None, repr=False)


@dataclass
class FrameWork:
    """One frame in flight between the phases: its model (None for a frame without the object),
    candidates, log and flags."""

    curr: FrameModel | None
    guess: Guess
    info: dict
    flags: list = field(default_factory=list)
    suspect: list = field(default_factory=list)
    candidates: dict = field(default_factory=dict)
    views: tuple | None = None  # route "frame": (frame t, frame t+1) crops; route "model": (pool, selection)
    route: str = "model"  # "model" (against the model) or "frame" (the frame's own splat, frame to frame)
    model_loss: float | None = None  # the chosen pose's photometric loss against the model


def _state_attr(name: str) -> property:
    """A tracker attribute that is the state's field of that name."""
    return property(lambda self: getattr(self.state, name), lambda self, v: setattr(self.state, name, v))


class LiftTracker:
    """LiFT tracking with keyframes. `init(lf0, pose0)`, then `step(lf)` for every later frame."""

    name = "lift"

    def __init__(self, config: LiftConfig | None = None, step_bar=None):
        """`step_bar`: optional progress-bar factory ``step_bar(desc, total)`` for the training and
        refinement steps (see lift_nb.method.pipeline.FrameContext)."""
        from ..allocator import keep_freed_memory

        keep_freed_memory()  # every frame's light-field-sized arrays reuse the last frame's memory
        self.config = (config or LiftConfig()).resolved()
        self.step_bar = step_bar
        self.state = TrackerState()
        self._model_cache: dict = {}  # the model's downsampled clouds (rebuilt with the model)
        g = self.config.gaussians
        # the tree without training (the warm start trains instead) and without Gaussians (mode "model":
        # a frame gets them only as a keyframe)
        self._no_training = _resolved_copy(self.config, gaussians=replace(g, train=replace(g.train, steps=0)))
        self._no_gaussians = _resolved_copy(self.config, gaussians=replace(g, enabled=False))
        # a keyframe on the model route: its own Gaussians, trained as mapping.keyframe_* say
        mp = self.config.mapping
        kf_train = {k: v for k, v in (("steps", mp.keyframe_train_steps),
                                      ("views_per_step", mp.keyframe_views_per_step)) if v is not None}
        self._keyframe_config = _resolved_copy(self.config, gaussians=replace(g, train=replace(g.train, **kf_train))) \
            if kf_train else self.config

    # --- the state, by name --------------------------------------------------------------------------
    pose, prev, keyframes, model = (_state_attr(n) for n in ("pose", "prev", "keyframes", "model"))
    frame, lost, motions, last_loss = (_state_attr(n) for n in ("frame", "lost", "motions", "last_loss"))

    @property
    def by_model(self) -> bool:
        return self.config.tracking.mode == "model"

    @property
    def last_rel(self) -> np.ndarray:
        return self.state.motions[-1] if self.state.motions else np.eye(4)

    @last_rel.setter
    def last_rel(self, rel: np.ndarray) -> None:  # a resume without a saved state restores the velocity
        self.state.motions = [np.asarray(rel, dtype=np.float64)]

    def prediction(self) -> np.ndarray:
        """The predicted motion into the next frame (centre camera frame)."""
        if not self.config.tracking.constant_velocity:
            return np.eye(4)
        return mean_motion(self.state.motions[-self.config.tracking.velocity_frames:])

    def init(self, lf: LightField, pose0: np.ndarray | None) -> dict:
        """Build frame 0. `pose0` (4, 4) obj_to_cam, or None: the first frame defines the object frame
        (origin at its centroid, camera axes; info["init_pose"] says which pose that is)."""
        with StageClock() as clock:
            prev = build_frame_model(lf, self.config, step_bar=self.step_bar)
            pose = _centroid_pose(prev.cloud.points) if pose0 is None else np.asarray(pose0, dtype=np.float64)
            self.state = TrackerState(pose=pose, prev=prev)
            info = {**prev.info}
            if self.config.tracking.keyframes:
                self._add_keyframe(prev, info)
                info["keyframe"] = True
        info.update(clock.report(), init_pose=self.state.pose.tolist())
        return info

    # --- one frame ----------------------------------------------------------------------------------
    def step(self, lf: LightField) -> tuple[np.ndarray, dict]:
        """Track into the next frame: (obj_to_cam (4, 4), info for frames.jsonl)."""
        if self.state.prev is None:
            raise LiftDataError("LiftTracker.step called before init")
        with StageClock() as clock:
            self.state.frame += 1
            guess = self._predict()
            try:
                work = self._observe(lf, guess)
            except ObjectNotVisible as exc:  # occlusion is a state, not an error (design.md#lost-frames)
                work = FrameWork(None, guess, {"not_visible": exc.problem}, flags=[NOT_VISIBLE, LOST])
                pose, chosen = guess.pose, "prediction"
            else:
                self._track(work)
                pose, chosen = self._decide(work)
            self._map(work, pose)
        work.info.update(chosen=chosen, flags=work.flags, route=work.route, **clock.report(),
                         rel=(self.state.pose @ np.linalg.inv(guess.start)).tolist())
        return self.state.pose.copy(), work.info

    # --- 1. predict ----------------------------------------------------------------------------------
    def _predict(self) -> Guess:
        motion = self.prediction()
        return Guess(motion, motion @ self.state.pose, self.state.pose.copy())

    # --- 2. observe ----------------------------------------------------------------------------------
    def _observe(self, lf: LightField, guess: Guess) -> FrameWork:
        """Segment and build the frame's points (and its Gaussians in mode "frame")."""
        tr = self.config.tracking
        prior = self._silhouette(lf, guess) if tr.silhouette_prompt else self.state.prev.masks
        route = self._route(guess)
        warm = route == "frame" and self._warm_start_applies()
        config = self._no_gaussians if route == "model" else (self._no_training if warm else self.config)
        curr = build_frame_model(lf, config, previous_masks=prior, step_bar=self.step_bar, fallback_masks=prior,
                                 fallback_depth=self._depth_range(guess), expected_depth=self._search_depth(guess))
        if warm and curr.gaussians is not None:
            curr = self._warm_started(curr)
        work = FrameWork(curr, guess, {**curr.info}, route=route)
        if curr.info["segment"].get("fallback"):
            work.flags.append("segmentation_fallback")
        work.flags += [f"points:{f}" for f in curr.info.get("points", {}).get("flags", []) if f.startswith("fit_fallback")]
        return work

    def _route(self, guess: Guess) -> str:
        """How this frame is tracked. Against the model in mode "model", except when the prediction
        alone turns the view by more than tracking.keyframe_deg: such a frame becomes a keyframe and
        gets its Gaussians anyway, and the model has not seen the surface it turns towards, so it is
        tracked frame to frame on its own splat (the paper's route; design.md#tracking-and-mapping)."""
        if not self.by_model:
            return "frame"
        fast = view_change_deg(guess.pose, self.state.pose) > self.config.tracking.keyframe_deg
        return "frame" if fast and self.state.prev.gaussians is not None and self.config.gaussians.enabled else "model"

    # --- 3. track --------------------------------------------------------------------------------------
    def _track(self, w: FrameWork) -> None:
        """Fill w.candidates (name → pose) and w.suspect."""
        if w.route == "model":
            self._track_against_model(w)
        else:
            self._track_frame_to_frame(w)
        if self.state.model is not None and self.config.tracking.recover and (w.suspect or self.state.lost):
            w.candidates.update(self._reregister(w.curr, w.guess.pose))

    def _track_against_model(self, w: FrameWork) -> None:
        """Registrations from the prediction: the model's points, the previous frame's cloud."""
        cfg, st = self.config, self.state
        model_pose, reg = register_to_reference(w.curr, st.model.points, w.guess.pose, cfg, self._model_cache)
        w.candidates = {"model": model_pose}
        if cfg.tracking.rotation_sweep_deg and (not st.motions or st.lost):
            w.candidates.update(self._rotation_sweep(w))
        # the model holds sides this frame does not show, so its registration's fitness is no failure
        # sign; the frame-to-frame registrations' is, as on the paper's route
        w.info["registration"] = {"model_fitness": reg.get("fitness", 0.0), "fitness": reg.get("fitness", 0.0)}
        frame_to_frame = tuple(c for c in cfg.track.candidates if c != "model")
        if frame_to_frame:  # the coarse hypotheses of the paper's route, from the previous frame's points
            hyp_cfg = _resolved_copy(cfg, coarse=replace(cfg.coarse, hypotheses=frame_to_frame))
            with stage("register"):
                motions, local, glob = motion_hypotheses(st.prev, w.curr, w.guess.motion, hyp_cfg)
            w.candidates.update({name: rel @ st.pose for name, rel in motions.items()})
            w.info["registration"]["fitness"] = max(r.fitness for r in (local, glob) if r is not None)
        if w.info["registration"]["fitness"] < cfg.tracking.suspect_fitness:
            w.suspect.append("low_registration_fitness")
        if self._far_from(model_pose @ np.linalg.inv(st.pose), w.guess.motion, w.curr):
            w.suspect.append("motion_far_from_prior")
        if st.model.gaussians is not None:
            w.views = self._model_views(w.curr)

    def _rotation_sweep(self, w: FrameWork) -> dict:
        """Without a motion prior: the model registered from the prediction turned about the object's
        centre by every seed of :func:`sweep_rotations` ({"sweep<k>": pose}; design.md#first-step)."""
        cfg, st = self.config, self.state
        P = w.guess.pose
        centre = P[:3, :3] @ st.model.points.mean(0) + P[:3, 3]
        out = {}
        with stage("sweep"):
            for k, R in enumerate(sweep_rotations(cfg.tracking.rotation_sweep_deg)):
                turn = make_pose(R, centre - R @ centre)  # R about the object's centre
                out[f"sweep{k}"] = register_to_reference(w.curr, st.model.points, turn @ P, cfg, self._model_cache)[0]
        return out

    def _model_views(self, curr: FrameModel) -> tuple:
        """(the views the pose is refined on, the objective's selection views or None): object crops of
        the frame's subviews, disjoint."""
        from .objective import selection_rows, spread_rows

        cfg = self.config
        pool, sel = selection_rows(curr.lf.n_views, cfg.objective.selection_views)
        refine = pool[spread_rows(len(pool), cfg.track.views)]
        kept = refine if sel is None else np.concatenate([refine, sel])  # only these views are cropped and resized
        views = ViewSet.from_lightfield(curr.lf, object_box([curr.masks]), cfg.track.max_side, views=kept)
        n = len(refine)
        return views.subset(np.arange(n)), None if sel is None else views.subset(np.arange(n, len(kept)))

    def _track_frame_to_frame(self, w: FrameWork) -> None:
        """The paper's route: coarse hypotheses, the joint-render refinement, the gate; then the model."""
        cfg, st, curr = self.config, self.state, w.curr
        uses_views = cfg.gaussians.enabled and (cfg.refine.steps > 0 or cfg.coarse.selection != "global")
        w.views = motion_views(st.prev, curr, cfg) if uses_views else None
        objective = motion_objective(st.prev, curr, cfg, w.views) if cfg.coarse.selection == "objective" \
            or cfg.objective.gate_refinement else None
        rel, w.info["registration"] = coarse_motion(st.prev, curr, w.guess.motion, cfg, w.views, objective)
        if w.info["registration"]["fitness"] < cfg.tracking.suspect_fitness:
            w.suspect.append("low_registration_fitness")
        if cfg.gaussians.enabled and cfg.refine.steps > 0:
            rel, w.info["refine"] = refine_motion(st.prev, curr, rel, cfg, w.views, step_bar=self.step_bar,
                                                  objective=objective)
            self._loss_jump(w, w.info["refine"]["best_loss"])
        if cfg.refine.ray_translation_scale < 1 and objective is not None:
            # the depth the refinement left alone comes from the geometry (lift_nb/refine/design.md#depth-along-the-ray)
            rel, shift = objective.along_ray(rel)
            w.info["depth_from_geometry_mm"] = 1000 * shift
        if self._far_from(rel, w.guess.motion, curr):
            w.suspect.append("motion_far_from_prior")
        w.candidates = {"frame": rel @ st.pose}
        if st.model is not None:
            w.candidates["model"] = register_to_reference(curr, st.model.points, w.candidates["frame"], cfg,
                                                          self._model_cache)[0]

    @staticmethod
    def _frame_pose(w: FrameWork) -> np.ndarray:
        """The frame-to-frame pose (full-density ICP from the previous frame), else the prediction."""
        return w.candidates.get("frame", w.candidates.get("dense", w.guess.pose))

    def _loss_jump(self, w: FrameWork, loss: float) -> None:
        """Flag a refinement loss far above the previous frame's (the same route's: the two losses differ)."""
        last = self.state.last_loss
        if last is not None and last[0] == w.route and loss > LOSS_JUMP * last[1]:
            w.suspect.append("refinement_loss_jump")
        self.state.last_loss = (w.route, float(loss))

    # --- 4. decide ------------------------------------------------------------------------------------
    def _decide(self, w: FrameWork) -> tuple[np.ndarray, str]:
        """The candidate the objective prefers against the reference, refined, checked for overlap."""
        st, tr = self.state, self.config.tracking
        if st.model is None:  # frame to frame only (the paper)
            w.flags += w.suspect
            return nearest_rigid(w.candidates["frame"]), "frame"
        with stage("decide"):
            objective = self._model_objective(w)
            photometric = self._photometric_ok(w.guess.motion, w.route)
            # a suspect pose does not choose the reference: recovery is judged against the whole model
            older = None if (w.suspect or st.lost) else self._revisited(self._frame_pose(w))
            if older is None:
                pose, chosen, terms = objective.decide_poses(w.candidates, photometric=photometric)
            else:
                chosen, terms = self._rank_against_keyframe(w, st.keyframes[older])
                pose = w.candidates[chosen]
            w.info["model"] = {"chosen": chosen, "candidates": terms,
                               "against": "model" if older is None else f"keyframe{st.keyframes[older].frame}",
                               "poses": {n: np.asarray(P).reshape(-1).tolist() for n, P in w.candidates.items()}}
            decided = terms[chosen]
            if not np.array_equal(pose, w.candidates[chosen]):  # a blend: its own terms judge it
                decided = objective.terms(np.linalg.inv(pose))
                w.info["model"]["blend"] = {k: decided[k] for k in ("geometric", "overlap", "photometric")}
        if w.route == "model" and st.model.gaussians is not None and w.views is not None and older is None:
            # back at a keyframe's view that keyframe is the reference (design.md#revisits): the model,
            # fused from the other keyframes at their tracked poses, would pull the pose to their drift
            starts = self._refine_starts(w, terms, chosen, pose, photometric)
            pose = self._refine_against_model(w, objective, starts, photometric)
        if self.config.refine.ray_translation_scale < 1:
            pose = self._depth_from_model(w, objective, pose)
        w.model_loss = decided["photometric"]
        failed = self._model_check(w, decided["overlap"]) if tr.recover else None
        if failed:
            w.flags.append(LOST)
            w.info["model"]["lost"] = failed
        w.flags += w.suspect
        return nearest_rigid(pose), chosen  # float32 refinements would otherwise drift the chain off SO(3)

    def _model_check(self, w: FrameWork, overlap: float) -> dict | None:
        """Why the chosen pose is no measurement (design.md#lost-frames), or None: it overlaps the
        model too little, or the model does not explain the frame at it while a failure sign is up."""
        tr = self.config.tracking
        if overlap < tr.lost_overlap:
            return {"overlap": overlap}
        recent = self.state.model_losses.get(w.route) or []
        signs = w.suspect + (["segmentation_fallback"] if "segmentation_fallback" in w.flags else [])
        if w.model_loss is None or not recent or not signs or tr.lost_loss_ratio <= 0:
            return None
        ratio = w.model_loss / max(float(np.median(recent)), 1e-12)
        return {"loss_ratio": ratio, "signs": signs} if ratio > tr.lost_loss_ratio else None

    def _rank_against_keyframe(self, w: FrameWork, kf: Keyframe) -> tuple[str, dict]:
        """Back at an older keyframe's view: that keyframe, seen the same way, is the reference and its
        own registration joins the candidates. Seen from (nearly) the same view its light-field depth
        errors are the frame's own, so geometry decides, as on exact depth (design.md#revisits)."""
        start = self._frame_pose(w)
        T, _ = register_to_reference(w.curr, kf.model.cloud.points, start @ np.linalg.inv(kf.pose), self.config,
                                     kf.model.cache.setdefault("icp", {}), w.curr.size)
        w.candidates[f"keyframe{kf.frame}"] = T @ kf.pose
        objective = MotionObjective(w.curr.cloud.points, kf.model.cloud.points, self.config.objective)
        return objective.rank_poses(w.candidates, reference_pose=kf.pose, photometric=False)

    def _refine_starts(self, w: FrameWork, terms: dict, chosen: str, pose: np.ndarray, photometric: bool) -> dict:
        """The poses refined: the decided one, and with ``track.refine_top`` = k > 1 the next admissible
        candidates by the photometric term, up to k (design.md#refine-the-best-few)."""
        starts = {chosen: pose}
        if self.config.track.refine_top > 1 and photometric and "weight" in terms[chosen]:
            ranked = sorted((n for n in terms if terms[n]["admissible"]), key=lambda n: terms[n]["photometric"])
            for n in ranked:
                if len(starts) >= self.config.track.refine_top:
                    break
                starts.setdefault(n, w.candidates[n])
        return starts

    def _refine_against_model(self, w: FrameWork, objective: MotionObjective, starts: dict,
                              photometric: bool) -> np.ndarray:
        """Pose-only refinement of each start: the model rendered into the frame's views. The objective
        then chooses among the refined poses and the first (decided) start, unrefined."""
        from ..refine.model_pose import refine_pose_against_model

        results = {n: refine_pose_against_model(self.state.model.gaussians, w.views[0], P, self.config.track)
                   for n, P in starts.items()}
        first = next(iter(starts))
        poses = {"coarse": starts[first], **{f"refined:{n}": r.pose for n, r in results.items()}}
        from_start = {"coarse": first, **{f"refined:{n}": n for n in results}}
        best, terms = objective.rank_poses(poses, photometric=photometric)
        r = results[from_start[best]]
        w.info["track"] = {"initial_loss": r.initial_loss, "best_loss": r.best_loss, "iterations": r.iterations,
                           "stopped": r.stopped, "accepted": best != "coarse", "from": best, "gate": terms}
        self._loss_jump(w, r.best_loss)
        return poses[best]

    def _depth_from_model(self, w: FrameWork, objective: MotionObjective, pose: np.ndarray) -> np.ndarray:
        """The depth along the viewing ray re-fitted against the model: no frame-to-frame accumulation in z."""
        centre = pose[:3, :3] @ self.state.model.points.mean(0) + pose[:3, 3]
        ray_obj = pose[:3, :3].T @ (centre / np.linalg.norm(centre))
        moved, shift = objective.along_ray(np.linalg.inv(pose), ray=ray_obj)
        w.info["model"]["depth_from_model_mm"] = -1000 * shift
        return np.linalg.inv(moved)

    def _model_objective(self, w: FrameWork) -> MotionObjective:
        """The objective of motions from the frame's camera into the object frame (candidates inv(P)):
        geometry on the model's surface; photometry on the frame's selection views — mode "model":
        the model rendered into them; mode "frame": the joint render of the frame's and the model's
        Gaussians (design.md#joint-objective)."""
        cfg, model, curr = self.config, self.state.model, w.curr
        if w.route == "model":
            return self._model_render_objective(w)
        selection, with_g = None, cfg.gaussians.enabled and model.gaussians is not None \
            and curr.gaussians is not None and w.views is not None and cfg.objective.selection_views > 0
        if with_g:
            sel = split_selection(w.views[1], cfg.objective.selection_views)[1]
            selection = None if sel is None else (sel, None)
        return MotionObjective(curr.cloud.points, model.points, cfg.objective,
                               curr.gaussians if selection else None, model.gaussians if selection else None,
                               selection, replace(cfg.refine, supervision="t"))

    def _model_render_objective(self, w: FrameWork) -> MotionObjective:
        from ..refine.model_pose import model_loss

        cfg, model, sel = self.config, self.state.model, (w.views or (None, None))[1]
        fn = None if sel is None else (
            lambda rel: model_loss(model.gaussians, np.linalg.inv(rel), sel, cfg.track.mask_weight, cfg.track.backend,
                                   per_view=True))
        return MotionObjective(w.curr.cloud.points, model.points, cfg.objective, photometric_fn=fn)

    # --- 5. map ---------------------------------------------------------------------------------------
    def _map(self, w: FrameWork, pose: np.ndarray) -> None:
        """Commit the frame to the state; a lost frame keeps the last good frame as the reference."""
        st = self.state
        if LOST in w.flags:
            st.lost += 1
            st.pose = nearest_rigid(w.guess.pose)
            st.motions = (st.motions + [w.guess.motion])[-max(self.config.tracking.velocity_frames, 1):]
            return  # the next frame tries again against the model
        if st.lost:
            w.flags.append("recovered")
        st.lost = 0
        if w.model_loss is not None:
            st.model_losses[w.route] = (st.model_losses.get(w.route, []) + [float(w.model_loss)])[-3:]
        st.motions = (st.motions + [pose @ np.linalg.inv(st.pose)])[-max(self.config.tracking.velocity_frames, 1):]
        st.pose, st.prev = pose, w.curr
        if st.keyframes:
            with stage("map"):
                w.info["keyframe"] = self._maybe_keyframe(w)
            if w.info["keyframe"]:
                st.pose = st.keyframes[-1].pose.copy()

    def _maybe_keyframe(self, w: FrameWork) -> bool:
        """Add the frame (at the state's pose) as a keyframe when it is new enough."""
        tr, st = self.config.tracking, self.state
        add, why = needs_keyframe(st.pose, st.keyframes, w.curr.cloud.points, st.model, tr.keyframe_deg,
                                  tr.keyframe_coverage, w.curr.size)
        loss = (w.info.get("track") or {}).get("best_loss")
        if loss is not None and tr.keyframe_loss_ratio > 0:
            # the model no longer explains the frame (appearance changed, e.g. reflections moved): map
            # again; measured against the loss the model had on the first frame after the last keyframe
            st.keyframe_loss = loss if st.keyframe_loss is None else st.keyframe_loss
            why["loss_ratio"] = loss / st.keyframe_loss
            add = add or why["loss_ratio"] > tr.keyframe_loss_ratio
        w.info["keyframe_test"] = why
        if add:
            if w.curr.gaussians is None and self.by_model and self.config.gaussians.enabled:
                st.prev = w.curr = self._with_gaussians(w.curr, w.info)
            self._add_keyframe(w.curr, w.info)
        return bool(add)

    def _add_keyframe(self, frame: FrameModel, info: dict) -> None:
        """A keyframe at the state's pose: loop edge and pose graph (sensor points), the model fused
        anew and, in mode "model", optimised on the window of keyframes' views."""
        from .mapping import keyframe_views

        st, tr, mp = self.state, self.config.tracking, self.config.mapping
        views = keyframe_views(frame.lf, mp.views, mp.max_side) if self._maps and frame.gaussians is not None else None
        kf = Keyframe(st.frame, st.pose.copy(), self._slim(frame), views=views)
        older = self._nearest_older(kf.pose, 3 * tr.keyframe_deg) if self._loops and st.keyframes else None
        if older is not None:
            loop = self._loop_edge(st.keyframes[older], kf)
            if loop is not None:
                kf.loops.append((st.keyframes[older].frame, loop))
        st.keyframes.append(kf)
        st.keyframe_loss = None  # the next tracked frame sets the new keyframe's reference loss
        if len(st.keyframes) > tr.max_keyframes:
            del st.keyframes[1]  # the first keyframe holds the given pose; the oldest other one goes
        for old in st.keyframes[:-mp.window]:
            old.views = None  # out of the window: its views are not needed again
        if self._loops and any(k.loops for k in st.keyframes):
            info["pose_graph"] = self._optimise()
        self._rebuild_model(info)

    def _with_gaussians(self, frame: FrameModel, info: dict) -> FrameModel:
        """A keyframe's own Gaussians (mode "model"): SH initialisation and training on its views."""
        ctx = FrameContext(frame.lf, self._keyframe_config, step_bar=self.step_bar)
        fit, g_info = frame_gaussians(ctx, frame.cloud)
        info.update({k: v for k, v in g_info.items() if k != "seconds"})
        return FrameModel(frame.lf, frame.cloud, fit.trained, {**frame.info, **g_info}, initial=fit.initial,
                          cache=frame.cache)

    @property
    def _maps(self) -> bool:
        """Whether the model is optimised at keyframes (mode "model" with mapping steps)."""
        return self.by_model and self.config.mapping.steps > 0

    def _rebuild_model(self, info: dict | None = None) -> None:
        from .mapping import optimise_model

        st, tr = self.state, self.config.tracking
        st.model = ObjectModel.from_keyframes(st.keyframes, st.keyframes[0].model.size, tr.model_points,
                                              tr.model_gaussians)
        self._model_cache = {}
        window = [(kf.pose, kf.views) for kf in st.keyframes if kf.views is not None]
        if self._maps and st.model.gaussians is not None and window:
            st.model.gaussians, report = optimise_model(st.model.gaussians, window, self.config.mapping)
            if info is not None:
                info["mapping"] = report

    # --- pieces ------------------------------------------------------------------------------------
    def _warm_start_applies(self) -> bool:
        """Not on frame 1 (no velocity yet, so no prediction to move the Gaussians by) nor after a
        lost frame (the previous model is not the last frame's)."""
        st = self.state
        return (self.config.gaussians.warm_start.enabled and self.config.gaussians.enabled and st.frame >= 2
                and not st.lost and st.prev is not None and st.prev.gaussians is not None)

    def _warm_started(self, model: FrameModel) -> FrameModel:
        from ..fitting.train import train_gaussians
        from ..fitting.warm_start import warm_start_gaussians, warm_train_config

        with stage("train"):
            g_cfg, lf = self.config.gaussians, model.lf
            g0 = warm_start_gaussians(self.state.prev.gaussians, self.prediction(), lf, lf.masks[lf.centre_index],
                                      model.cloud, g_cfg.warm_start, g_cfg.init)
            short = warm_train_config(g_cfg.train, g_cfg.warm_start)
            g = train_gaussians(lf, g0, short).gaussians.detach() if short.steps > 0 else g0
        info = {**model.info, "warm_start": {"steps": short.steps, "n_gaussians": len(g)}, "n_gaussians": len(g)}
        return FrameModel(lf, model.cloud, g, info, initial=model.initial, cache=model.cache)

    def _expected_points(self, guess: Guess) -> np.ndarray:
        """(N, 3) the object's points where the prediction puts them, centre camera frame, metres."""
        if guess.expected is None:
            st = self.state
            if st.model is not None:
                guess.expected = st.model.points @ guess.pose[:3, :3].T + guess.pose[:3, 3]
            else:
                guess.expected = st.prev.cloud.points.astype(np.float64) @ guess.motion[:3, :3].T + guess.motion[:3, 3]
        return guess.expected

    def _expected_depths(self, guess: Guess, percentiles: list, margin: float) -> tuple[float, float]:
        """The camera-z percentiles of the expected points, widened by `margin` metres each side."""
        lo, hi = np.percentile(self._expected_points(guess)[:, 2], percentiles)
        return float(lo - margin), float(hi + margin)

    def _prev_centre(self) -> np.ndarray:
        """(3,) the mean of the last tracked frame's points, centre camera frame."""
        return self.state.prev.cloud.points.astype(np.float64).mean(0)

    def _depth_range(self, guess: Guess) -> tuple[float, float]:
        """Camera z the object's points should span at the prediction, widened by a quarter of its
        size (the prediction's own error) — what a fallback silhouette's points are trimmed to.
        Percentiles 5–95 (as the size is trimmed), not the extremes: a mask's edge pixels can carry
        the background's depth."""
        return self._expected_depths(guess, [5, 95], 0.25 * self.state.prev.size)

    def _search_depth(self, guess: Guess) -> tuple[float, float] | None:
        """Camera z the disparity is searched in (``tracking.disparity_window``): the object's span at
        the prediction, widened by that share of its size plus the depth the prediction moves the
        object's centre by (how far a prediction is off is of the order of the motion it predicts);
        None: the whole range."""
        share = self.config.tracking.disparity_window
        if share <= 0 or self.config.points.source != "lightfield":
            return None
        centre = self._prev_centre()
        moved = guess.motion[:3, :3] @ centre + guess.motion[:3, 3]
        return self._expected_depths(guess, [1, 99], share * self.state.prev.size + abs(float(moved[2] - centre[2])))

    def _silhouette(self, lf: LightField, guess: Guess) -> np.ndarray | None:
        """The predicted footprint of the object in every view of `lf` (model, else previous cloud)."""
        with stage("silhouette"):
            masks = project_silhouette(self._expected_points(guess), lf)
        return masks if masks.any() else self.state.prev.masks

    def _far_from(self, rel: np.ndarray, prediction: np.ndarray, curr: FrameModel) -> bool:
        tr = self.config.tracking
        d = rel @ np.linalg.inv(prediction)
        centre = self._prev_centre()
        shift = np.linalg.norm(rel[:3, :3] @ centre + rel[:3, 3] - (prediction[:3, :3] @ centre + prediction[:3, 3]))
        return bool(rotation_angle_deg(d[:3, :3]) > tr.suspect_deg or shift > tr.suspect_translation * curr.size)

    def _photometric_ok(self, prediction: np.ndarray, route: str = "frame") -> bool:
        """Whether the image decides between the candidates. Against the model always: the model has
        seen the sides a turn brings into view, which the large-motion gate is for on the paper's
        route, and gating on the predicted rotation made a tracker at about the threshold switch the
        image on and off from frame to frame (design.md#knife-edges)."""
        if route == "model":
            return True
        return bool(rotation_angle_deg(prediction[:3, :3]) < self.config.coarse.photometric_max_deg)

    def _nearest_older(self, pose: np.ndarray, within_deg: float) -> int | None:
        """Position of the keyframe, other than the latest, nearest in view to `pose` when its view
        differs by less than `within_deg`; else None. The latest is left out: it is where frame to
        frame already registers from. An older one within the bound counts even when the latest is
        nearer."""
        kfs = self.state.keyframes
        i = nearest_keyframe(pose, kfs, exclude=(len(kfs) - 1,))
        return i if i is not None and view_change_deg(pose, kfs[i].pose) < within_deg else None

    def _revisited(self, pose: np.ndarray) -> int | None:
        """The older keyframe `pose` is back at (within ``tracking.revisit_deg``), or None."""
        deg = self.config.tracking.revisit_deg
        return self._nearest_older(pose, deg) if deg > 0 and len(self.state.keyframes) >= 2 else None

    def _reregister(self, curr: FrameModel, predicted_pose: np.ndarray) -> dict:
        """Global re-registration of the nearest keyframes onto the frame, several RANSAC seeds each,
        every result refined by full-density ICP of the model: {name: pose}."""
        from ..register import register_point_clouds

        cfg, tr, st = self.config, self.config.tracking, self.state
        out = {}
        order = sorted(range(len(st.keyframes)), key=lambda i: view_change_deg(predicted_pose, st.keyframes[i].pose))
        tgt, ct = curr.registration_points(cfg.coarse.register_on, cfg.coarse.colour)
        with stage("recover"):
            for i in order[:2]:
                kf = st.keyframes[i]
                src, cs = kf.model.registration_points(cfg.coarse.register_on, cfg.coarse.colour)
                for k in range(tr.recovery_seeds):
                    reg_cfg = replace(cfg.coarse.registration, seed=int(cfg.seed) + 1000 * (k + 1) + i)
                    try:
                        r = register_point_clouds(src, tgt, cs, ct, reg_cfg, init=predicted_pose @ np.linalg.inv(kf.pose),
                                                  global_stage=True)
                    except LiftDataError:
                        continue
                    out[f"keyframe{kf.frame}-seed{k}"] = register_to_reference(
                        curr, st.model.points, r.transform @ kf.pose, cfg, self._model_cache)[0]
        return out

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
        T, reg = register_to_reference(new.model, older.model.cloud.points, new.pose @ np.linalg.inv(older.pose),
                                       self.config, older.model.cache.setdefault("icp", {}), new.model.size)
        return T if reg.get("ok") and reg.get("fitness", 0.0) >= self.config.tracking.loop_min_overlap else None

    def _optimise(self) -> dict:
        """Pose graph over the keyframes: odometry between neighbours, the loop edges; poses updated."""
        kfs = self.state.keyframes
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


def _resolved_copy(config: LiftConfig, **nodes) -> LiftConfig:
    """A copy of a resolved tree with whole nodes replaced (no re-validation: the values are the tree's)."""
    cfg = replace(config, **nodes)
    cfg._resolved = True
    return cfg


__all__ = ["LiftTracker", "TrackerState", "mean_motion"]
