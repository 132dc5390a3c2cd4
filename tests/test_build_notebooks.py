"""tools/build_notebooks.py keeps .ipynb / .py pairs in step and never drops an edit silently; the
jupytext pairing (notebooks/jupytext.toml) makes a save in JupyterLab write the same .py."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def tool(tmp_path, monkeypatch):
    """The tool on a copy of the notebooks (ROOT, SRC, OUT pointed at tmp_path)."""
    spec = importlib.util.spec_from_file_location("build_notebooks", REPO / "tools" / "build_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    (tmp_path / "notebooks" / "src").mkdir(parents=True)
    shutil.copy(REPO / "notebooks" / "jupytext.toml", tmp_path / "notebooks")
    for stem in ("00_lightfield_explorer", "03_sh_initialisation"):
        shutil.copy(REPO / "notebooks" / "src" / f"{stem}.py", tmp_path / "notebooks" / "src")
        shutil.copy(REPO / "notebooks" / f"{stem}.ipynb", tmp_path / "notebooks")
    monkeypatch.setattr(mod, "ROOT", tmp_path)
    monkeypatch.setattr(mod, "SRC", tmp_path / "notebooks" / "src")
    monkeypatch.setattr(mod, "OUT", tmp_path / "notebooks")
    monkeypatch.setattr(mod, "CONFIG", tmp_path / "notebooks" / "jupytext.toml")
    return mod


def _edit_in_lab(nb_path: Path, new_line: str, outputs: bool = True) -> None:
    """What a Lab session leaves in the .ipynb when the pairing is bypassed: an edited cell, outputs."""
    data = json.loads(nb_path.read_text())
    code = [c for c in data["cells"] if c["cell_type"] == "code"]
    code[1]["source"] = code[1]["source"] + ([new_line] if isinstance(code[1]["source"], list) else "\n" + new_line)
    if outputs:
        code[1]["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["hi\n"]}]
        code[1]["execution_count"] = 3
    nb_path.write_text(json.dumps(data))
    later = time.time() + 5
    os.utime(nb_path, (later, later))


def test_outputs_are_stripped_without_losing_anything(tool, tmp_path, capsys):
    nb_path = tmp_path / "notebooks" / "00_lightfield_explorer.ipynb"
    data = json.loads(nb_path.read_text())
    data["cells"][2]["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["x\n"]}]
    data["cells"][2]["execution_count"] = 1
    nb_path.write_text(json.dumps(data))
    assert tool.main(["--check"]) == 1
    assert "carries outputs" in capsys.readouterr().err
    assert tool.main([]) == 0
    assert tool.main(["--check"]) == 0


def test_an_edit_made_in_the_notebook_is_never_discarded(tool, tmp_path, capsys):
    nb_path = tmp_path / "notebooks" / "00_lightfield_explorer.ipynb"
    src = tmp_path / "notebooks" / "src" / "00_lightfield_explorer.py"
    _edit_in_lab(nb_path, "print('edited in Lab')")
    assert tool.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert "00_lightfield_explorer.ipynb is newer" in err and "--from-ipynb 00_lightfield_explorer" in err
    assert "edited in Lab" in err  # the diff shows what differs
    assert tool.main([]) == 1  # a plain rebuild refuses to overwrite it
    assert "edited in Lab" in nb_path.read_text()
    assert tool.main(["--from-ipynb", "00"]) == 0
    assert "print('edited in Lab')" in src.read_text()
    cells = json.loads(nb_path.read_text())["cells"]
    assert all(not c.get("outputs") for c in cells if c["cell_type"] == "code")  # rebuilt without outputs
    assert tool.main(["--check"]) == 0


def test_force_keeps_the_source(tool, tmp_path):
    nb_path = tmp_path / "notebooks" / "03_sh_initialisation.ipynb"
    _edit_in_lab(nb_path, "x = 1", outputs=False)
    assert tool.main(["--force", "03"]) == 0
    assert "x = 1" not in nb_path.read_text()
    assert tool.main(["--check"]) == 0


def test_a_lab_save_writes_the_source(tmp_path):
    """Save through jupytext's contents manager (what JupyterLab uses with the pairing): the .py
    follows the edit and stays in the form the tool expects."""
    cm_mod = pytest.importorskip("jupytext.sync_contentsmanager")
    root = tmp_path / "repo"
    (root / "notebooks" / "src").mkdir(parents=True)
    shutil.copy(REPO / "notebooks" / "jupytext.toml", root / "notebooks")
    stem = "03_sh_initialisation"
    shutil.copy(REPO / "notebooks" / "src" / f"{stem}.py", root / "notebooks" / "src")
    shutil.copy(REPO / "notebooks" / f"{stem}.ipynb", root / "notebooks")
    from jupyter_server.services.contents.filemanager import FileContentsManager

    cm = cm_mod.build_sync_jupytext_contents_manager_class(FileContentsManager)(root_dir=str(root))
    model = cm.get(f"notebooks/{stem}.ipynb")
    cells = model["content"]["cells"]
    code = [c for c in cells if c["cell_type"] == "code"]
    code[1]["source"] += "\nprint('saved from Lab')"
    code[1]["outputs"] = [{"output_type": "stream", "name": "stdout", "text": "x\n"}]
    cm.save(model, f"notebooks/{stem}.ipynb")
    py = (root / "notebooks" / "src" / f"{stem}.py").read_text()
    assert "print('saved from Lab')" in py
    assert "jupytext" not in py.split("\n# %%")[0]  # no metadata header: the same form as the committed .py
    assert "# %% tags=[\"parameters\"]" in py
