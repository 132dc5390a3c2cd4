"""The benchmark harness: every method on every sequence of a suite, one table per depth source.

`run_bench(suite_dir, methods, out, depth_source)` tracks with lift_nb.harness.track_sequence into
``out/runs/<depth_source>/<method>/<sequence>/`` (finished runs are reused, interrupted ones resume)
and writes ``out/bench_<depth_source>.md`` and ``.csv``: ADD and ADD-S AUC (FoundationPose's
101-threshold trapezoid, ``fp101``, over 0–0.1 m; lift_nb.metrics), mean absolute and relative
rotation / translation errors, and the method's wall and CPU seconds per frame, per sequence and
averaged over the sequences (each sequence weighs the same).

Each (sequence, method) run is one task of lift_nb.harness.engine: in this process one after the
other (the default), or on a Dask cluster (`engine=Engine("dask", ...)`, `lift bench --engine dask`:
a LocalCluster, `--scheduler ADDRESS` or `--slurm-jobs N`). The runs are the same either way (same
run folders, same poses and metrics, bit for bit); on the engine, runs already finished with the
same settings are read here without starting a cluster. A run that fails (a broken sequence folder,
another run's settings in its folder, a worker that died) does not stop the others: the tables are
written from the runs that finished, the failures are listed under them and in
``bench_<depth_source>.failed.txt`` (with tracebacks), and run_bench raises BenchFailed after.
"""

from __future__ import annotations

import csv
import os
import socket
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..metrics import AUC_MAX, HEADLINE_VARIANT
from .engine import Engine, Outcome, Task, call, run_tasks

COLUMNS = [  # (csv key, markdown header, metrics.json key, scale, format)
    ("add_auc", "ADD AUC", "ADD_AUC", 1.0, "{:.3f}"),
    ("adds_auc", "ADD-S AUC", "ADDS_AUC", 1.0, "{:.3f}"),
    ("r_abs_deg", "ΔR_abs (°)", "R_abs_deg", 1.0, "{:.2f}"),
    ("t_abs_cm", "Δt_abs (cm)", "t_abs_m", 100.0, "{:.2f}"),
    ("r_rel_deg", "ΔR_rel (°)", "R_rel_deg", 1.0, "{:.2f}"),
    ("t_rel_mm", "Δt_rel (mm)", "t_rel_m", 1000.0, "{:.2f}"),
    ("s_per_frame", "s/frame", "seconds_per_frame", 1.0, "{:.3f}"),
    ("cpu_s_per_frame", "CPU s/frame", "cpu_seconds_per_frame", 1.0, "{:.3f}"),
]


def find_sequences(suite_dir: str | Path) -> list[Path]:
    """LiFT sequence folders directly under suite_dir (suite order first when it is the named suite)."""
    root = Path(suite_dir)
    if not root.is_dir():
        raise LiftDataError("suite folder does not exist", root)
    seqs = [p for p in sorted(root.iterdir()) if p.is_dir() and (p / "metadata.json").is_file()]
    if not seqs:
        raise LiftDataError("no LiFT sequences (folders with metadata.json) inside", root)
    from ..synthetic.suite import SUITE

    order = {n: k for k, n in enumerate(SUITE)}
    return sorted(seqs, key=lambda p: (order.get(p.name, len(order)), p.name))


@dataclass
class BenchResult:
    """rows: one dict per (sequence, method) plus the per-method means; the written files; failed:
    one dict per run that failed (sequence, method, run_dir, error, traceback)."""

    rows: list
    markdown: str
    md_path: Path
    csv_path: Path
    failed: list = field(default_factory=list)


class BenchFailed(LiftDataError):
    """Some runs of a bench failed; the others finished and the tables were written (`result`)."""

    def __init__(self, result: BenchResult):
        self.result = result
        first = result.failed[0]
        super().__init__(f"{len(result.failed)} run(s) failed, first {first['sequence']} / {first['method']}: "
                         f"{first['error']} (all in {result.md_path.with_suffix('.failed.txt')}; the other runs "
                         "finished)", result.md_path.parent)


