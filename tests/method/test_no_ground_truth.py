"""A capture with neither masks nor poses: automatic segmentation, the first frame defines the object
frame, and `lift eval --align first-frame` scores the run against ground truth kept aside."""

import json
import shutil

import numpy as np
import pytest

from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

TINY = ["gaussians.train.steps=8", "refine.steps=3", "gaussians.init.max_gaussians=600"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """(capture folder without masks/ and object_poses/, the full sequence beside it)."""
    base = tmp_path_factory.mktemp("capture")
    full = base / "full"
    write_procedural_sequence(full, 3, ProceduralScene(size=(96, 72), views=(5, 5), fov_deg=26),
                              procedural_trajectory(3, step_t=(0.003, 0.0, 0.0), step_rotvec=(0.0, 0.03, 0.0)))
    bare = base / "bare"
    shutil.copytree(full, bare)
    shutil.rmtree(bare / "object_poses")
    for frame in bare.glob("LF_*"):
        shutil.rmtree(frame / "masks", ignore_errors=True)
    return bare, full


def test_track_without_masks_or_poses_defines_the_object_frame(capture, tmp_path, capsys):
    from lift_nb.cli import main
    from lift_nb.io import LiftSequence

    bare, full = capture
    out = tmp_path / "run"
    assert main(["track", str(bare), "--out", str(out), *sum((["--set", s] for s in TINY), [])]) == 0
    said = capsys.readouterr()
    assert "defines the object frame" in said.out + said.err
    recs = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert recs[0]["info"]["segment"]["backend"] == "lf-grabcut"
    P0 = np.array(recs[0]["pose"]).reshape(4, 4)
    np.testing.assert_array_equal(P0[:3, :3], np.eye(3))  # camera axes
    # origin at the object's centroid: the true object centre (box centre) lies within a few cm
    gt = LiftSequence(full).obj_to_cam
    assert np.linalg.norm(P0[:3, 3] - gt[0][:3, 3]) < 0.04
    assert not (out / "metrics.json").exists()  # nothing to score against in the capture itself

    # lift eval: aligned at frame 0, the tracked motion is scored against the kept ground truth
    metrics = tmp_path / "m.json"
    assert main(["eval", str(full), str(out / "poses.npy"), "--align", "first-frame", "--out", str(metrics)]) == 0
    m = json.loads(metrics.read_text())
    assert m["align"] == "first-frame" and m["ADDS_AUC"] > 0.8
    # without alignment the frames differ by the object-frame change: far worse
    assert main(["eval", str(full), str(out / "poses.npy"), "--out", str(tmp_path / "raw.json")]) == 0
    raw = json.loads((tmp_path / "raw.json").read_text())
    assert raw["ADD_AUC"] < m["ADD_AUC"]


def test_a_peer_without_a_first_pose_is_one_clear_error(capture, tmp_path, capsys):
    from lift_nb.cli import main

    bare, _ = capture
    rc = main(["track", str(bare), "--method", "icp", "--depth-source", "gt", "--out", str(tmp_path / "icp")])
    err = capsys.readouterr().err
    assert rc != 0 and "cannot define the object frame" in err and "Traceback" not in err
