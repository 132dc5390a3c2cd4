import json

import numpy as np
import pytest

from lift_nb.errors import LiftDataError
from lift_nb.io import results as R
from lift_nb.testing import random_poses


def _poses(n=4, seed=0):
    return random_poses(n, seed, rot_std=1.0, trans_std=0.2)


def test_poses_round_trip_npy_and_txt(tmp_path):
    P = _poses()
    R.write_poses(tmp_path, P)
    assert np.array_equal(R.read_poses(tmp_path / "poses.npy"), P)
    assert np.allclose(R.read_poses(tmp_path / "poses.txt"), P, atol=1e-11)


def test_bop_csv_round_trip_mm_and_row_major(tmp_path):
    P = _poses(3)
    R.write_bop_csv(tmp_path / "r.csv", P, scene_id=7, obj_id=2, times=np.array([0.5, 0.5, 1.0]))
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"
    first_t = [float(v) for v in lines[1].split(",")[5].split()]
    assert np.allclose(first_t, P[0, :3, 3] * 1000, atol=1e-6)  # millimetres
    rows = R.read_bop_csv(tmp_path / "r.csv")
    for P_i, row in zip(P, rows):
        assert np.allclose(row["R"], P_i[:3, :3], atol=1e-8)  # row-major
        assert np.allclose(row["t"], P_i[:3, 3], atol=1e-6)
    assert rows[2]["time"] == 1.0 and rows[0]["scene_id"] == 7


def test_metrics_json_is_standard_json(tmp_path):
    R.write_metrics(tmp_path, {"a": float("nan"), "b": np.float32(0.5), "c": np.arange(2)})
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data == {"a": None, "b": 0.5, "c": [0, 1]}


def test_frame_log_survives_a_cut_line(tmp_path):
    log = R.FrameLog(tmp_path)
    log.append({"frame": 0, "seconds": 1.0})
    log.append({"frame": 1, "seconds": 2.0})
    with open(log.path, "a") as fh:
        fh.write('{"frame": 2, "sec')  # interrupted mid-write
    assert [r["frame"] for r in log.read()] == [0, 1]
    log.truncate(2)
    log.append({"frame": 2})
    assert [r["frame"] for r in log.read()] == [0, 1, 2]


def test_non_rigid_poses_file(tmp_path):
    np.save(tmp_path / "p.npy", np.stack([np.eye(4) * 2]))
    with pytest.raises(LiftDataError, match="p.npy.*rigid"):
        R.read_poses(tmp_path / "p.npy")
    with pytest.raises(LiftDataError, match="missing"):
        R.read_poses(tmp_path / "none.npy")
