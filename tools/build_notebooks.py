"""Build notebooks/NN_name.ipynb (no outputs) from their reviewable sources notebooks/src/NN_name.py
(jupytext percent format; the first code cell carries `tags=["parameters"]`).

    python tools/build_notebooks.py           # rebuild all
    python tools/build_notebooks.py --check   # fail if an .ipynb is out of date or has outputs
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jupytext

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "notebooks" / "src"
OUT = ROOT / "notebooks"


def build(src: Path) -> str:
    nb = jupytext.read(src, fmt="py:percent")
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    nb.metadata.pop("jupytext", None)
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{i:03d}"  # stable ids: rebuilding an unchanged source changes nothing
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    return jupytext.writes(nb, fmt="ipynb")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    bad = []
    for src in sorted(SRC.glob("*.py")):
        text = build(src)
        dst = OUT / (src.stem + ".ipynb")
        if args.check:
            if not dst.is_file() or json.loads(dst.read_text()) != json.loads(text):
                bad.append(dst.name)
        else:
            dst.write_text(text)
    if bad:
        print("out of date (run python tools/build_notebooks.py):", ", ".join(bad))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
