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
import os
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


# What a full run reads that a clean clone does not have, and the command that makes it (in the
# order to run them). Times: 2 CPU cores (issue #15's measurement on a fresh machine).
PREREQUISITES = (
    ("data/", "make data", "the synthetic suite, about 35 min"),
    ("reports/bench/runs", "make bench", "the lift bench runs with the drift and no-masks runs, about 2 h on 2 cores; needs make data"),
    ("../shared/data/real", "put the real light fields (HCI 4D benchmark) at ../shared/data/real",
     "or change the path in reports/params/"),
)
PATH_KEYS = ("path", "sequence", "suite_dir", "runs_dir", "bench_dir")


def missing_inputs(notebooks: list[Path], params_dir: Path, root: Path = ROOT) -> list[tuple[str, Path]]:
    """(notebook, path) for every input a full run's parameters name that does not exist: the
    values of PATH_KEYS, and `runs/` under a bench_dir (the notebooks read finished bench runs)."""
    out = []
    for nb in notebooks:
        params = load_params(params_dir, nb.stem)
        for key in PATH_KEYS:
            value = params.get(key)
            if not isinstance(value, str) or not value:
                continue
            paths = [Path(value)] + ([Path(value) / "runs"] if key == "bench_dir" else [])
            for p in paths:
                full = p if p.is_absolute() else root / p
                if not full.exists():
                    out.append((nb.stem, p))
    return out


def check_inputs(notebooks: list[Path], params_dir: Path, root: Path = ROOT) -> None:
    """Refuse a full run in one line when its inputs are missing (a clean clone has no data/ and no
    bench runs), naming the first command to run (see PREREQUISITES)."""
    missing = missing_inputs(notebooks, params_dir, root)
    if not missing:
        return

    def rank(item):
        text = item[1].as_posix()
        return next((k for k, (prefix, *_r) in enumerate(PREREQUISITES) if text.startswith(prefix)),
                    len(PREREQUISITES))

    nb, path = min(missing, key=rank)
    k = rank((nb, path))
    if k < len(PREREQUISITES):
        _, cmd, what = PREREQUISITES[k]
        then = " then `make bench` (about 2 h)," if cmd == "make data" and any(
            rank(m) == 1 for m in missing) else ""
        fix = f"run `{cmd}` first ({what}),{then} or `make reports-smoke` for the tiny-data run"
    else:
        fix = "create it or change the path in reports/params/"
    raise LiftDataError(f"{len(missing)} input(s) of the full run are missing, first {path} (notebook {nb}): {fix}")


def _drop_dash_comm(record) -> bool:
    # `import open3d` imports dash (open3d.visualization.draw_plotly), which opens a comm to a
    # 'dash' frontend extension no headless run has: papermill's warning about it says nothing
    return "comm target 'dash'" not in record.getMessage()


def execute_notebook(nb_path: Path, out_dir: Path, parameters: dict, timeout: int = 3600) -> Path:
    """Execute one notebook (a `.py` source or an `.ipynb`) with papermill into out_dir: its executed
    copy, with outputs, is out_dir/<stem>.ipynb.

    Raises:
        papermill.PapermillExecutionError: with the failing cell's index, source and error.
    """
    import papermill

    import logging

    from .notebook_sources import write_ipynb

    papermill_log = logging.getLogger("papermill")
    if _drop_dash_comm not in papermill_log.filters:
        papermill_log.addFilter(_drop_dash_comm)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = {**parameters, "out_dir": str(out_dir)}
    # papermill reads .ipynb only: the source's executable copy, executed in place
    executed = write_ipynb(nb_path, out_dir / f"{Path(nb_path).stem}.ipynb")
    papermill.execute_notebook(str(executed), str(executed), parameters=params, cwd=str(ROOT),
                               kernel_name="python3", progress_bar=False, execution_timeout=timeout,
                               config=local_kernel_config())
    return executed


def local_kernel_config():
    """Kernels we start for papermill talk to us over IPC sockets, not loopback TCP: nothing to
    eavesdrop on, and ipykernel ≥ 7.4 no longer prints its 'running over TCP without encryption'
    warning once per notebook. The sockets are files under Jupyter's runtime folder with a name of
    their own per call (jupyter_client's default, `kernel-ipc-N` in the working folder, would be
    shared by two reports started together: their kernels would bind the same sockets)."""
    import uuid

    from traitlets.config import Config

    cfg = Config()
    if os.name == "posix":
        from jupyter_core.paths import jupyter_runtime_dir

        runtime = Path(jupyter_runtime_dir())
        runtime.mkdir(parents=True, exist_ok=True)
        cfg.KernelManager.transport = "ipc"
        cfg.KernelManager.ip = str(runtime / f"lift-{uuid.uuid4().hex[:12]}-ipc")
    return cfg


