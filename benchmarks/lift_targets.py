"""Check the LiFT targets of the tracking issue against the bench tables and write a report.

    python benchmarks/lift_targets.py [--bench reports/bench] [--out reports/bench/lift_targets.md]

Reads `bench_sensor.csv` (lift on the light field only, peers on the simulated sensor) and, when
present, `bench_gt.csv` (lift and peers on exact depth), both written by `lift bench`; nothing is
recomputed. Every target is listed with the measured numbers and met / missed.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

PEERS = ("icp", "colored-icp", "rgbd-odometry", "cv-odometry")
ABLATIONS = ("lift-no-online-training", "lift-no-sh-init", "lift-icp-only")
TWINS = (("box_shiny_slide", "box_diffuse_slide"), ("car_shiny_throw", "car_diffuse_throw"))


def read_table(path: Path) -> dict:
    """{(sequence, method): row with floats}."""
    out = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            row = {k: (float(v) if v not in ("", "None") and k not in ("sequence", "method", "depth_source",
                                                                      "auc_variant") else v) for k, v in r.items()}
            out[(r["sequence"], r["method"])] = row
    return out


def _mark(ok: bool) -> str:
    return "met" if ok else "**missed**"


def check(bench: Path) -> str:
    t = read_table(bench / "bench_sensor.csv")
    seqs = [s for s, m in t if m == "lift" and s != "mean"]
    throws = [s for s in seqs if s.endswith("_throw")]
    slow = [s for s in seqs if s not in throws]
    lines = ["# LiFT against the targets", "",
             f"From `{bench}/bench_sensor.csv`" + (" and `bench_gt.csv`" if (bench / "bench_gt.csv").is_file() else "")
             + " (written by `lift bench`; AUC `fp101`). `lift` = the fast preset, weight-free defaults, light "
             "field only (no depth sensor), ground-truth masks; the peers get the simulated sensor depth.", ""]

    lines += ["## ADD-S ≥ 0.95 and ADD ≥ 0.90 on every non-throw sequence", "",
              "| sequence | ADD AUC | ADD-S AUC | target |", "|---|---|---|---|"]
    for s in slow:
        r = t[(s, "lift")]
        lines.append(f"| {s} | {r['add_auc']:.3f} | {r['adds_auc']:.3f} | "
                     f"{_mark(r['add_auc'] >= 0.90 and r['adds_auc'] >= 0.95)} |")
    lines.append("")

    lines += ["## Shiny within 0.03 of its diffuse twin", "", "| pair | ΔADD | ΔADD-S | target |", "|---|---|---|---|"]
    for shiny, diffuse in TWINS:
        if (shiny, "lift") in t and (diffuse, "lift") in t:
            a, b = t[(shiny, "lift")], t[(diffuse, "lift")]
            da, ds = a["add_auc"] - b["add_auc"], a["adds_auc"] - b["adds_auc"]
            lines.append(f"| {shiny} − {diffuse} | {da:+.3f} | {ds:+.3f} | {_mark(da >= -0.03 and ds >= -0.03)} |")
    lines.append("")

    lines += ["## Fast throws: ADD ≥ 0.5", "", "| sequence | ADD AUC | ADD-S AUC | ΔR_rel (°) | target |",
              "|---|---|---|---|---|"]
    for s in throws:
        r = t[(s, "lift")]
        lines.append(f"| {s} | {r['add_auc']:.3f} | {r['adds_auc']:.3f} | {r['r_rel_deg']:.2f} | "
                     f"{_mark(r['add_auc'] >= 0.5)} |")
    lines.append("")

    lines += ["## Shiny sequences: higher ADD-S and lower mean ΔR_rel than every peer (sensor depth)", "",
              "| sequence | lift ADD-S | best peer ADD-S | lift ΔR_rel | best peer ΔR_rel | target |", "|---|---|---|---|---|---|"]
    for s in (x for x in seqs if "shiny" in x or "glossy" in x):
        peers = [t[(s, p)] for p in PEERS if (s, p) in t]
        if not peers:
            continue
        r = t[(s, "lift")]
        best_s = max(peers, key=lambda p: p["adds_auc"])
        best_r = min(peers, key=lambda p: p["r_rel_deg"])
        ok = r["adds_auc"] > best_s["adds_auc"] and r["r_rel_deg"] < best_r["r_rel_deg"]
        lines.append(f"| {s} | {r['adds_auc']:.3f} | {best_s['adds_auc']:.3f} ({best_s['method']}) | "
                     f"{r['r_rel_deg']:.2f} | {best_r['r_rel_deg']:.2f} ({best_r['method']}) | {_mark(ok)} |")
    lines += ["", "(`glossy` sequences are listed too; the issue names the shiny ones.)", ""]

    present = [m for m in ABLATIONS if ("mean", m) in t]
    if present:
        lines += ["## Ablations (Table 3 style): full better than no-online-training and no-SH-init", "",
                  "| variant | mean ADD AUC | mean ADD-S AUC | mean ΔR_rel (°) | sequences where full has the higher ADD |",
                  "|---|---|---|---|---|"]
        full = t[("mean", "lift")]
        lines.append(f"| lift (full) | {full['add_auc']:.3f} | {full['adds_auc']:.3f} | {full['r_rel_deg']:.2f} | |")
        for m in present:
            r = t[("mean", m)]
            wins = sum(t[(s, "lift")]["add_auc"] > t[(s, m)]["add_auc"] for s in seqs if (s, m) in t)
            n = sum((s, m) in t for s in seqs)
            lines.append(f"| {m} | {r['add_auc']:.3f} | {r['adds_auc']:.3f} | {r['r_rel_deg']:.2f} | {wins} of {n} |")
        order = all(full["add_auc"] > t[("mean", m)]["add_auc"] for m in ("lift-no-online-training", "lift-no-sh-init")
                    if ("mean", m) in t)
        lines += ["", f"Ordering full > no-online-training, no-SH-init on the mean ADD AUC: {_mark(order)}.", ""]

    lines += ["## Under 20 s per frame on 2 cores (fast)", "", "| sequence | s/frame (wall) | CPU s/frame | target |",
              "|---|---|---|---|"]
    for s in seqs + ["mean"]:
        r = t[(s, "lift")]
        lines.append(f"| {s} | {r['s_per_frame']:.1f} | {r['cpu_s_per_frame']:.1f} | {_mark(r['s_per_frame'] < 20)} |")
    lines += ["", "Wall time of one single-threaded process while a second bench process shared the two cores.", ""]

    if (bench / "bench_gt.csv").is_file():
        g = read_table(bench / "bench_gt.csv")
        if ("mean", "lift") in g:
            lines += ["## Exact depth (`lift --depth sensor --depth-source gt`, peers on `depth_gt/`)", "",
                      "| method | mean ADD AUC | mean ADD-S AUC | mean ΔR_rel (°) | mean Δt_rel (mm) |", "|---|---|---|---|---|"]
            for m in ("lift",) + PEERS:
                if ("mean", m) in g:
                    r = g[("mean", m)]
                    lines.append(f"| {m} | {r['add_auc']:.3f} | {r['adds_auc']:.3f} | {r['r_rel_deg']:.2f} | "
                                 f"{r['t_rel_mm']:.2f} |")
            lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", default="reports/bench")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    bench = Path(args.bench)
    text = check(bench)
    out = Path(args.out) if args.out else bench / "lift_targets.md"
    out.write_text(text)
    print(text)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
