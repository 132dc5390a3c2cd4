import json

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.geometry import make_pose, rotvec_to_matrix
from lift_nb.io import LiftSequence, open_any, write_lift_sequence
from lift_nb.io.images import write_rgb
from lift_nb.lightfield import LightField
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence
from lift_nb.testing import random_poses

K = np.array([[60.0, 0, 7.5], [0, 61.0, 5.5], [0, 0, 1]])


def _frames(n=3, S=3, T=3, H=12, W=16, seed=0):
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n):
        # Values on the 8-bit grid survive the PNG round trip exactly.
        img = rng.integers(0, 256, (S, T, H, W, 3)).astype(np.float32) / 255
        # Plausible object masks (a random blob inside the image; opening refuses empty, full or
        # inverted ones), random inside so the round trip is still tested bit for bit.
        masks = np.zeros((S, T, H, W), bool)
        masks[..., 2:H - 2, 3:W - 3] = rng.random((S, T, H - 4, W - 6)) > 0.3
        depth = np.round(rng.uniform(0.3, 0.8, (H, W)), 3).astype(np.float32)
        frames.append(LightField(img, K, 0.005, masks=masks, depth=depth))
    return frames


def _poses(n, seed=1):
    return random_poses(n, seed, rot_std=0.5, trans_std=0.1, centre=(0, 0, 0.5))


def test_round_trip_is_exact(tmp_path):
    frames = _frames()
    obj = _poses(3)
    base = make_pose(rotvec_to_matrix([0.1, 0.2, -0.3]), [1.0, 2.0, 0.5])
    write_lift_sequence(tmp_path / "seq", frames, obj_to_cam=obj, camera_to_base=base, prompt="jug")
    seq = LiftSequence(tmp_path / "seq")
    assert (seq.S, seq.T, len(seq)) == (3, 3, 3)
    assert np.array_equal(seq.K, K) and seq.baseline == 0.005 and seq.prompt == "jug"
    assert np.allclose(seq.obj_to_cam, obj, atol=1e-10)
    assert np.allclose(seq.rig_poses, frames[0].poses, atol=1e-10)
    for i, lf in enumerate(seq):
        assert np.array_equal(lf.images, frames[i].images)
        assert np.array_equal(lf.masks, frames[i].masks)
        assert np.allclose(lf.depth, frames[i].depth, atol=5e-4)  # mm quantisation
        assert lf.meta["frame"] == i


def test_files_match_the_reference_layout(tmp_path):
    write_lift_sequence(tmp_path / "s", _frames(2), obj_to_cam=_poses(2), prompt="box")
    root = tmp_path / "s"
    meta = json.loads((root / "metadata.json").read_text())
    assert meta["n_views"] == [3, 3] and meta["x_spacing"] == 0.005
    assert sorted(p.name for p in (root / "camera_poses").iterdir())[0] == "0000.txt"
    assert len(list((root / "camera_poses").iterdir())) == 9
    assert (root / "LF_0001" / "0008.png").is_file() and (root / "LF_0000" / "masks" / "0004.png").is_file()
    assert (root / "object_poses" / "0001.txt").is_file() and (root / "depth" / "0001.png").is_file()
    assert np.loadtxt(root / "camera_matrix.txt").shape == (3, 3)


def test_frames_load_lazily(tmp_path):
    write_lift_sequence(tmp_path / "s", _frames(3), obj_to_cam=_poses(3))
    # Opening decodes no image (it reads the PNG headers only): a later frame's view whose data is
    # cut short after a valid header only breaks that frame.
    p = tmp_path / "s" / "LF_0002" / "0003.png"
    p.write_bytes(p.read_bytes()[:40])
    seq = LiftSequence(tmp_path / "s")
    assert seq[0].images.shape == (3, 3, 12, 16, 3)
    with pytest.raises(LiftDataError, match="0003.png"):
        seq[2]


def test_procedural_sequence_geometry(tmp_path):
    scene = ProceduralScene(size=(48, 36), views=(3, 3))
    poses = procedural_trajectory(2)
    write_procedural_sequence(tmp_path / "p", 2, scene, poses)
    seq = open_any(tmp_path / "p")
    assert seq.mesh_path is not None and np.allclose(seq.obj_to_cam, poses, atol=1e-9)
    lf = seq[1]
    # Mesh vertices projected with the GT pose fall inside the object's mask bounding box.
    from lift_nb.io.mesh import read_mesh_vertices

    V = read_mesh_vertices(seq.mesh_path)
    X = V @ poses[1][:3, :3].T + poses[1][:3, 3]
    uv = (X @ seq.K.T)[:, :2] / X[:, 2:]
    ys, xs = np.nonzero(lf.centre_mask())
    assert xs.min() - 1.5 <= uv[:, 0].min() and uv[:, 0].max() <= xs.max() + 1.5
    assert ys.min() - 1.5 <= uv[:, 1].min() and uv[:, 1].max() <= ys.max() + 1.5


# --- bad input: each broken fixture gives a clear LiftDataError naming the path -----------------

@pytest.fixture
def good(tmp_path):
    write_lift_sequence(tmp_path / "seq", _frames(2), obj_to_cam=_poses(2))
    return tmp_path / "seq"


