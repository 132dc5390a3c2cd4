"""How far one lift run is from the next when only the capture noise changes: the clean render and
M perturbed copies (lift_nb.synthetic.perturb) of a small synthetic suite, lift and two peers.

    python benchmarks/noise_spread.py [--work /tmp/lift_engine_bench] [--seeds 3] [--workers 2]
        [--size 160 120] [--views 5 5] [--frames 8] [--methods lift,icp,colored-icp] [--out reports/noise_spread.md]

Runs `lift bench` twice on the same suite (as stored, and with `--noise-seeds M`), on a LocalCluster
of --workers single-threaded workers (the runs are independent: the engine pays here), then writes
per (sequence, method) the clean ADD AUC, the mean ± standard deviation over the seeds, their range,
and the spread over all M + 1 inputs. The suite is the one benchmarks/engine.py generates (box,
jug, teabox, car; a fixed seed), so the two share it when --work is the same.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def read_csv(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def main(argv=None) -> int:
    from engine import SEQUENCES, make_suite

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--work", default="/tmp/lift_engine_bench")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--size", type=int, nargs=2, default=(160, 120))
    p.add_argument("--views", type=int, nargs=2, default=(5, 5))
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--methods", default="lift,icp,colored-icp")
    p.add_argument("--out", default=str(ROOT / "reports" / "noise_spread.md"))
    args = p.parse_args(argv)
    work = Path(args.work)
    suite = work / f"suite_{args.size[0]}x{args.size[1]}_{args.views[0]}x{args.views[1]}_{args.frames}f"
    make_suite(suite, args.size, args.views, args.frames)
    bench = [sys.executable, "-m", "lift_nb", "bench", str(suite), "--methods", args.methods, "--depth-source",
             "sensor", "--quiet", "--workers", str(args.workers)]
    t0 = time.perf_counter()
    for sub, extra in (("clean", []), ("noisy", ["--noise-seeds", str(args.seeds)])):
        print(f"lift bench ({sub}) ...", flush=True)
        r = subprocess.run(bench + ["--out", str(work / f"noise_{sub}")] + extra, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"lift bench ({sub}) failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    wall = time.perf_counter() - t0
    clean = {(r["sequence"], r["method"]): float(r["add_auc"]) for r in read_csv(work / "noise_clean" / "bench_sensor.csv")
             if r["sequence"] != "mean"}
    runs: dict = {}
    for r in read_csv(work / "noise_noisy" / "bench_sensor_runs.csv"):
        runs.setdefault((r["sequence"], r["method"]), []).append(float(r["add_auc"]))
    methods = args.methods.split(",")
    lines = [
        "# ADD AUC against capture noise: the clean render and perturbed copies",
        "",
        (f"`benchmarks/noise_spread.py`, measured {time.strftime('%Y-%m-%d %H:%M')} ({wall / 60:.1f} min on a "
         f"{args.workers}-worker LocalCluster). Suite: {', '.join(SEQUENCES)} ({args.size[0]}×{args.size[1]}, "
         f"{args.views[0]}×{args.views[1]} views, {args.frames} frames), sensor depth for the peers, the light "
         f"field alone for lift (fast preset). Noisy: {args.seeds} copies by `lift bench --noise-seeds "
         f"{args.seeds}` (lift_nb.synthetic.perturb defaults: calibration 0.1 mm / 0.03° per view, gain 2 %, "
         "black level 0.004, vignetting 15 %, defocus 0.4 px, shot + read noise 6 000 / 4 e⁻; sensor depth "
         "unperturbed). std: over the noisy copies (ddof 1); all: over the clean render and the copies."),
        "",
        "| sequence | method | clean | noisy mean ± std | noisy min … max | std over all |",
        "|---|---|---|---|---|---|",
    ]
    stds = {m: [] for m in methods}
    for seq in SEQUENCES:
        for m in methods:
            v = runs.get((seq, m), [])
            if not v:
                continue
            allv = v + ([clean[(seq, m)]] if (seq, m) in clean else [])
            sd_all = float(np.std(allv, ddof=1)) if len(allv) > 1 else 0.0
            stds[m].append(float(np.std(v, ddof=1)) if len(v) > 1 else 0.0)
            lines.append(f"| {seq} | {m} | {clean.get((seq, m), float('nan')):.3f} | {np.mean(v):.3f} ± "
                         f"{stds[m][-1]:.3f} | {min(v):.3f} … {max(v):.3f} | {sd_all:.3f} |")
    lines += ["", "Largest per-sequence standard deviation over the noisy copies: "
              + ", ".join(f"{m} {max(s):.3f}" for m, s in stds.items() if s)
              + " (issue 26's target for lift: ≤ 0.005 on every non-throw sequence).", ""]
    out = Path(args.out)
    out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
