"""The notebooks are their percent sources: a JupyterLab save (jupytext's contents manager, the one
`make lab` serves) writes a source back unchanged whatever Lab adds (kernelspec, language_info,
outputs, cell ids), an edit lands in the source, and tools/build_notebooks.py --check names any
source out of that form with its fix."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
STEMS = sorted(p.stem for p in (REPO / "notebooks").glob("[0-9][0-9]_*.py"))


@pytest.fixture
def tool():
    spec = importlib.util.spec_from_file_location("build_notebooks", REPO / "tools" / "build_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def copy(tmp_path):
    """A checkout-like folder with the notebooks and their jupytext.toml."""
    nbs = tmp_path / "notebooks"
    nbs.mkdir()
    shutil.copy(REPO / "notebooks" / "jupytext.toml", nbs)
    for stem in STEMS:
        shutil.copy(REPO / "notebooks" / f"{stem}.py", nbs)
    return tmp_path


def _contents_manager(root: Path):
    from jupyter_server.services.contents.filemanager import FileContentsManager
    from jupytext.sync_contentsmanager import build_sync_jupytext_contents_manager_class

    return build_sync_jupytext_contents_manager_class(FileContentsManager)(root_dir=str(root))


def _as_lab_leaves_it(model: dict) -> None:
    """What a Lab session adds to a notebook before saving: its kernel, outputs, counts, cell ids."""
    content = model["content"]
    content["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3 (ipykernel)",
                                         "language": "python"}
    content["metadata"]["language_info"] = {"name": "python", "version": "3.11.2", "mimetype": "text/x-python"}
    for i, cell in enumerate(content["cells"]):
        cell["id"] = f"lab-{i}"
        if cell["cell_type"] == "code":
            cell["outputs"] = [{"output_type": "stream", "name": "stdout", "text": "ran\n"}]
            cell["execution_count"] = i + 1


@pytest.mark.parametrize("stem", STEMS)
def test_a_lab_save_writes_the_source_back_unchanged(copy, stem):
    cm = _contents_manager(copy)
    model = cm.get(f"notebooks/{stem}.py")
    assert model["type"] == "notebook"  # jupytext opens the source as a notebook
    _as_lab_leaves_it(model)
    before = (copy / "notebooks" / f"{stem}.py").read_text()
    cm.save(model, f"notebooks/{stem}.py")
    assert (copy / "notebooks" / f"{stem}.py").read_text() == before
    assert sorted(p.name for p in (copy / "notebooks").iterdir() if p.suffix == ".ipynb") == []


def test_an_edit_saved_in_lab_lands_in_the_source_and_passes_the_check(copy, tool):
    cm = _contents_manager(copy)
    stem = "03_sh_initialisation"
    model = cm.get(f"notebooks/{stem}.py")
    _as_lab_leaves_it(model)
    code = [c for c in model["content"]["cells"] if c["cell_type"] == "code"]
    code[1]["source"] += "\nprint('saved from Lab')"
    cm.save(model, f"notebooks/{stem}.py")
    text = (copy / "notebooks" / f"{stem}.py").read_text()
    assert "print('saved from Lab')" in text and "ran\n" not in text
    assert "jupytext" not in text.split("\n# %%")[0] and "language_info" not in text  # only the kernel
    assert tool.main(["--check", "--folder", str(copy / "notebooks")]) == 0


def test_a_source_out_of_form_is_named_and_rewritten_keeping_its_cells(copy, tool, capsys):
    src = copy / "notebooks" / "00_lightfield_explorer.py"
    original = src.read_text()
    # the header an unfiltered jupytext writes: language_info and a jupytext block beside the kernel
    assert original.startswith("# ---\n# jupyter:\n")
    src.write_text(original.replace("# jupyter:\n", "# jupyter:\n#   jupytext:\n#     text_representation:\n"
                                    "#       extension: .py\n#       format_name: percent\n"
                                    "#   language_info:\n#     name: python\n", 1))
    assert tool.main(["--check", "--folder", str(copy / "notebooks")]) == 1
    err = capsys.readouterr().err
    assert "00_lightfield_explorer.py is not in the form a JupyterLab save writes" in err
    assert "python tools/build_notebooks.py 00_lightfield_explorer" in err
    assert tool.main(["--folder", str(copy / "notebooks"), "00"]) == 0
    assert src.read_text() == original
    assert tool.main(["--check", "--folder", str(copy / "notebooks")]) == 0


def test_a_notebook_without_its_parameters_cell_fails_the_check(copy, tool, capsys):
    src = copy / "notebooks" / "05_registration.py"
    src.write_text(src.read_text().replace('# %% tags=["parameters"]', "# %%", 1))
    assert tool.main(["--check", "--folder", str(copy / "notebooks")]) == 1
    assert 'not tagged "parameters"' in capsys.readouterr().err


def test_executable_copies_have_no_outputs_and_the_python_kernel(copy, tool, tmp_path):
    assert tool.main(["--folder", str(copy / "notebooks"), "--ipynb", str(tmp_path / "built"), "04"]) == 0
    data = json.loads((tmp_path / "built" / "04_gaussian_training.ipynb").read_text())
    assert data["metadata"]["kernelspec"]["name"] == "python3"
    code = [c for c in data["cells"] if c["cell_type"] == "code"]
    assert code[0]["metadata"]["tags"] == ["parameters"] and all(not c["outputs"] for c in code)
    assert [c["id"] for c in data["cells"]][:2] == ["cell-000", "cell-001"]


def test_the_committed_notebooks_pass_the_check(tool):
    assert tool.main(["--check"]) == 0
