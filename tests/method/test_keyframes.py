"""Keyframes, the object model, the pose graph, the refinement gate and the recovery from failures."""

import numpy as np
import pytest

from lift_nb.geometry import invert_rigid, rotvec_to_matrix
from lift_nb.method import LiftTracker, build_config
from lift_nb.method.keyframes import Keyframe, ObjectModel, fuse, information_matrix, needs_keyframe, \
    optimise_pose_graph, view_change_deg
from lift_nb.method.pipeline import FrameModel
from lift_nb.method.tracker import mean_motion
from lift_nb.pointcloud import PointCloud
from lift_nb.register.dense import point_to_plane_residual, surface_index
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory


def _motion(rotvec, t) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = rotvec_to_matrix(np.asarray(rotvec, dtype=np.float64))
    M[:3, 3] = t
    return M


def _box_points(n: int = 3000, seed: int = 0) -> np.ndarray:
    """Points on a 10 × 7 × 5 cm box surface, object frame (centred)."""
    rng = np.random.default_rng(seed)
    half = np.array([0.05, 0.035, 0.025])
    face = rng.integers(0, 6, n)
    p = rng.uniform(-1, 1, (n, 3)) * half
    axis = face % 3
    p[np.arange(n), axis] = np.where(face < 3, -1, 1) * half[axis]
    return p


def _frame(points_obj: np.ndarray, pose: np.ndarray) -> FrameModel:
    cam = points_obj @ pose[:3, :3].T + pose[:3, 3]
    return FrameModel(lf=None, cloud=PointCloud(cam, colors=np.full_like(cam, 0.5)), gaussians=None)


# --- the object model -----------------------------------------------------------------------------
def test_the_fused_model_stays_in_place_under_a_known_motion():
    """Keyframes seen at different (exact) poses fuse into a model lying on the object's own surface,
    in the object frame, whatever the motion; the cap holds."""
    obj = _box_points(4000)
    poses = [_motion([0, 0, 0], [0, 0, 0.5]), _motion([0, 0.4, 0.1], [0.03, -0.01, 0.55]),
             _motion([0.3, -0.5, 0], [-0.02, 0.02, 0.6])]
    kfs = [Keyframe(i, P, _frame(_box_points(4000, seed=i + 1), P)) for i, P in enumerate(poses)]
    model = ObjectModel.from_keyframes(kfs, size=0.13, max_points=2500, max_gaussians=100)
    assert 0 < len(model.points) <= 2500
    res = point_to_plane_residual(model.points, surface_index(obj), np.eye(4), 0.005)
    assert res["overlap"] == 1.0 and res["rms"] < 1e-3  # sample spacing of the surface, not the motion
    # a wrong keyframe pose puts the model off the surface: the test can fail
    kfs[1].pose = _motion([0, 0.4, 0.1], [0.03, -0.01, 0.57])
    bad = ObjectModel.from_keyframes(kfs, size=0.13, max_points=2500, max_gaussians=100)
    assert point_to_plane_residual(bad.points, surface_index(obj), np.eye(4), 0.005)["rms"] > 2 * res["rms"]


def test_fusion_keeps_the_most_frontal_sample_per_voxel_and_the_newer_on_ties():
    a = (np.array([[0.001, 0.001, 0.001]]), np.array([0.9]), 0)
    b = (np.array([[0.002, 0.002, 0.002]]), np.array([0.5]), 1)
    c = (np.array([[0.0015, 0.0015, 0.0015]]), np.array([0.9]), 2)
    assert list(fuse([a, b], 0.01, 10)) == [0]
    assert list(fuse([a, c], 0.01, 10)) == [1]  # tie on confidence: the newer keyframe
    far = (np.array([[0.5, 0.5, 0.5]]), np.array([0.1]), 1)
    assert sorted(fuse([a, far], 0.01, 10)) == [0, 1]
    assert len(fuse([a, far], 0.01, 1)) == 1  # the grid coarsens until the cap holds


