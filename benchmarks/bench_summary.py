"""Summarise the peer benchmark: sensor vs exact depth, shiny vs diffuse pairs, generation cost.

    .venv/bin/python benchmarks/bench_summary.py [--bench reports/bench] [--suite data/synthetic]

Reads reports/bench/bench_sensor.csv and bench_gt.csv (written by `lift bench`) and the suite's
suite.json / generation.json files, and writes reports/bench/summary.md:

* per method, the mean ADD / ADD-S AUC with sensor depth and with exact depth, side by side;
* for each material pair of the suite (same object and motion), the shiny/glossy sequence against
  its diffuse twin in both depth settings (the difference is what the material costs);
* the sensor's own depth quality per sequence (share of the object with a depth value, share more
  than 1 cm off) and the generation time (wall and CPU seconds).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PAIRS = [("box_shiny_slide", "box_diffuse_slide"), ("car_shiny_throw", "car_diffuse_throw")]


def _read(path: Path) -> dict:
    out = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            out[(r["sequence"], r["method"])] = {k: (float(v) if v not in ("", None) and k not in
                                                     ("sequence", "method", "depth_source", "auc_variant") else v)
                                                 for k, v in r.items()}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bench", default=str(REPO / "reports" / "bench"))
    p.add_argument("--suite", default=str(REPO / "data" / "synthetic"))
    a = p.parse_args(argv)
    bench, suite = Path(a.bench), Path(a.suite)
    tabs = {ds: _read(bench / f"bench_{ds}.csv") for ds in ("sensor", "gt") if (bench / f"bench_{ds}.csv").is_file()}
    if len(tabs) < 2:
        print("need both bench_sensor.csv and bench_gt.csv (run `lift bench` with both --depth-source)")
        return 1
    methods = sorted({m for (_, m) in tabs["gt"]})
    L = ["# Peer benchmark summary", "",
         "ADD / ADD-S AUC: `fp101` (0–0.1 m). Means over the suite's sequences; from bench_sensor.csv "
         "and bench_gt.csv. Δ = sensor − exact.", "",
         "## Sensor depth vs exact depth", "",
         "| Method | ADD AUC sensor | ADD AUC exact | Δ | ADD-S AUC sensor | ADD-S AUC exact | ΔR_rel sensor (°) | "
         "ΔR_rel exact (°) | s/frame (sensor) |", "|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        s, g = tabs["sensor"][("mean", m)], tabs["gt"][("mean", m)]
        L.append(f"| {m} | {s['add_auc']:.3f} | {g['add_auc']:.3f} | {s['add_auc'] - g['add_auc']:+.3f} | "
                 f"{s['adds_auc']:.3f} | {g['adds_auc']:.3f} | {s['r_rel_deg']:.2f} | {g['r_rel_deg']:.2f} | "
                 f"{s['s_per_frame']:.3f} |")
    L += ["", "## What the material costs: shiny sequence − its diffuse twin (ADD AUC)", "",
          "| Pair | Method | sensor: shiny / diffuse | Δ sensor | exact: shiny / diffuse | Δ exact |",
          "|---|---|---|---|---|---|"]
    for shiny, diffuse in PAIRS:
        for m in methods:
            try:
                ss, sd = tabs["sensor"][(shiny, m)]["add_auc"], tabs["sensor"][(diffuse, m)]["add_auc"]
                gs, gd = tabs["gt"][(shiny, m)]["add_auc"], tabs["gt"][(diffuse, m)]["add_auc"]
            except KeyError:
                continue
            L.append(f"| {shiny.split('_')[0]} {shiny.split('_')[2]} | {m} | {ss:.3f} / {sd:.3f} | {ss - sd:+.3f} | "
                     f"{gs:.3f} / {gd:.3f} | {gs - gd:+.3f} |")
    gens = []
    for d in sorted(suite.iterdir()) if suite.is_dir() else []:
        g = d / "generation.json"
        if g.is_file():
            st = json.loads(g.read_text())
            gens.append((d.name, st))
    if gens:
        L += ["", "## The sensor's depth and the generation cost per sequence", "",
              "| Sequence | object width px (median) | sensor depth on object | > 1 cm off | median error (mm) | "
              "generation wall s | CPU s |", "|---|---|---|---|---|---|---|"]
        for name, st in gens:
            sm = st["summary"]
            L.append(f"| {name} | {sm['width_px_median']:.0f} | {100 * sm['sensor_valid_on_object_mean']:.0f} % | "
                     f"{100 * sm['sensor_err_over_1cm_mean']:.0f} % | {sm['sensor_abs_err_median_mm_mean']:.1f} | "
                     f"{st['wall_s']:.0f} | {st['cpu_s']:.0f} |")
        sj = suite / "suite.json"
        if sj.is_file():
            s = json.loads(sj.read_text())
            L += ["", f"Suite: {len(gens)} sequences; CPU {s['cpu_s_sum']:.0f} s in total "
                      f"({s['cpu_s_sum'] / 60:.1f} min); workers {s.get('workers')}; this run "
                      f"{s['wall_s_this_run']:.0f} s wall."]
    text = "\n".join(L) + "\n"
    (bench / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
