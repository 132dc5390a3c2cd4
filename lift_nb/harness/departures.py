"""The paper's method against its departures, one at a time (what benchmarks/departures.py runs).

Rows (lift on the light field alone; lift_nb.method.presets): ``paper`` = the paper preset at a
reduced budget (:data:`BUDGET`), ``paper + <departure>`` = the same with one departure switched to
what ``fast`` does, ``fast`` = the fast preset as it is, and the paper's Table 3 ablations for both.
Each (row, sequence) is one resumable run folder; :func:`write_report` writes the markdown table
and a CSV that notebook 08 draws.
"""

from __future__ import annotations

import csv
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from ..method.presets import ABLATIONS, DEPARTURES, departure_row

# The reduced paper budget: the fast preset's training and view budget, and 40 refinement steps (the
# paper's StepLR leaves the learning rate at 1e-5 after step 40, so later steps hardly move the pose).
BUDGET = {
    "gaussians.init.max_gaussians": 2048,
    "gaussians.train.steps": 100,
    "gaussians.train.views_per_step": 8,
    "gaussians.train.crop_to_object": True,
    "gaussians.train.max_side": 96,
    "gaussians.train.eval_every": 25,
    "coarse.selection_views": 16,
    "refine.steps": 40,
    "refine.views_per_step": 6,
    "refine.max_side": 96,
}
SEQUENCES = ("box_shiny_slide", "jug_glossy_tilt", "car_diffuse_throw")


def rows(budget: dict | None = None) -> tuple[dict[str, dict], list[str]]:
    """({row name: lift options} in report order, departures that change nothing here).

    Args:
        budget: the reduced paper budget (overrides on top of the paper preset); default BUDGET.
    """
    from ..method.method import lift_config

    budget = BUDGET if budget is None else budget
    out = {"paper": {"preset": "paper", **budget}}
    paper, same = lift_config(out["paper"])[0], []
    for name in DEPARTURES:
        opts = {"preset": "paper", **budget, **departure_row(name)}
        if lift_config(opts)[0] == paper:  # e.g. the dense prior without Depth Anything weights
            same.append(name)
            continue
        out[f"paper + {name}"] = opts
    out["fast"] = {"preset": "fast"}
    for ablation in ABLATIONS:
        if ablation != "full":
            # the ablation's own settings after the budget (no-online-training sets the training steps)
            out[f"paper, {ablation}"] = {"preset": "paper", **budget, **ABLATIONS[ablation], "ablation": ablation}
            out[f"fast, {ablation}"] = {"preset": "fast", "ablation": ablation}
    return out, same


def _folder(row: str) -> str:
    return row.replace(" + ", "+").replace(", ", "_").replace(" ", "_")


def _run(task) -> tuple[str, str, str]:
    """(row, sequence name, error or "") of one resumable run."""
    row, options, seq, out, max_frames = task
    from .run import track_sequence

    try:
        track_sequence(seq, out, "lift", options, depth_source="sensor", max_frames=max_frames)
    except Exception as exc:  # one failed run is reported, the others go on
        return row, Path(seq).name, f"{type(exc).__name__}: {exc}"
    return row, Path(seq).name, ""


def _metrics_of_prefix(run_dir: Path, seq: Path, n: int) -> dict | None:
    """Metrics of the first n frames of a run (a --max-frames run is not 'complete', so score it here);
    None while fewer than n readable records exist."""
    import numpy as np

    from ..io import LiftSequence
    from ..io.results import FrameLog
    from ..metrics import evaluate

    records = FrameLog(run_dir).read()[:n]
    if len(records) < n:
        return None
    s = LiftSequence(seq)
    poses = np.stack([np.array(r["pose"]).reshape(4, 4) for r in records])
    m = evaluate(poses, s.obj_to_cam[:n], s.mesh_points())
    cpu = [r.get("step_cpu_s") for r in records[1:]]
    m["cpu_seconds_per_frame"] = float(np.mean(cpu)) if cpu and None not in cpu else None
    return m

def run_departures(seqs: list[Path], out: Path, table: dict[str, dict], max_frames: int, workers: int = 1,
                   log=print) -> tuple[dict, list, float]:
    """Track every (row, sequence); returns ({(row, sequence name): metrics of the first max_frames
    frames or None}, failures [(row, sequence, error)], seconds)."""
    tasks = [(row, opts, str(seq), str(out / "runs" / _folder(row) / seq.name), max_frames)
             for row, opts in table.items() for seq in seqs]
    t0 = time.perf_counter()
    failures = []

    def report(row: str, seq: str, err: str) -> None:
        log(f"[departures] {row} / {seq}: {'failed: ' + err if err else 'done'} ({time.perf_counter() - t0:.0f} s)")
        if err:
            failures.append((row, seq, err))

    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for fut in as_completed([pool.submit(_run, t) for t in tasks]):
                report(*fut.result())
    else:
        for t in tasks:
            report(*_run(t))
    return collect(seqs, out, table, max_frames), failures, time.perf_counter() - t0


