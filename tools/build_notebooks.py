"""Keep each notebooks/NN_name.ipynb and its reviewable source notebooks/src/NN_name.py in step.

The pair is a jupytext pairing (notebooks/jupytext.toml): saving a notebook in JupyterLab writes both
files. The committed .ipynb carries no outputs and stable cell ids; this tool makes it so, and never
throws away an edit without saying so:

    python tools/build_notebooks.py                 # rebuild each .ipynb from its .py (no outputs);
                                                    # refuses a notebook whose cells differ from its
                                                    # .py and that is the newer of the two
    python tools/build_notebooks.py --from-ipynb 00 # take notebook 00's cells (edited in Lab or
                                                    # elsewhere) into its .py, then rebuild the .ipynb
    python tools/build_notebooks.py --force 00      # rebuild 00 from its .py, discarding the
                                                    # .ipynb's differing cells
    python tools/build_notebooks.py --check         # (make test) fail, naming the file to sync and
                                                    # the command, when a pair disagrees or an
                                                    # .ipynb has outputs; writes nothing

Names are notebook stems or their prefixes (00, 03_sh); none means every notebook.
"""

from __future__ import annotations

import argparse
import difflib
import json
import sys
from pathlib import Path

import jupytext
from jupytext.config import load_jupytext_configuration_file

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "notebooks" / "src"
OUT = ROOT / "notebooks"
CONFIG = OUT / "jupytext.toml"
TOOL = "python tools/build_notebooks.py"


def _rel(p: Path) -> str:
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(p)


def build(src: Path) -> str:
    """The committed .ipynb text for a .py source: no outputs, stable ids, a python3 kernelspec."""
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


def source_of(ipynb: Path) -> str:
    """The .py text that saving `ipynb` in JupyterLab writes (jupytext with notebooks/jupytext.toml)."""
    config = load_jupytext_configuration_file(str(CONFIG)) if CONFIG.is_file() else None
    fmt = {"extension": ".py", "format_name": "percent"}
    if config is not None:
        config.set_default_format_options(fmt)
    return jupytext.writes(jupytext.read(ipynb), fmt=fmt, config=config)


def _has_outputs(ipynb: Path) -> bool:
    cells = json.loads(ipynb.read_text()).get("cells", [])
    return any(c.get("outputs") or c.get("execution_count") for c in cells if c.get("cell_type") == "code")


def _diff(a: str, b: str, name_a: str, name_b: str, limit: int = 24) -> str:
    lines = list(difflib.unified_diff(a.splitlines(True), b.splitlines(True), name_a, name_b, n=1))
    more = f"    ... ({len(lines) - limit} more diff lines)\n" if len(lines) > limit else ""
    return "".join("    " + ln if ln.endswith("\n") else "    " + ln + "\n" for ln in lines[:limit]) + more


def status(src: Path) -> tuple[str, str]:
    """(state, message) of one pair: "ok", "stale" (.ipynb only needs a rebuild: outputs, metadata,
    ids), "missing", "ipynb-newer" or "py-newer" (their cells differ)."""
    dst = OUT / (src.stem + ".ipynb")
    stem = src.stem
    if not dst.is_file():
        return "missing", f"{_rel(dst)} is missing: run `{TOOL} {stem}`"
    text = src.read_text()
    try:
        from_nb = source_of(dst)
    except Exception as exc:  # noqa: BLE001 (a damaged notebook: say so, by name)
        return "ipynb-newer", (f"{_rel(dst)} cannot be read ({exc}); to rebuild it from {_rel(src)}: "
                               f"`{TOOL} --force {stem}`")
    if from_nb != text:
        newer = "ipynb-newer" if dst.stat().st_mtime > src.stat().st_mtime + 1.0 else "py-newer"
        which = (f"{_rel(dst)} is newer (edited in Lab without the pairing?)" if newer == "ipynb-newer"
                 else f"{_rel(src)} is newer")
        msg = (f"{_rel(dst)} and {_rel(src)} differ; {which}.\n"
               f"  keep the notebook's cells: `{TOOL} --from-ipynb {stem}`\n"
               f"  keep the source's cells:   `{TOOL} --force {stem}`\n"
               + _diff(text, from_nb, _rel(src), _rel(dst) + " (as .py)"))
        return newer, msg
    if json.loads(dst.read_text()) != json.loads(build(src)):
        what = "carries outputs" if _has_outputs(dst) else "has other metadata or cell ids"
        return "stale", (f"{_rel(dst)} {what}; its cells match {_rel(src)}, so nothing is lost by "
                         f"`{TOOL} {stem}` (rewrites it without outputs)")
    return "ok", ""


def _select(names: list[str]) -> list[Path]:
    srcs = sorted(SRC.glob("*.py"))
    if not names:
        return srcs
    out = []
    for n in names:
        n = Path(n).stem
        hit = [s for s in srcs if s.stem.startswith(n)]
        if not hit:
            raise SystemExit(f"no notebook source matches {n!r} in {_rel(SRC)}")
        out += [s for s in hit if s not in out]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook stems or prefixes (default: all)")
    ap.add_argument("--check", action="store_true", help="report disagreeing pairs and outputs; write nothing")
    ap.add_argument("--from-ipynb", action="store_true", help="update the .py from the .ipynb, then rebuild")
    ap.add_argument("--force", action="store_true", help="rebuild from the .py even if the .ipynb's cells differ")
    args = ap.parse_args(argv)
    bad = []
    for src in _select(args.names):
        dst = OUT / (src.stem + ".ipynb")
        if args.from_ipynb:
            if not dst.is_file():
                bad.append(f"{_rel(dst)} does not exist")
                continue
            new = source_of(dst)
            if new != src.read_text():
                src.write_text(new)
                print(f"updated {_rel(src)} from {_rel(dst)}")
        state, msg = status(src)
        if args.check:
            if state != "ok":
                bad.append(msg)
            continue
        if state in ("ipynb-newer", "py-newer") and not args.force:
            if state == "ipynb-newer":
                bad.append("not rebuilt: " + msg)
                continue
            print(f"rebuilt {_rel(dst)} from its newer source {_rel(src)}; the notebook's older cells were:\n"
                  + _diff(src.read_text(), source_of(dst), _rel(src), _rel(dst) + " (as .py)"))
        if state != "ok":
            dst.write_text(build(src))
            if state == "stale":
                print(f"rebuilt {_rel(dst)} (no outputs)")
    if bad:
        print("\n".join(bad), file=sys.stderr)
        if args.check:
            print(f"{len(bad)} notebook pair(s) out of step (notebooks/jupytext.toml pairs them; see above)",
                  file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