def test_keyframe_rule_and_view_change():
    P = _motion([0, 0, 0], [0, 0, 0.5])
    Q = _motion([0, np.radians(12), 0], [0, 0, 0.5])
    assert view_change_deg(P, Q) == pytest.approx(12, abs=1e-6)
    assert view_change_deg(P, P) == pytest.approx(0, abs=1e-6)
    kfs = [Keyframe(0, P, _frame(_box_points(500), P))]
    model = ObjectModel.from_keyframes(kfs, 0.13, 5000, 10)
    near = _motion([0, np.radians(4), 0], [0, 0, 0.5])
    cam = _box_points(500, 3) @ near[:3, :3].T + near[:3, 3]
    assert not needs_keyframe(near, kfs, cam, model, 10.0, 0.5, 0.13)[0]
    assert needs_keyframe(Q, kfs, cam, model, 10.0, 0.5, 0.13)[0]


# --- the pose graph ------------------------------------------------------------------------------------
def test_the_pose_graph_closes_a_planted_loop_error():
    """Four keyframes: odometry with a 12 mm / 3° error planted on the last edge, and an exact loop
    edge from the first keyframe. The optimised last pose sheds most of the error; the first stays."""
    obj = _box_points(3000)
    truth = [_motion([0, 0.15 * i, 0], [0.01 * i, 0, 0.5]) for i in range(4)]
    clouds = [obj @ P[:3, :3].T + P[:3, 3] for P in truth]
    bump = _motion([0, 0, np.radians(3)], [0.012, 0, 0])
    odo = [truth[i + 1] @ invert_rigid(truth[i]) for i in range(3)]
    odo[2] = bump @ odo[2]
    start = [truth[0]]
    for m in odo:
        start.append(m @ start[-1])
    dist = 0.13 / 25
    edges = [(i, i + 1, odo[i], information_matrix(clouds[i], clouds[i + 1], odo[i], dist), False) for i in range(3)]
    loop = truth[3] @ invert_rigid(truth[0])
    edges.append((0, 3, loop, information_matrix(clouds[0], clouds[3], loop, dist), True))

    def err(P, T):
        d = invert_rigid(T) @ P
        return np.linalg.norm(d[:3, 3]) * 1000, view_change_deg(P, T)

    out = optimise_pose_graph(start, edges, 0.13 / 5, fixed=0)
    np.testing.assert_array_equal(out[0], truth[0])
    mm_before, deg_before = err(start[3], truth[3])
    mm_after, deg_after = err(out[3], truth[3])
    assert mm_after < mm_before / 3 and deg_after < deg_before / 3, (mm_before, mm_after, deg_before, deg_after)


def test_mean_motion_of_equal_motions_is_that_motion():
    M = _motion([0.01, 0.2, -0.05], [0.004, 0.001, -0.002])
    np.testing.assert_allclose(mean_motion([M, M, M]), M, atol=1e-12)
    np.testing.assert_allclose(mean_motion([]), np.eye(4))


# --- the tracker: gate, recovery, lost frames -----------------------------------------------------------
TINY = {"points.source": "sensor", "gaussians.train.steps": 12, "gaussians.train.views_per_step": 6,
        "gaussians.train.max_side": 64, "refine.steps": 6, "refine.views_per_step": 4, "refine.max_side": 64}


