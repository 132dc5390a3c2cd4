"""Finished `lift track` / `lift bench` run folders side by side: ADD AUC, CPU s per tracked frame and
keyframes per sequence, and the error at a chosen frame, one column per labelled root.

    .venv/bin/python benchmarks/compare_runs.py --out reports/bench/tracking_defaults.md \
        --title "..." --note "..." old=reports/bench/runs/sensor/lift new=/tmp/b/runs/sensor/lift

Each ROOT holds one folder per sequence with `metrics.json` and `frames.jsonl` (a run folder of
`lift track`), or with one such folder per noise seed (`noise1/`, … as `lift bench --noise-seeds`
writes them: the cell is then mean ± std over the seeds, and a run of the sequence as stored
beside them is left out); a sequence missing from a root is shown
as "-". The mean row is over the sequences every root has. Nothing is recomputed: the numbers are
the runs' own. `--cpu stages` takes the tracker's own stage clock (info.cpu_seconds.total) instead
of the run loop's step time: comparable across commits where step_cpu_s changed meaning (since
7210c62 it leaves out reading the light field, as it always did for the peers).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def run_row(folder: Path, cpu: str = "step") -> dict | None:
    """ADD AUC, CPU s per tracked frame (`cpu` "step": step_cpu_s; "stages": the stage clock's total),
    keyframes, and per-frame errors of one run folder, or None."""
    metrics = folder / "metrics.json"
    if not metrics.is_file():
        return None
    m = json.loads(metrics.read_text())
    records = [json.loads(line) for line in (folder / "frames.jsonl").read_text().splitlines() if line.strip()]
    tracked = [r for r in records if r["frame"] > 0]
    seconds = [r["step_cpu_s"] if cpu == "step" else (r.get("info") or {}).get("cpu_seconds", {}).get("total", np.nan)
               for r in tracked]
    return {"add": float(m["ADD_AUC"]), "cpu": float(np.mean(seconds)),
            "keyframes": sum(bool((r.get("info") or {}).get("keyframe")) for r in tracked), "frames": len(records),
            "t_mm": [1000 * t for t in m["per_frame"]["t_abs_m"]], "r_deg": list(m["per_frame"]["R_abs_deg"])}


def sequence_row(folder: Path, cpu: str = "step") -> dict | None:
    """The mean over a sequence folder's noise-seed runs (`noise*/`) with the ADD AUC's standard
    deviation (ddof 1) and their count, or, without any, run_row of the folder itself (a run of the
    sequence as stored, which a bench folder may hold beside its noise runs); None when neither."""
    runs = [r for r in (run_row(d, cpu) for d in sorted(folder.glob("noise*"))) if r is not None]
    if not runs:
        one = run_row(folder, cpu)
        return None if one is None else {**one, "add_std": None, "n": 1}
    add = [r["add"] for r in runs]
    return {"add": float(np.mean(add)), "add_std": float(np.std(add, ddof=1)) if len(add) > 1 else 0.0, "n": len(runs),
            "cpu": float(np.mean([r["cpu"] for r in runs])), "keyframes": float(np.mean([r["keyframes"] for r in runs])),
            "frames": runs[0]["frames"]}


def _cell(r: dict) -> str:
    if r["add_std"] is None:
        return f"{r['add']:.3f} · {r['cpu']:.2f} s · kf {r['keyframes']}"
    return f"{r['add']:.3f} ± {r['add_std']:.3f} ({r['n']}) · {r['cpu']:.2f} s · kf {r['keyframes']:.1f}"


def table(roots: list[tuple[str, Path]], cpu: str = "step") -> list[str]:
    seqs = sorted({p.parent.name for _, r in roots for p in r.glob("*/metrics.json")}
                  | {p.parent.parent.name for _, r in roots for p in r.glob("*/noise*/metrics.json")})
    rows = {(label, s): sequence_row(root / s, cpu) for label, root in roots for s in seqs}
    lines = ["| sequence | " + " | ".join(f"`{label}`" for label, _ in roots) + " |",
             "|---|" + "---|" * len(roots)]
    for s in seqs:
        cells = []
        for label, _ in roots:
            r = rows[(label, s)]
            cells.append("-" if r is None else _cell(r))
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    common = [s for s in seqs if all(rows[(label, s)] is not None for label, _ in roots)]
    if common:
        means = []
        for label, _ in roots:
            v = [rows[(label, s)] for s in common]
            means.append(f"**{np.mean([r['add'] for r in v]):.3f} · {np.mean([r['cpu'] for r in v]):.2f} s**")
        lines.append(f"| mean of {len(common)} | " + " | ".join(means) + " |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("roots", nargs="+", help="LABEL=ROOT (a folder of per-sequence run folders)")
    ap.add_argument("--out", required=True, help="markdown report to write")
    ap.add_argument("--title", default="Runs side by side")
    ap.add_argument("--note", action="append", default=[], help="a paragraph above the table (repeatable)")
    ap.add_argument("--cpu", choices=("step", "stages"), default="step",
                    help="CPU s per frame from the run loop's step time or the tracker's stage clock")
    args = ap.parse_args(argv)
    roots = []
    for item in args.roots:
        label, sep, root = item.partition("=")
        if not sep or not Path(root).is_dir():
            ap.error(f"{item!r}: give LABEL=ROOT with an existing folder")
        roots.append((label, Path(root)))
    text = [f"# {args.title}", "", *[p + "\n" for p in args.note],
            "Cells: ADD AUC (± std over noise seeds, their number) · CPU s per tracked frame (process time, "
            f"frame 0 left out; {'the step' if args.cpu == 'step' else 'the sum of the tracker stages'}) · "
            "keyframes after frame 0.", "", *table(roots, args.cpu), ""]
    Path(args.out).write_text("\n".join(text))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