def collect(seqs: list[Path], out: Path, table: dict[str, dict], max_frames: int) -> dict:
    """{(row, sequence name): metrics of the first max_frames frames of its run, or None}."""
    return {(row, seq.name): _metrics_of_prefix(out / "runs" / _folder(row) / seq.name, seq, max_frames)
            for row in table for seq in seqs}


def read_csv(path: str | Path) -> list[dict]:
    """Rows of departures.csv with numbers as floats (None where missing)."""
    with open(path) as fh:
        return [{k: (v if k in ("row", "sequence") else (float(v) if v not in ("", "None") else None))
                 for k, v in r.items()} for r in csv.DictReader(fh)]


def write_report(results, row_names, seq_names, out: Path, max_frames: int, failures, seconds: float,
                 workers: int, same: list[str]) -> None:
    import numpy as np

    out.mkdir(parents=True, exist_ok=True)
    keys = (("ADD_AUC", "ADD AUC"), ("ADDS_AUC", "ADD-S AUC"), ("R_abs_deg", "ΔR_abs (°)"),
            ("t_abs_m", "Δt_abs (mm)"), ("cpu_seconds_per_frame", "CPU s/frame"))

    def cell(m, k):
        if m is None or m.get(k) is None:
            return None
        return m[k] * (1000 if k == "t_abs_m" else 1)

    mean = {row: {k: (float(np.mean(v)) if len(v := [cell(results[(row, s)], k) for s in seq_names
                                                        if cell(results[(row, s)], k) is not None]) == len(seq_names)
                      else None) for k, _ in keys} for row in row_names}
    with open(out / "departures.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["row", "sequence"] + [k for k, _ in keys])
        for row in row_names:
            for s in seq_names:
                w.writerow([row, s] + [cell(results[(row, s)], k) for k, _ in keys])
            w.writerow([row, "mean"] + [mean[row][k] for k, _ in keys])
    base = mean.get("paper", {}).get("ADD_AUC")
    lines = ["# Departures from the paper, measured one at a time", "",
             f"`python benchmarks/departures.py` ({len(seq_names)} sequences: {', '.join(seq_names)}; first "
             f"{max_frames} frames each; light field only, ground-truth masks; single-threaded runs, "
             + (f"{workers} side by side, {seconds / 60:.0f} min)." if seconds else
                "this table rebuilt from the finished run folders with --report-only).")
             + " `paper` = the paper preset with every departure switched "
             "back, at a reduced budget (the fast preset's training and view budget, 40 refinement steps: "
             "`lift_nb.harness.departures.BUDGET`); `paper + X` switches one departure to what `fast` does; "
             "`fast` has them all (its own budget, 20 refinement steps). The dense prior is the plane sweep "
             "in every row (no Depth Anything weights here). Switches and reasons: docs/departures.md.", "",
             "| row | " + " | ".join(h for _, h in keys) + " | ΔADD vs paper |", "|---" * (len(keys) + 2) + "|"]
    for row in row_names:
        m = mean[row]
        vals = ["n/a" if m[k] is None else (f"{m[k]:.3f}" if "AUC" in k else f"{m[k]:.2f}") for k, _ in keys]
        delta = "" if base is None or m["ADD_AUC"] is None or row == "paper" else f"{m['ADD_AUC'] - base:+.3f}"
        lines.append(f"| {row} | " + " | ".join(vals) + f" | {delta} |")
    lines += ["", "Per sequence (ADD / ADD-S AUC):", "", "| row | " + " | ".join(seq_names) + " |",
              "|---" * (len(seq_names) + 1) + "|"]
    for row in row_names:
        cells = []
        for s in seq_names:
            m = results[(row, s)]
            cells.append("n/a" if m is None else f"{m['ADD_AUC']:.3f} / {m['ADDS_AUC']:.3f}")
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    if same:
        lines += ["", "Not run, because switching them changes nothing on this machine: "
                  + ", ".join(f"`{n}`" for n in same) + "."]
    if failures:
        lines += ["", "Failed runs:", ""] + [f"* {r} / {s}: {e}" for r, s, e in failures]
    (out.parent / "departures.md").write_text("\n".join(lines) + "\n")
