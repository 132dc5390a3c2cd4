"""The generator's ground truth, checked against independent computations on small sequences.

Everything here is computed from the files a user gets (camera_matrix.txt, camera_poses/,
object_poses/, object.ply, the PNGs), not from the renderer's internals.
"""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.geometry import invert_rigid
from lift_nb.io import LiftSequence
from lift_nb.io.mesh import read_mesh
from lift_nb.synthetic import SequenceSpec, generate_sequence, parse_scene, scene_names


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """box_diffuse_slide and box_shiny_slide at 112x84, 2 frames, same seed, on a 3x3 rig with a
    20 mm baseline (the outer views sit where a 9x9 rig's corners do, at a ninth of the cost)."""
    root = tmp_path_factory.mktemp("synth")
    out = {}
    for name in ("box_diffuse_slide", "box_shiny_slide"):
        generate_sequence(SequenceSpec(name, size=(112, 84), frames=2, views=(3, 3), seed=3, baseline=0.02),
                          root / name)
        out[name] = LiftSequence(root / name)
    return out


@pytest.fixture(scope="module")
def sensor_pair(tmp_path_factory):
    """The same pair at 192x144 with only the centre view (the sensor needs resolution, not views)."""
    root = tmp_path_factory.mktemp("sensor")
    out = {}
    for name in ("box_diffuse_slide", "box_shiny_slide"):
        generate_sequence(SequenceSpec(name, size=(192, 144), frames=2, views=(1, 1), seed=3), root / name)
        out[name] = LiftSequence(root / name)
    return out


def _project(K, P):
    return np.stack([K[0, 0] * P[:, 0] / P[:, 2] + K[0, 2], K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]], 1)


def test_folder_has_every_file_of_the_format(pair):
    seq = pair["box_diffuse_slide"]
    root = seq.root
    n = len(seq)
    assert n == 2 and (seq.S, seq.T) == (3, 3) and seq.baseline == pytest.approx(0.02)
    for f in ("camera_matrix.txt", "metadata.json", "gdino_prompt.txt", "object.ply", "generation.json"):
        assert (root / f).is_file(), f
    assert len(list((root / "camera_poses").glob("*.txt"))) == 9
    for sub in ("object_poses", "depth", "depth_gt"):
        assert sorted(p.stem for p in (root / sub).iterdir()) == [f"{i:04d}" for i in range(n)], sub
    assert seq.has_masks and seq.prompt == "box"
    lf = seq[0]
    assert lf.images.shape == (3, 3, 84, 112, 3) and lf.masks.shape == (3, 3, 84, 112)
    # The rig is ideal: subview (s, t) sits at ((t - 1) b, (s - 1) b, 0) in the centre frame.
    assert np.allclose(seq.rig_poses[0, 2, :3, 3], [0.02, -0.02, 0.0], atol=1e-9)
    assert np.allclose(seq.rig_poses[..., :3, :3], np.eye(3), atol=1e-9)


def test_mesh_projected_with_ground_truth_fills_the_masks(pair):
    """Every mesh vertex projects inside the object's mask in every subview, and the mask lies inside
    the projected mesh (the box is convex: its silhouette is the hull of its projected vertices)."""
    import cv2

    seq = pair["box_diffuse_slide"]
    V, _ = read_mesh(seq.mesh_path)
    K = seq.K
    for i in range(len(seq)):
        masks = seq.read_masks(i)
        for s in range(seq.S):
            for t in range(seq.T):
                cam_from_obj = invert_rigid(seq.rig_poses[s, t]) @ seq.obj_to_cam[i]
                uv = _project(K, V @ cam_from_obj[:3, :3].T + cam_from_obj[:3, 3])
                m = masks[s, t]
                grown = cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
                x, y = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
                inside = (x >= 0) & (x < m.shape[1]) & (y >= 0) & (y < m.shape[0])
                assert inside.mean() > 0.8
                assert grown[y[inside], x[inside]].mean() > 0.99, (i, s, t)
                hull = np.zeros(m.shape, np.uint8)
                cv2.fillConvexPoly(hull, cv2.convexHull(np.round(uv).astype(np.int32)), 1)
                hull = cv2.dilate(hull, np.ones((3, 3), np.uint8)).astype(bool)
                assert (m & ~hull).sum() <= 2, (i, s, t)
                assert m.sum() > 0.8 * hull.sum() - 4 * np.sqrt(hull.sum())  # and it is not much smaller


