"""The LiFT tracker recovers a known motion of the procedural box, in every mode."""

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.method import LiftConfig, LiftTracker, build_config
from lift_nb.metrics import add_errors
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory


@pytest.fixture(scope="module")
def sequence():
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    poses = procedural_trajectory(3, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
    return scene, poses, [scene.render(P) for P in poses]


TINY = {"points.source": "sensor", "gaussians.train.steps": 12, "gaussians.train.views_per_step": 6,
        "gaussians.train.max_side": 64, "refine.steps": 6, "refine.views_per_step": 4, "refine.max_side": 64}


def _tiny(ablation: str, **overrides) -> LiftConfig:
    return build_config("fast", ablation, {**TINY, **overrides})


def _track(tracker, poses, lfs):
    tracker.init(lfs[0], poses[0])
    est, infos = [poses[0]], []
    for lf in lfs[1:]:
        P, info = tracker.step(lf)
        est.append(P)
        infos.append(info)
    return np.stack(est), infos


@pytest.mark.parametrize("tracking", ["model", "frame"])  # against the model, or frame to frame
@pytest.mark.parametrize("mode", ["icp-only", "full", "no-sh-init", "no-online-training"])  # the ablations
def test_every_mode_tracks_the_procedural_box(sequence, mode, tracking):
    scene, poses, lfs = sequence
    est, infos = _track(LiftTracker(_tiny(mode, **{"tracking.mode": tracking})), poses, lfs)
    V, _ = scene.box_mesh()
    add = add_errors(est, poses, V)
    # Standing still would cost the object's whole motion: ~4 mm translation plus 2.3° per frame.
    # Measured ADD / standing-still ratio (config seeds 0-2, this motion and one 0.5 mm off it,
    # OMP_NUM_THREADS 1 and 2 (no difference); issue #15): at most 0.275 (icp-only; full <= 0.22).
    # Bound 0.4: 1.45x headroom.
    still = add_errors(np.repeat(poses[:1], 3, 0), poses, V)
    assert add[0] == 0 and np.all(add[1:] < 0.4 * still[1:]), (mode, add, still)
    refined = "track" if tracking == "model" else "refine"  # the photometric refinement's log
    for info in infos:
        assert info["registration"]["fitness"] > 0.8
        assert (refined in info) == (mode != "icp-only")
        assert set(info["seconds"]) >= {"segment", "points", "icp" if tracking == "model" else "register", "total"}
        assert set(info["cpu_seconds"]) == set(info["seconds"])
        assert info["seconds"]["total"] == pytest.approx(sum(v for k, v in info["seconds"].items() if k != "total"))


@pytest.mark.parametrize("ablation", ["full", "icp-only"])
def test_the_paper_preset_tracks_the_procedural_box(sequence, ablation):
    """The paper's method (no motion prior, FPFH + RANSAC + colored ICP on the trained centres with DC
    features, L_t supervision) at a tiny budget on all views of the small rig."""
    scene, poses, lfs = sequence
    cfg = build_config("paper", ablation, {**TINY, "gaussians.train.max_side": None, "refine.max_side": None})
    assert cfg.coarse.selection == "global" and not cfg.tracking.constant_velocity
    est, infos = _track(LiftTracker(cfg), poses, lfs)
    V, _ = scene.box_mesh()
    add = add_errors(est, poses, V)
    still = add_errors(np.repeat(poses[:1], 3, 0), poses, V)
    # Measured ratio (spread as above): full <= 0.234, icp-only 0.338-0.339 on this motion (0.30 on the
    # other): 0.35 kept 3 % headroom; 0.5 keeps 1.45x. (With config seed 1 on the other motion the
    # paper's icp-only loses the box, ratio 5.4: a weakness of its global stage at this budget.)
    assert np.all(add[1:] < 0.5 * still[1:]), (ablation, add, still)
    assert all(info["registration"]["chosen"] == "global" and info["registration"]["local_fitness"] is None
               for info in infos)


def test_colourless_mode_really_starts_without_colour(sequence):
    from lift_nb.method import build_frame_model

    _, _, lfs = sequence
    cfg = _tiny("no-sh-init", **{"gaussians.train.steps": 0})
    model = build_frame_model(lfs[0], cfg)
    assert float(model.gaussians.sh.abs().max()) == 0.0
    _, colours = model.registration_points("initial")  # registration sees no SH-fit colour either
    assert np.all(colours == colours[0])
    g_init = build_frame_model(lfs[0], _tiny("no-online-training")).gaussians
    assert float(g_init.sh[:, 0].abs().mean()) > 0.05  # the SH fit put colour into DC


def test_config_rejects_unknown_values():
    with pytest.raises(LiftDataError, match="ablation"):
        build_config("fast", "bogus")
    with pytest.raises(LiftDataError, match="unknown setting 'colour'"):
        build_config(overrides={"colour": "red"})
    with pytest.raises(LiftDataError, match="preset"):
        build_config("slow")
    with pytest.raises(LiftDataError, match="hypotheses"):
        build_config(overrides={"coarse.hypotheses": ("prediction", "guess")})
    with pytest.raises(LiftDataError, match="coarse.selection"):
        build_config(overrides={"coarse.selection": "best"})


def test_step_before_init_is_an_error(sequence):
    with pytest.raises(LiftDataError, match="before init"):
        LiftTracker(_tiny("icp-only")).step(sequence[2][0])


def test_photometric_selection_prefers_the_hypothesis_the_joint_render_supports(sequence):
    """Between an exact prediction and registrations of the same frames, the joint-render ranking
    keeps the prediction (the registrations cannot beat the exact motion), records every
    hypothesis' loss, and the fitness rule never offers the prediction at all."""
    from lift_nb.geometry import invert_rigid, rotvec_to_matrix
    from lift_nb.method import build_frame_model, coarse_motion

    _, poses, lfs = sequence
    cfg = _tiny("full", **{"coarse.selection": "photometric"})
    a, b = build_frame_model(lfs[0], cfg), build_frame_model(lfs[1], cfg)
    exact = poses[1] @ invert_rigid(poses[0])
    rel, info = coarse_motion(a, b, exact, cfg)
    losses = info["candidate_losses"]
    assert set(losses) == {"prediction", "centroid", "local", "global", "dense"}
    assert info["chosen"] == min(losses, key=losses.get)
    if info["chosen"] == "prediction":
        np.testing.assert_allclose(rel, exact)
    assert losses["prediction"] <= min(losses.values()) + 1e-3
    # a prediction far off loses against the registrations
    wrong = exact.copy()
    wrong[:3, 3] += [0.01, -0.01, 0.0]
    _, info_wrong = coarse_motion(a, b, wrong, cfg)
    assert info_wrong["chosen"] != "prediction"
    assert info_wrong["candidate_losses"]["prediction"] > min(info_wrong["candidate_losses"].values())
    # the fitness rule: no photometric ranking
    _, info_fit = coarse_motion(a, b, exact, _tiny("full", **{"coarse.selection": "fitness"}))
    assert "candidate_losses" not in info_fit and info_fit["chosen"] in ("local", "global")
    # a fast predicted rotation is ranked by the image too (no large-motion gate by default), and
    # not once a gate below it is set
    spin = exact.copy()
    spin[:3, :3] = spin[:3, :3] @ rotvec_to_matrix([0, 0.2, 0])  # 11.5° per frame predicted
    _, info_spin = coarse_motion(a, b, spin, cfg)
    assert set(info_spin["candidate_losses"]) == set(losses)
    gated = _tiny("full", **{"coarse.selection": "photometric", "coarse.photometric_max_deg": 5.0})
    _, info_gated = coarse_motion(a, b, spin, gated)
    assert "candidate_losses" not in info_gated


def test_tracker_survives_a_failed_disparity_fit(sequence, monkeypatch):
    """A frame whose affine fit fails is built from the prior as it is and flagged, not fatal; the
    default for the plane sweep (taken as it is, no fit) has nothing to fall back from."""
    from lift_nb.disparity import pointcloud

    _, poses, lfs = sequence
    real_fit = pointcloud.fuse_disparity

    def failing_fit(sparse, dense, region, cfg, **kw):
        fused, fit = real_fit(sparse, dense, region, cfg, **kw)
        fit.flags.append("uncorrelated_prior")
        return fused, fit

    monkeypatch.setattr(pointcloud, "fuse_disparity", failing_fit)
    for scale in ("affine", "auto"):
        cfg = build_config("fast", "icp-only", {"points.lightfield.fusion.scale": scale})  # light-field depth, cheap
        tracker = LiftTracker(cfg)
        tracker.init(lfs[0], poses[0])
        _, info = tracker.step(lfs[1])
        assert ("points:fit_fallback_prior_as_is" in info["flags"]) == (scale == "affine"), scale
        assert info["points"]["n"] > 100


def test_sweep_rotations_turn_by_each_angle_about_a_cube_s_axes():
    from lift_nb.geometry import rotation_angle_deg, rotvec_to_matrix
    from lift_nb.method.tracker import sweep_rotations

    R = sweep_rotations((15.0, 30.0))
    assert R.shape == (28, 3, 3)
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    angles = np.array([rotation_angle_deg(r) for r in R])
    np.testing.assert_allclose(angles, np.repeat([15.0, 30.0], 14))
    axes = np.array([[r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]] for r in R[:14]])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    assert (axes @ axes.T - 2 * np.eye(14)).max() < 1 - 1e-6  # 14 distinct directions
    # they cover the rotations up to the largest angle: with the identity, every rotation of at most
    # 30° lies within 18° of a seed (the 14 directions are at most 54.7° apart)
    rng = np.random.default_rng(0)
    seeds = np.concatenate([np.eye(3)[None], R])
    for _ in range(300):
        v = rng.normal(size=3)
        Q = rotvec_to_matrix(np.radians(rng.uniform(0, 30)) * v / np.linalg.norm(v))
        assert min(rotation_angle_deg(Q @ S.T) for S in seeds) < 18.0


