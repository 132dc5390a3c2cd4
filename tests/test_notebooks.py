"""Every notebook runs headless in smoke mode as a person would run it, follows the notebook rules,
and leaves reports/ alone (interactive runs write into runs/notebooks/; only `lift reports` writes
reports/)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from lift_nb.notebook_sources import find_notebooks, read_notebook

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = find_notebooks(REPO / "notebooks")
REQUIRED_PARAMETERS = ("smoke", "seed", "device", "out_dir")


def _parameters_source(nb_path: Path) -> str:
    return next(c for c in read_notebook(nb_path).cells if c.cell_type == "code").source


def _defaults(nb_path: Path) -> dict:
    """The parameters cell's values (plain literals, as the rules require)."""
    import ast

    tree = ast.parse(_parameters_source(nb_path))
    return {t.targets[0].id: ast.literal_eval(t.value) for t in tree.body if isinstance(t, ast.Assign)}


def test_the_notebooks_are_their_sources():
    """The committed notebooks are notebooks/NN_name.py, none is an .ipynb (nothing to drift)."""
    import subprocess

    tracked = subprocess.run(["git", "ls-files", "notebooks"], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout.split()
    assert NOTEBOOKS and all(p.suffix == ".py" for p in NOTEBOOKS)
    assert not [t for t in tracked if t.endswith(".ipynb")], "an .ipynb is committed under notebooks/"
    assert sorted(f"notebooks/{p.name}" for p in NOTEBOOKS) == sorted(t for t in tracked if t.endswith(".py"))


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_rules(nb_path):
    nb = read_notebook(nb_path)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and "parameters" in code[0].get("metadata", {}).get("tags", []), "first code cell must be tagged"
    for name in REQUIRED_PARAMETERS:
        assert f"{name} =" in code[0].source, f"parameter {name} missing"
    assert any("import lift_nb" in c.source for c in code)
    defaults = _defaults(nb_path)
    # one smoke default for every notebook: a notebook opened in Lab runs in seconds to a minute
    assert defaults["smoke"] is True
    # an interactive run writes into the git-ignored scratch folder, never into reports/
    assert defaults["out_dir"] == f"runs/notebooks/{nb_path.stem}"
    written = {k: v for k, v in defaults.items() if k.endswith("_dir") and k not in ("bench_dir", "suite_dir")}
    assert all(not str(v).startswith("reports") for v in written.values()), written


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_papermill_sees_every_parameter(nb_path, tmp_path):
    """papermill must parse every line of the parameters cell (a quote or '=' in a comment breaks it)."""
    import papermill

    from lift_nb.notebook_sources import write_ipynb

    src = _parameters_source(nb_path)
    assigned = {m.group(1) for m in re.finditer(r"^(\w+)\s*=", src, flags=re.M)}
    assert set(papermill.inspect_notebook(str(write_ipynb(nb_path, tmp_path / "nb.ipynb")))) == assigned


def _tree_state(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_as_opened(nb_path, tmp_path):
    """Executed with nothing but its own defaults (what Run All in Lab does, the kernel started in
    notebooks/): its figures land in runs/notebooks/NN_name/, each with a caption, nothing under
    reports/ changes, and no cell echoes a path."""
    import shutil

    import papermill

    from lift_nb.notebook_sources import write_ipynb

    out_dir = REPO / "runs" / "notebooks" / nb_path.stem
    shutil.rmtree(out_dir, ignore_errors=True)
    before = _tree_state(REPO / "reports")
    executed = write_ipynb(nb_path, tmp_path / f"{nb_path.stem}.ipynb")
    papermill.execute_notebook(str(executed), str(executed), cwd=str(REPO / "notebooks"), kernel_name="python3",
                               progress_bar=False, execution_timeout=300)
    assert _tree_state(REPO / "reports") == before, "running the notebook changed files under reports/"
    assert list(out_dir.glob("*.png")), "the notebook saved no figure"
    # the reports index gives every figure and table one line: each needs a caption
    captions = json.loads((out_dir / "captions.json").read_text())
    missing = sorted(p.name for p in out_dir.iterdir() if p.suffix in (".png", ".md") and p.name not in captions)
    assert not missing, f"figures/tables without a caption: {missing}"
    assert all(text.strip() for text in captions.values()), "an empty caption"
    cells = json.loads(executed.read_text())["cells"]
    outputs = json.dumps([c.get("outputs", []) for c in cells])
    # a 3D view (nb.show3d) shows its still headless: the executed copy carries it as a PNG output
    for cell in (c for c in cells if c["cell_type"] == "code" and "nb.show3d(" in "".join(c["source"])):
        assert any("image/png" in o.get("data", {}) for o in cell.get("outputs", [])), "a 3D view without its still"
    for noise in ("PosixPath(", "Open3D WebVisualizer", "[Open3D INFO]", str(REPO)):
        assert noise not in outputs, f"a cell output shows {noise!r}"  # absolute paths included


def test_lift_reports_writes_where_it_is_told(tmp_path):
    """The papermill path of `lift reports --smoke`: out_dir is the one given, with the executed copy."""
    from lift_nb.reports import ROOT, execute_notebook, load_params

    nb_path = NOTEBOOKS[3]
    params = {**load_params(ROOT / "reports" / "params", nb_path.stem), "smoke": True}
    executed = execute_notebook(nb_path, tmp_path / "out", params, timeout=300)
    assert executed == tmp_path / "out" / f"{nb_path.stem}.ipynb"
    cells = json.loads(executed.read_text())["cells"]
    assert any(c.get("outputs") for c in cells if c["cell_type"] == "code")
    assert list((tmp_path / "out").glob("*.png"))
    assert "PosixPath(" not in json.dumps([c.get("outputs", []) for c in cells])
