"""Check the notebook sources notebooks/NN_name.py, the only committed form of the notebooks.

A source is in its committed form when a JupyterLab save of it writes it back unchanged (jupytext
with notebooks/jupytext.toml: percent cells, cell tags kept, no notebook metadata) and it follows the
notebook rules (a first code cell tagged `parameters` holding smoke, seed, device and out_dir).

    python tools/build_notebooks.py --check         # (make test) fail, naming the file and the fix;
                                                    # writes nothing
    python tools/build_notebooks.py                 # rewrite each source in the form a Lab save
                                                    # writes (the cells are kept; only their layout
                                                    # changes), then check
    python tools/build_notebooks.py --ipynb build/notebooks 00
                                                    # also write executable .ipynb copies (no outputs)
                                                    # there, for tools that want .ipynb; never committed

Names are notebook stems or their prefixes (00, 03_sh); none means every notebook.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lift_nb.errors import LiftDataError  # noqa: E402
from lift_nb.notebook_sources import NOTEBOOKS_DIR, find_notebooks, lab_save_text, read_notebook, write_ipynb  # noqa: E402

TOOL = "python tools/build_notebooks.py"
REQUIRED_PARAMETERS = ("smoke", "seed", "device", "out_dir")


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def _diff(a: str, b: str, name_a: str, name_b: str, limit: int = 24) -> str:
    lines = list(difflib.unified_diff(a.splitlines(True), b.splitlines(True), name_a, name_b, n=1))
    more = f"    ... ({len(lines) - limit} more diff lines)\n" if len(lines) > limit else ""
    return "".join("    " + ln if ln.endswith("\n") else "    " + ln + "\n" for ln in lines[:limit]) + more


def rule_problems(src: Path) -> list[str]:
    """What breaks the notebook rules in one source (empty when it follows them)."""
    nb = read_notebook(src)
    code = [c for c in nb.cells if c.cell_type == "code"]
    if not code:
        return ["has no code cell"]
    first = code[0]
    if "parameters" not in first.get("metadata", {}).get("tags", []):
        return ['its first code cell is not tagged "parameters" (write it as `# %% tags=["parameters"]`)']
    missing = [n for n in REQUIRED_PARAMETERS if f"{n} =" not in first.source]
    out = [f"its parameters cell lacks {', '.join(missing)}"] if missing else []
    if nb.metadata.get("kernelspec", {}).get("name") != "python3":
        out.append("names no python3 kernel in its header (Lab would ask for one on every open)")
    if not any("lift_nb" in c.source for c in code):
        out.append("never imports lift_nb")
    return out


def status(src: Path) -> str:
    """'' when the source is in its committed form, else the problem and its fix."""
    try:
        saved = lab_save_text(src)
        problems = rule_problems(src)
    except LiftDataError as exc:
        return str(exc)
    text = src.read_text()
    if saved != text:
        return (f"{_rel(src)} is not in the form a JupyterLab save writes: run `{TOOL} {src.stem}` "
                "(it keeps the cells)\n" + _diff(text, saved, _rel(src), "as a Lab save writes it"))
    return "; ".join(f"{_rel(src)} {p}" for p in problems)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook stems or prefixes (default: all)")
    ap.add_argument("--check", action="store_true", help="report sources out of form; write nothing")
    ap.add_argument("--ipynb", metavar="DIR", help="also write executable .ipynb copies into DIR")
    ap.add_argument("--folder", default=str(NOTEBOOKS_DIR), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    folder = Path(args.folder)
    sources = [p for p in find_notebooks(folder, args.names or None) if p.suffix == ".py"]
    if not sources:
        print(f"no notebook source matches {args.names} in {_rel(folder)}", file=sys.stderr)
        return 1
    bad = []
    for src in sources:
        if not args.check:
            try:
                saved = lab_save_text(src)
            except LiftDataError as exc:
                bad.append(str(exc))
                continue
            if saved != src.read_text():
                src.write_text(saved)
                print(f"rewrote {_rel(src)} in the form a Lab save writes")
            if args.ipynb:
                dst = write_ipynb(src, Path(args.ipynb) / f"{src.stem}.ipynb")
                print(f"wrote {_rel(dst)}")
        problem = status(src)
        if problem:
            bad.append(problem)
    if bad:
        print("\n".join(bad), file=sys.stderr)
        print(f"{len(bad)} notebook source(s) out of form (environment.md#notebooks)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
