"""`lift sweep`: a tiny notebook over a 3-point grid on a 2-worker LocalCluster; each point its own
folder, a failing point reported while the others finish, a rerun reusing the finished points."""

from __future__ import annotations

import csv
import json

import nbformat
import pytest

from lift_nb.cli import main
from lift_nb.cli.cmd_sweep import grid_points, parse_grid, point_name
from lift_nb.errors import LiftDataError


@pytest.fixture
def notebook(tmp_path):
    nb = nbformat.v4.new_notebook()
    params = nbformat.v4.new_code_cell('x = 1\nlabel = "a"\nsmoke = False\nout_dir = "unset"')
    params.metadata["tags"] = ["parameters"]
    nb.cells = [params, nbformat.v4.new_code_cell(
        "from pathlib import Path\n"
        "if x == 3:\n    raise ValueError('x is 3')\n"
        "Path(out_dir).mkdir(parents=True, exist_ok=True)\n"
        "Path(out_dir, 'result.csv').write_text(f'label,double\\n{label},{2 * x}\\n')")]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    path = tmp_path / "tiny.ipynb"
    nbformat.write(nb, path)
    return path


def test_grid_parsing():
    grid = parse_grid(["x=1,2", "mode=a,true"])
    assert grid == [("x", [1, 2]), ("mode", ["a", True])]
    assert grid_points(grid) == [{"x": 1, "mode": "a"}, {"x": 1, "mode": True}, {"x": 2, "mode": "a"},
                                 {"x": 2, "mode": True}]
    assert point_name({"x": 1, "mode": "a b/c"}) == "x=1__mode=a_b_c"
    with pytest.raises(LiftDataError, match="KEY=VALUE"):
        parse_grid(["x"])


def test_sweep_on_a_two_worker_cluster(notebook, tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", str(notebook), "--grid", "x=1,2,3", "--set", "label=b", "--out", str(out), "--workers", "2",
            "--quiet", "--timeout", "120"]
    assert main(args) == 1  # x=3 fails, the others finish
    cap = capsys.readouterr()
    assert "2 point(s) ok, 1 failed" in cap.out and "x=3 failed" in cap.err and "x is 3" in cap.err
    for x in (1, 2):
        folder = out / f"x={x}"
        assert (folder / "tiny.ipynb").is_file() and not (out / f".x={x}.running").exists()
        assert (folder / "result.csv").read_text() == f"label,double\nb,{2 * x}\n"
        info = json.loads((folder / "sweep.json").read_text())
        assert info["state"] == "complete" and info["parameters"]["x"] == x and info["parameters"]["label"] == "b"
    assert not (out / "x=3").exists() and (out / ".x=3.failed" / "tiny.ipynb").is_file()
    with open(out / "result.csv") as fh:
        assert list(csv.DictReader(fh)) == [{"x": "1", "label": "b", "double": "2"},
                                            {"x": "2", "label": "b", "double": "4"}]
    md = (out / "sweep.md").read_text()
    assert "| 1 | done |" in md and "| 3 | failed |" in md
    # Rerun of the done points: reused, no cluster started, nothing executed again.
    stamp = (out / "x=1" / "tiny.ipynb").read_bytes()
    assert main(["sweep", str(notebook), "--grid", "x=1,2", "--set", "label=b", "--out", str(out), "--workers", "2",
                 "--quiet"]) == 0
    cap = capsys.readouterr()
    assert "[engine]" not in cap.out and cap.out.count("(reused)") == 2
    assert (out / "x=1" / "tiny.ipynb").read_bytes() == stamp
