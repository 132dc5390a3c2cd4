"""Regenerate every figure and table headlessly: run the notebooks with papermill, in order.

    lift reports            # full run: reports/<notebook>/ (committed)
    lift reports --smoke    # tiny data, into reports/_smoke/ (what CI runs)

Each notebook runs with the parameters of `reports/params/<notebook>.yaml` (when present), then
`smoke`/`out_dir` overrides. It writes into a temporary folder that replaces `reports/<notebook>/`
only when the notebook succeeded, so a failure leaves the earlier reports intact; the run stops at
the first failure and shows the failing cell and error. `reports/README.md` indexes every figure and
table from the captions the notebooks record (`lift_nb.notebook.savefig(..., caption=...)`).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .errors import LiftDataError

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class NotebookRun:
    name: str
    out_dir: Path
    seconds: float
    ok: bool
    error: str | None = None


def load_params(params_dir: Path, stem: str) -> dict:
    path = params_dir / f"{stem}.yaml"
    if not path.is_file():
        return {}
    import yaml

    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise LiftDataError(f"malformed YAML ({exc})", path) from None
    if not isinstance(data, dict):
        raise LiftDataError("a parameter file must hold a mapping of name: value", path)
    return data


def execute_notebook(nb_path: Path, out_dir: Path, parameters: dict, timeout: int = 3600) -> Path:
    """Execute one notebook with papermill into out_dir (its executed copy is out_dir/<name>.ipynb).

    Raises:
        papermill.PapermillExecutionError: with the failing cell's index, source and error.
    """
    import papermill

    out_dir.mkdir(parents=True, exist_ok=True)
    params = {**parameters, "out_dir": str(out_dir)}
    executed = out_dir / nb_path.name
    papermill.execute_notebook(str(nb_path), str(executed), parameters=params, cwd=str(ROOT),
                               kernel_name="python3", progress_bar=False, execution_timeout=timeout)
    return executed


def _describe_failure(exc) -> str:
    source = getattr(exc, "source", "") or ""
    cell = getattr(exc, "cell_index", "?")
    return (f"cell {cell} failed with {getattr(exc, 'ename', type(exc).__name__)}: "
            f"{getattr(exc, 'evalue', exc)}\n--- cell source ---\n{source.strip()}")


def run_reports(smoke: bool = False, out: Path | None = None, notebooks_dir: Path | None = None,
                params_dir: Path | None = None, only: list[str] | None = None, write_index: bool = True,
                log=print) -> list[NotebookRun]:
    """Run every notebook (sorted by name) and index the results; stops at the first failure."""
    notebooks_dir = notebooks_dir or ROOT / "notebooks"
    params_dir = params_dir or ROOT / "reports" / "params"
    out = Path(out) if out is not None else ROOT / "reports" / ("_smoke" if smoke else "")
    notebooks = sorted(notebooks_dir.glob("*.ipynb"))
    if only:
        notebooks = [p for p in notebooks if any(p.stem.startswith(o) for o in only)]
    if not notebooks:
        raise LiftDataError("no notebooks to run", notebooks_dir)
    runs: list[NotebookRun] = []
    t_all = time.perf_counter()
    for nb in notebooks:
        params = load_params(params_dir, nb.stem)
        params["smoke"] = bool(smoke)
        final = out / nb.stem
        tmp = out / f".{nb.stem}.running"
        shutil.rmtree(tmp, ignore_errors=True)
        log(f"[{nb.stem}] running ({'smoke' if smoke else 'full'}) ...")
        t0 = time.perf_counter()
        try:
            # Figures land in the final folder's name (captions and paths stay right), built in tmp.
            execute_notebook(nb, tmp, params)
        except Exception as exc:  # papermill raises its own error type with the cell attached
            runs.append(NotebookRun(nb.stem, final, time.perf_counter() - t0, False, _describe_failure(exc)))
            log(f"[{nb.stem}] FAILED after {runs[-1].seconds:.1f} s\n{runs[-1].error}")
            shutil.rmtree(tmp, ignore_errors=True)
            break
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
        runs.append(NotebookRun(nb.stem, final, time.perf_counter() - t0, True))
        log(f"[{nb.stem}] ok in {runs[-1].seconds:.1f} s")
    total = time.perf_counter() - t_all
    if write_index:
        write_index_file(out, runs, total, smoke, partial=bool(only))
    return runs


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _md_title(path: Path) -> str:
    """The first markdown heading of a file, else its name."""
    try:
        for line in path.read_text(errors="replace").splitlines():
            if line.startswith("#"):
                return line.lstrip("#").strip()
    except OSError:
        pass
    return "(no caption)"


def write_index_file(out: Path, runs: list[NotebookRun], total_seconds: float, smoke: bool,
                     partial: bool = False) -> Path:
    """reports/README.md: every figure and table of every notebook folder with its caption, then the
    benchmark tables (markdown files directly in `out` and in folders without captions)."""
    what = (f"the run of {', '.join(r.name for r in runs)} took" if partial else "the whole run took")
    lines = ["# Reports", "",
             f"Generated by `lift reports{' --smoke' if smoke else ''}` on "
             f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} at commit `{_git_commit()}`; "
             f"{what} {total_seconds / 60:.1f} min on this machine.", "",
             "Notebooks 07 and 08 reuse the `lift bench` runs under `bench/runs/` when they are up to date "
             "(finished runs are read, not tracked again); `bench/README.md` says how those were made and "
             "what they cost.", ""]
    failed = [r for r in runs if not r.ok]
    if failed:
        lines += [f"**Incomplete run**: `{failed[0].name}` failed; later notebooks were not run.", ""]
    for folder in sorted(p for p in out.iterdir() if p.is_dir() and not p.name.startswith((".", "_"))):
        if folder.name == "params":
            continue
        captions = {}
        if (folder / "captions.json").is_file():
            captions = json.loads((folder / "captions.json").read_text())
        files = sorted(p for p in folder.iterdir() if p.suffix in (".png", ".md"))
        if not files:
            continue
        if not captions:  # not a notebook's folder (e.g. bench/): titles of its tables
            captions = {f.name: _md_title(f) for f in files if f.suffix == ".md"}
        run = next((r for r in runs if r.name == folder.name), None)
        took = f" — {run.seconds:.0f} s" if run else ""
        lines += [f"## {folder.name}{took}", ""]
        nb_copy = folder / f"{folder.name}.ipynb"
        if nb_copy.is_file():
            lines += [f"Executed notebook: [{nb_copy.name}]({folder.name}/{nb_copy.name})", ""]
        for f in files:
            lines.append(f"* [{f.name}]({folder.name}/{f.name}) — {captions.get(f.name, '(no caption)')}")
        lines.append("")
    tables = sorted(p for p in out.glob("*.md") if p.name != "README.md")
    if tables:
        lines += ["## Benchmark tables", "", "Written by the scripts in `benchmarks/` (each file says how it was made).", ""]
        lines += [f"* [{p.name}]({p.name}) — {_md_title(p)}" for p in tables]
        lines.append("")
    path = out / "README.md"
    path.write_text("\n".join(lines))
    return path
