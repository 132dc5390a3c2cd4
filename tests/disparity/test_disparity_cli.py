"""`lift disparity`: LiFT sequence frames and HCI-format scenes, arrays in our convention, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.cli import main
from lift_nb.io.images import write_rgb


@pytest.fixture(scope="module")
def procedural_sequence(tmp_path_factory):
    from lift_nb.synthetic.procedural import write_procedural_sequence

    root = tmp_path_factory.mktemp("seq") / "box"
    write_procedural_sequence(root, n_frames=2)
    return root


def _load(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def test_sensor_and_structure_tensor_on_a_lift_frame(procedural_sequence, tmp_path, capsys):
    from lift_nb.io import LiftSequence

    seq = LiftSequence(procedural_sequence)
    lf = seq[1]
    out = tmp_path / "sensor.npz"
    assert main(["disparity", str(procedural_sequence), "--out", str(out), "--method", "sensor", "--frame", "1"]) == 0
    z = _load(out)
    assert z["disparity"].shape == (lf.H, lf.W) and z["disparity"].dtype == np.float32
    assert np.allclose(z["disparity"], lf.K[0, 0] * lf.baseline / lf.depth, rtol=1e-5)
    out2 = tmp_path / "st.npz"
    assert main(["disparity", str(procedural_sequence), "--out", str(out2), "--frame", "1", "--views", "cross"]) == 0
    st = _load(out2)
    conf = st["confidence"] >= 0.9
    assert conf.mean() > 0.2
    assert np.median(np.abs(st["disparity"] - z["disparity"])[conf]) < 0.02
    assert "structure-tensor" in capsys.readouterr().out


def test_fused_reports_the_fit(procedural_sequence, tmp_path, capsys):
    out = tmp_path / "fused.npz"
    assert main(["disparity", str(procedural_sequence), "--out", str(out), "--method", "fused", "--prior", "sensor",
                 "--views", "cross"]) == 0
    z = _load(out)
    assert abs(float(z["alpha"]) - 1.0) < 0.05 and abs(float(z["beta"])) < 0.1
    assert str(z["fit_region"]) == "object band"
    assert "alpha" in capsys.readouterr().out


def test_hci_folder_plane(make_plane_views, tmp_path):
    """An HCI-format folder (input_CamNNN.png + parameters.cfg) of a plane with d = −0.7 px/view."""
    views = make_plane_views(-0.7, H=48, W=64)
    scene = tmp_path / "plane"
    scene.mkdir()
    for k in range(81):
        write_rgb(scene / f"input_Cam{k:03d}.png", views[k // 9, k % 9])
    (scene / "parameters.cfg").write_text(
        "[intrinsics]\nfocal_length_mm = 100\nimage_resolution_x_px = 64\nimage_resolution_y_px = 48\n"
        "sensor_size_mm = 35\n[extrinsics]\nnum_cams_x = 9\nnum_cams_y = 9\nbaseline_mm = 25\n"
        "focus_distance_m = 4.25\n")
    out = tmp_path / "plane.npz"
    assert main(["disparity", str(scene), "--out", str(out), "--method", "plane-sweep"]) == 0
    z = _load(out)
    assert abs(np.median(z["disparity"][6:-6, 6:-6]) + 0.7) < 0.02


def test_cli_errors(procedural_sequence, tmp_path, capsys):
    assert main(["disparity", str(procedural_sequence), "--out", str(tmp_path / "a.npz"), "--frame", "7"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert main(["disparity", str(procedural_sequence), "--out", str(tmp_path / "a.txt"), "--method", "sensor"]) == 2
    assert ".npz" in capsys.readouterr().err
    assert main(["disparity", str(procedural_sequence), "--out", str(tmp_path / "a.npz"),
                 "--method", "depth-anything"]) == 2
    assert "--model-path" in capsys.readouterr().err
    assert main(["disparity", str(tmp_path / "nowhere"), "--out", str(tmp_path / "a.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
