"""lift_nb.synthetic.perturb: the ground truth stays exact (calibration, object poses, the centre
view's geometry), the draws are reproducible by seed and independent of reading order, the
calibration error moves a view by the homography it predicts, and the noise has the modelled size."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.synthetic.perturb import (PerturbConfig, PerturbedSequence, calibration_homography, draw_rig_errors,
                                       perturb_depth, perturb_view)
from lift_nb.synthetic.textures import linear_to_srgb

OFF = dict(pose_translation_mm=0.0, pose_rotation_deg=0.0, gain_std=0.0, black_level_std=0.0, vignetting=0.0,
           defocus_px=0.0, full_well_e=0.0)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    from lift_nb.io import LiftSequence
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    root = tmp_path_factory.mktemp("seq") / "slide"
    write_procedural_sequence(root, 3, ProceduralScene(size=(64, 48), views=(3, 3)),
                              procedural_trajectory(3, step_t=(0.003, 0.0, 0.0)))
    return LiftSequence(root)


def test_ground_truth_and_calibration_are_untouched(sequence):
    seq = PerturbedSequence(sequence, PerturbConfig(seed=3))
    lf, ref = seq.load(1), sequence.load(1)
    assert np.array_equal(lf.poses, ref.poses) and np.array_equal(lf.K, ref.K) and lf.baseline == ref.baseline
    assert np.array_equal(seq.obj_to_cam, sequence.obj_to_cam) and np.array_equal(lf.masks, ref.masks)
    assert seq.rig_errors.pose_errors.shape == (3, 3, 4, 4)
    assert np.array_equal(seq.rig_errors.pose_errors[1, 1], np.eye(4))  # the calibration's reference view
    assert not np.allclose(seq.rig_errors.pose_errors[0, 0], np.eye(4))
    # geometry only: the centre view is exactly the ideal one, the others moved
    geo = PerturbedSequence(sequence, PerturbConfig(seed=3, **{**OFF, "pose_translation_mm": 0.1,
                                                                  "pose_rotation_deg": 0.03}))
    views, ideal = geo.load(1).images, sequence.load(1).images
    assert np.array_equal(views[1, 1], ideal[1, 1])
    assert all(not np.array_equal(views[s, t], ideal[s, t]) for s in range(3) for t in range(3) if (s, t) != (1, 1))


def test_reproducible_by_seed_and_by_frame_whatever_the_order(sequence):
    a = PerturbedSequence(sequence, PerturbConfig(seed=5))
    b = PerturbedSequence(sequence, PerturbConfig(seed=5))
    late_first = [b.load(2).images, b.load(0).images]
    assert np.array_equal(a.load(0).images, late_first[1]) and np.array_equal(a.load(2).images, late_first[0])
    # one view read alone is that view of the whole frame (Frame.from_sequence reads only the centre)
    assert np.array_equal(a.read_view(2, 4), a.load(2).images[1, 1])
    assert np.array_equal(a.read_view(2, 0), a.load(2).images[0, 0])
    import copy
    import pickle

    for clone in (copy.copy(a), copy.deepcopy(a), pickle.loads(pickle.dumps(a))):  # no delegation loop
        assert np.array_equal(clone.load(2).images, late_first[0])
    other = PerturbedSequence(sequence, PerturbConfig(seed=6)).load(0).images
    assert not np.array_equal(other, late_first[1])
    # frames differ in their noise, not in their rig
    assert not np.array_equal(a.load(0).images[1, 1], a.load(1).images[1, 1])


def test_calibration_error_moves_a_view_by_its_homography():
    """The homography of a known error (0.2° about y, 1 mm in x) maps where a point of the plane
    z = 0.5 m projects in the calibrated view to where the displaced camera sees it, and the view is
    resampled through it (checked against an independent bilinear resampling)."""
    import cv2
    from scipy.ndimage import map_coordinates

    rng = np.random.default_rng(0)
    H, W = 96, 128
    K = np.array([[300.0, 0, (W - 1) / 2], [0, 300.0, (H - 1) / 2], [0, 0, 1]])
    E = np.eye(4)
    a = np.radians(0.2)
    E[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    E[:3, 3] = [0.001, 0.0, 0.0]
    Hm = calibration_homography(K, E, 0.5)
    X = np.column_stack([rng.uniform(-0.1, 0.1, (50, 2)), np.full(50, 0.5)])
    nominal, true = X @ K.T, (X @ E[:3, :3].T + E[:3, 3]) @ K.T
    mapped = np.column_stack([nominal[:, :2] / nominal[:, 2:], np.ones(50)]) @ Hm.T
    assert np.allclose(mapped[:, :2] / mapped[:, 2:], true[:, :2] / true[:, 2:], atol=1e-9)
    shift = true[:, 0] / true[:, 2] - nominal[:, 0] / nominal[:, 2]
    assert shift.min() > 1.5  # about 1.6 px: the error is worth modelling

    img = cv2.GaussianBlur(rng.uniform(0, 1, (H, W, 3)).astype(np.float32), (0, 0), 2.0)
    cfg = PerturbConfig(**OFF)
    rig = draw_rig_errors(3, 3, cfg)
    rig.pose_errors[0, 0] = E
    out = perturb_view(img, K, 0, 0, 0, cfg, rig, depth=0.5)
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    src = np.stack([x.ravel(), y.ravel(), np.ones(H * W)], 1) @ np.linalg.inv(Hm).T
    sx, sy = (src[:, 0] / src[:, 2]).reshape(H, W), (src[:, 1] / src[:, 2]).reshape(H, W)
    ref = np.stack([map_coordinates(img[..., c], [sy, sx], order=1) for c in range(3)], -1)
    inner = (slice(4, -4), slice(4, -4))
    assert np.abs(out[inner] - np.round(ref[inner] * 255) / 255).max() <= 1.5 / 255  # 8-bit rounding


def test_shot_and_read_noise_have_the_modelled_size():
    """On a flat grey view the noise's standard deviation is the model's sqrt(e + r²)/full well in
    linear units, carried through the sRGB curve's slope (8-bit quantisation adds 1/255/√12)."""
    H = W = 200
    K = np.array([[300.0, 0, (W - 1) / 2], [0, 300.0, (H - 1) / 2], [0, 0, 1]])
    grey = 0.5
    cfg = PerturbConfig(**{**OFF, "full_well_e": 2000.0, "read_noise_e": 6.0})
    rig = draw_rig_errors(1, 1, cfg)
    out = perturb_view(np.full((H, W, 3), grey, np.float32), K, 0, 0, 0, cfg, rig)
    lin = ((grey + 0.055) / 1.055) ** 2.4
    sigma_lin = np.sqrt(lin * 2000.0 + 36.0) / 2000.0
    slope = (float(linear_to_srgb(np.float32(lin + 1e-4))) - float(linear_to_srgb(np.float32(lin - 1e-4)))) / 2e-4
    expected = np.hypot(slope * sigma_lin, 1 / 255 / np.sqrt(12))
    assert out.std() == pytest.approx(expected, rel=0.05)
    assert abs(out.mean() - grey) < 0.01


def test_sensor_depth_noise_scales_with_depth_squared_and_keeps_holes():
    d = np.full((300, 300), 0.5, np.float32)
    d[:10] = 0
    cfg = PerturbConfig(depth_noise_at_1m=0.004)
    noisy = perturb_depth(d, 0, cfg)
    assert (noisy[:10] == 0).all()
    assert noisy[10:].std() == pytest.approx(0.004 * 0.25, rel=0.05)
    assert np.array_equal(perturb_depth(d, 0, PerturbConfig()), d)  # off by default


def test_bad_settings_are_one_clear_error():
    with pytest.raises(LiftDataError, match="vignetting"):
        PerturbConfig(vignetting=0.95).validate()
    with pytest.raises(LiftDataError):
        PerturbConfig(gain_std=-0.1).validate()
