"""The generator on rigs other than 9×9 (a 5×5 and a 7×9 rig with row spacing ≠ column spacing), and the
revisit / long motions of the suite.

Expected geometry is computed here from the convention (view (s, t) at ((t − T//2)·b_x, (s − S//2)·b_y,
0) in the centre camera frame, pinhole K) and from the files a user gets, not from the renderer.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lift_nb.geometry import invert_rigid, rotation_angle_deg
from lift_nb.io import LiftSequence
from lift_nb.io.mesh import read_mesh
from lift_nb.synthetic import SUITE, SequenceSpec, generate_sequence
from lift_nb.synthetic.motion import MOTIONS, motion_metadata

BX, BY = 0.005, 0.008  # the 7×9 rig: columns 5 mm, rows 8 mm apart


def expected_centres(S, T, bx, by):
    sc, tc = S // 2, T // 2
    return np.array([[[(t - tc) * bx, (s - sc) * by, 0.0] for t in range(T)] for s in range(S)])


@pytest.fixture(scope="module")
def rig79(tmp_path_factory):
    root = tmp_path_factory.mktemp("rig79")
    spec = SequenceSpec("box_diffuse_slide", size=(80, 60), frames=1, views=(7, 9), seed=3, baseline=BX,
                        y_spacing=BY)
    generate_sequence(spec, root / "seq")
    return LiftSequence(root / "seq")


@pytest.fixture(scope="module")
def revisit55(tmp_path_factory):
    """A 5×5 revisit made through the command line (3 frames: out, and back at frame 2)."""
    from lift_nb.cli import main

    out = tmp_path_factory.mktemp("rig55") / "seq"
    assert main(["generate", "box_diffuse_revisit", "--out", str(out), "--views", "5", "5", "--size", "48", "36",
                 "--frames", "3", "--baseline", "0.006", "--y-spacing", "0.004", "--quiet"]) == 0
    return LiftSequence(out)


def _project(K, P):
    return np.stack([K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2], K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]], 1)


# ---- rigs ----------------------------------------------------------------------------------------
def test_7x9_rig_round_trips(rig79):
    seq = rig79
    meta = json.loads((seq.root / "metadata.json").read_text())
    assert meta["n_views"] == [7, 9] and meta["x_spacing"] == BX and meta["y_spacing"] == BY
    assert meta["centre_view"] == [3, 4]
    assert seq.spacing == (BY, BX)
    assert np.allclose(seq.rig_poses[..., :3, 3], expected_centres(7, 9, BX, BY), atol=1e-9)
    assert np.allclose(seq.rig_poses[..., :3, :3], np.eye(3), atol=1e-9)
    lf = seq[0]
    assert lf.images.shape[:2] == (7, 9) and lf.spacing == pytest.approx((BY, BX))
    assert lf.vertical_step_ratio == pytest.approx(BY / BX)


def test_5x5_rig_from_the_command_line(revisit55):
    seq = revisit55
    assert (seq.S, seq.T) == (5, 5) and seq.spacing == pytest.approx((0.004, 0.006))
    assert np.allclose(seq.rig_poses[..., :3, 3], expected_centres(5, 5, 0.006, 0.004), atol=1e-9)
    assert seq.image_size() == (48, 36) and len(seq) == 3


def test_every_view_sees_the_object_where_the_pinhole_model_puts_it(rig79):
    """The mask in each of the 63 views is the projected convex hull of object.ply (at the ground-truth
    pose, through that view's camera): same centroid within a fraction of a pixel. With the rows at a
    square rig's spacing the outer rows would be off by 3·(b_y − b_x)·f/Z ≈ 3 px."""
    import cv2

    seq = rig79
    V, _ = read_mesh(seq.mesh_path)
    K = seq.K
    masks = seq.read_masks(0)
    for s in range(seq.S):
        for t in range(seq.T):
            centre = np.array([(t - 4) * BX, (s - 3) * BY, 0.0])  # the view's camera centre, by the convention
            P = V @ seq.obj_to_cam[0][:3, :3].T + seq.obj_to_cam[0][:3, 3] - centre
            uv = _project(K, P)
            hull = np.zeros(masks.shape[2:], np.uint8)
            cv2.fillConvexPoly(hull, cv2.convexHull(np.round(uv * 16).astype(np.int32)), 1, cv2.LINE_8, 4)
            m = masks[s, t]
            ys, xs = np.nonzero(m)
            hy, hx = np.nonzero(hull)
            assert abs(xs.mean() - hx.mean()) < 0.35 and abs(ys.mean() - hy.mean()) < 0.35, (s, t)
            iou = (m & hull.astype(bool)).sum() / (m | hull.astype(bool)).sum()
            assert iou > 0.9, (s, t, iou)


def test_sh_init_rays_follow_the_rig_geometry(rig79):
    """SH initialisation's rays of the 7×9 light field read from disk: the directions are X − c_v with
    c_v by the convention, the pixels are the pinhole projections, and the diffuse box's colour sampled
    along them agrees across the views (as it cannot if the views were misplaced)."""
    from lift_nb.fitting.config import SHInitConfig
    from lift_nb.fitting.sh_init import observe_rays
    from lift_nb.geometry import unproject

    seq = rig79
    lf = seq.load(0)
    depth = seq.read_depth(0, "gt")
    m = lf.centre_mask()
    import cv2

    inner = cv2.erode(m.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & (depth > 0)
    ys, xs = np.nonzero(inner)
    pick = np.random.default_rng(0).choice(len(xs), 60, replace=False)
    pix = np.stack([xs[pick], ys[pick]], 1).astype(np.float64)
    X = unproject(pix, depth[ys[pick], xs[pick]].astype(np.float64), lf.K)
    rays = observe_rays(lf, X, None, SHInitConfig())
    c = expected_centres(7, 9, BX, BY).reshape(-1, 3)  # (V, 3)
    d = X[:, None, :] - c[None]
    assert np.allclose(rays.dirs, d / np.linalg.norm(d, axis=-1, keepdims=True), atol=1e-6)
    proj = np.stack([_project(lf.K, X - cv) for cv in c], 1)  # (N, V, 2)
    assert np.allclose(rays.pixels, proj, atol=1e-6)
    # Every ray of a point hits the box, and (depth rounded to mm) the colours agree across views.
    seen = rays.weights > 0
    assert seen.mean() > 0.9
    spread = np.median(np.abs(rays.colors - np.median(rays.colors, axis=1, keepdims=True))[seen])
    between = np.median(np.abs(rays.colors[:, lf.flat_index(3, 4)] - np.median(rays.colors[:, lf.flat_index(3, 4)], 0)))
    assert spread < 0.25 * between and spread < 0.03, (spread, between)


# ---- the revisit and long motions ------------------------------------------------------------------
LO, HI = np.array([-0.045, -0.03, -0.07]), np.array([0.045, 0.03, 0.07])  # a tea-box-sized object
CORNERS = np.array([[x, y, z] for x in (LO[0], HI[0]) for y in (LO[1], HI[1]) for z in (LO[2], HI[2])])


def _steps(P):
    """Per-frame rotation (deg) and translation (m) of the object centre between consecutive poses."""
    rel = P[1:] @ np.linalg.inv(P[:-1])
    return rotation_angle_deg(rel[:, :3, :3]), np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)


def test_revisit_returns_along_the_same_path():
    n = 41
    P = MOTIONS["revisit"](n, LO, HI)
    assert P.shape == (n, 4, 4)
    meta = motion_metadata("revisit", n)
    r = meta["return_frame"]
    assert r == 40
    assert np.allclose(P[r], P[0], atol=1e-12)
    for i in range(n):  # the way back is the way out, reversed
        assert np.allclose(P[r - i], P[i], atol=1e-12)
    away = rotation_angle_deg(P[:, :3, :3] @ P[0, :3, :3].T)
    assert 40 <= away.max() <= 60 and meta["revisit_angle_deg"] == pytest.approx(away.max())
    assert int(np.argmax(away)) == 20
    rot, tr = _steps(P)
    assert rot.max() < 4.5 and tr.max() < 0.002
    assert np.all(P[:, 2, 3] == P[0, 2, 3])  # stays on the table
    # Fewer frames: never faster than the 41-frame sequence, still back at the end.
    P9 = MOTIONS["revisit"](9, LO, HI)
    assert np.allclose(P9[8], P9[0]) and _steps(P9)[0].max() < 4.5
    assert motion_metadata("revisit", 9)["return_frame"] == 8


def test_long_motion_is_slow_smooth_and_mixed():
    n = 100
    P = MOTIONS["long"](n, LO, HI)
    rot, tr = _steps(P)
    assert rot.max() < 3.5 and tr.max() < 0.003
    # smooth: the per-frame motion changes little from one frame to the next
    rel = P[1:] @ np.linalg.inv(P[:-1])
    acc = rel[1:] @ np.linalg.inv(rel[:-1])
    assert rotation_angle_deg(acc[:, :3, :3]).max() < 0.3
    assert np.abs(np.diff(P[:, :3, 3], n=2, axis=0)).max() < 3e-4
    # mixed: it turns, tips and moves in x and y over the sequence
    yaw = np.degrees(np.arctan2(P[:, 1, 0], P[:, 0, 0]))
    tip = np.degrees(np.arccos(np.clip(P[:, 2, 2], -1, 1)))
    assert np.ptp(yaw) > 60 and 3 < tip.max() < 5
    assert np.ptp(P[:, 0, 3]) > 0.04 and np.ptp(P[:, 1, 3]) > 0.015
    # the object rests on the table (a corner at z = 0) and never goes through it
    z = np.einsum("nij,kj->nki", P[:, :3, :3], CORNERS)[..., 2] + P[:, None, 2, 3]
    assert z.min() > -1e-9 and np.abs(z.min(axis=1)).max() < 1e-9
    assert motion_metadata("long", n) == {}


def test_suite_presets_for_revisit_and_long():
    assert {"box_diffuse_revisit", "box_shiny_revisit", "teabox_diffuse_long"} <= set(SUITE)
    rv = SequenceSpec.preset("box_shiny_revisit")
    lg = SequenceSpec.preset("teabox_diffuse_long")
    assert (rv.frames, rv.size, rv.views) == (41, (200, 150), (9, 9))
    assert (lg.frames, lg.size) == (100, (200, 150))
    assert SequenceSpec.preset("box_diffuse_slide").size == (320, 240)
    assert SequenceSpec.preset("box_diffuse_revisit", "tiny").frames == 4
    assert SequenceSpec.preset("box_diffuse_revisit", frames=9).frames == 9
    # A square rig's key is the one from before y_spacing existed (no regeneration of old folders).
    assert "y_spacing" not in SequenceSpec("box_diffuse_slide").key()
    assert SequenceSpec("box_diffuse_slide", y_spacing=0.004).key()["y_spacing"] == 0.004
    from lift_nb.errors import LiftDataError

    with pytest.raises(LiftDataError, match="millimetres"):
        SequenceSpec("box_diffuse_slide", y_spacing=5.0)


def test_generated_revisit_is_back_at_the_start(revisit55):
    seq = revisit55
    meta = json.loads((seq.root / "metadata.json").read_text())
    assert meta["motion"] == "revisit" and meta["return_frame"] == 2
    assert np.allclose(seq.obj_to_cam[2], seq.obj_to_cam[0], atol=1e-9)
    assert not np.allclose(seq.obj_to_cam[1], seq.obj_to_cam[0], atol=1e-4)
    assert np.array_equal(seq.read_masks(2), seq.read_masks(0))
    assert np.abs(seq.read_views(2) - seq.read_views(0)).mean() < 0.01  # camera noise only
    assert np.allclose(invert_rigid(seq.obj_to_cam[0]) @ seq.obj_to_cam[2], np.eye(4), atol=1e-9)
