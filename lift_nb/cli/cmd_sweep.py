"""`lift sweep NOTEBOOK --grid KEY=V1,V2 [--grid ...] [--set KEY=VALUE] [--smoke] [--out DIR] [engine]`:
a papermill parameter sweep of one notebook over a grid, each point a task of lift_nb.harness.engine.

    lift sweep 07 --grid depth=lightfield,sensor --grid preset=fast,paper --workers 2
    lift sweep notebooks/07_tracking_and_ablations.py --smoke --grid seed=0,1 --scheduler tcp://HOST:8786

The parameters of a point: reports/params/<notebook>.yaml (as `lift reports`), `smoke`, the --set
values, then the point's grid values (each value read as YAML: 3 is a number, true a boolean). Each
point runs into its own folder OUT/<key>=<value>__.../ (default OUT: runs/sweeps/<notebook>/, git-ignored): the
executed notebook, what the notebook wrote to its out_dir, and sweep.json (its parameters). It is
built in .<name>.running/ and moved there only when the notebook succeeded; a failed point keeps its
executed copy (with the failing cell) in .<name>.failed/ and does not stop the others. A rerun skips
the points already done with the same parameters. OUT/sweep.md lists the points (done, reused,
failed) and OUT/<table>.csv gathers every point's <table>.csv (lift_nb.notebook.save_table) with the
grid values as first columns.
"""

from __future__ import annotations

import itertools
import json
import re
import shutil
import sys
import time
from pathlib import Path

from ..errors import LiftDataError


def parse_grid(items: list[str] | None, what: str = "--grid") -> list[tuple[str, list]]:
    """["a=1,2", "b=x"] -> [("a", [1, 2]), ("b", ["x"])] (values read as YAML)."""
    import yaml

    out: list[tuple[str, list]] = []
    for item in items or []:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise LiftDataError(f"{what} takes KEY=VALUE[,VALUE...], got {item!r}")
        if any(k == key for k, _ in out):
            raise LiftDataError(f"{what}: {key} given twice")
        vals = []
        for v in values.split(","):
            try:
                vals.append(yaml.safe_load(v.strip()))
            except yaml.YAMLError as exc:
                raise LiftDataError(f"{what} {key}: value {v!r} is not YAML ({exc})") from None
        out.append((key, vals))
    return out


def grid_points(grid: list[tuple[str, list]]) -> list[dict]:
    """The cartesian product of the grid, in order (the last key varies fastest)."""
    if not grid:
        return [{}]
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo)) for combo in itertools.product(*[v for _, v in grid])]


def point_name(point: dict) -> str:
    """Folder name of a grid point: key=value__key=value (characters unsafe in a file name as _)."""
    if not point:
        return "default"
    parts = [f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in point.items()]
    return re.sub(r"[^A-Za-z0-9._=,+-]", "_", "__".join(parts))[:200]


def resolve_notebook(name: str, notebooks_dir: Path | None = None) -> Path:
    """A notebook path, or a name prefix of one in notebooks/ (e.g. 07)."""
    from ..notebook_sources import resolve_notebook as resolve

    return resolve(name, notebooks_dir)


def _done(folder: Path, nb: Path, params: dict) -> bool:
    try:
        info = json.loads((folder / "sweep.json").read_text())
    except (OSError, ValueError):
        return False
    return (isinstance(info, dict) and info.get("state") == "complete" and info.get("notebook") == nb.name
            and info.get("parameters") == json.loads(json.dumps(params)) and (folder / f"{nb.stem}.ipynb").is_file())


