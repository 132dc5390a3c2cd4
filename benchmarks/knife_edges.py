"""Which tracker decisions flip when only the capture noise changes, by how much they were decided,
and what the spread of ADD AUC is: read from noise-seed bench runs, nothing recomputed.

    python benchmarks/knife_edges.py [RUNS ...] [--labels before after] [--method lift]
                                     [--out reports/knife_edges.md]

RUNS (default reports/bench/runs/sensor): the `runs/<depth>/` folder of a `lift bench --noise-seeds M`
(M >= 2): for each sequence the
folders `<method>/<sequence>/noise<k>/` with frames.jsonl, metrics.json and run.json. With several
RUNS (e.g. before and after a change) the tables stand side by side.

Per (sequence, frame) the decisions logged in frames.jsonl are compared across the seeds:

* fusion: whether the frame's disparity fit was used or fell back (prior as it is, sparse only),
  with the fitted α (lift_nb/disparity/design.md#fusion-under-noise);
* ranking: the candidate the objective preferred (info.chosen);
* keyframe: whether the frame became a keyframe; its margin is the nearest criterion's distance to
  its threshold, relative (|value / threshold − 1|, of tracking.keyframe_deg, keyframe_coverage,
  keyframe_loss_ratio);
* gate: whether the pose-only refinement against the model was kept;
* reference: model or a revisited keyframe; route: against the model or frame to frame; lost.

A decision *flips* on a frame when the seeds do not all take the same one. For the ranking its
margin is the gap between the winner's photometric loss and the runner-up's, relative to the
winner's (and, on runs that log candidate weights, the runner-up's weight). When the runs log the
candidate poses (info.model.poses), each candidate's ADD error against the ground truth is known
too: how often the winner was the most accurate candidate, and how far the decided pose is.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DECISIONS = ("fusion", "ranking", "keyframe", "gate", "reference", "route", "lost")


def load_runs(runs: Path, method: str) -> dict:
    """{sequence: [(seed, frames, metrics, run)]} of the noise-seed runs of one method; a sequence
    without noise runs gives its one run as stored (seed 0: the disparity-fit table only)."""
    out: dict = {}
    for seq in sorted(p for p in (runs / method).glob("*") if p.is_dir()):
        noisy = sorted(d for d in seq.glob("noise*") if (d / "metrics.json").is_file())
        for d in noisy or ([seq] if (seq / "metrics.json").is_file() else []):
            frames = [json.loads(line) for line in (d / "frames.jsonl").read_text().splitlines() if line.strip()]
            seed = int(d.name[5:]) if d.name.startswith("noise") else 0
            out.setdefault(seq.name, []).append((seed, frames, json.loads((d / "metrics.json").read_text()),
                                                 json.loads((d / "run.json").read_text())))
    return out


def decisions(frame: dict) -> dict:
    """The decisions of one frames.jsonl record and their margins."""
    info = frame.get("info", {})
    model = info.get("model") or {}
    points = info.get("points") or {}
    fallback = [f for f in points.get("flags", []) if f.startswith("fit_fallback")]
    out = {"fusion": fallback[0] if fallback else "fit", "alpha": points.get("alpha"),
           "ranking": info.get("chosen"), "keyframe": bool(info.get("keyframe")),
           "gate": (info.get("track") or {}).get("accepted"), "reference": model.get("against"),
           "route": info.get("route"), "lost": "lost" in (info.get("flags") or [])}
    cands = {n: t for n, t in (model.get("candidates") or {}).items() if t.get("admissible")
             and t.get("photometric") is not None}
    if len(cands) >= 2:
        order = sorted(cands, key=lambda n: cands[n]["photometric"])
        best, second = cands[order[0]], cands[order[1]]
        out["ranking_gap"] = (second["photometric"] - best["photometric"]) / max(best["photometric"], 1e-12)
        if "weight" in second:
            out["runner_up_weight"] = second["weight"]
    return out


def keyframe_margin(test: dict, tracking: dict) -> float | None:
    """The keyframe criterion nearest its threshold: min |value / threshold − 1|."""
    pairs = [("nearest_deg", "keyframe_deg"), ("new_surface", "keyframe_coverage"),
             ("loss_ratio", "keyframe_loss_ratio")]
    m = [abs(test[k] / tracking[t] - 1) for k, t in pairs if k in test and tracking.get(t)]
    return min(m) if m else None


def candidate_errors(frames: list, points: np.ndarray, gt: np.ndarray) -> list:
    """Per frame with logged candidate poses: {name: ADD error (m)} and the decided pose's."""
    from lift_nb.metrics import add_errors

    out = []
    for f in frames:
        poses = ((f.get("info") or {}).get("model") or {}).get("poses")
        k = f["frame"]
        if not poses or k >= len(gt):
            continue
        names = list(poses)
        est = np.stack([np.asarray(poses[n]).reshape(4, 4) for n in names] + [np.asarray(f["pose"]).reshape(4, 4)])
        err = add_errors(est, np.repeat(gt[k:k + 1], len(est), axis=0), points)
        out.append({"frame": k, "chosen": f["info"].get("chosen"), "errors": dict(zip(names, err[:-1])),
                    "decided": float(err[-1])})
    return out