def test_depth_gt_matches_the_mesh(pair):
    """Ray cast object.ply at the ground-truth pose ourselves: the depth_gt PNG agrees within mm rounding."""
    import open3d as o3d

    seq = pair["box_diffuse_slide"]
    V, F = read_mesh(seq.mesh_path)
    W, H = seq.image_size()
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    d = np.stack([(xs - seq.K[0, 2]) / seq.K[0, 0], (ys - seq.K[1, 2]) / seq.K[1, 1], np.ones_like(xs)], -1)
    for i in range(len(seq)):
        T = seq.obj_to_cam[i]
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor((V @ T[:3, :3].T + T[:3, 3]).astype(np.float32)),
                            o3d.core.Tensor(F.astype(np.uint32)))
        rays = np.concatenate([np.zeros_like(d), d], -1).reshape(-1, 6).astype(np.float32)
        z = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(H, W)  # |d_z| = 1: t is depth
        gt = seq.read_depth(i, "gt")
        hit = np.isfinite(z)
        assert hit.sum() > 500
        err = np.abs(gt[hit] - z[hit])
        # Rounding to whole millimetres (+ float32) everywhere the mesh is the nearest surface.
        assert np.quantile(err, 0.99) <= 0.0006 and err.max() < 0.002
        assert np.all(gt[~hit] > 0.2)  # the set fills the rest of the view


