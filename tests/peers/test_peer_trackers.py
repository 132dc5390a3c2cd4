"""The peer trackers recover known motions; the run loop logs, resumes and refuses what it should."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.geometry import rotation_angle_deg
from lift_nb.io import LiftSequence
from lift_nb.metrics import relative_pose_errors
from lift_nb.synthetic import SequenceSpec, generate_sequence
from lift_nb.harness import Frame, get_method, make_method, track_sequence
from lift_nb.harness.registry import register_method

PEERS = ("icp", "colored-icp", "rgbd-odometry", "cv-odometry")


@pytest.fixture(scope="module")
def slide(tmp_path_factory):
    """A matte textured box sliding 7 mm and turning 1.5° per frame; 160x120 centre view only."""
    root = tmp_path_factory.mktemp("peers") / "box_diffuse_slide"
    generate_sequence(SequenceSpec("box_diffuse_slide", size=(160, 120), frames=4, views=(1, 1), seed=0), root)
    return root


@pytest.fixture(scope="module")
def spin(tmp_path_factory):
    """The printed tea box spinning 8° per frame about the vertical."""
    root = tmp_path_factory.mktemp("peers") / "teabox_diffuse_rotate"
    generate_sequence(SequenceSpec("teabox_diffuse_rotate", size=(160, 120), frames=4, views=(1, 1), seed=0), root)
    return root


def _errors(res, seq_path):
    gt = LiftSequence(seq_path).obj_to_cam
    dR, dt = relative_pose_errors(res.poses, gt)
    return float(dR.max()), float(dt.max())


def test_the_four_peers_are_registered():
    for name in PEERS:
        cls = get_method(name)  # imports only the peers (not the torch-based methods)
        assert cls.name == name and cls.help


@pytest.mark.parametrize("method", PEERS)
def test_peer_recovers_a_known_motion_with_exact_depth(method, slide, tmp_path):
    res = track_sequence(slide, tmp_path / method, method, depth_source="gt")
    assert res.complete and res.computed == 4
    dR, dt = _errors(res, slide)
    # Standing still would be 1.5° and 7 mm off per frame. Bounds from the measured spread (fixture
    # seeds 0-3 and image sizes 152x114 / 160x120 / 168x126, OMP_NUM_THREADS and Open3D threads 1 and
    # 2; issue #15): max dR 0.87° (rgbd-odometry; icp 0.05°), max dt 0.79 mm, ADD AUC >= 0.991.
    # Bounds: 1.2° (1.4x the worst, still below standing still), 1.5 mm (1.9x), AUC 0.97.
    assert dR < 1.2 and dt < 0.0015, (method, dR, dt)
    assert res.metrics["ADD_AUC"] > 0.97


@pytest.mark.parametrize("method", ("colored-icp", "rgbd-odometry", "cv-odometry"))
def test_peer_follows_a_fast_spin_with_exact_depth(method, spin, tmp_path):
    """8° per frame about the vertical (frame 1 starts from no motion at all). Point-to-plane ICP is
    left out: on a box turning about its vertical edges it slides (see reports/bench)."""
    res = track_sequence(spin, tmp_path / method, method, depth_source="gt")
    gt = LiftSequence(spin).obj_to_cam
    dR, dt = relative_pose_errors(res.poses, gt)
    # Standing still would be 8° (and 3 mm: the box turns about its own axis, so translation only
    # checks that nothing is lost). Measured spread (as above): mean dR <= 2.15°, max dR <= 4.24°,
    # max dt <= 3.7 mm, all from colored-icp on the 168x126 variant (odometry peers <= 1.1/1.6°/1.2 mm).
    # Bounds with ~1.4x headroom, all below standing still in rotation.
    assert dR.mean() < 3.0 and dR.max() < 6.0 and dt.max() < 0.005, (method, dR, dt)


def test_peers_track_the_matte_box_with_sensor_depth(slide, tmp_path):
    for method in PEERS:
        res = track_sequence(slide, tmp_path / method, method, depth_source="sensor")
        dR, dt = _errors(res, slide)
        # The simulated sensor's noise costs rotation on this small box: measured max dR 0.8-4.7°
        # (icp, over the spread of the exact-depth test), max dt 0.8-2.9 mm (standing still: 7.2 mm).
        # Bounds: 7° (1.5x; a lost frame is tens of degrees off) and 4 mm (1.4x, below standing still).
        assert dR < 7.0 and dt < 0.004, (method, dR, dt)


def test_one_step_is_the_ground_truth_motion_not_its_inverse(slide):
    """One step of each peer from frame 0 lands near frame 1's pose and far from where the inverse
    motion would put it (3° and 14 mm away). The property, not a bound tuned to one machine: the
    estimate is at least 3× closer to the truth than to the inverse, in rotation and in translation
    (errors in the object frame, as metrics.relative_pose_errors computes them)."""
    seq = LiftSequence(slide, depth_source="gt")
    P0, P1 = seq.obj_to_cam[0], seq.obj_to_cam[1]
    rel = P1 @ np.linalg.inv(P0)
    P1_inverse = np.linalg.inv(rel) @ P0
    f0, f1 = Frame.from_sequence(seq, 0, "gt"), Frame.from_sequence(seq, 1, "gt")

    def errors(pose, target):
        d = np.linalg.inv(pose) @ target
        return rotation_angle_deg(d[:3, :3]), np.linalg.norm(d[:3, 3])

    for name in PEERS:
        m = make_method(name, {"constant_velocity": False})
        m.init(f0, P0)
        pose, info = m.step(f1)
        (r_true, t_true), (r_inv, t_inv) = errors(pose, P1), errors(pose, P1_inverse)
        # Measured ratios (spread as above): rotation >= 4.7 (rgbd-odometry; others >= 15), translation
        # >= 18: the 3x bound keeps 1.5x headroom.
        assert 3 * r_true < r_inv and 3 * t_true < t_inv, (name, r_true, r_inv, t_true, t_inv, info)


def test_run_files_and_bop_csv(slide, tmp_path):
    from lift_nb.io.results import read_bop_csv, read_poses

    out = tmp_path / "icp"
    res = track_sequence(slide, out, "icp", depth_source="gt")
    for f in ("run.json", "frames.jsonl", "poses.npy", "poses.txt", "metrics.json", "results_bop.csv"):
        assert (out / f).is_file(), f
    assert np.allclose(read_poses(out / "poses.txt"), res.poses, atol=1e-9)
    rows = read_bop_csv(out / "results_bop.csv")
    assert len(rows) == 4 and np.allclose(rows[2]["t"], res.poses[2][:3, 3], atol=1e-6)
    recs = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in recs] == [0, 1, 2, 3] and all(r["step_s"] >= 0 for r in recs)
    assert np.allclose(np.array(recs[0]["pose"]).reshape(4, 4), LiftSequence(slide).obj_to_cam[0])
    m = json.loads((out / "metrics.json").read_text())
    assert m["method"] == "icp" and m["depth_source"] == "gt" and m["auc_variant"] == "fp101"
    assert m["seconds_per_frame"] == pytest.approx(np.mean([r["step_s"] for r in recs[1:]]))
    assert m["cpu_seconds_per_frame"] == pytest.approx(np.mean([r["step_cpu_s"] for r in recs[1:]]))


class _Crash(Exception):
    pass


@register_method
class _CountingIcp(get_method("icp")):
    """ICP that counts its steps and can be made to 'die' after a given frame (a kill between frames)."""

    name = "test-counting-icp"
    steps = 0
    die_after: int | None = None

    def step(self, frame):
        if type(self).die_after is not None and frame.index > type(self).die_after:
            raise _Crash()
        type(self).steps += 1
        return super().step(frame)


def test_rerun_resumes_without_recomputing(slide, tmp_path):
    out = tmp_path / "run"
    ref = track_sequence(slide, tmp_path / "ref", "icp", depth_source="gt")
    _CountingIcp.die_after, _CountingIcp.steps = 1, 0
    with pytest.raises(_Crash):
        track_sequence(slide, out, "test-counting-icp", depth_source="gt")
    before = (out / "frames.jsonl").read_text().splitlines()
    assert len(before) == 2 and _CountingIcp.steps == 1  # frames 0 (init) and 1 are logged
    assert not (out / "poses.npy").exists()
    # A kill in the middle of writing frame 2's record leaves half a line behind.
    with open(out / "frames.jsonl", "a") as fh:
        fh.write('{"frame": 2, "pose": [1, 0, 0')
    _CountingIcp.die_after, _CountingIcp.steps = None, 0
    res = track_sequence(slide, out, "test-counting-icp", depth_source="gt")
    assert res.complete and res.computed == 2 and _CountingIcp.steps == 2
    after = (out / "frames.jsonl").read_text().splitlines()
    assert after[:2] == before and len(after) == 4  # earlier records untouched, the cut one redone
    # The resumed run continues from the logged pose, motion and state: same result as one go.
    assert np.allclose(res.poses, ref.poses, atol=1e-7)
    again = track_sequence(slide, out, "test-counting-icp", depth_source="gt")
    assert again.computed == 0 and _CountingIcp.steps == 2


def test_max_frames_then_rerun(slide, tmp_path):
    out = tmp_path / "run"
    part = track_sequence(slide, out, "cv-odometry", depth_source="gt", max_frames=2)
    assert not part.complete and part.metrics is None and len(part.records) == 2
    full = track_sequence(slide, out, "cv-odometry", depth_source="gt")
    assert full.complete and full.computed == 2 and full.metrics["frames"] == 4


def test_other_settings_are_refused_unless_overwrite(slide, tmp_path):
    out = tmp_path / "run"
    track_sequence(slide, out, "icp", depth_source="gt", max_frames=2)
    with pytest.raises(LiftDataError, match="other settings"):
        track_sequence(slide, out, "icp", depth_source="sensor")
    with pytest.raises(LiftDataError, match="other settings"):
        track_sequence(slide, out, "icp", {"constant_velocity": False}, depth_source="gt")
    res = track_sequence(slide, out, "icp", depth_source="sensor", overwrite=True)
    assert res.complete and res.computed == 4


def test_restart_on_change_reuses_same_settings_and_restarts_other_ones(slide, tmp_path):
    out = tmp_path / "run"
    first = track_sequence(slide, out, "icp", depth_source="gt")
    same = track_sequence(slide, out, "icp", depth_source="gt", restart_on_change=True)
    assert same.computed == 0 and np.array_equal(same.poses, first.poses)  # finished and unchanged: reused
    other = track_sequence(slide, out, "icp", {"constant_velocity": False}, depth_source="gt", restart_on_change=True)
    assert other.complete and other.computed == 4  # other settings: started over, not refused
    assert '"constant_velocity": false' in (out / "run.json").read_text()
    assert len((out / "frames.jsonl").read_text().splitlines()) == 4  # the old records were discarded
    part = tmp_path / "part"
    track_sequence(slide, part, "icp", depth_source="gt", max_frames=2)
    resumed = track_sequence(slide, part, "icp", depth_source="gt", restart_on_change=True)
    assert resumed.complete and resumed.computed == 2  # same settings, unfinished: resumed, not restarted


def test_bad_inputs_get_clear_errors(slide, tmp_path):
    with pytest.raises(LiftDataError, match="unknown method"):
        track_sequence(slide, tmp_path / "a", "no-such-method")
    with pytest.raises(LiftDataError, match="unknown setting .voxel.; did you mean"):
        track_sequence(slide, tmp_path / "b", "icp", {"voxel": 3})
    with pytest.raises(LiftDataError, match="depth-source"):
        track_sequence(slide, tmp_path / "c", "icp", depth_source="lidar")
    # A sequence without depth maps: the peers say which file is missing.
    import shutil

    broken = tmp_path / "nodepth"
    shutil.copytree(slide, broken)
    shutil.rmtree(broken / "depth")
    with pytest.raises(LiftDataError, match="depth/0000.png"):
        track_sequence(broken, tmp_path / "d", "icp", depth_source="sensor")


def test_cli_track(slide, tmp_path, capsys):
    from lift_nb.cli import main

    out = tmp_path / "cli"
    assert main(["track", str(slide), "--out", str(out), "--method", "colored-icp", "--depth-source", "gt",
                 "--set", "constant_velocity=false"]) == 0
    text = capsys.readouterr().out
    assert "ADD AUC" in text and (out / "metrics.json").is_file()
    cfg = json.loads((out / "run.json").read_text())["config"]
    assert cfg["constant_velocity"] is False
    assert main(["track", "--list"]) == 0
    assert "cv-odometry" in capsys.readouterr().out
    assert main(["track", str(tmp_path / "missing"), "--out", str(out), "--method", "icp"]) == 2


def test_peer_falls_back_to_the_prediction_without_points(slide):
    """A frame whose mask is empty is not registered: the constant-velocity prediction is used."""
    seq = LiftSequence(slide, depth_source="gt")
    m = make_method("icp")
    f0, f1, f2 = (Frame.from_sequence(seq, i, "gt") for i in range(3))
    m.init(f0, seq.obj_to_cam[0])
    p1, _ = m.step(f1)
    f2.mask = np.zeros_like(f2.mask)
    p2, info = m.step(f2)
    assert "too_few_points" in info["flags"] and not info["registered"]
    rel1 = p1 @ np.linalg.inv(seq.obj_to_cam[0])
    assert np.allclose(p2, rel1 @ p1, atol=1e-9)


@pytest.mark.parametrize("method", PEERS)
def test_a_lost_frame_does_not_stop_the_run(method, slide):
    """The object jumps 30 cm away (no correspondences at all): the libraries fail, the peer logs it
    and keeps the constant-velocity prediction instead of raising."""
    seq = LiftSequence(slide, depth_source="gt")
    m = make_method(method)
    f0, f1, f2 = (Frame.from_sequence(seq, i, "gt") for i in range(3))
    m.init(f0, seq.obj_to_cam[0])
    p1, _ = m.step(f1)
    f2.depth = np.where(f2.depth > 0, f2.depth + 0.3, 0).astype(np.float32)
    p2, info = m.step(f2)
    assert np.all(np.isfinite(p2))
    if method == "rgbd-odometry":
        # Open3D's odometry reports success on the jump; the estimate stays near the prediction
        # (the plausibility check only catches results far from it).
        d = np.linalg.inv(p2) @ ((p1 @ np.linalg.inv(seq.obj_to_cam[0])) @ p1)
        assert rotation_angle_deg(d[:3, :3]) < 5 and np.linalg.norm(d[:3, 3]) < 0.05
        return
    assert not info["registered"] and "fallback_to_prediction" in info["flags"], info
    assert np.allclose(p2, (p1 @ np.linalg.inv(seq.obj_to_cam[0])) @ p1, atol=1e-9)


def test_a_tumbling_throw_is_not_rejected_as_implausible(tmp_path):
    """20° per frame about the object's own centre moves the camera-frame transform's translation by
    ~15 cm (lever arm to the camera), but the object's centre by only ~1 cm: it must be accepted."""
    root = tmp_path / "car_diffuse_throw"
    generate_sequence(SequenceSpec("car_diffuse_throw", size=(160, 120), frames=3, views=(1, 1), seed=0), root)
    res = track_sequence(root, tmp_path / "run", "cv-odometry", depth_source="gt")
    flags = [f for r in res.records[1:] for f in r["info"]["flags"]]
    assert "implausible_jump" not in flags
    assert sum(r["info"]["registered"] for r in res.records[1:]) >= 1