def _row(seq: str, method: str, m: dict) -> dict:
    row = {"sequence": seq, "method": method, "frames": m.get("frames")}
    for key, _, src, scale, _ in COLUMNS:
        v = m.get(src)
        row[key] = None if v is None else float(v) * scale
    return row


def _mean_rows(rows: list, methods: list) -> list:
    out = []
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        if not mine:
            continue
        mean = {"sequence": "mean", "method": method, "frames": int(sum(r["frames"] or 0 for r in mine))}
        for key, *_ in COLUMNS:
            vals = [r[key] for r in mine if r[key] is not None]
            mean[key] = float(np.mean(vals)) if vals else None
        out.append(mean)
    return out


def aggregate_rows(runs: list, methods: list) -> list:
    """Per (sequence, method) over its noise seeds: each metric's mean, and `<key>_std` (sample
    standard deviation, ddof = 1; 0 for one seed), `<key>_min`, `<key>_max`, `n_seeds`. Then per
    method a "mean" row: the suite mean of each seed, averaged, with the spread of those suite means
    over the seeds (a seed missing on some sequence is left out of that row)."""
    def stats(vals: list, row: dict, key: str) -> None:
        a = np.asarray([v for v in vals if v is not None], dtype=np.float64)
        row[key] = float(a.mean()) if len(a) else None
        row[f"{key}_std"] = float(a.std(ddof=1)) if len(a) > 1 else (0.0 if len(a) else None)
        row[f"{key}_min"] = float(a.min()) if len(a) else None
        row[f"{key}_max"] = float(a.max()) if len(a) else None

    out = []
    groups: dict = {}
    for r in runs:
        groups.setdefault((r["sequence"], r["method"]), []).append(r)
    for (seq, method), rs in groups.items():
        row = {"sequence": seq, "method": method, "frames": rs[0]["frames"], "n_seeds": len(rs)}
        for key, *_ in COLUMNS:
            stats([r[key] for r in rs], row, key)
        out.append(row)
    for method in methods:
        mine = [r for r in runs if r["method"] == method]
        if not mine:
            continue
        seqs = sorted({r["sequence"] for r in mine})
        by_seed: dict = {}
        for r in mine:
            by_seed.setdefault(r.get("noise_seed"), {})[r["sequence"]] = r
        full = {k: v for k, v in by_seed.items() if len(v) == len(seqs)}
        row = {"sequence": "mean", "method": method, "frames": int(sum(r["frames"] or 0 for r in out
                                                                          if r["method"] == method)),
               "n_seeds": len(full)}
        for key, *_ in COLUMNS:
            means = []
            for per_seq in full.values():
                vals = [per_seq[s][key] for s in seqs if per_seq[s][key] is not None]
                means.append(float(np.mean(vals)) if vals else None)
            stats(means, row, key)
        out.append(row)
    return out


def write_run_rows(runs: list, out, depth_source: str) -> Path:
    """bench_<depth>_runs.csv: one row per run (sequence, method, noise seed and its metrics)."""
    import io

    from ..io.files import atomic_path

    path = Path(out) / f"bench_{depth_source}_runs.csv"
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(["sequence", "method", "noise_seed", "frames"] + [c[0] for c in COLUMNS])
    for r in runs:
        w.writerow([r["sequence"], r["method"], r.get("noise_seed", ""), r["frames"]]
                   + ["" if r[c[0]] is None else f"{r[c[0]]:.6g}" for c in COLUMNS])
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, "bench runs table") as tmp:
        tmp.write_text(buf.getvalue(), newline="")
    return path


