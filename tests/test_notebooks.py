"""Every notebook runs headless in smoke mode and follows the notebook rules."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
REQUIRED_PARAMETERS = ("smoke", "seed", "device", "out_dir")


def _cells(nb_path):
    return json.loads(nb_path.read_text())["cells"]


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_rules(nb_path):
    cells = _cells(nb_path)
    code = [c for c in cells if c["cell_type"] == "code"]
    assert code and "parameters" in code[0].get("metadata", {}).get("tags", []), "first code cell must be tagged"
    src = "".join(code[0]["source"])
    for name in REQUIRED_PARAMETERS:
        assert f"{name} =" in src, f"parameter {name} missing"
    assert all(not c.get("outputs") for c in code), "committed with outputs"
    assert any("import lift_nb" in "".join(c["source"]) for c in code)


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_papermill_sees_every_parameter(nb_path):
    """papermill must parse every line of the parameters cell (a quote or '=' in a comment breaks it)."""
    import re

    import papermill

    src = "".join(next(c for c in _cells(nb_path) if c["cell_type"] == "code")["source"])
    assigned = {m.group(1) for m in re.finditer(r"^(\w+)\s*=", src, flags=re.M)}
    assert set(papermill.inspect_notebook(str(nb_path))) == assigned


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_smoke_mode(nb_path, tmp_path):
    """The smoke path of `lift reports --smoke`, one notebook at a time."""
    from lift_nb.reports import ROOT, execute_notebook, load_params

    out_dir = tmp_path / "out"
    params = {**load_params(ROOT / "reports" / "params", nb_path.stem), "smoke": True}
    execute_notebook(nb_path, out_dir, params, timeout=300)
    assert list(out_dir.glob("*.png")), "the notebook saved no figure"
    # the reports index gives every figure and table one line: each needs a caption
    captions = json.loads((out_dir / "captions.json").read_text())
    missing = sorted(p.name for p in out_dir.iterdir() if p.suffix in (".png", ".md") and p.name not in captions)
    assert not missing, f"figures/tables without a caption: {missing}"
    assert all(text.strip() for text in captions.values()), "an empty caption"