@pytest.mark.parametrize("method", ("icp", "colored-icp"))
def test_icp_peers_are_bitwise_reproducible(method, slide):
    """Open3D's multi-threaded reduction made repeated ICP runs differ by ~1e-15 (every one of 6
    repeats distinct); the peers solve with one Open3D thread, so repeats are identical."""
    seq = LiftSequence(slide)
    frames = [Frame.from_sequence(seq, i) for i in range(len(seq))]
    results = []
    for _ in range(3):
        m = make_method(method)
        m.init(frames[0], seq.obj_to_cam[0])
        results.append(np.stack([m.step(f)[0] for f in frames[1:]]))
    assert all(np.array_equal(results[0], r) for r in results[1:])


@register_method
class _LightFieldReader(get_method("icp")):
    """ICP that also reads each frame's whole light field, as LiFT does, from a slow copy of the sequence."""

    name = "test-light-field-reader"

    def step(self, frame):
        frame.lightfield()
        return super().step(frame)


def test_reading_the_light_field_is_load_time_not_step_time(slide, tmp_path, monkeypatch):
    busy = 0.3  # CPU seconds every light-field read burns (a slow disk or a perturbed copy)
    original = LiftSequence.load

    def slow_load(self, *args, **kwargs):
        c0 = time.process_time()
        while time.process_time() - c0 < busy:
            pass
        return original(self, *args, **kwargs)

    monkeypatch.setattr(LiftSequence, "load", slow_load)
    track_sequence(slide, tmp_path / "run", "test-light-field-reader", depth_source="gt")
    recs = [json.loads(line) for line in (tmp_path / "run" / "frames.jsonl").read_text().splitlines()]
    for r in recs[1:]:
        # the read is booked as load time; the step (ICP on a tiny sequence) stays far below the read
        assert r["load_s"] >= busy and r["step_cpu_s"] < busy / 2, r