def format_table(rows: list, depth_source: str, note: str = "", failed: list | None = None) -> str:
    """Markdown table of bench rows (per-sequence rows, then the means)."""
    head = ["Sequence", "Method"] + [c[1] for c in COLUMNS]
    lines = [f"# Trackers on the synthetic suite — depth: `{depth_source}`", "",
             (f"AUC variant: `{HEADLINE_VARIANT}` (FoundationPose: accuracy at 101 thresholds 0…{AUC_MAX} m, "
             "trapezoid, ÷0.1; mesh vertices of `object.ply` as model points). ΔR/Δt: means over frames "
             "(absolute) and over consecutive pairs (relative, object frame), as in the paper's Table 1. "
             "s/frame: the method's wall time per tracked frame (frame 0 is the ground-truth start); CPU "
             "s/frame: its process time (all threads). Reading the frame (the light field's views, a noisy "
             "copy's perturbation) is input, booked as load time, for every method alike. The machine may be "
             "shared: compare CPU times."), ""]
    if note:
        lines += [note, ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [("**mean**" if r["sequence"] == "mean" else r["sequence"]), r["method"]]
        for key, _, _, _, fmt in COLUMNS:
            v, sd = r[key], r.get(f"{key}_std")
            cells.append("n/a" if v is None else fmt.format(v) + ("" if sd is None else " ± " + fmt.format(sd)))
        lines.append("| " + " | ".join(cells) + " |")
    if failed:
        head_line = (f"**{len(failed)} run(s) failed** (not in the table; tracebacks in "
                     f"`bench_{depth_source}.failed.txt`):")
        lines += ["", head_line, ""]
        lines += [f"* {f['sequence']} / {f['method']}: {_one_line(f['error'])}" for f in failed]
    return "\n".join(lines) + "\n"


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


def bench_run(seq: str, run_dir: str, method: str, options: dict | None, depth_source: str,
              max_frames: int | None, noise_seed: int | None = None, log=None, progress=None) -> dict:
    """One bench task: track_sequence of one method on one sequence (perturbed by noise_seed when
    given) into its run folder (resumes an interrupted run, reuses a finished one). What it returns
    is small, so a worker sends it back cheaply."""
    from .run import track_sequence

    res = track_sequence(seq, run_dir, method, options, depth_source=depth_source, max_frames=max_frames, log=log,
                         progress=progress, perturb=noise_seed)
    return {"metrics": res.metrics, "computed": res.computed, "untracked": list(res.untracked),
            "complete": res.complete}


def run_is_finished(seq, run_dir, method: str, options: dict | None, depth_source: str,
                    noise_seed: int | None = None) -> bool:
    """Whether run_dir holds a complete run of exactly these settings (run.json "complete", the same
    settings hash, poses and metrics written): track_sequence would compute nothing there."""
    import json

    from ..io.results import settings_hash
    from .registry import make_method
    from .run import _settings, open_sequence

    run_dir = Path(run_dir)
    try:
        info = json.loads((run_dir / "run.json").read_text())
        if not isinstance(info, dict) or info.get("state") != "complete":
            return False
        if not all((run_dir / f).is_file() for f in ("poses.npy", "metrics.json", "frames.jsonl")):
            return False
        digest = settings_hash(_settings(make_method(method, options), open_sequence(seq, depth_source, noise_seed),
                                         depth_source))
    except (OSError, ValueError):  # unreadable, or a broken sequence (LiftDataError): the task will say why
        return False
    return info.get("settings_hash") == digest


def _run_line(o: Outcome, seq: str, method: str, here: str) -> str:
    """The one line a finished bench run gets ("[bench] SEQ / METHOD: ADD AUC ...")."""
    on = f" on {o.where}" if o.where and o.where != here else ""  # a worker's host:pid
    if not o.ok:
        return f"[bench] {seq} / {method}: FAILED after {o.seconds:.1f} s{on}: {_one_line(o.error)}"
    res = o.value
    if res["metrics"] is None:
        return f"[bench] {seq} / {method}: no metrics (incomplete run or no ground truth)"
    lost = f"; {len(res['untracked'])} frames NOT TRACKED: {res['untracked']}" if res["untracked"] else ""
    return (f"[bench] {seq} / {method}: ADD AUC {res['metrics']['ADD_AUC']:.3f} "
            f"({res['computed']} frames computed, {o.seconds:.1f} s{on}{lost})")


def run_bench(suite_dir, methods: list[str], out, depth_source: str = "sensor", sequences: list[str] | None = None,
              options: dict | None = None, max_frames: int | None = None, note: str = "", log=None,
              track_progress=None, engine: Engine | None = None, raise_on_failure: bool = True,
              tables_only: bool = False, progress=None, noise_seeds: int = 0) -> BenchResult:
    """Run (or resume) every method on every sequence and write the tables (see the module docstring).

    log: optional callable(str) for one line per run (and one about the engine). progress: optional
    lift_nb.progress callback, a "bench" event as each run ends (its detail that line). track_progress:
    optional callable(sequence name, method) giving the progress callback of that run's track_sequence
    (e.g. a frame bar; its `write`, when it has one, takes the run's messages), closed afterwards when
    it has a close() (serial runs only: a worker has no console).
    engine: where the runs go (default: serial, in this process). raise_on_failure: raise BenchFailed
    after writing the tables when a run failed (else the failures are in the result's `failed`).
    tables_only: compute nothing; tabulate the runs that are finished (e.g. while a long bench is
    still going) and list the others, left out, in the table's note.
    noise_seeds: 0 tracks the sequences as stored; M ≥ 1 tracks each one M times, perturbed by noise
    seeds 1…M (lift_nb.synthetic.perturb, what a real rig adds) into ``<run folder>/noise<k>/``; the
    table then holds per (sequence, method) the mean ± standard deviation over the seeds, with min,
    max and n in the CSV, and every run's row in ``bench_<depth>_runs.csv`` (:func:`aggregate_rows`).
    The suite, the sequence names and the method names are checked first (LiftDataError)."""
    from ..progress import emit
    from . import get_method

    say = log or (lambda s: None)
    engine = engine or Engine()
    for m in methods:
        get_method(m)  # fail early on a typo
    seqs = find_sequences(suite_dir)
    if sequences:
        names = {p.name for p in seqs}
        bad = [s for s in sequences if s not in names]
        if bad:
            raise LiftDataError(f"sequences {bad} not in the suite ({sorted(names)})", suite_dir)
        seqs = [p for p in seqs if p.name in sequences]
    out = Path(out)
    if isinstance(noise_seeds, bool) or int(noise_seeds) != noise_seeds or noise_seeds < 0:
        raise LiftDataError(f"--noise-seeds must be a whole number >= 0, got {noise_seeds}")
    seeds = list(range(1, int(noise_seeds) + 1)) or [None]
    plan = [(seq, method, out / "runs" / depth_source / method / seq.name / (f"noise{k}" if k else ""), k)
            for seq in seqs for method in methods for k in seeds]
    tasks = [Task(f"{depth_source}/{method}/{seq.name}" + (f"/noise{k}" if k else ""), bench_run,
                  (str(seq.absolute()), str(run_dir.absolute()), method, (options or {}).get(method), depth_source,
                   max_frames, k))  # absolute: a remote worker's working folder is not ours
             for seq, method, run_dir, k in plan]
    where = {t.key: (seq.name + (f" noise {k}" if k else ""), method) for t, (seq, method, _, k) in zip(tasks, plan)}

    here = f"{socket.gethostname()}:{os.getpid()}"

    finished = []

    def report(o: Outcome) -> None:
        finished.append(o.key)
        line = _run_line(o, *where[o.key], here)
        say(line)
        emit(progress, "bench", len(finished), len(tasks), line)

    outcomes: dict[str, Outcome] = {}

    def read_finished(todo: list) -> list:
        """Read the finished runs here (nothing to compute, no cluster for them); the rest back."""
        rest = []
        for t in todo:
            if run_is_finished(t.args[0], t.args[1], t.args[2], t.args[3], depth_source, t.args[6]):
                outcomes[t.key] = call(t.fn, t.args, t.kwargs, None, t.key)
                report(outcomes[t.key])
            else:
                rest.append(t)
        return rest

    if tables_only:
        left_out = [t.key for t in read_finished(tasks)]
        for key in left_out:
            seq, method = where[key]
            say(f"[bench] {seq} / {method}: not finished, left out (--tables-only)")
        tasks_plan = [(t, p) for t, p in zip(tasks, plan) if t.key in outcomes]
        tasks, plan = [t for t, _ in tasks_plan], [p for _, p in tasks_plan]
        if left_out:
            note = (note + "\n\n" if note else "") + ("Not finished when this table was written, left out "
                                                     "(means are over the rest): " + ", ".join(left_out) + ".")
    elif engine.kind == "serial":
        for t in tasks:
            seq, method = where[t.key]
            tp = track_progress(seq, method) if track_progress is not None else None
            try:
                o = call(t.fn, t.args, {"log": getattr(tp, "write", None), "progress": tp}, engine.task_threads, t.key)
            finally:
                if hasattr(tp, "close"):
                    tp.close()
            outcomes[t.key] = o
            report(o)
    else:
        for o in run_tasks(read_finished(tasks), engine, on_done=report, log=say):
            outcomes[o.key] = o
    rows, failed = [], []
    for t, (seq, method, run_dir, k) in zip(tasks, plan):
        o = outcomes[t.key]
        if not o.ok:
            failed.append({"sequence": where[t.key][0], "method": method, "run_dir": str(run_dir), "error": o.error,
                           "traceback": o.traceback, "where": o.where})
        elif o.value["metrics"] is not None:
            rows.append({**_row(seq.name, method, o.value["metrics"]), **({"noise_seed": k} if k else {})})
    if noise_seeds:
        write_run_rows(rows, out, depth_source)
        rows = aggregate_rows(rows, methods)
        note = (note + "\n\n" if note else "") + (
            f"Each row: mean ± standard deviation over {noise_seeds} noise seed(s) (the sequence as a real rig "
            "would record it: lift_nb.synthetic.perturb); the **mean** row's spread is that of the suite mean "
            f"over the seeds. Every run's row: `bench_{depth_source}_runs.csv`.")
    else:
        rows += _mean_rows(rows, methods)
        # an earlier noise-seed bench's per-run rows no longer describe this table (its runs stay in runs/)
        (out / f"bench_{depth_source}_runs.csv").unlink(missing_ok=True)
    result = write_tables(rows, out, depth_source, note, failed)
    if failed and raise_on_failure:
        raise BenchFailed(result)
    return result


def write_tables(rows: list, out, depth_source: str, note: str = "", failed: list | None = None) -> BenchResult:
    """Write bench_<depth_source>.md and .csv (atomically) and, when runs failed, .failed.txt."""
    import io

    from ..io.files import atomic_path

    out = Path(out)
    md = format_table(rows, depth_source, note, failed)
    md_path = out / f"bench_{depth_source}.md"
    csv_path = out / f"bench_{depth_source}.csv"
    fail_path = out / f"bench_{depth_source}.failed.txt"
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    spread = any("n_seeds" in r for r in rows)
    keys = [c[0] for c in COLUMNS]
    if spread:  # the aggregates of a noise-seed bench: each metric's mean, then its spread
        keys += [f"{k}_{s}" for k in (c[0] for c in COLUMNS) for s in ("std", "min", "max")]
    w.writerow(["sequence", "method", "frames", "depth_source", "auc_variant"] + (["n_seeds"] if spread else [])
               + keys)

    def num(v):
        return "" if v is None else f"{v:.6g}"

    for r in rows:
        w.writerow([r["sequence"], r["method"], r["frames"], depth_source, HEADLINE_VARIANT]
                   + ([r.get("n_seeds", "")] if spread else []) + [num(r.get(k)) for k in keys])
    with atomic_path(md_path, "bench table") as tmp:
        tmp.write_text(md)
    with atomic_path(csv_path, "bench table") as tmp:
        tmp.write_text(buf.getvalue(), newline="")
    if failed:
        text = "\n".join(f"== {f['sequence']} / {f['method']} ({f['run_dir']}; ran on {f.get('where') or '?'})\n"
                         f"{f['error']}\n{f.get('traceback') or ''}" for f in failed)
        with atomic_path(fail_path, "list of failed runs") as tmp:
            tmp.write_text(text)
    else:
        fail_path.unlink(missing_ok=True)
    return BenchResult(rows, md, md_path, csv_path, list(failed or []))
