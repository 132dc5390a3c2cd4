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


def _v(row: dict, key: str, digits: int = 3) -> str:
    """A cell: the value, with "± std" when the table is a noise-seed bench's aggregate."""
    v, sd = row.get(key), row.get(f"{key}_std")
    if v is None or v == "":
        return "n/a"
    return f"{v:.{digits}f}" + ("" if sd in (None, "") else f" ± {sd:.{digits}f}")


def _diff(a: dict, b: dict, key: str) -> str:
    """a − b of the means, with the combined standard deviation when both carry one (an upper bound
    on the paired difference's: both tables saw the same noise seeds)."""
    d = a[key] - b[key]
    sa, sb = a.get(f"{key}_std"), b.get(f"{key}_std")
    if sa in (None, "") or sb in (None, ""):
        return f"{d:+.3f}"
    return f"{d:+.3f} ± {(sa ** 2 + sb ** 2) ** 0.5:.3f}"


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
         "and bench_gt.csv. Δ = sensor − exact. In a noise-seed bench (`lift bench --noise-seeds M`) each "
         "number is mean ± standard deviation over the seeds, and a difference carries the two spreads "
         "combined (an upper bound: the two tables saw the same noisy copies).", "",
         "## Sensor depth vs exact depth", "",
         "| Method | ADD AUC sensor | ADD AUC exact | Δ | ADD-S AUC sensor | ADD-S AUC exact | ΔR_rel sensor (°) | "
         "ΔR_rel exact (°) | s/frame (sensor) |", "|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        s, g = tabs["sensor"][("mean", m)], tabs["gt"][("mean", m)]
        L.append(f"| {m} | {_v(s, 'add_auc')} | {_v(g, 'add_auc')} | {_diff(s, g, 'add_auc')} | "
                 f"{_v(s, 'adds_auc')} | {_v(g, 'adds_auc')} | {_v(s, 'r_rel_deg', 2)} | {_v(g, 'r_rel_deg', 2)} | "
                 f"{s['s_per_frame']:.3f} |")
    L += ["", "## What the material costs: shiny sequence − its diffuse twin (ADD AUC)", "",
          "| Pair | Method | sensor: shiny / diffuse | Δ sensor | exact: shiny / diffuse | Δ exact |",
          "|---|---|---|---|---|---|"]
    for shiny, diffuse in PAIRS:
        for m in methods:
            try:
                ss, sd = tabs["sensor"][(shiny, m)], tabs["sensor"][(diffuse, m)]
                gs, gd = tabs["gt"][(shiny, m)], tabs["gt"][(diffuse, m)]
            except KeyError:
                continue
            L.append(f"| {shiny.split('_')[0]} {shiny.split('_')[2]} | {m} | {_v(ss, 'add_auc')} / {_v(sd, 'add_auc')} | "
                     f"{_diff(ss, sd, 'add_auc')} | {_v(gs, 'add_auc')} / {_v(gd, 'add_auc')} | "
                     f"{_diff(gs, gd, 'add_auc')} |")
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
