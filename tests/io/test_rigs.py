"""Rigs other than 9×9: 5×5, 7×9 with separate row and column spacings, even counts (docs/conventions.md).

The expected view positions are written out here from the convention (view (s, t) at
((t − T//2)·b_x, (s − S//2)·b_y, 0)), not taken from lift_nb.lightfield.ideal_rig_poses.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.io import LiftSequence, read_grid_folder, read_hci_scene, write_lift_sequence
from lift_nb.io.images import write_rgb
from lift_nb.lightfield import LightField, ideal_rig_poses
from lift_nb.synthetic.procedural import ProceduralScene, default_pose

RIGS = [((5, 5), 0.005, None), ((7, 9), 0.005, 0.008), ((4, 6), 0.006, 0.004)]


def expected_centres(S, T, bx, by):
    """(S, T, 3) view centres by the convention, computed view by view."""
    sc, tc = S // 2, T // 2
    out = np.zeros((S, T, 3))
    for s in range(S):
        for t in range(T):
            out[s, t] = [(t - tc) * bx, (s - sc) * by, 0.0]
    return out


@pytest.mark.parametrize("views,bx,by", RIGS)
def test_ideal_rig_positions_and_centre(views, bx, by):
    S, T = views
    P = ideal_rig_poses(S, T, bx, by)
    assert P.shape == (S, T, 4, 4)
    assert np.allclose(P[..., :3, 3], expected_centres(S, T, bx, by if by is not None else bx))
    assert np.allclose(P[..., :3, :3], np.eye(3))
    lf = LightField(np.zeros((S, T, 8, 10, 3), np.float32), np.diag([50.0, 50.0, 1.0]), bx, poses=P)
    # The centre view is the identity, also for even counts (the view just past the middle).
    assert lf.centre_index == (S // 2, T // 2)
    assert np.allclose(P[lf.centre_index], np.eye(4))
    assert lf.spacing == pytest.approx((by if by is not None else bx, bx))
    if views == (4, 6):
        assert lf.centre_index == (2, 3)
        assert lf.view_offsets()[0, 0].tolist() == [-2, -3] and lf.view_offsets()[-1, -1].tolist() == [1, 2]


def _scene(views, bx, by, size=(40, 30)):
    return ProceduralScene(size=size, views=views, baseline=bx, y_spacing=by, supersample=1)


@pytest.mark.parametrize("views,bx,by", RIGS)
def test_lift_round_trip_keeps_poses_and_spacings(tmp_path, views, bx, by):
    scene = _scene(views, bx, by)
    poses = np.stack([default_pose(), default_pose(0.52)])
    frames = [scene.render(P) for P in poses]
    base = np.eye(4)
    base[:3, 3] = [0.1, -0.2, 0.3]  # a centre camera that is not the base frame
    write_lift_sequence(tmp_path / "seq", frames, obj_to_cam=poses, camera_to_base=base)
    meta = json.loads((tmp_path / "seq" / "metadata.json").read_text())
    S, T = views
    assert meta["n_views"] == [S, T] and meta["x_spacing"] == pytest.approx(bx)
    if by is None:
        assert "y_spacing" not in meta  # a square rig's metadata stays as the dataset's
    else:
        assert meta["y_spacing"] == pytest.approx(by)
    seq = LiftSequence(tmp_path / "seq")
    byy = bx if by is None else by
    assert (seq.S, seq.T) == views and seq.spacing == pytest.approx((byy, bx))
    assert seq.centre_index == (S // 2) * T + T // 2
    assert np.allclose(seq.rig_poses[..., :3, 3], expected_centres(S, T, bx, byy), atol=1e-9)
    assert np.allclose(seq.obj_to_cam, poses, atol=1e-9)
    lf = seq[1]
    assert lf.spacing == pytest.approx((byy, bx))
    assert lf.vertical_step_ratio == pytest.approx(byy / bx)
    assert np.allclose(lf.images, frames[1].images, atol=1 / 255)


def test_reader_checks_the_row_spacing(tmp_path):
    lf = _scene((5, 7), 0.005, 0.008).render(default_pose())
    root = tmp_path / "seq"
    write_lift_sequence(root, [lf])
    meta_path = root / "metadata.json"
    meta = json.loads(meta_path.read_text())
    # y_spacing missing: the rows are where a square rig would not put them.
    del meta["y_spacing"]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(LiftDataError, match="y_spacing"):
        LiftSequence(root)
    # y_spacing wrong (in millimetres).
    meta["y_spacing"] = 8.0
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(LiftDataError, match="vertically"):
        LiftSequence(root)
    meta["y_spacing"] = 0.008
    meta["centre_view"] = [2, 2]  # the writer's convention is [S // 2, T // 2] = [2, 3]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(LiftDataError, match="centre_view"):
        LiftSequence(root)
    meta["centre_view"] = [2, 3]
    meta_path.write_text(json.dumps(meta))
    assert LiftSequence(root).spacing == pytest.approx((0.008, 0.005))


def _warp(view, dy, dx):
    """Sample view at (x + dx, y + dy) per pixel (bilinear)."""
    import cv2

    H, W = dx.shape
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    return cv2.remap(view, (xs + dx).astype(np.float32), (ys + dy).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def test_disparity_shifts_explain_the_parallax_of_a_7x9_rig():
    """With the exact depth, d = f·b_x/Z and the shifts of LightField.disparity_shifts warp every view
    onto the centre one; a square-rig assumption (row shift = d) does not for b_y ≠ b_x."""
    lf = ProceduralScene(size=(64, 48), views=(7, 9), baseline=0.005, y_spacing=0.009, supersample=2).render(
        default_pose(0.35))
    d = lf.depth_to_disparity(lf.depth)
    shifts = lf.disparity_shifts()
    c = lf.centre_view()
    inner = np.zeros(d.shape, bool)
    inner[8:-8, 8:-8] = True
    for s, t in [(0, 0), (6, 8), (0, 4), (3, 0), (6, 2)]:
        dy, dx = shifts[s, t]
        # A point at centre pixel p appears at p + (dx, dy)·d in view (s, t).
        # (median: the disoccluded pixels beside the box, up to 11 px wide here, cannot match)
        err = np.median(np.abs(_warp(lf.images[s, t], dy * d, dx * d) - c)[inner])
        wrong = np.median(np.abs(_warp(lf.images[s, t], -(s - 3) * d, dx * d) - c)[inner])
        assert err < 0.015, (s, t, err)
        if s != 3:
            assert wrong > 5 * err, (s, t, err, wrong)


def test_hci_reader_takes_the_grid_from_parameters(tmp_path):
    S, T, W, H = 5, 7, 12, 10
    rng = np.random.default_rng(0)
    for k in range(S * T):
        write_rgb(tmp_path / f"input_Cam{k:03d}.png", rng.uniform(0, 1, (H, W, 3)).astype(np.float32))
    (tmp_path / "parameters.cfg").write_text(
        "[intrinsics]\nfocal_length_mm = 100\nsensor_size_mm = 35\nimage_resolution_x_px = 12\n"
        "image_resolution_y_px = 10\n[extrinsics]\nnum_cams_x = 7\nnum_cams_y = 5\nbaseline_mm = 20\n"
        "focus_distance_m = 3.5\n")
    lf = read_hci_scene(tmp_path)
    assert lf.images.shape == (S, T, H, W, 3) and lf.centre_index == (2, 3)
    assert np.allclose(lf.poses[..., :3, 3], expected_centres(S, T, 0.02, 0.02))
    from lift_nb.io.images import read_rgb

    assert np.array_equal(lf.subview(1, 4), read_rgb(tmp_path / f"input_Cam{1 * T + 4:03d}.png"))


def test_uncalibrated_grid_has_a_unit_vertical_step_ratio(tmp_path):
    for r in (1, 2, 3, 4):
        for c in (1, 2, 3):
            write_rgb(tmp_path / f"scene_{r:02d}_{c:02d}.png", np.full((6, 8, 3), 0.1 * r, np.float32))
    lf = read_grid_folder(tmp_path)
    assert (lf.S, lf.T) == (4, 3) and lf.centre_index == (2, 1)
    assert lf.vertical_step_ratio == 1.0
    assert np.allclose(lf.disparity_shifts()[0, 0], [2.0, 1.0])
