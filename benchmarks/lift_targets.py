"""Check the tracking targets (keyframes, never worse than its inputs, recovery) against the bench
tables and the drift runs, and write a report.

    python benchmarks/lift_targets.py [--bench reports/bench] [--drift reports/09_keyframes_and_drift/runs]
                                      [--out reports/bench/lift_targets.md]

Reads `bench_sensor.csv` (lift on the light field only, lift+depth and the peers on the simulated
sensor) and, when present, `bench_gt.csv` (exact depth), both written by `lift bench`, and the
drift runs of notebook 09 (`DRIFT/keyframes/SEQ` and `DRIFT/f2f/SEQ` run folders), and, when
present, `no_masks/bench_sensor.csv` (lift on copies without masks) and `rig5x5/bench_sensor.csv`
(lift on 5×5 versions of suite sequences); nothing is recomputed. Every target is listed with the
measured numbers and met / missed / within the spread (RULE below: with noise seeds, a target holds
only beyond twice the standard error of its mean, orderings on paired per-seed differences); a
target whose data is missing says so.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

PEERS = ("icp", "colored-icp", "rgbd-odometry", "cv-odometry")
ABLATIONS = ("lift-no-online-training", "lift-no-sh-init", "lift-icp-only")


def read_table(path: Path) -> dict:
    """{(sequence, method): row with floats} of a bench table (the aggregates of a noise-seed bench
    carry `<key>_std`, `_min`, `_max` and `n_seeds`)."""
    out = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            row = {k: (float(v) if v not in ("", "None") and k not in ("sequence", "method", "depth_source",
                                                                      "auc_variant") else v) for k, v in r.items()}
            out[(r["sequence"], r["method"])] = row
    return out


class Bench:
    """One bench folder's table for a depth source, and every run's row when it has them.

    `samples(method, key, sequences)` gives a metric per noise seed ({seed: value}; the suite mean
    over `sequences` when several): from `bench_<depth>_runs.csv` of a noise-seed bench, else the
    one value of `bench_<depth>.csv` under seed 0 (no spread)."""

    def __init__(self, folder: Path, depth: str = "sensor"):
        self.folder, self.depth = Path(folder), depth
        self.table = read_table(self.folder / f"bench_{depth}.csv")
        runs_path = self.folder / f"bench_{depth}_runs.csv"
        self.runs: dict = {}
        if runs_path.is_file():
            with open(runs_path) as fh:
                for r in csv.DictReader(fh):
                    vals = {k: float(v) for k, v in r.items() if k not in ("sequence", "method", "noise_seed") and v}
                    self.runs.setdefault((r["sequence"], r["method"]), {})[int(r["noise_seed"] or 0)] = vals

    def has(self, seq: str, method: str) -> bool:
        return (seq, method) in self.table

    def sequences(self, method: str) -> list[str]:
        return [s for s, m in self.table if m == method and s != "mean"]

    def samples(self, method: str, key: str, seqs: list[str]) -> dict:
        per = []
        for s in seqs:
            if self.runs:
                per.append({k: v[key] for k, v in self.runs.get((s, method), {}).items() if key in v})
            elif (s, method) in self.table and self.table[(s, method)].get(key) is not None:
                per.append({0: self.table[(s, method)][key]})
            else:
                per.append({})
        common = set.intersection(*(set(d) for d in per)) if per else set()
        return {k: float(np.mean([d[k] for d in per])) for k in sorted(common)}


def stats(samples: dict) -> tuple[float, float | None, int]:
    """(mean, standard error of the mean or None with one sample, n)."""
    a = np.asarray(list(samples.values()), dtype=np.float64)
    if len(a) == 0:
        return float("nan"), None, 0
    return float(a.mean()), (float(a.std(ddof=1) / np.sqrt(len(a))) if len(a) > 1 else None), len(a)


def show(samples: dict, scale: float = 1.0, digits: int = 3) -> str:
    """"0.983 ± 0.004" (mean ± standard deviation over the seeds), or the one value."""
    a = scale * np.asarray(list(samples.values()), dtype=np.float64)
    if len(a) == 0:
        return "n/a"
    if len(a) == 1:
        return f"{a[0]:.{digits}f}"
    return f"{a.mean():.{digits}f} ± {a.std(ddof=1):.{digits}f}"


RULE = ("**The rule.** Each number is the mean ± standard deviation over the noise seeds "
        "(`lift bench --noise-seeds M`: the same sequences as a real rig would record them, "
        "lift_nb.synthetic.perturb). A target holds only beyond the spread: a bound x ≥ τ is **met** when "
        "mean − 2·SE ≥ τ (SE = standard deviation / √n, the standard error of the mean), **missed** when "
        "mean + 2·SE < τ, and **within the spread** otherwise, which counts as not met. An ordering A > B "
        "is judged on the per-seed difference A − B (both methods saw the same noisy copy: a paired "
        "difference), the same way against 0. With one seed there is no spread: the plain comparison, "
        "marked (1 seed).")


def at_least(samples: dict, bound: float) -> str:
    """Verdict of mean ≥ bound under RULE."""
    mean, se, n = stats(samples)
    if n == 0:
        return "**missed** (no data)"
    if se is None:
        return ("met" if mean >= bound else "**missed**") + " (1 seed)"
    if mean - 2 * se >= bound:
        return "met"
    return "**missed**" if mean + 2 * se < bound else "**within the spread**"


def at_most(samples: dict, bound: float) -> str:
    return at_least({k: -v for k, v in samples.items()}, -bound)


def difference(a: dict, b: dict) -> dict:
    """Per-seed a − b over the seeds both have; when they share none (a single-seed table against a
    noise-seed one) the difference of their means, one value without a spread."""
    common = {k: a[k] - b[k] for k in a if k in b}
    if common or not a or not b:
        return common
    return {0: float(np.mean(list(a.values())) - np.mean(list(b.values())))}


def _mark(ok: bool) -> str:
    return "met" if ok else "**missed**"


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
    b = Bench(bench, "sensor")
    seqs = b.sequences("lift")
    throws = [s for s in seqs if s.endswith("_throw")]
    slow = [s for s in seqs if s not in throws]
    tilts = [s for s in seqs if s.endswith("_tilt")]
    n_seeds = max((len(b.samples("lift", "add_auc", [s])) for s in seqs), default=0)
    lines = ["# LiFT against the tracking targets", "",
             f"From `{bench}/bench_sensor.csv`" + (" and `bench_gt.csv`" if (bench / "bench_gt.csv").is_file() else "")
             + (" (every run's row: `bench_sensor_runs.csv`)" if b.runs else "")
             + (f" and the drift runs in `{drift}`" if drift else "")
             + " (written by `lift bench` and notebook 09; AUC `fp101`). `lift` = the fast preset, light field "
             f"only (no depth sensor), ground-truth masks; the peers get the simulated sensor depth. Sequences: "
             f"{', '.join(seqs)} ({len(seqs)}); noise seeds per run: {n_seeds if b.runs else '1 (the sequences as stored)'}.",
             "", RULE, ""]

    # 1. light field only
    lines += ["## Light field only", "", "| target | measured | |", "|---|---|---|"]
    lift_mean, icp_mean = b.samples("lift", "add_auc", seqs), b.samples("icp", "add_auc", seqs)
    if lift_mean:
        lines.append(f"| mean ADD AUC ≥ 0.93 | lift {show(lift_mean)} | {at_least(lift_mean, 0.93)} |")
        if icp_mean:
            d = difference(lift_mean, icp_mean)
            lines.append(f"| mean ADD AUC above point-to-plane ICP on sensor depth | lift − icp {show(d)} (icp "
                         f"{show(icp_mean)}) | {at_least(d, 0.0)} |")
    for s in slow:
        x = b.samples("lift", "adds_auc", [s])
        lines.append(f"| ADD-S ≥ 0.95 on {s} | {show(x)} | {at_least(x, 0.95)} |")
    for s in tilts:
        x = b.samples("lift", "t_abs_cm", [s])
        lines.append(f"| Δt_abs ≤ 2 mm on {s} | {show(x, 10, 2)} mm | {at_most(x, 0.2)} |")
    for s in throws:
        x = b.samples("lift", "add_auc", [s])
        lines.append(f"| ADD ≥ 0.80 on {s} | {show(x)} | {at_least(x, 0.80)} |")
    lines.append("")

    # 2. depth
    lines += ["## With depth", "", "| target | measured | |", "|---|---|---|"]
    if (bench / "bench_gt.csv").is_file():
        g = Bench(bench, "gt")
        gseqs = g.sequences("lift+depth")
        a, ref = g.samples("lift+depth", "add_auc", gseqs), g.samples("icp", "add_auc", gseqs)
        if a:
            lines.append(f"| exact depth: mean ADD AUC ≥ 0.985 (ICP on the same depth: {show(ref)}) | lift+depth "
                         f"{show(a)} over {len(gseqs)} | {at_least(a, 0.985)} |")
    else:
        lines.append("| exact depth: mean ADD AUC ≥ 0.985 | no bench_gt.csv | **missed** (not run) |")
    for s in b.sequences("lift+depth"):
        peers = [(p, b.samples(p, "add_auc", [s])) for p in PEERS if b.has(s, p)]
        if peers:
            best = max(peers, key=lambda x: stats(x[1])[0])
            v = b.samples("lift+depth", "add_auc", [s])
            d = difference(v, best[1])
            lines.append(f"| lift+depth ≥ best peer on {s} (sensor depth) | {show(v)} vs {show(best[1])} ({best[0]}); "
                         f"difference {show(d)} | {at_least(d, 0.0)} |")
    lines.append("")

    # 3. ablations
    present = [m for m in ABLATIONS if any(b.has(s, m) for s in seqs)]
    if present:
        lines += ["## Ablations (Table 3): full above every ablation on the mean and on ≥ 7 of 8 sequences", "",
                  "A sequence counts for full only when its per-seed difference is above 0 beyond the spread.", "",
                  "| variant | mean ADD AUC | full − variant (suite mean) | sequences where full is higher beyond the "
                  "spread | |", "|---|---|---|---|---|"]
        lines.append(f"| lift (full) | {show(lift_mean)} | | | |")
        for m in present:
            common = [s for s in seqs if b.has(s, m)]
            d_mean = difference(b.samples("lift", "add_auc", common), b.samples(m, "add_auc", common))
            wins = sum(at_least(difference(b.samples("lift", "add_auc", [s]), b.samples(m, "add_auc", [s])),
                                0.0).startswith("met") for s in common)
            need = len(common) - max(1, len(common) // 8)
            ok = at_least(d_mean, 0.0)
            verdict = ok if not ok.startswith("met") else _mark(wins >= need)
            lines.append(f"| {m} | {show(b.samples(m, 'add_auc', common))} | {show(d_mean)} | {wins} of "
                         f"{len(common)} | {verdict} |")
        lines.append("")

    # 4. drift
    lines += ["## Revisit and long sequences", "", "One run each (the drift runs are not repeated over noise "
              "seeds): plain comparisons.", ""]
    rows = _drift_rows(drift) if drift and drift.is_dir() else []
    if not rows:
        lines += ["No drift runs found (run notebook 09 with its full parameters): **missed** (not run).", ""]
    else:
        lines += ["| sequence | target | keyframes | frame to frame | |", "|---|---|---|---|---|"]
        for name, meta, a, c in rows:
            pa, pb = a["per_frame"], c["per_frame"]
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
    cpu = b.samples("lift", "cpu_s_per_frame", seqs)
    lines += ["## Cost", "", "| target | measured | |", "|---|---|---|"]
    if cpu:
        lines.append(f"| ≤ 15 CPU-s per frame on average (fast, light field) | {show(cpu, 1, 2)} | {at_most(cpu, 15)} |")
        lines.append(f"| ≤ 2.0 CPU-s per tracked frame on average at 320×240 (issue 23) | {show(cpu, 1, 2)} | "
                     f"{at_most(cpu, 2.0)} |")
    lines.append("")
    lines += _model_against_frame(b, seqs)
    lines += _capture_targets(bench, b, seqs)
    lines += _spread_targets(b, seqs)
    return "\n".join(lines)


def _model_against_frame(b: Bench, seqs: list[str]) -> list[str]:
    """`lift` (tracking against the model) against `lift-frame-to-frame` (the tracker before it) in the
    same bench: cost ratio and accuracy kept."""
    common = [s for s in seqs if b.has(s, "lift-frame-to-frame")]
    lines = ["## Tracking against the model against frame to frame (same bench)", ""]
    if not common:
        return lines + ["No `lift-frame-to-frame` rows: **missed** (not run).", ""]
    d_mean = difference(b.samples("lift", "add_auc", common), b.samples("lift-frame-to-frame", "add_auc", common))
    diffs = {s: difference(b.samples("lift", "add_auc", [s]), b.samples("lift-frame-to-frame", "add_auc", [s]))
             for s in common}
    worst = min(diffs, key=lambda s: stats(diffs[s])[0])
    verdicts = {s: at_least(d, -0.01) for s, d in diffs.items()}
    below = [s for s, v in verdicts.items() if not v.startswith("met")]
    c_model = stats(b.samples("lift", "cpu_s_per_frame", common))[0]
    c_frame = stats(b.samples("lift-frame-to-frame", "cpu_s_per_frame", common))[0]
    lines += ["| target | measured | |", "|---|---|---|",
              f"| mean ADD AUC not below frame to frame (model − frame ≥ 0) | {show(d_mean)} over {len(common)} | "
              f"{at_least(d_mean, 0.0)} |",
              f"| no sequence more than 0.01 below frame to frame | worst {worst} {show(diffs[worst])}"
              + (f"; not beyond the spread: {', '.join(below)}" if below else "") + f" | {_mark(not below)} |"]
    if c_model and c_frame:
        lines.append(f"| CPU s per frame against frame to frame | {c_model:.2f} vs {c_frame:.2f} "
                     f"({c_frame / c_model:.1f}× less) | |")
    return lines + [""]


def _capture_targets(bench: Path, b: Bench, seqs: list[str]) -> list[str]:
    """The real-capture targets: `lift` on copies without masks (BENCH/no_masks) and on 5×5 rigs
    (BENCH/rig5x5) against the same sequences with ground-truth masks on the 9×9 rig."""
    lines = ["## Without masks, and on a 5×5 rig", ""]
    nm_path, rig_path = bench / "no_masks" / "bench_sensor.csv", bench / "rig5x5" / "bench_sensor.csv"
    if not nm_path.is_file() and not rig_path.is_file():
        return lines + ["No `no_masks/` or `rig5x5/` tables: **missed** (not run).", ""]
    lines += ["| target | measured | |", "|---|---|---|"]
    if nm_path.is_file():
        nm = Bench(nm_path.parent)
        common = [s for s in seqs if nm.has(s, "lift")]
        if common:
            d_mean = difference(nm.samples("lift", "add_auc", common), b.samples("lift", "add_auc", common))
            diffs = {s: difference(nm.samples("lift", "add_auc", [s]), b.samples("lift", "add_auc", [s]))
                     for s in common}
            worst = min(diffs, key=lambda s: stats(diffs[s])[0])
            lines.append(f"| no masks (`--segmentation auto`): mean ADD AUC within 0.02 of GT masks | no masks − GT "
                         f"masks {show(d_mean)} over {len(common)} | {at_least(d_mean, -0.02)} |")
            lines.append(f"| no masks: no sequence more than 0.05 below GT masks | worst {worst} {show(diffs[worst])} | "
                         f"{at_least(diffs[worst], -0.05)} |")
    if rig_path.is_file():
        rig = Bench(rig_path.parent)
        for s in [x for x in seqs if rig.has(x, "lift")]:
            d = difference(rig.samples("lift", "add_auc", [s]), b.samples("lift", "add_auc", [s]))
            lines.append(f"| 5×5 within 0.05 ADD AUC of 9×9 on {s} | {show(rig.samples('lift', 'add_auc', [s]))} vs "
                         f"{show(b.samples('lift', 'add_auc', [s]))} | {at_least(d, -0.05)} |")
    lines.append("")
    return lines


def _spread_targets(b: Bench, seqs: list[str]) -> list[str]:
    """Issue 26: every row over >= 3 noise seeds, and lift's spread on the non-throw sequences."""
    lines = ["## The spread itself (issue 26)", ""]
    if not b.runs:
        return lines + ["A single-seed bench (no `bench_sensor_runs.csv`): **missed** (run `make bench`, 3 noise "
                        "seeds).", ""]
    methods = sorted({m for _, m in b.table})
    fewest = min(len(b.samples(m, "add_auc", [s])) for m in methods for s in b.sequences(m))
    lines += ["| target | measured | |", "|---|---|---|",
              f"| every row over ≥ 3 noise seeds | fewest seeds in a row: {fewest} | {_mark(fewest >= 3)} |"]
    for s in [x for x in seqs if not x.endswith("_throw")]:
        x = np.asarray(list(b.samples("lift", "add_auc", [s]).values()))
        sd = float(x.std(ddof=1)) if len(x) > 1 else float("nan")
        lines.append(f"| lift's standard deviation of ADD AUC ≤ 0.005 on {s} | {sd:.4f} over {len(x)} | "
                     f"{_mark(sd <= 0.005)} |")
    return lines + [""]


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
