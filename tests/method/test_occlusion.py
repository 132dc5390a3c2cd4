"""Occlusion is a state, not an error (issue 24): a frame without the object is `lost` (its pose the
prediction), the run goes on, and the object is picked up again when it reappears."""

import json

import numpy as np
import pytest

from lift_nb.errors import ObjectNotVisible
from lift_nb.flags import LOST, NOT_VISIBLE
from lift_nb.geometry import rotation_angle_deg
from lift_nb.lightfield import LightField
from lift_nb.method import LiftTracker, build_config
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory

N_FRAMES = 9
# the light-field points' own drift on this small scene is ~2 mm by frame 8 without any occlusion, so
# the recovery is measured on exact depth (sensor points): what is tested is the state, not the points
TINY = {"points.source": "sensor", "gaussians.train.steps": 12, "gaussians.train.views_per_step": 6,
        "gaussians.train.max_side": 64, "refine.steps": 6, "refine.views_per_step": 4, "refine.max_side": 64}


@pytest.fixture(scope="module")
def scene_and_frames():
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    poses = procedural_trajectory(N_FRAMES, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
    return scene, poses, [scene.render(P) for P in poses], scene.render_empty()


def _without_masks(lf: LightField) -> LightField:
    return LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=None, depth=lf.depth, meta=lf.meta)


def _track(frames, poses0):
    tracker = LiftTracker(build_config("fast", "full", TINY))
    tracker.init(frames[0], poses0)
    est, infos = [poses0], [None]
    for lf in frames[1:]:
        P, info = tracker.step(lf)
        est.append(P)
        infos.append(info)
    return np.stack(est), infos


def _errors(P, G):
    return rotation_angle_deg(P[:3, :3] @ G[:3, :3].T), 1000 * np.linalg.norm(P[:3, 3] - G[:3, 3])


@pytest.mark.parametrize("masks", [True, False], ids=["masks", "no-masks"])
@pytest.mark.parametrize("hidden", [(3,), (3, 4, 5)], ids=["1-frame", "3-frames"])
def test_hidden_frames_are_lost_and_the_track_comes_back(scene_and_frames, masks, hidden):
    scene, poses, lfs, empty = scene_and_frames
    frames = [empty if i in hidden else lf for i, lf in enumerate(lfs)]
    if not masks:
        frames = [_without_masks(lf) for lf in frames]
    est, infos = _track(frames, poses[0])
    for i in range(1, N_FRAMES):
        assert (LOST in infos[i]["flags"]) == (i in hidden), (i, infos[i]["flags"])
    for i in hidden:
        # the pose of a lost frame is the prediction: the last motion again (constant velocity, 1 frame)
        predicted = est[i - 1] @ np.linalg.inv(est[i - 2]) @ est[i - 1]
        np.testing.assert_allclose(est[i], predicted, atol=1e-9)
        if masks:  # an empty mask says it outright; without masks the model check finds it
            assert NOT_VISIBLE in infos[i]["flags"]
    back = hidden[-1] + 1
    assert "recovered" in infos[back]["flags"]
    # the target of issue 24: within 2 mm / 2° of the truth two frames after the object reappears
    # (measured 0.3-0.9 mm and 0.5-1.3° over these four cases)
    deg, mm = _errors(est[back + 2], poses[back + 2])
    assert deg < 2.0 and mm < 2.0, (deg, mm)


def test_a_blank_frame_is_lost_not_fatal(scene_and_frames):
    scene, poses, lfs, _ = scene_and_frames
    blank = LightField(np.full_like(lfs[3].images, 0.5), lfs[3].K, lfs[3].baseline, lfs[3].poses, masks=None,
                       depth=lfs[3].depth, meta={"path": "/data/seq/LF_0003"})
    frames = [_without_masks(lf) for lf in lfs[:6]]
    frames[3] = blank
    est, infos = _track(frames, poses[0])
    assert LOST in infos[3]["flags"] and NOT_VISIBLE in infos[3]["flags"]
    assert "no textured region" in infos[3]["not_visible"]
    assert all(LOST not in infos[i]["flags"] for i in (1, 2, 4, 5))
    deg, mm = _errors(est[5], poses[5])
    assert deg < 2.0 and mm < 2.0, (deg, mm)


def test_a_first_frame_without_the_object_is_an_error_naming_the_frame(scene_and_frames):
    scene, poses, lfs, empty = scene_and_frames
    blank = LightField(np.full_like(empty.images, 0.5), empty.K, empty.baseline, empty.poses,
                       meta={"path": "/data/seq/LF_0000"})
    with pytest.raises(ObjectNotVisible, match="LF_0000: no textured region"):
        LiftTracker(build_config("fast", "full", TINY)).init(blank, poses[0])


def test_the_run_counts_hidden_frames_as_untracked(tmp_path, capsys):
    """Through the CLI: frames.jsonl, metrics.json's untracked frames and the BOP CSV's score agree."""
    from lift_nb.cli import main
    from lift_nb.synthetic.procedural import write_procedural_sequence

    seq = tmp_path / "seq"
    scene = ProceduralScene(size=(80, 60), views=(5, 5), fov_deg=26)
    poses = procedural_trajectory(6, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
    write_procedural_sequence(seq, scene=scene, poses=poses, hidden=(2, 3))
    sets = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
    rc = main(["track", str(seq), "--out", str(tmp_path / "run"), "--quiet", *sets])
    out = capsys.readouterr()
    assert rc == 0, out.err
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["untracked_frames"] == 2 and metrics["untracked_frame_indices"] == [2, 3]
    records = [json.loads(line) for line in (tmp_path / "run" / "frames.jsonl").read_text().splitlines()]
    assert [LOST in (r["info"].get("flags") or []) for r in records] == [False, False, True, True, False, False]
    scores = [line.split(",")[3] for line in (tmp_path / "run" / "results_bop.csv").read_text().splitlines()[1:]]
    assert scores == ["1", "1", "0", "0", "1", "1"]
    assert "frames 2, 3" in out.out + out.err  # said on the console