def analyse(runs: Path, method: str) -> dict:
    from lift_nb.io.lift_sequence import LiftSequence

    data = load_runs(runs, method)
    res = {"sequences": {}, "flips": {d: [0, 0] for d in DECISIONS}, "gaps_flipped": [], "gaps_kept": [], "alphas": [],
           "fallbacks": [0, 0],
           "kf_margins_flipped": [], "kf_margins_kept": [], "candidates": []}
    for seq, seeds in data.items():
        n = min(len(fr) for _, fr, _, _ in seeds)
        for k in range(n):  # the disparity fit of every frame, frame 0 included
            for _, fr, _, _ in seeds:
                dec = decisions(fr[k])
                res["fallbacks"][0] += dec["fusion"] != "fit"
                res["fallbacks"][1] += 1
                if dec["alpha"] is not None:
                    res["alphas"].append(dec["alpha"])
        if len(seeds) < 2:
            continue
        aucs = [m["ADD_AUC"] for _, _, m, _ in seeds]
        tracking = seeds[0][3]["config"]["tracking"]
        first = None
        for k in range(1, n):
            per_seed = [decisions(fr[k]) for _, fr, _, _ in seeds]
            for d in DECISIONS:
                vals = [p[d] for p in per_seed]
                res["flips"][d][1] += 1
                flipped = len({json.dumps(v) for v in vals}) > 1
                res["flips"][d][0] += flipped
                if flipped and first is None:
                    first = (k, d)
                if d == "ranking":
                    gaps = [p["ranking_gap"] for p in per_seed if "ranking_gap" in p]
                    (res["gaps_flipped"] if flipped else res["gaps_kept"]).extend(gaps)
                if d == "keyframe":
                    ms = [keyframe_margin(fr[k]["info"].get("keyframe_test") or {}, tracking) for _, fr, _, _ in seeds]
                    (res["kf_margins_flipped"] if flipped else res["kf_margins_kept"]).extend(
                        m for m in ms if m is not None)
        seq_dir = Path(seeds[0][3]["sequence"])
        try:
            sq = LiftSequence(seq_dir)
            gt, points = sq.obj_to_cam, sq.mesh_points()
        except Exception:  # no ground truth or mesh here: the decision tables alone
            gt = points = None
        if gt is not None and points is not None:
            for _, fr, _, _ in seeds:
                res["candidates"].extend(candidate_errors(fr, points, gt))
        res["sequences"][seq] = {"auc": aucs, "first": first}
    return res


def _fmt_auc(aucs: list) -> str:
    a = np.asarray(aucs)
    return f"{a.mean():.3f} ± {a.std(ddof=1):.3f} ({len(a)})"