def sweep_point(nb_path: str, folder: str, params: dict, timeout: int = 3600) -> dict:
    """One sweep task: execute the notebook with params into folder (see the module docstring)."""
    from ..io.results import write_json
    from ..reports import _describe_failure, execute_notebook

    nb, final = Path(nb_path), Path(folder)
    if _done(final, nb, params):
        return {"reused": True, "folder": str(final)}
    tmp = final.parent / f".{final.name}.running"
    failed = final.parent / f".{final.name}.failed"
    shutil.rmtree(tmp, ignore_errors=True)
    t0 = time.perf_counter()
    try:
        execute_notebook(nb, tmp, params, timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - papermill's error carries the cell; the sweep goes on
        shutil.rmtree(failed, ignore_errors=True)
        if tmp.exists():
            tmp.rename(failed)
        raise LiftDataError(f"{_describe_failure(exc)}\n(executed copy in {failed})", nb) from None
    write_json(tmp / "sweep.json", {"notebook": nb.name, "parameters": params, "state": "complete",
                                    "seconds": time.perf_counter() - t0, "finished": time.time()}, "sweep.json")
    shutil.rmtree(final, ignore_errors=True)
    shutil.rmtree(failed, ignore_errors=True)
    tmp.rename(final)
    return {"reused": False, "folder": str(final)}


def run_sweep(notebook, grid: list[tuple[str, list]], out=None, fixed: dict | None = None, smoke: bool = False,
              engine=None, params_dir: Path | None = None, timeout: int = 3600, log=print) -> list[dict]:
    """Run every grid point (see the module docstring); one dict per point: point, folder, state
    ("done", "reused", "failed"), seconds, error."""
    from ..harness.engine import Engine, Task, run_tasks
    from ..reports import ROOT, load_params

    nb = resolve_notebook(str(notebook))
    engine = engine or Engine()
    base = load_params(params_dir or ROOT / "reports" / "params", nb.stem)
    base["smoke"] = bool(smoke)
    base.update(fixed or {})
    out = Path(out) if out is not None else ROOT / "runs" / "sweeps" / nb.stem
    out = (out if out.is_absolute() else Path.cwd() / out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    points = grid_points(grid)
    names = [point_name(p) for p in points]
    if len(set(names)) != len(names):
        raise LiftDataError("two grid points give the same folder name; use distinct values", out)
    rows, tasks = [], []
    for point, name in zip(points, names):
        params = {**base, **point}
        row = {"point": point, "folder": out / name, "state": None, "seconds": 0.0, "error": None}
        rows.append(row)
        if _done(out / name, nb, params):
            row["state"] = "reused"
            log(f"[sweep] {name}: done before with these parameters (reused)")
        else:
            tasks.append(Task(name, sweep_point, (str(nb), str(out / name), params, timeout)))
    by_name = {r["folder"].name: r for r in rows}

    def done(o) -> None:
        r = by_name[o.key]
        r["seconds"] = o.seconds
        if o.ok:
            r["state"] = "reused" if o.value.get("reused") else "done"
            log(f"[sweep] {o.key}: {r['state']} in {o.seconds:.1f} s")
        else:
            r["state"], r["error"] = "failed", o.error
            log(f"[sweep] {o.key}: FAILED after {o.seconds:.1f} s: {o.error}")

    run_tasks(tasks, engine, on_done=done, log=log)
    write_summary(out, nb, grid, rows)
    return rows


def write_summary(out: Path, nb: Path, grid: list[tuple[str, list]], rows: list[dict]) -> Path:
    """OUT/sweep.md (one line per point) and OUT/<table>.csv (every point's <table>.csv, grid values first)."""
    import csv
    import io

    from ..io.files import atomic_path

    keys = [k for k, _ in grid]
    n_ok = sum(r["state"] in ("done", "reused") for r in rows)
    grid_text = ", ".join(f"{k} = {v}" for k, v in grid) or "(none)"
    lines = [f"# Sweep of `{nb.name}`", "", f"Grid: {grid_text}; {n_ok} of {len(rows)} point(s) ok.", "",
             "| " + " | ".join(keys + ["state", "s", "executed notebook"]) + " |", "|" + "---|" * (len(keys) + 3)]
    tables: dict[str, list] = {}
    for r in rows:
        ok = r["state"] in ("done", "reused")
        link = f"[{r['folder'].name}/{nb.stem}.ipynb]({r['folder'].name}/{nb.stem}.ipynb)" if ok else \
            " ".join(str(r["error"] or "").split())[:200]
        lines.append("| " + " | ".join([str(r["point"].get(k)) for k in keys]
                                       + [r["state"] or "?", f"{r['seconds']:.1f}", link]) + " |")
        if not ok:
            continue
        for table in sorted(r["folder"].glob("*.csv")):
            with open(table, newline="") as fh:
                for rec in csv.DictReader(fh):
                    tables.setdefault(table.stem, []).append({**{k: r["point"].get(k) for k in keys}, **rec})
    md = out / "sweep.md"
    with atomic_path(md, "sweep summary") as tmp:
        tmp.write_text("\n".join(lines) + "\n" + (f"\nTables gathered here: {', '.join(f'`{t}.csv`' for t in tables)}\n"
                                                   if tables else ""))
    for name, recs in tables.items():
        fields = list(dict.fromkeys(k for rec in recs for k in rec))
        buf = io.StringIO(newline="")
        w = csv.DictWriter(buf, fieldnames=fields)
        w.writeheader()
        w.writerows(recs)
        with atomic_path(out / f"{name}.csv", "sweep table") as tmp:
            tmp.write_text(buf.getvalue(), newline="")
    return md


def run(args) -> int:
    from .cmd_bench import engine_from_args
    from .progress import bar, say

    grid = parse_grid(args.grid)
    fixed = dict((k, v[0]) if len(v) == 1 else (k, v) for k, v in parse_grid(args.set, "--set"))
    n = len(grid_points(grid))
    points = bar(n, "sweep", unit="point", quiet=args.quiet)

    def log(line: str) -> None:
        say(line, points)
        if points is not None and line.startswith("[sweep]"):
            points.update(1)

    try:
        rows = run_sweep(args.notebook, grid, args.out, fixed, smoke=args.smoke, engine=engine_from_args(args),
                         timeout=args.timeout, log=log)
    finally:
        if points is not None:
            points.close()
    failed = [r for r in rows if r["state"] == "failed"]
    print(f"{len(rows) - len(failed)} point(s) ok, {len(failed)} failed; summary in "
          f"{rows[0]['folder'].parent / 'sweep.md'}")
    for r in failed:
        print(f"lift sweep: {r['folder'].name} failed: {r['error']}", file=sys.stderr)
    return 1 if failed else 0


def register(sub) -> None:
    from .cmd_bench import add_engine_arguments
    from .progress import add_quiet_argument

    p = sub.add_parser("sweep", help="run a notebook over a parameter grid (papermill), one task per point")
    p.add_argument("notebook", help="notebook path, or a name prefix in notebooks/ (e.g. 07)")
    p.add_argument("--grid", action="append", metavar="KEY=V1,V2", help="a parameter and its values (repeatable)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="a parameter for every point (repeatable)")
    p.add_argument("--smoke", action="store_true", help="the notebook's tiny-data mode (smoke = True)")
    p.add_argument("--out", default=None, help="output folder (default runs/sweeps/<notebook>/)")
    p.add_argument("--timeout", type=int, default=3600, help="seconds one cell may run (default 3600)")
    add_quiet_argument(p)
    add_engine_arguments(p)
    p.set_defaults(func=run)
