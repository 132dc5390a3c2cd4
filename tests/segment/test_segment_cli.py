"""`lift segment`: masks written to an .npz, IoU printed when ground truth exists, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from lift_nb.cli import main


@pytest.fixture(scope="module")
def seq_path(tmp_path_factory):
    from lift_nb.synthetic.procedural import write_procedural_sequence

    return write_procedural_sequence(tmp_path_factory.mktemp("seg_cli") / "seq", n_frames=2)


def test_gt_backend_writes_the_dataset_masks(seq_path, tmp_path, capsys):
    from lift_nb.io import LiftSequence

    out = tmp_path / "gt.npz"
    assert main(["segment", str(seq_path), "--frame", "1", "--backend", "gt", "--out", str(out)]) == 0
    z = np.load(out)
    np.testing.assert_array_equal(z["masks"], LiftSequence(seq_path).read_masks(1))
    assert z["masks"].dtype == bool and z["masks"].shape == (9, 9, 72, 96)
    np.testing.assert_allclose(z["iou"], 1.0)
    assert "mean 1.0000" in capsys.readouterr().out


def test_lf_grabcut_with_a_box(seq_path, tmp_path, capsys):
    out = tmp_path / "m.npz"
    rc = main(["segment", str(seq_path), "--box", "25", "15", "70", "55", "--disparity-source", "depth",
               "--out", str(out)])
    assert rc == 0
    z = np.load(out)
    assert z["masks"].shape == (9, 9, 72, 96) and z["iou"].shape == (9, 9)
    assert z["iou"].mean() > 0.93
    text = capsys.readouterr().out
    assert "IoU vs GT" in text and f"mean {z['iou'].mean():.4f}" in text


def test_foundation_with_a_model_dir(seq_path, tmp_path, tiny_model_dir):
    out = tmp_path / "f.npz"
    rc = main(["segment", str(seq_path), "--backend", "foundation", "--box", "25", "15", "70", "55",
               "--model-dir", str(tiny_model_dir), "--device", "cpu",
               "--disparity-source", "depth", "--out", str(out)])
    assert rc == 0
    assert np.load(out)["masks"].shape == (9, 9, 72, 96)


@pytest.mark.parametrize("args, message", [
    (["--box", "1", "2", "300", "4"], "outside the 96x72 image"),
    (["--point", "-4", "10"], "outside"),
    (["--frame", "7"], "out of range"),
    (["--backend", "foundation", "--model-dir", "/nonexistent/models"], "does not exist"),
    (["--backend", "gt", "--model-dir", "x"], "only used by --backend foundation"),
])
def test_bad_arguments_exit_2_with_a_message(seq_path, tmp_path, capsys, args, message):
    rc = main(["segment", str(seq_path), *args, "--out", str(tmp_path / "x.npz")])
    assert rc == 2
    assert message in capsys.readouterr().err


def test_out_must_be_npz(seq_path, tmp_path, capsys):
    assert main(["segment", str(seq_path), "--backend", "gt", "--out", str(tmp_path / "x.png")]) == 2
    assert ".npz" in capsys.readouterr().err
