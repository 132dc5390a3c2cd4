"""The benchmark harness: every method on every sequence of a suite, one table per depth source.

`run_bench(suite_dir, methods, out, depth_source)` tracks with lift_nb.harness.track_sequence into
``out/runs/<depth_source>/<method>/<sequence>/`` (finished runs are reused, interrupted ones resume)
and writes ``out/bench_<depth_source>.md`` and ``.csv``: ADD and ADD-S AUC (FoundationPose's
101-threshold trapezoid, ``fp101``, over 0–0.1 m; lift_nb.metrics), mean absolute and relative
rotation / translation errors, and the method's wall and CPU seconds per frame, per sequence and
averaged over the sequences (each sequence weighs the same).
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LiftDataError
from ..metrics import AUC_MAX, HEADLINE_VARIANT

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
    """rows: one dict per (sequence, method) plus the per-method means; the written files."""

    rows: list
    markdown: str
    md_path: Path
    csv_path: Path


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


def format_table(rows: list, depth_source: str, note: str = "") -> str:
    """Markdown table of bench rows (per-sequence rows, then the means)."""
    head = ["Sequence", "Method"] + [c[1] for c in COLUMNS]
    lines = [f"# Trackers on the synthetic suite — depth: `{depth_source}`", "",
             f"AUC variant: `{HEADLINE_VARIANT}` (FoundationPose: accuracy at 101 thresholds 0…{AUC_MAX} m, "
             "trapezoid, ÷0.1; mesh vertices of `object.ply` as model points). ΔR/Δt: means over frames "
             "(absolute) and over consecutive pairs (relative, object frame), as in the paper's Table 1. "
             "s/frame: the method's wall time per tracked frame (frame 0 is the ground-truth start); CPU "
             "s/frame: its process time (all threads). The machine may be shared: compare CPU times.", ""]
    if note:
        lines += [note, ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [("**mean**" if r["sequence"] == "mean" else r["sequence"]), r["method"]]
        for key, _, _, _, fmt in COLUMNS:
            v = r[key]
            cells.append("n/a" if v is None else fmt.format(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_bench(suite_dir, methods: list[str], out, depth_source: str = "sensor", sequences: list[str] | None = None,
              options: dict | None = None, max_frames: int | None = None, note: str = "", log=None,
              track_log=None) -> BenchResult:
    """Run (or resume) every method on every sequence and write the tables (see the module docstring).

    log: optional callable(str) for one line per run; track_log: optional callable(sequence name,
    method) giving the `log` of that run's track_sequence (e.g. a progress bar), which is closed
    afterwards when it has a close()."""
    from . import get_method, track_sequence

    say = log or (lambda s: None)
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
    rows = []
    for seq in seqs:
        for method in methods:
            run_dir = out / "runs" / depth_source / method / seq.name
            t0 = time.perf_counter()
            tlog = track_log(seq.name, method) if track_log is not None else None
            try:
                res = track_sequence(seq, run_dir, method, (options or {}).get(method), depth_source=depth_source,
                                     max_frames=max_frames, log=tlog)
            finally:
                if hasattr(tlog, "close"):
                    tlog.close()
            if res.metrics is None:
                say(f"[bench] {seq.name} / {method}: no metrics (incomplete run or no ground truth)")
                continue
            rows.append(_row(seq.name, method, res.metrics))
            lost = f"; {len(res.untracked)} frames NOT TRACKED: {res.untracked}" if res.untracked else ""
            say(f"[bench] {seq.name} / {method}: ADD AUC {res.metrics['ADD_AUC']:.3f} "
                f"({res.computed} frames computed, {time.perf_counter() - t0:.1f} s{lost})")
    rows += _mean_rows(rows, methods)
    md = format_table(rows, depth_source, note)
    out.mkdir(parents=True, exist_ok=True)
    md_path = out / f"bench_{depth_source}.md"
    csv_path = out / f"bench_{depth_source}.csv"
    md_path.write_text(md)
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sequence", "method", "frames", "depth_source", "auc_variant"] + [c[0] for c in COLUMNS])
        for r in rows:
            w.writerow([r["sequence"], r["method"], r["frames"], depth_source, HEADLINE_VARIANT]
                       + ["" if r[c[0]] is None else f"{r[c[0]]:.6g}" for c in COLUMNS])
    return BenchResult(rows, md, md_path, csv_path)
