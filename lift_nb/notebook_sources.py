"""The notebooks as files: percent-format sources `notebooks/NN_name.py`, the only committed form.

JupyterLab opens a source as a notebook through jupytext's contents manager and saves it back as
the same text (`notebooks/jupytext.toml` filters every metadata field but cell tags), so there is no
committed `.ipynb` that a save, an autosave or a run could make drift. Whatever executes a notebook
(papermill for `lift reports` and `lift sweep`, the tests) gets a fresh `.ipynb` written from the
source by :func:`write_ipynb`, next to its outputs. Design and alternatives: environment.md#notebooks.
"""

from __future__ import annotations

import re
from pathlib import Path

from .errors import LiftDataError

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS_DIR = ROOT / "notebooks"
SOURCE_NAME = re.compile(r"^\d\d_\w+\.py$")


def find_notebooks(folder: Path | None = None, only: list[str] | None = None) -> list[Path]:
    """The notebooks of `folder` (default notebooks/), sorted by name: its `NN_name.py` sources and
    any `.ipynb` without a source of the same stem (one a user added). `only`: name prefixes."""
    folder = Path(folder or NOTEBOOKS_DIR)
    sources = {p.stem: p for p in folder.glob("*.py") if SOURCE_NAME.match(p.name)}
    for p in folder.glob("*.ipynb"):
        sources.setdefault(p.stem, p)
    found = [sources[k] for k in sorted(sources)]
    if only:
        found = [p for p in found if any(p.stem.startswith(Path(o).stem) for o in only)]
    return found


def resolve_notebook(name: str, folder: Path | None = None) -> Path:
    """A notebook file (a `.py` source or an `.ipynb`), or the one notebook of `folder` whose name
    starts with `name` (e.g. "07")."""
    p = Path(name)
    if p.suffix in (".py", ".ipynb") and p.is_file():
        return p.resolve()
    folder = Path(folder or NOTEBOOKS_DIR)
    found = find_notebooks(folder, [p.stem])
    if len(found) != 1:
        raise LiftDataError(f"{'no notebook' if not found else 'several notebooks'} named like {name!r} "
                            f"in {folder}" + (f": {[q.name for q in found]}" if found else ""), p)
    return found[0]


def _jupytext_config(path: Path):
    """The jupytext configuration that applies to `path` (its folder's jupytext.toml), or None."""
    from jupytext.config import find_jupytext_configuration_file, load_jupytext_configuration_file

    found = find_jupytext_configuration_file(str(path.parent))
    return load_jupytext_configuration_file(found) if found else None


def read_notebook(path: str | Path):
    """The notebook (nbformat NotebookNode) of a `.py` source or an `.ipynb`; LiftDataError naming
    the file when it cannot be read."""
    import jupytext

    path = Path(path)
    try:
        if path.suffix == ".py":
            return jupytext.read(path, fmt="py:percent")
        return jupytext.read(path)
    except (OSError, ValueError) as exc:
        raise LiftDataError(f"cannot read the notebook ({exc})", path) from None


def lab_save_text(path: str | Path) -> str:
    """The text a JupyterLab save of the source at `path` writes (read, then written back by jupytext
    with the folder's configuration, as its contents manager does). Equal to the file's text for a
    source in the committed form."""
    import jupytext

    path = Path(path)
    config = _jupytext_config(path)
    fmt = {"extension": ".py", "format_name": "percent"}
    if config is not None:
        config.set_default_format_options(fmt)
    return jupytext.writes(read_notebook(path), fmt=fmt, config=config)


def write_ipynb(source: str | Path, dst: str | Path) -> Path:
    """Write the executable `.ipynb` of a notebook (no outputs, stable cell ids, the python3 kernel)
    to `dst`; returns dst."""
    import jupytext

    nb = read_notebook(source)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    nb.metadata.pop("jupytext", None)
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{i:03d}"
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(jupytext.writes(nb, fmt="ipynb"))
    return dst
