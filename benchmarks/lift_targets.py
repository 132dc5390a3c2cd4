"""Check the tracking targets (keyframes, never worse than its inputs, recovery) against the bench
tables and the drift runs, and write a report.

    python benchmarks/lift_targets.py [--bench reports/bench] [--drift reports/09_keyframes_and_drift/runs]
                                      [--out reports/bench/lift_targets.md]

Reads `bench_sensor.csv` (lift on the light field only, lift+depth and the peers on the simulated
sensor) and, when present, `bench_gt.csv` (exact depth), both written by `lift bench`, and the
drift runs of notebook 09 (`DRIFT/keyframes/SEQ` and `DRIFT/f2f/SEQ` run folders), and, when
present, `no_masks/bench_sensor.csv` (lift on copies without masks) and `rig5x5/bench_sensor.csv`
(lift on 5×5 versions of suite sequences); nothing is recomputed. Every target is listed with the measured numbers and met / missed; a target whose data
is missing says so.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

PEERS = ("icp", "colored-icp", "rgbd-odometry", "cv-odometry")
ABLATIONS = ("lift-no-online-training", "lift-no-sh-init", "lift-icp-only")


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


def _mean(t: dict, method: str, key: str, seqs: list[str]) -> float | None:
    vals = [t[(s, method)][key] for s in seqs if (s, method) in t]
    return sum(vals) / len(vals) if vals and len(vals) == len(seqs) else None


def _drift_rows(drift: Path) -> list[tuple[str, dict, dict, dict]]:
    """[(sequence, metadata, keyframes metrics, frame-to-frame metrics)] of the finished drift runs."""
    out = []
    for kf in sorted((drift / "keyframes").glob("*/metrics.json")):
        f2f = drift / "f2f" / kf.parent.name / "metrics.json"
        if not f2f.is_file():
            continue
        a, b = json.loads(kf.read_text()), json.loads(f2f.read_text())
        run = json.loads((kf.parent / "run.json").read_text())
        meta_path = Path(run["sequence"]) / "metadata.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        out.append((kf.parent.name, meta, a, b))
    return out


def check(bench: Path, drift: Path | None = None) -> str:
    t = read_table(bench / "bench_sensor.csv")
    seqs = [s for s, m in t if m == "lift" and s != "mean"]
    throws = [s for s in seqs if s.endswith("_throw")]
    slow = [s for s in seqs if s not in throws]
    tilts = [s for s in seqs if s.endswith("_tilt")]
    lines = ["# LiFT against the tracking targets", "",
             f"From `{bench}/bench_sensor.csv`" + (" and `bench_gt.csv`" if (bench / "bench_gt.csv").is_file() else "")
             + (f" and the drift runs in `{drift}`" if drift else "")
             + " (written by `lift bench` and notebook 09; AUC `fp101`). `lift` = the fast preset, light field "
             f"only (no depth sensor), ground-truth masks; the peers get the simulated sensor depth. Sequences: "
             f"{', '.join(seqs)} ({len(seqs)}).", ""]

    # 1. light field only
    lines += ["## Light field only", "", "| target | measured | |", "|---|---|---|"]
    m_lift, m_icp = _mean(t, "lift", "add_auc", seqs), _mean(t, "icp", "add_auc", seqs)
    if m_lift is not None:
        ok = m_lift >= 0.93 and (m_icp is None or m_lift > m_icp)
        lines.append(f"| mean ADD AUC ≥ 0.93 and above point-to-plane ICP on sensor depth | lift {m_lift:.3f}, icp "
                     f"{'n/a' if m_icp is None else f'{m_icp:.3f}'} | {_mark(ok)} |")
    for s in slow:
        r = t[(s, "lift")]
        lines.append(f"| ADD-S ≥ 0.95 on {s} | {r['adds_auc']:.3f} | {_mark(r['adds_auc'] >= 0.95)} |")
    for s in tilts:
        r = t[(s, "lift")]
        lines.append(f"| Δt_abs ≤ 2 mm on {s} | {10 * r['t_abs_cm']:.2f} mm | {_mark(10 * r['t_abs_cm'] <= 2)} |")
    for s in throws:
        r = t[(s, "lift")]
        lines.append(f"| ADD ≥ 0.80 on {s} | {r['add_auc']:.3f} | {_mark(r['add_auc'] >= 0.80)} |")
    lines.append("")

    # 2. depth
    lines += ["## With depth", "", "| target | measured | |", "|---|---|---|"]
    if (bench / "bench_gt.csv").is_file():
        g = read_table(bench / "bench_gt.csv")
        gseqs = [s for s, m in g if m == "lift+depth" and s != "mean"]
        a, b = _mean(g, "lift+depth", "add_auc", gseqs), _mean(g, "icp", "add_auc", gseqs)
        if a is not None:
            lines.append(f"| exact depth: mean ADD AUC ≥ 0.985 (ICP on the same depth: "
                         f"{'n/a' if b is None else f'{b:.3f}'}) | lift+depth {a:.3f} over {len(gseqs)} | {_mark(a >= 0.985)} |")
    else:
        lines.append("| exact depth: mean ADD AUC ≥ 0.985 | no bench_gt.csv | **missed** (not run) |")
    for s in [x for x, m in t if m == "lift+depth" and x != "mean"]:
        peers = [(p, t[(s, p)]["add_auc"]) for p in PEERS if (s, p) in t]
        if peers:
            best = max(peers, key=lambda x: x[1])
            v = t[(s, "lift+depth")]["add_auc"]
            lines.append(f"| lift+depth ≥ best peer on {s} (sensor depth) | {v:.3f} vs {best[1]:.3f} ({best[0]}) | "
                         f"{_mark(v >= best[1])} |")
    lines.append("")

    # 3. ablations
    present = [m for m in ABLATIONS if any((s, m) in t for s in seqs)]
    if present:
        lines += ["## Ablations (Table 3): full above every ablation on the mean and on ≥ 7 of 8 sequences", "",
                  "| variant | mean ADD AUC | sequences where full has the higher ADD | |", "|---|---|---|---|"]
        lines.append(f"| lift (full) | {m_lift:.3f} | | |")
        for m in present:
            common = [s for s in seqs if (s, m) in t]
            mean_m = sum(t[(s, m)]["add_auc"] for s in common) / len(common)
            mean_full = sum(t[(s, "lift")]["add_auc"] for s in common) / len(common)
            wins = sum(t[(s, "lift")]["add_auc"] > t[(s, m)]["add_auc"] for s in common)
            need = len(common) - max(1, len(common) // 8)
            lines.append(f"| {m} | {mean_m:.3f} (full on the same: {mean_full:.3f}) | {wins} of {len(common)} | "
                         f"{_mark(mean_full > mean_m and wins >= need)} |")
        lines.append("")

    # 4. drift
    lines += ["## Revisit and long sequences", ""]
    rows = _drift_rows(drift) if drift and drift.is_dir() else []
    if not rows:
        lines += ["No drift runs found (run notebook 09 with its full parameters): **missed** (not run).", ""]
    else:
        lines += ["| sequence | target | keyframes | frame to frame | |", "|---|---|---|---|---|"]
        for name, meta, a, b in rows:
            pa, pb = a["per_frame"], b["per_frame"]
            if "return_frame" in meta:
                k = int(meta["return_frame"])
                ta, tb = 1000 * pa["t_abs_m"][k], 1000 * pb["t_abs_m"][k]
                ra, rb = pa["R_abs_deg"][k], pb["R_abs_deg"][k]
                lines.append(f"| {name} | Δt_abs at the return (frame {k}) ≤ ⅓ of frame to frame | {ta:.2f} mm | "
                             f"{tb:.2f} mm | {_mark(ta <= tb / 3)} |")
                lines.append(f"| {name} | ΔR_abs at the return ≤ ⅓ of frame to frame | {ra:.2f}° | {rb:.2f}° | "
                             f"{_mark(ra <= rb / 3)} |")
            n = len(pa["t_abs_m"])
            if n >= 100:  # "frame 100" of a 100-frame sequence is its last one
                k = min(100, n - 1)
                e20, e100 = 1000 * pa["t_abs_m"][20], 1000 * pa["t_abs_m"][k]
                lines.append(f"| {name} | Δt_abs at frame {k} ≤ 2 × at frame 20 | {e20:.2f} → {e100:.2f} mm | "
                             f"{1000 * pb['t_abs_m'][20]:.2f} → {1000 * pb['t_abs_m'][k]:.2f} mm | "
                             f"{_mark(e100 <= 2 * max(e20, 1e-9))} |")
        lines.append("")

    # 5. cost, and tracking against the model against the frame-to-frame tracker in the same bench
    cpu = _mean(t, "lift", "cpu_s_per_frame", seqs)
    lines += ["## Cost", "", "| target | measured | |", "|---|---|---|"]
    if cpu is not None:
        lines.append(f"| ≤ 15 CPU-s per frame on average (fast, light field) | {cpu:.1f} | {_mark(cpu <= 15)} |")
        lines.append(f"| ≤ 2.0 CPU-s per tracked frame on average at 320×240 (issue 23) | {cpu:.2f} | {_mark(cpu <= 2.0)} |")
    lines.append("")
    lines += _model_against_frame(t, seqs)
    lines += _capture_targets(bench, t, seqs)
    return "\n".join(lines)


def _model_against_frame(t: dict, seqs: list[str]) -> list[str]:
    """`lift` (tracking against the model) against `lift-frame-to-frame` (the tracker before it) in the
    same bench: cost ratio and accuracy kept."""
    common = [s for s in seqs if (s, "lift-frame-to-frame") in t]
    lines = ["## Tracking against the model against frame to frame (same bench)", ""]
    if not common:
        return lines + ["No `lift-frame-to-frame` rows: **missed** (not run).", ""]
    m_model = sum(t[(s, "lift")]["add_auc"] for s in common) / len(common)
    m_frame = sum(t[(s, "lift-frame-to-frame")]["add_auc"] for s in common) / len(common)
    diffs = {s: t[(s, "lift")]["add_auc"] - t[(s, "lift-frame-to-frame")]["add_auc"] for s in common}
    worst = min(diffs, key=diffs.get)
    c_model = _mean(t, "lift", "cpu_s_per_frame", common)
    c_frame = _mean(t, "lift-frame-to-frame", "cpu_s_per_frame", common)
    lines += ["| target | measured | |", "|---|---|---|",
              f"| mean ADD AUC not below frame to frame | {m_model:.3f} vs {m_frame:.3f} over {len(common)} | "
              f"{_mark(m_model >= m_frame)} |",
              f"| no sequence more than 0.01 below frame to frame | worst {worst} {diffs[worst]:+.3f} | "
              f"{_mark(diffs[worst] >= -0.01)} |"]
    if c_model and c_frame:
        lines.append(f"| CPU s per frame against frame to frame | {c_model:.2f} vs {c_frame:.2f} "
                     f"({c_frame / c_model:.1f}× less) | |")
    return lines + [""]


def _capture_targets(bench: Path, t: dict, seqs: list[str]) -> list[str]:
    """The real-capture targets: `lift` on copies without masks (BENCH/no_masks) and on 5×5 rigs
    (BENCH/rig5x5) against the same sequences with ground-truth masks on the 9×9 rig."""
    lines = ["## Without masks, and on a 5×5 rig", ""]
    nm_path, rig_path = bench / "no_masks" / "bench_sensor.csv", bench / "rig5x5" / "bench_sensor.csv"
    if not nm_path.is_file() and not rig_path.is_file():
        return lines + ["No `no_masks/` or `rig5x5/` tables: **missed** (not run).", ""]
    lines += ["| target | measured | |", "|---|---|---|"]
    if nm_path.is_file():
        nm = read_table(nm_path)
        common = [s for s in seqs if (s, "lift") in nm]
        if common:
            diffs = {s: nm[(s, "lift")]["add_auc"] - t[(s, "lift")]["add_auc"] for s in common}
            mean_nm = sum(nm[(s, "lift")]["add_auc"] for s in common) / len(common)
            mean_gt = sum(t[(s, "lift")]["add_auc"] for s in common) / len(common)
            worst = min(diffs, key=diffs.get)
            lines.append(f"| no masks (`--segmentation auto`): mean ADD AUC within 0.02 of GT masks | {mean_nm:.3f} vs "
                         f"{mean_gt:.3f} over {len(common)} | {_mark(mean_nm >= mean_gt - 0.02)} |")
            lines.append(f"| no masks: no sequence more than 0.05 below GT masks | worst {worst} "
                         f"{diffs[worst]:+.3f} | {_mark(diffs[worst] >= -0.05)} |")
    if rig_path.is_file():
        rig = read_table(rig_path)
        for s in [x for x in seqs if (x, "lift") in rig]:
            a, b = rig[(s, "lift")]["add_auc"], t[(s, "lift")]["add_auc"]
            lines.append(f"| 5×5 within 0.05 ADD AUC of 9×9 on {s} | {a:.3f} vs {b:.3f} | {_mark(a >= b - 0.05)} |")
    lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", default="reports/bench")
    ap.add_argument("--drift", default="reports/09_keyframes_and_drift/runs")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    bench = Path(args.bench)
    text = check(bench, Path(args.drift))
    out = Path(args.out) if args.out else bench / "lift_targets.md"
    out.write_text(text)
    print(text)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