def test_subviews_shift_by_disparity_f_b_over_z_with_the_documented_sign(pair):
    """A textured surface point at (x, y) in the centre view appears at (x - dt·d, y - ds·d) in view
    (s, t), d = f·b/Z; sampling the other way round (+dt·d) gives a clearly worse match."""
    import cv2

    seq = pair["box_diffuse_slide"]
    lf = seq[1]
    Z = seq.read_depth(1, "gt")
    f, b = seq.K[0, 0], seq.baseline
    sc, tc = seq.S // 2, seq.T // 2
    centre = lf.images[sc, tc]
    inner = cv2.erode(lf.masks[sc, tc].astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    ys, xs = np.nonzero(inner)
    d = f * b / Z[ys, xs]
    for (s, t) in ((sc, tc + 1), (sc - 1, tc), (0, 2)):
        ds, dt = s - sc, t - tc
        view = lf.images[s, t]

        def residual(sign):
            mx = (xs - sign * dt * d).astype(np.float32).reshape(-1, 1)
            my = (ys - sign * ds * d).astype(np.float32).reshape(-1, 1)
            warped = cv2.remap(view, mx, my, cv2.INTER_LINEAR).reshape(-1, 3)
            return np.abs(warped - centre[ys, xs]).mean()

        good, bad = residual(+1), residual(-1)
        assert good < 0.03, (s, t, good)
        assert bad > 2 * good, (s, t, good, bad)


def test_shiny_highlights_change_across_subviews_more_than_diffuse(pair):
    """View dependence: after undoing the disparity, the shiny box differs between subviews far more
    than the matte one (same geometry, textures and noise)."""
    import cv2

    res = {}
    for name, seq in pair.items():
        lf = seq[1]
        Z = seq.read_depth(1, "gt")
        f, b = seq.K[0, 0], seq.baseline
        inner = cv2.erode(lf.masks[1, 1].astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
        ys, xs = np.nonzero(inner)
        d = f * b / Z[ys, xs]
        warped = []
        for s, t in ((0, 0), (0, 2), (2, 0), (2, 2)):
            mx = (xs - (t - 1) * d).astype(np.float32).reshape(-1, 1)
            my = (ys - (s - 1) * d).astype(np.float32).reshape(-1, 1)
            warped.append(cv2.remap(lf.images[s, t], mx, my, cv2.INTER_LINEAR).reshape(-1, 3))
        res[name] = float(np.mean([np.abs(warped[0] - warped[3]).mean(), np.abs(warped[1] - warped[2]).mean()]))
    assert res["box_shiny_slide"] > 1.3 * res["box_diffuse_slide"], res


def test_material_pair_differs_only_in_the_object(pair):
    a, b = pair["box_diffuse_slide"], pair["box_shiny_slide"]
    assert np.allclose(a.obj_to_cam, b.obj_to_cam) and np.allclose(a.camera_poses, b.camera_poses)
    for i in range(len(a)):
        ma, mb = a.read_masks(i), b.read_masks(i)
        assert np.array_equal(ma, mb)
        va, vb = a.read_views(i), b.read_views(i)
        import cv2

        far = np.stack([~cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
                        for m in ma.reshape(-1, *ma.shape[2:])]).reshape(ma.shape)
        assert np.abs(va - vb)[far].max() <= 1.5 / 255  # background (incl. shadows) identical
        assert np.abs(va - vb)[ma].mean() > 0.03        # the object itself looks different


def test_sensor_depth_fails_on_the_shiny_box(sensor_pair):
    """Active stereo sees the matte box's dots; the shiny box mirrors them away (holes / wrong depth)."""
    stats = {}
    for name, seq in sensor_pair.items():
        bad, valid = [], []
        for i in range(len(seq)):
            m = seq.read_masks(i)[0, 0]
            d, gt = seq.read_depth(i, "sensor")[m], seq.read_depth(i, "gt")[m]
            ok = d > 0
            valid.append(ok.mean())
            # Wrong: missing, or more than 1 cm off.
            bad.append(np.mean(~ok | (np.abs(d - gt) > 0.01)))
        stats[name] = (float(np.mean(valid)), float(np.mean(bad)))
    (v_d, bad_d), (v_s, bad_s) = stats["box_diffuse_slide"], stats["box_shiny_slide"]
    assert v_d > 0.75 and bad_d < 0.3, stats
    assert bad_s > bad_d + 0.3, stats
    # Where the diffuse box is measured, the sensor is accurate (median error of a few mm).
    seq = sensor_pair["box_diffuse_slide"]
    m = seq.read_masks(0)[0, 0]
    d, gt = seq.read_depth(0, "sensor")[m], seq.read_depth(0, "gt")[m]
    assert np.median(np.abs(d[d > 0] - gt[d > 0])) < 0.006


def test_generation_is_deterministic_for_a_seed(tmp_path):
    specs = [SequenceSpec("jug_glossy_tilt", size=(48, 36), frames=1, views=(1, 1), seed=s) for s in (1, 1, 2)]
    outs = [tmp_path / f"r{k}" for k in range(3)]
    for spec, out in zip(specs, outs):
        generate_sequence(spec, out)
    a, b, c = ((o / "LF_0000" / "0000.png").read_bytes() for o in outs)
    assert a == b and a != c
    assert (outs[0] / "depth" / "0000.png").read_bytes() == (outs[1] / "depth" / "0000.png").read_bytes()


def test_scene_names_and_errors():
    names = scene_names()
    assert "car_shiny_throw" in names and "box_diffuse_slide" in names and len(names) == 4 * 3 * 7  # objects × materials × motions
    assert parse_scene("jug_glossy_zmotion") == ("jug", "glossy", "zmotion")
    with pytest.raises(LiftDataError, match="OBJECT_MATERIAL_MOTION"):
        parse_scene("jug_wooden_tilt")
    with pytest.raises(LiftDataError, match="--size"):
        SequenceSpec("box_diffuse_slide", size=(8, 8))


def test_cli_generate(tmp_path, capsys):
    from lift_nb.cli import main

    assert main(["generate", "--list"]) == 0
    text = capsys.readouterr().out
    assert "car_shiny_throw" in text and "zmotion" in text and "tiny" in text
    out = tmp_path / "seq"
    assert main(["generate", "teabox_diffuse_rotate", "--out", str(out), "--size", "40", "30", "--frames", "2",
                 "--views", "1", "1"]) == 0
    seq = LiftSequence(out)
    assert len(seq) == 2 and seq.image_size() == (40, 30) and seq.prompt == "tea box"
    assert main(["generate", "teabox_wooden_rotate", "--out", str(out)]) == 2  # clear error, no traceback


@pytest.mark.parametrize("obj", ["box", "teabox", "jug", "car"])
@pytest.mark.parametrize("motion", ["slide", "tilt", "rotate", "zmotion", "throw", "revisit", "long"])
def test_no_motion_puts_the_object_into_the_table(obj, motion):
    """The table top is z = 0 of the base frame: over every frame of every motion, the mesh's lowest
    vertex stays on or above it (resting objects touch it, within float error)."""
    from lift_nb.synthetic.generate import trajectory
    from lift_nb.synthetic.objects import make_object

    spec = SequenceSpec.preset(f"{obj}_diffuse_{motion}")  # the suite's frame counts
    mesh = make_object(obj, "diffuse", np.random.default_rng(0)).mesh
    lo, hi = mesh.bounds()
    V = np.c_[mesh.vertices, np.ones(len(mesh.vertices))]
    lowest = [float((V @ P.T)[:, 2].min()) for P in trajectory(spec, lo, hi, mesh.vertices)]
    assert min(lowest) > -1e-6, (min(lowest), int(np.argmin(lowest)))
