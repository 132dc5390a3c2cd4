"""What each departure from the paper buys: the paper's method at a CPU budget, then one departure at a time.

    python benchmarks/departures.py --suite data/synthetic [--out reports/departures] [--max-frames 8]
        [--sequences box_shiny_slide,jug_glossy_tilt,car_diffuse_throw] [--workers 2]

Rows (all on the light field alone, ground-truth masks, `lift_nb.method.presets`):
* ``paper``: the ``paper`` preset (every departure switched back) at the reduced budget BUDGET below
  instead of the paper's 1000 + 400 steps on every full-size view (hours per frame on a CPU);
* ``paper + <departure>``: the same with one departure switched to what ``fast`` does;
* ``fast``: the fast preset as it is (every departure, its own budget);
* the paper's Table 3 ablations for both (``paper`` at BUDGET, ``fast``).

Each (row, sequence) is one resumable run folder under OUT/runs/<row>/<sequence>; the tables go to
OUT/../departures.md (markdown) and OUT/departures.csv. Nothing is timed in tests; this is the
measurement.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "LIFT_RENDER_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core per run; the runs go side by side

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lift_nb.method.presets import ABLATIONS, DEPARTURES, departure_row  # noqa: E402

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


def rows() -> dict[str, dict]:
    """{row name: lift options} in report order."""
    out = {"paper": {"preset": "paper", **BUDGET}}
    for name in DEPARTURES:
        out[f"paper + {name}"] = {"preset": "paper", **BUDGET, **departure_row(name)}
    out["fast"] = {"preset": "fast"}
    for ablation in ABLATIONS:
        if ablation != "full":
            out[f"paper, {ablation}"] = {"preset": "paper", "ablation": ablation, **BUDGET}
            out[f"fast, {ablation}"] = {"preset": "fast", "ablation": ablation}
    return out


def _folder(row: str) -> str:
    return row.replace(" + ", "+").replace(", ", "_").replace(" ", "_")


def _run(task) -> tuple[str, str, dict | None, str]:
    row, options, seq, out, max_frames = task
    from lift_nb.harness import track_sequence

    try:
        res = track_sequence(seq, out, "lift", options, depth_source="sensor", max_frames=max_frames)
    except Exception as exc:  # one failed run is reported, the others go on
        return row, Path(seq).name, None, f"{type(exc).__name__}: {exc}"
    return row, Path(seq).name, res.metrics, ""


def _metrics_of_prefix(run_dir: Path, seq: Path, n: int) -> dict | None:
    """Metrics of the first n frames of a run (a --max-frames run is not 'complete', so score it here)."""
    import json

    import numpy as np

    from lift_nb.io import LiftSequence
    from lift_nb.io.mesh import read_mesh_vertices
    from lift_nb.metrics import evaluate

    log = run_dir / "frames.jsonl"
    if not log.is_file():
        return None
    records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()][:n]
    if len(records) < n:
        return None
    s = LiftSequence(seq)
    poses = np.stack([np.array(r["pose"]).reshape(4, 4) for r in records])
    m = evaluate(poses, s.obj_to_cam[:n], read_mesh_vertices(s.mesh_path) if s.mesh_path else None)
    cpu = [r.get("step_cpu_s") for r in records[1:]]
    m["cpu_seconds_per_frame"] = float(np.mean(cpu)) if cpu and None not in cpu else None
    return m


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--suite", default="data/synthetic")
    p.add_argument("--out", default="reports/departures")
    p.add_argument("--sequences", default=",".join(SEQUENCES))
    p.add_argument("--max-frames", type=int, default=8)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only-rows", default=None, help="comma-separated row names (default: all)")
    args = p.parse_args(argv)
    suite, out = Path(args.suite), Path(args.out)
    seqs = [suite / s for s in args.sequences.split(",")]
    missing = [str(s) for s in seqs if not (s / "metadata.json").is_file()]
    if missing:
        print(f"missing sequences {missing}: run `make data` (or `lift generate NAME --out DIR`) first")
        return 2
    table = rows()
    if args.only_rows:
        table = {k: v for k, v in table.items() if k in args.only_rows.split(",")}
    tasks = [(row, opts, str(seq), str(out / "runs" / _folder(row) / seq.name), args.max_frames)
             for row, opts in table.items() for seq in seqs]
    t0 = time.perf_counter()
    failures = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for fut in as_completed([pool.submit(_run, t) for t in tasks]):
            row, seq, _m, err = fut.result()
            print(f"[departures] {row} / {seq}: {'failed: ' + err if err else 'done'} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            if err:
                failures.append((row, seq, err))
    results = {(row, seq.name): _metrics_of_prefix(out / "runs" / _folder(row) / seq.name, seq, args.max_frames)
               for row in table for seq in seqs}
    write_report(results, list(table), [s.name for s in seqs], out, args.max_frames, failures,
                 time.perf_counter() - t0, args.workers)
    return 0


def write_report(results, row_names, seq_names, out: Path, max_frames: int, failures, seconds: float,
                 workers: int) -> None:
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
             f"{max_frames} frames each; light field only, ground-truth masks; {workers} single-threaded runs "
             f"side by side, {seconds / 60:.0f} min). `paper` = the paper preset with every departure switched "
             "back, at a reduced budget (the fast preset's training and view budget, 40 refinement steps: "
             "`benchmarks/departures.py::BUDGET`); `paper + X` switches one departure to what `fast` does; "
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
    if failures:
        lines += ["", "Failed runs:", ""] + [f"* {r} / {s}: {e}" for r, s, e in failures]
    (out.parent / "departures.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out.parent / 'departures.md'} and {out / 'departures.csv'}")


if __name__ == "__main__":
    raise SystemExit(main())