@pytest.fixture(scope="module")
def sequence():
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    poses = procedural_trajectory(5, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
    return scene, poses, [scene.render(P) for P in poses]


def _err(P, T):
    d = invert_rigid(T) @ P
    return float(np.linalg.norm(d[:3, 3]) * 1000), view_change_deg(P, T)


def test_the_refinement_gate_rejects_a_planted_worse_pose_and_takes_a_better_one(sequence, monkeypatch):
    from lift_nb.method import build_frame_model, pipeline
    from lift_nb.refine.pose import RefineResult

    _, poses, lfs = sequence
    cfg = build_config("fast", "full", TINY)
    a, b = build_frame_model(lfs[0], cfg), build_frame_model(lfs[1], cfg)
    exact = poses[1] @ invert_rigid(poses[0])
    off = _motion([0, 0, 0], [0.008, 0, 0]) @ exact
    planted = {}
    monkeypatch.setattr(pipeline, "refine_relative_pose", lambda *args, **kw: RefineResult(
        rel=planted["rel"], losses=[1.0], best_step=0, initial_loss=1.0, best_loss=1.0, seconds=0.0))
    planted["rel"] = off
    motion, info = pipeline.refine_motion(a, b, exact, cfg)
    assert info["gate"]["accepted"] is False and np.array_equal(motion, exact)
    assert info["gate"]["coarse"]["admissible"] and not info["gate"]["refined"]["admissible"]
    planted["rel"] = exact
    motion, info = pipeline.refine_motion(a, b, off, cfg)
    assert info["gate"]["accepted"] is True and np.array_equal(motion, exact)


def test_a_forced_flip_is_recovered_by_reregistration(sequence, monkeypatch):
    """Frame 2's frame-to-frame motion is replaced by the true one turned 180° about the box's
    vertical axis (the box's geometry maps onto itself; only its texture tells). The frame is
    suspect, is re-registered against the keyframes, and the joint objective picks a pose near the
    truth instead of the flip."""
    from lift_nb.method import tracker as tracker_module

    _, poses, lfs = sequence
    cfg = build_config("fast", "full", {**TINY, "refine.steps": 0, "tracking.mode": "frame"})
    real = tracker_module.coarse_motion
    calls = {"n": 0}

    def flipped(prev, curr, prediction, config, views=None, objective=None):
        rel, info = real(prev, curr, prediction, config, views, objective)
        calls["n"] += 1
        if calls["n"] == 2:
            centre = prev.cloud.points.astype(np.float64).mean(0)
            C = _motion([0, 0, 0], centre)
            rel = rel @ C @ _motion([0, np.pi, 0], [0, 0, 0]) @ invert_rigid(C)
        return rel, info

    monkeypatch.setattr(tracker_module, "coarse_motion", flipped)
    tr = LiftTracker(cfg)
    tr.init(lfs[0], poses[0])
    tr.step(lfs[1])
    pose, info = tr.step(lfs[2])
    assert "motion_far_from_prior" in info["flags"]
    assert info["model"]["chosen"] != "frame"
    mm, deg = _err(pose, poses[2])
    assert deg < 3 and mm < 5, (mm, deg, info["model"])


def test_a_lost_frame_is_marked_and_the_track_picked_up_again(sequence):
    """Frame 2's masks cover a patch of the background plane, larger than any face of the box: no
    pose puts those points on the model, so the frame is lost (pose = prediction); frame 3 is
    tracked again from the last good frame."""
    from lift_nb.lightfield import LightField

    _, poses, lfs = sequence
    cfg = build_config("fast", "full", {**TINY, "refine.steps": 0})
    bad = lfs[2]
    masks = np.zeros_like(bad.masks)
    masks[..., 0:50, 0:70] = True
    masks &= ~bad.masks
    bad = LightField(bad.images, bad.K, bad.baseline, bad.poses, masks=masks, depth=bad.depth, meta=bad.meta)
    tr = LiftTracker(cfg)
    tr.init(lfs[0], poses[0])
    tr.step(lfs[1])
    p2, info2 = tr.step(bad)
    assert "lost" in info2["flags"]
    p3, info3 = tr.step(lfs[3])
    assert "lost" not in info3["flags"] and "recovered" in info3["flags"]
    mm, deg = _err(p3, poses[3])
    assert mm < 5 and deg < 3, (mm, deg)


@pytest.mark.parametrize("failure", ["raises", "implausible"])
def test_a_failed_or_implausible_segmentation_falls_back_to_the_silhouette(sequence, monkeypatch, failure):
    """Frame 2's segmentation either raises or returns a patch of the background (an area jump and
    no overlap with the predicted silhouette). The frame is flagged, its masks are the tracker's
    silhouette at the predicted pose, and it is tracked; a good segmentation is left alone."""
    from lift_nb.errors import LiftDataError
    from lift_nb.method import pipeline

    _, poses, lfs = sequence
    cfg = build_config("fast", "full", {**TINY, "refine.steps": 0})
    real = pipeline.segment_frame
    calls = {"n": 0}

    def segment(ctx, previous=None):
        masks, info = real(ctx, previous)
        calls["n"] += 1
        if calls["n"] == 3:  # frame 2
            if failure == "raises":
                raise LiftDataError("no object found")
            masks = np.zeros_like(masks)
            masks[..., 0:12, 0:12] = True
        return masks, {**info, "backend": "lf-grabcut"}  # computed masks, as a real capture has

    monkeypatch.setattr(pipeline, "segment_frame", segment)
    tr = LiftTracker(cfg)
    tr.init(lfs[0], poses[0])
    _, info1 = tr.step(lfs[1])
    assert "segmentation_fallback" not in info1["flags"] and info1["segment"]["plausibility"]["ok"]
    pose, info2 = tr.step(lfs[2])
    assert "segmentation_fallback" in info2["flags"]
    if failure == "implausible":
        assert {"area_jump", "low_prior_iou"} <= set(info2["segment"]["plausibility"]["flags"])
    masks = tr.prev.masks
    iou = (masks & lfs[2].masks).sum() / (masks | lfs[2].masks).sum()
    assert iou > 0.6, iou  # the silhouette at the predicted pose, not the planted patch
    mm, deg = _err(pose, poses[2])
    # Measured 0.03 mm / 0.05° (the true masks: 0.06 mm / 0.05°). Without trimming the silhouette's
    # points to the predicted depth range, its closed footprint took in background: 0.6 mm / 3.2°.
    assert mm < 1 and deg < 1, (mm, deg)


def test_warm_started_gaussians_track_like_trained_ones(sequence):
    """With gaussians.warm_start on, frames ≥ 2 start from the previous Gaussians moved by the
    prediction (frame 1 has no prediction yet and is trained from scratch); the track stays close to
    the truth, as the one trained from scratch on every frame does."""
    _, poses, lfs = sequence
    errors = {}
    for warm in (False, True):
        cfg = build_config("fast", "full", {**TINY, "gaussians.warm_start.enabled": warm,
                                            "gaussians.warm_start.steps": 12, "tracking.mode": "frame"})
        tr = LiftTracker(cfg)
        tr.init(lfs[0], poses[0])
        errors[warm] = []
        for i in range(1, len(lfs)):
            pose, info = tr.step(lfs[i])
            assert ("warm_start" in info) == (warm and i >= 2), (warm, i)
            errors[warm].append(_err(pose, poses[i]))
    # Measured over frames 1–4: scratch 0.01–0.47 mm / 0.05–0.26°, warm 0.01–0.56 mm / 0.06–0.56°
    # (the refinement on warm Gaussians ends 0.2 mm / 0.3° farther off on frame 2 here; on the suite
    # the mean ADD did not change, reports/training_variants.md). Both stay well inside 1 mm / 1°.
    for warm in (False, True):
        assert all(mm < 1 and deg < 1 for mm, deg in errors[warm]), errors


@pytest.mark.parametrize("mode", ["model", "frame"])
def test_back_at_a_keyframes_view_the_frame_is_registered_to_that_keyframe(mode):
    """The box turns away (a later frame becomes a keyframe) and comes back to frame 0's view. Before the
    last step a drift of 2° (about the object's origin) and 3 mm is planted in the tracker's pose:
    frame 4 is within tracking.revisit_deg of keyframe 0, is ranked against it, takes keyframe 0's
    registration, and ends nearer the truth than the same track ranked against the model alone
    (revisit_deg = 0), which also takes out most of the plant here (exact depth)."""
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    start = procedural_trajectory(1)[0]
    poses = [_motion([0, a, 0], [0, 0, 0]) @ start for a in (0.0, 0.12, 0.24, 0.12, 0.0)]
    lfs = [scene.render(P) for P in poses]
    ends = {}
    for revisit_deg in (5.0, 0.0):
        tr = LiftTracker(build_config("fast", "full", {**TINY, "refine.steps": 0, "tracking.revisit_deg": revisit_deg,
                                                       "tracking.mode": mode}))
        tr.init(lfs[0], poses[0])
        against = [tr.step(lfs[i])[1]["model"]["against"] for i in (1, 2, 3)]
        # one more keyframe on the way out (frame 2, the farthest view, frame to frame; against the
        # model frame 1 or 2, as its new-surface share falls), never ranked against before the return
        kfs = [kf.frame for kf in tr.keyframes]
        assert kfs[0] == 0 and len(kfs) == 2 and kfs[1] in (1, 2) and against == ["model"] * 3, (kfs, against)
        tr.pose = tr.pose @ _motion([0, np.radians(2), 0], [0.003, 0, 0])
        planted = _err(tr.pose, poses[3])
        assert planted[0] > 2.5 and planted[1] > 1.5  # the plant took
        pose, info = tr.step(lfs[4])
        ends[revisit_deg] = (_err(pose, poses[4]), info["model"])
        if mode == "model":  # the keyframe's registration stands: no refinement against the whole model
            assert ("track" in info) == (revisit_deg == 0), info.get("track")
    (mm, deg), model = ends[5.0]
    assert model["against"] == "keyframe0" and model["chosen"] == "keyframe0", model
    assert ends[0.0][1]["against"] == "model"
    assert mm < planted[0] / 3 and deg < planted[1] / 3, (mm, deg, planted)
    (mm_off, deg_off), _ = ends[0.0]
    # Measured over seeds 0-2, OMP_NUM_THREADS 1 and 2 (identical): frame to frame, with the revisit
    # 0.003-0.012 mm / <2e-5°, against the model alone 0.031-0.079 mm / 0.033-0.29°; against the model,
    # with the revisit 0.0096 mm / < 8e-5°, without 0.104 mm / 0.081° (seeds 0-2, 2 threads).
    assert deg < deg_off / 3 and mm < mm_off, (mm, deg, mm_off, deg_off)


def test_the_tracked_pose_stays_rigid_when_a_stage_returns_a_near_rigid_motion(sequence, monkeypatch):
    """A float32 optimiser's motion is off SO(3) by ~1e-6; chained over a long sequence that grows
    until a logged pose is refused on resume. The tracker hands on the nearest rigid pose."""
    from lift_nb.geometry import rigid_error
    from lift_nb.method import tracker as tracker_module

    _, poses, lfs = sequence
    real = tracker_module.coarse_motion

    def sloppy(*args, **kw):
        rel, info = real(*args, **kw)
        rel = rel.copy()
        rel[:3, :3] *= 1 + 1e-4  # a scaled rotation: rigid_error 2e-4
        return rel, info

    monkeypatch.setattr(tracker_module, "coarse_motion", sloppy)
    tr = LiftTracker(build_config("fast", "full", {**TINY, "refine.steps": 0, "tracking.keyframes": False,
                                                   "tracking.mode": "frame"}))
    tr.init(lfs[0], poses[0])
    for i in (1, 2):
        pose, _ = tr.step(lfs[i])
        assert rigid_error(pose) < 1e-12 and rigid_error(tr.pose) < 1e-12
        mm, deg = _err(pose, poses[i])
        assert mm < 2 and deg < 1, (mm, deg)


def test_a_frame_the_model_no_longer_explains_becomes_a_keyframe(sequence):
    """Against the model, a frame whose render loss exceeds tracking.keyframe_loss_ratio × the loss of
    the first frame after the latest keyframe becomes a keyframe (the view and new-surface rules
    switched off here): a ratio below 1 makes every frame one, 0 none."""
    _, poses, lfs = sequence
    # revisits off too: a frame back at an older keyframe's view is ranked against that keyframe and
    # not refined against the model (design.md#revisits), so it has no render loss to test
    off = {**TINY, "refine.steps": 0, "tracking.keyframe_deg": 180.0, "tracking.keyframe_coverage": 1.0,
           "tracking.revisit_deg": 0.0}
    made = {}
    for ratio in (0.5, 0.0):
        tr = LiftTracker(build_config("fast", "full", {**off, "tracking.keyframe_loss_ratio": ratio}))
        tr.init(lfs[0], poses[0])
        infos = [tr.step(lf)[1] for lf in lfs[1:]]
        made[ratio] = [kf.frame for kf in tr.keyframes]
        assert all(("loss_ratio" in i["keyframe_test"]) == (ratio > 0) for i in infos)
    assert made == {0.5: [0, 1, 2, 3, 4], 0.0: [0]}, made