def test_only_a_step_without_a_motion_prior_sweeps_rotations(sequence):
    _, poses, lfs = sequence
    tracker = LiftTracker(_tiny("full", **{"tracking.rotation_sweep_deg": (20.0,)}))
    _, infos = _track(tracker, poses, lfs)
    first, second = (set(info["model"]["candidates"]) for info in infos)
    assert {f"sweep{k}" for k in range(14)} <= first and "sweep" in infos[0]["seconds"]
    assert not any(name.startswith("sweep") for name in second) and "sweep" not in infos[1]["seconds"]
    with pytest.raises(LiftDataError, match="rotation_sweep_deg"):
        build_config("fast", overrides={"tracking.rotation_sweep_deg": (0.0,)})


@pytest.mark.parametrize("top", [1, 3])
def test_the_best_few_candidates_are_refined_and_the_objective_picks_among_them(sequence, monkeypatch, top):
    """track.refine_top = k refines the decided candidate and then the next admissible ones by the
    photometric term, up to k, each from its own pose; the pose kept is one of the refined ones or
    the decided one as it was."""
    import lift_nb.refine.model_pose as model_pose

    _, poses, lfs = sequence
    starts, results, real = [], [], model_pose.refine_pose_against_model

    def recording(model, views, pose_init, config=None):
        starts[-1].append(np.array(pose_init))
        results[-1].append(real(model, views, pose_init, config))
        return results[-1][-1]

    monkeypatch.setattr(model_pose, "refine_pose_against_model", recording)
    tracker = LiftTracker(_tiny("full", **{"track.refine_top": top}))
    tracker.init(lfs[0], poses[0])
    decided = extra = 0
    for lf in lfs[1:]:
        starts.append([])
        results.append([])
        pose, info = tracker.step(lf)
        terms, chosen = info["model"]["candidates"], info["model"]["chosen"]
        candidates = {n: np.array(p).reshape(4, 4) for n, p in info["model"]["poses"].items()}
        admissible = sorted((n for n in terms if terms[n]["admissible"]), key=lambda n: terms[n]["photometric"])
        photometric = "weight" in terms[chosen]  # the image decided (else geometry alone: no extra starts)
        expected = [chosen] + ([n for n in admissible if n != chosen][:top - 1] if photometric else [])
        decided += photometric
        assert len(starts[-1]) == len(expected)
        extra += len(expected) - 1
        for P, name in zip(starts[-1][1:], expected[1:]):  # the first start is the decided pose (maybe a blend)
            np.testing.assert_array_equal(P, candidates[name])
        kept = info["track"]["from"]
        assert kept == "coarse" or kept.split(":", 1)[1] in expected
        if kept != "coarse":
            refined = results[-1][expected.index(kept.split(":", 1)[1])].pose
            # the depth along the ray is re-fitted after the refinement: compare the rotation
            np.testing.assert_allclose(pose[:3, :3], refined[:3, :3], atol=1e-6)
    assert decided and (extra > 0) == (top > 1)  # the photometric route was exercised, with extra starts for k > 1
    with pytest.raises(LiftDataError, match="refine_top"):
        build_config("fast", overrides={"track.refine_top": 0})


def test_a_model_route_keyframe_trains_its_gaussians_as_the_mapping_node_says(sequence):
    """A keyframe on the model route trains its own Gaussians with mapping.keyframe_train_steps and
    keyframe_views_per_step (counted by the rasterizer); frame 0 keeps gaussians.train's budget."""
    _, poses, lfs = sequence
    cfg = _tiny("full", **{"mapping.keyframe_train_steps": 4, "mapping.keyframe_views_per_step": 3,
                           "tracking.keyframe_deg": 0.5})
    tracker = LiftTracker(cfg)
    first = tracker.init(lfs[0], poses[0])
    _, info = tracker.step(lfs[1])
    assert info["route"] == "model" and info["keyframe"]
    assert (info["counters"]["render_calls@train"], info["counters"]["render_views@train"]) == (4, 12)
    assert (first["counters"]["render_calls@train"], first["counters"]["render_views@train"]) == (12, 12 * 6)
    with pytest.raises(LiftDataError, match="keyframe_views_per_step"):
        build_config("fast", overrides={"mapping.keyframe_views_per_step": 0})