def _describe_failure(exc) -> str:
    source = getattr(exc, "source", "") or ""
    cell = getattr(exc, "cell_index", "?")
    return (f"cell {cell} failed with {getattr(exc, 'ename', type(exc).__name__)}: "
            f"{getattr(exc, 'evalue', exc)}\n--- cell source ---\n{source.strip()}")


def run_reports(smoke: bool = False, out: Path | None = None, notebooks_dir: Path | None = None,
                params_dir: Path | None = None, only: list[str] | None = None, write_index: bool = True,
                log=print, check: bool = True) -> list[NotebookRun]:
    """Run every notebook (sorted by name) and index the results; stops at the first failure. A full
    run first checks that its inputs exist (check_inputs: one line naming `make data` / `make bench`
    on a clean clone)."""
    notebooks_dir = notebooks_dir or ROOT / "notebooks"
    params_dir = params_dir or ROOT / "reports" / "params"
    out = Path(out) if out is not None else ROOT / "reports" / ("_smoke" if smoke else "")
    from .notebook_sources import find_notebooks

    notebooks = find_notebooks(notebooks_dir, only)
    if not notebooks:
        raise LiftDataError("no notebooks to run", notebooks_dir)
    if not smoke and check:
        check_inputs(notebooks, params_dir)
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
        _keep_browser_shots(final, tmp)
        seconds = time.perf_counter() - t0
        # when and at which commit this folder was made: a later partial run's index still says so
        (tmp / RUN_STAMP).write_text(json.dumps({"seconds": round(seconds, 1), "commit": _git_commit(),
                                                 "utc": _now()}) + "\n")
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
        runs.append(NotebookRun(nb.stem, final, seconds, True))
        log(f"[{nb.stem}] ok in {runs[-1].seconds:.1f} s")
    total = time.perf_counter() - t_all
    if write_index:
        write_index_file(out, runs, total, smoke, partial=bool(only))
    return runs


RUN_STAMP = "notebook_run.json"


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def _stamp(folder: Path) -> dict | None:
    try:
        return json.loads((folder / RUN_STAMP).read_text())
    except (OSError, ValueError):
        return None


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


def _keep_browser_shots(old: Path, new: Path) -> None:
    """Carry the browser test's screenshots (browser_*.png, made by `make test`, not by the notebook)
    and their captions from the folder being replaced into its replacement."""
    shots = sorted(old.glob("browser_*.png")) if old.is_dir() else []
    if not shots:
        return
    captions_old = old / "captions.json"
    old_caps = json.loads(captions_old.read_text()) if captions_old.is_file() else {}
    new_caps_path = new / "captions.json"
    new_caps = json.loads(new_caps_path.read_text()) if new_caps_path.is_file() else {}
    for shot in shots:
        if not (new / shot.name).exists():
            shutil.copy2(shot, new / shot.name)
            if shot.name in old_caps:
                new_caps.setdefault(shot.name, old_caps[shot.name])
    new_caps_path.write_text(json.dumps(dict(sorted(new_caps.items())), indent=1, ensure_ascii=True) + "\n")


def write_index_file(out: Path, runs: list[NotebookRun], total_seconds: float, smoke: bool,
                     partial: bool = False) -> Path:
    """reports/README.md: every figure and table of every notebook folder with its caption, then the
    benchmark tables (markdown files directly in `out` and in folders without captions)."""
    what = (f"this run (of {', '.join(r.name for r in runs)}) took" if partial else "the whole run took")
    lines = ["# Reports", "",
             f"Indexed by `lift reports{' --smoke' if smoke else ''}` on {_now()} at commit `{_git_commit()}`; "
             f"{what} {total_seconds / 60:.1f} min on this machine. Each notebook's heading says how long "
             "it took, when it last ran and at which commit.", "",
             "Notebooks 07 and 08 reuse the `lift bench` runs under `bench/runs/`, and notebook 09 the drift "
             "runs under `bench/drift/`, when they are up to date (finished runs are read, not tracked again); "
             "`bench/README.md` says how those were made and what they cost.", "",
             "From a clean clone the full chain is `make data` (the synthetic suite, about 35 min), `make bench` "
             "(the bench runs, about 2 h), then `make reports` (the notebooks' times below added up), on 2 CPU cores; `make reports` "
             "stops in one line naming the step that is missing (`data/README.md`).", ""]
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
        stamp = _stamp(folder)
        took = f" — {stamp['seconds']:.0f} s, {stamp['utc']} at `{stamp['commit']}`" if stamp else ""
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
