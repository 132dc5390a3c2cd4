import numpy as np
import pytest

from lift_nb import metrics as M
from lift_nb.errors import LiftDataError
from lift_nb.geometry import make_pose, rotvec_to_matrix
from lift_nb.testing import random_poses


def cube_vertices(h=0.05):
    return np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])


def test_add_of_a_translation_is_its_length():
    gt = np.stack([np.eye(4)] * 2)
    est = gt.copy()
    est[1, :3, 3] = [0.01, 0.0, 0.0]
    add = M.add_errors(est, gt, cube_vertices())
    assert add == pytest.approx([0.0, 0.01])


def test_adds_ignores_a_symmetry_that_add_sees():
    gt = np.eye(4)[None]
    est = make_pose(rotvec_to_matrix([0, 0, np.pi / 2]))[None]
    X = cube_vertices()
    assert M.adds_errors(est, gt, X)[0] == pytest.approx(0.0, abs=1e-12)
    # ADD: every vertex moves by the chord of a 90° turn about z, |xy|·√2.
    assert M.add_errors(est, gt, X)[0] == pytest.approx(np.hypot(0.05, 0.05) * np.sqrt(2))


def test_adds_matches_brute_force(rng):
    X = rng.normal(0, 0.05, (50, 3))
    gt = random_poses(3, rng, rot_std=1.0, trans_std=0.1)
    est = random_poses(3, rng, rot_std=1.0, trans_std=0.1)
    for i in range(3):
        xg = X @ gt[i, :3, :3].T + gt[i, :3, 3]
        xe = X @ est[i, :3, :3].T + est[i, :3, 3]
        brute = np.linalg.norm(xg[:, None] - xe[None], axis=-1).min(axis=1).mean()
        assert M.adds_errors(est[i:i + 1], gt[i:i + 1], X)[0] == pytest.approx(brute)


def test_auc_hand_computed_cases():
    # One frame at 5.05 cm: the accuracy curve steps from 0 to 1 at 0.0505 m.
    assert M.auc_integral([0.0505]) == pytest.approx(0.495)
    assert M.auc_fp101([0.0505]) == pytest.approx(0.495)  # 0.5 of the 50->51 step + 49 full steps, /100
    assert M.auc_lift100([0.0505]) == pytest.approx(49.5 / 99)
    for fn in M.AUC_VARIANTS.values():
        assert fn([0.0, 0.0]) == pytest.approx(1.0, abs=0.006)
        assert fn([0.2, 0.5]) == 0.0
    # VOCap as the toolbox computes it: two errors e1 < e2 < 0.1 give 1 − 5·e1 (right-endpoint sum).
    assert M.auc_vocap([0.03, 0.01]) == pytest.approx(1 - 5 * 0.01)
    assert M.auc_vocap([0.07]) == pytest.approx(1.0)
    assert M.auc_vocap([0.07, 0.5]) == pytest.approx(0.5)


def test_auc_variants_agree_on_many_frames(rng):
    e = rng.uniform(0, 0.12, 2000)
    ref = M.auc_integral(e)
    for name in ("fp101", "lift100", "vocap"):
        assert abs(M.AUC_VARIANTS[name](e) - ref) < 1e-2, name
    # ... and differ by several points on a short sequence, which is why tables name theirs.
    e = rng.uniform(0, 0.06, 15)
    assert abs(M.auc_vocap(e) - M.auc_fp101(e)) > 0.005


def test_pose_errors_absolute_and_relative():
    gt = random_poses(4, 1, rot_std=0.3, trans_std=0.1)
    # Perturb frame 2 only by a 10° rotation about the object's own x axis.
    est = gt.copy()
    est[2] = gt[2] @ make_pose(rotvec_to_matrix([np.radians(10), 0, 0]))
    dR, dt = M.absolute_pose_errors(est, gt)
    assert dR == pytest.approx([0, 0, 10, 0], abs=1e-6) and dt == pytest.approx([0, 0, 0, 0], abs=1e-12)
    rR, rt = M.relative_pose_errors(est, gt)
    assert rR == pytest.approx([0, 10, 10], abs=1e-6)
    assert len(rR) == 3  # N − 1 pairs


def test_evaluate_counts_every_frame_once():
    gt = np.stack([make_pose(t=[0, 0, 0.5 + 0.01 * i]) for i in range(5)])
    est = gt.copy()
    est[:, 0, 3] += 0.0025
    m = M.evaluate(est, gt, cube_vertices())
    assert m["frames"] == 5 and len(m["per_frame"]["ADD_m"]) == 5
    assert m["t_abs_m"] == pytest.approx(0.0025) and m["t_rel_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["ADD_AUC"] == pytest.approx(M.auc_fp101(np.full(5, 0.0025))) and m["auc_variant"] == "fp101"
    for k in ("ADD_AUC", "ADDS_AUC", "R_abs_deg", "t_abs_m", "R_rel_deg", "t_rel_m",
              "ADD_AUC_vocap", "ADDS_AUC_lift100", "ADD_AUC_fp101"):
        assert k in m
    no_mesh = M.evaluate(est, gt)
    assert no_mesh["ADD_AUC"] is None and no_mesh["R_abs_deg"] == pytest.approx(0.0, abs=1e-6)


def test_evaluate_bad_input():
    gt = np.stack([np.eye(4)] * 3)
    with pytest.raises(LiftDataError, match="2 estimated poses for 3"):
        M.evaluate(gt[:2], gt)
    bad = gt.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(LiftDataError, match="NaN"):
        M.evaluate(bad, gt)
    with pytest.raises(LiftDataError, match=r"\(N, 4, 4\)"):
        M.evaluate(np.eye(4), gt)
