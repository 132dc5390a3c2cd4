import json
import subprocess
import sys

import numpy as np
import pytest

from lift_nb.cli import main
from lift_nb.io.results import write_poses
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli") / "seq"
    write_procedural_sequence(root, 3, ProceduralScene(size=(40, 30), views=(3, 3)), procedural_trajectory(3))
    return root


def test_info_text_and_json(seq, capsys):
    assert main(["info", str(seq)]) == 0
    text = capsys.readouterr().out
    assert "3 x 3" in text and "40 x 30" in text and "object poses" in text and "mesh" in text
    assert main(["info", str(seq), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 3 and info["views"] == [3, 3] and info["baseline_m"] == 0.005


def test_eval_perfect_and_perturbed(seq, tmp_path, capsys):
    from lift_nb.io import LiftSequence

    gt = LiftSequence(seq).obj_to_cam
    write_poses(tmp_path / "perfect", gt)
    out = tmp_path / "m.json"
    assert main(["eval", str(seq), str(tmp_path / "perfect" / "poses.npy"), "--out", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["ADD_AUC"] == pytest.approx(1.0) and m["frames"] == 3 and m["t_abs_m"] == pytest.approx(0, abs=1e-9)
    shifted = gt.copy()
    shifted[:, 2, 3] += 0.05
    write_poses(tmp_path / "shift", shifted)
    assert main(["eval", str(seq), str(tmp_path / "shift" / "poses.npy"), "--out", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["ADD_AUC"] == pytest.approx(0.5, abs=0.011) and m["t_abs_m"] == pytest.approx(0.05)
    diverged = gt.copy()
    diverged[1:, 2, 3] = -3.0  # a tracker gone wrong is scored, however far off
    write_poses(tmp_path / "diverged", diverged)
    assert main(["eval", str(seq), str(tmp_path / "diverged" / "poses.npy"), "--out", str(out)]) == 0
    assert json.loads(out.read_text())["ADD_AUC"] < 0.4
    in_mm = gt.copy()
    in_mm[:, :3, 3] *= 1000  # ... but estimates in millimetres are refused, not scored
    write_poses(tmp_path / "mm", in_mm)
    assert main(["eval", str(seq), str(tmp_path / "mm" / "poses.npy")]) == 2
    assert "are these millimetres?" in capsys.readouterr().err


def test_errors_are_one_line_not_tracebacks(seq, tmp_path, capsys):
    write_poses(tmp_path / "short", np.stack([np.eye(4)] * 2))
    assert main(["eval", str(seq), str(tmp_path / "short" / "poses.npy")]) == 2
    err = capsys.readouterr().err
    assert "2 poses for a sequence of 3 frames" in err and "Traceback" not in err
    assert main(["info", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_console_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "lift_nb.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "info" in r.stdout and "eval" in r.stdout