def test_missing_folder(tmp_path):
    with pytest.raises(LiftDataError, match="does not exist"):
        LiftSequence(tmp_path / "nope")


def test_missing_camera_matrix(good):
    (good / "camera_matrix.txt").unlink()
    with pytest.raises(LiftDataError, match="camera_matrix.txt.*missing"):
        LiftSequence(good)


def test_malformed_matrix(good):
    (good / "camera_matrix.txt").write_text("1 2 3\n4 five 6\n")
    with pytest.raises(LiftDataError, match="camera_matrix.txt.*numeric"):
        LiftSequence(good)
    (good / "camera_matrix.txt").write_text("1 2\n3 4\n")
    with pytest.raises(LiftDataError, match="3x3"):
        LiftSequence(good)


def test_malformed_json(good):
    (good / "metadata.json").write_text('{"n_views": [3, 3], ')
    with pytest.raises(LiftDataError, match="metadata.json.*not valid JSON"):
        LiftSequence(good)
    (good / "metadata.json").write_text('{"n_views": [3], "x_spacing": 0.005}')
    with pytest.raises(LiftDataError, match="n_views"):
        LiftSequence(good)
    (good / "metadata.json").write_text('{"n_views": [3, 3], "x_spacing": -1}')
    with pytest.raises(LiftDataError, match="x_spacing"):
        LiftSequence(good)


def test_view_count_not_st(good):
    (good / "LF_0001" / "0005.png").unlink()
    with pytest.raises(LiftDataError, match=r"LF_0001.*expected S\*T = 9 subview PNGs, found 8"):
        LiftSequence(good)


def test_camera_pose_count(good):
    (good / "camera_poses" / "0008.txt").unlink()
    with pytest.raises(LiftDataError, match="camera_poses.*found 8"):
        LiftSequence(good)


def test_mixed_image_sizes(good):
    # Refused when the sequence is opened (PNG headers), not at the frame that has it.
    write_rgb(good / "LF_0001" / "0004.png", np.zeros((10, 16, 3)))
    with pytest.raises(LiftDataError, match="LF_0001/0004.png: view size 16x10 differs from 16x12"):
        LiftSequence(good)


def test_unreadable_png(good):
    (good / "LF_0000" / "0002.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(LiftDataError, match="0002.png.*cannot decode"):
        LiftSequence(good)[0]


def test_sixteen_bit_and_grey_and_rgba_are_handled(good):
    import cv2

    p = good / "LF_0000" / "0001.png"
    img16 = (np.random.default_rng(0).random((12, 16, 3)) * 65535).astype(np.uint16)
    cv2.imwrite(str(p), img16)
    lf = LiftSequence(good)[0]
    assert np.allclose(lf.images[0, 1], img16[..., ::-1] / 65535.0, atol=1e-6)
    cv2.imwrite(str(p), np.full((12, 16), 128, np.uint8))
    assert np.allclose(LiftSequence(good)[0].images[0, 1], 128 / 255)
    rgba = np.zeros((12, 16, 4), np.uint8)
    rgba[..., 2] = 255  # red in BGRA
    rgba[..., 3] = 7
    cv2.imwrite(str(p), rgba)
    assert np.allclose(LiftSequence(good)[0].images[0, 1], [1, 0, 0])


def test_float_image_is_refused(good):
    import cv2

    # A 32-bit float image (here TIFF bytes behind a .png name: decoders go by content) is refused.
    p = good / "LF_0000" / "0001.png"
    ok, buf = cv2.imencode(".tiff", np.zeros((12, 16, 3), np.float32))
    assert ok
    buf.tofile(str(p))
    with pytest.raises(LiftDataError, match="0001.png.*unsupported pixel type float32"):
        LiftSequence(good)[0]


def test_non_rigid_poses(good):
    np.savetxt(good / "object_poses" / "0001.txt", np.diag([2.0, 1, 1, 1]))
    with pytest.raises(LiftDataError, match="0001.txt.*not a rigid transform"):
        LiftSequence(good)
    np.savetxt(good / "object_poses" / "0001.txt", np.eye(4))
    bad = np.eye(4)
    bad[3] = [0, 0, 1, 1]
    np.savetxt(good / "camera_poses" / "0003.txt", bad)
    with pytest.raises(LiftDataError, match="0003.txt.*rigid"):
        LiftSequence(good)


def test_missing_object_pose_for_a_frame(good):
    (good / "object_poses" / "0001.txt").unlink()
    with pytest.raises(LiftDataError, match="0001.txt.*missing"):
        LiftSequence(good)


def test_no_frames(tmp_path, good):
    import shutil

    for f in good.glob("LF_*"):
        shutil.rmtree(f)
    with pytest.raises(LiftDataError, match="no LF_xxxx"):
        LiftSequence(good)


def test_depth_must_be_16_bit(good):
    write_rgb(good / "depth" / "0000.png", np.zeros((12, 16, 3)))
    with pytest.raises(LiftDataError, match="depth.*0000.png"):
        LiftSequence(good)[0]


def test_open_any_rejects_unknown_folder(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(LiftDataError, match="not a LiFT sequence"):
        open_any(tmp_path / "x")