def report(results: list[tuple[str, dict]], method: str) -> str:
    L = ["# Knife-edge decisions: what flips when only the capture noise changes", "",
         f"`benchmarks/knife_edges.py` on the noise-seed runs of `{method}` "
         f"({', '.join(f'{lab}: `{r}`' for lab, r, _ in results)}). A decision flips on a frame when the "
         "noise seeds do not all take the same one. Margins: the ranking's gap between the winner's "
         "photometric loss and the runner-up's (relative to the winner's); the keyframe test's criterion "
         "nearest its threshold (|value / threshold − 1|).", ""]
    labels = [lab for lab, _, _ in results]
    L += ["## ADD AUC over the noise seeds (mean ± standard deviation, n)", "",
          "| sequence | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    seqs = sorted({s for _, _, r in results for s in r["sequences"]})
    for s in seqs:
        L.append(f"| {s} | " + " | ".join(_fmt_auc(r["sequences"][s]["auc"]) if s in r["sequences"] else "n/a"
                                          for _, _, r in results) + " |")
    L += ["", "## Decisions that flip (frames where the seeds disagree / frames compared)", "",
          "| decision | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for d in DECISIONS:
        L.append(f"| {d} | " + " | ".join(f"{r['flips'][d][0]} / {r['flips'][d][1]}" for _, _, r in results) + " |")
    L += ["", "## Margins", "", "| | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]

    def med(v):
        return f"{np.median(v):.3f} (n {len(v)})" if v else "n/a"

    L.append("| ranking gap, median, on frames where the winner flips | "
             + " | ".join(med(r["gaps_flipped"]) for _, _, r in results) + " |")
    L.append("| ranking gap, median, on frames where it does not | "
             + " | ".join(med(r["gaps_kept"]) for _, _, r in results) + " |")
    def alphas(v):
        a = np.asarray([x for x in v if x is not None])
        return f"{np.percentile(a, 5):.2f} … {np.median(a):.2f} … {np.percentile(a, 95):.2f} (n {len(a)})" if len(a) else "n/a"

    L.append("| disparity fit: frames that fell back (prior as it is or sparse only) | "
             + " | ".join(f"{r['fallbacks'][0]} / {r['fallbacks'][1]}" for _, _, r in results) + " |")
    L.append("| disparity fit: α, 5th … median … 95th percentile | " + " | ".join(alphas(r["alphas"]) for _, _, r in results)
             + " |")
    L.append("| keyframe margin, median, where the decision flips | "
             + " | ".join(med(r["kf_margins_flipped"]) for _, _, r in results) + " |")
    L.append("| keyframe margin, median, where it does not | "
             + " | ".join(med(r["kf_margins_kept"]) for _, _, r in results) + " |")
    L += ["", "## First decision to differ, per sequence (frame, decision)", "",
          "| sequence | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for s in seqs:
        L.append(f"| {s} | " + " | ".join(
            (lambda f: "none" if f is None else f"{f[0]}: {f[1]}")(r["sequences"][s]["first"]) if s in r["sequences"]
            else "n/a" for _, _, r in results) + " |")
    cand = [(lab, r["candidates"]) for lab, _, r in results if r["candidates"]]
    if cand:
        L += ["", "## The candidates against the ground truth (runs that log their poses)", "",
              "| | frames | winner is the most accurate candidate | winner's ADD error, median (mm) | "
              "decided pose's ADD error, median (mm) | best candidate's, median (mm) |", "|---|---|---|---|---|---|"]
        for lab, rows in cand:
            win = [r for r in rows if r["chosen"] in r["errors"]]
            top = np.mean([min(r["errors"], key=r["errors"].get) == r["chosen"] for r in win]) if win else float("nan")
            L.append(f"| {lab} | {len(rows)} | {100 * top:.0f} % | "
                     f"{1000 * np.median([r['errors'][r['chosen']] for r in win]):.2f} | "
                     f"{1000 * np.median([r['decided'] for r in rows]):.2f} | "
                     f"{1000 * np.median([min(r['errors'].values()) for r in rows]):.2f} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="*", default=[str(ROOT / "reports" / "bench" / "runs" / "sensor")])
    p.add_argument("--labels", nargs="*")
    p.add_argument("--method", default="lift")
    p.add_argument("--out", default=str(ROOT / "reports" / "knife_edges.md"))
    a = p.parse_args(argv)
    labels = a.labels or [Path(r).parent.parent.name for r in a.runs]
    if len(labels) != len(a.runs):
        raise SystemExit("--labels: one per RUNS folder")
    results = [(lab, r, analyse(Path(r), a.method)) for lab, r in zip(labels, a.runs)]
    if not any(r["sequences"] or r["alphas"] for _, _, r in results):
        print(f"no noise-seed runs of {a.method} (two or more seeds of a sequence) in {', '.join(a.runs)}: "
              "run `make bench` (3 noise seeds) or `lift bench ... --noise-seeds 3`; nothing written")
        return 0
    text = report(results, a.method)
    Path(a.out).write_text(text)
    print(text)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
