"""Cost of a tracked frame, stage by stage: the tracker against the object model (`fast`, the
default) side by side with the frame-to-frame tracker (`tracking.mode=frame`, the tracker before it)
and variants, in one run. Writes reports/frame_cost.md (+ .json).

Every number comes from the tracker's own stage clock (lift_nb.timing): exclusive wall and CPU
seconds per stage and the rasterizer's counters (calls, views, pixels, Gaussian·views), logged in each
frame's info. Nothing is patched. A speed-of-light line puts the rasterizer's rate against what one
core does on the same arithmetic: Gaussian–pixel evaluations per second of the render calls the
tracker made, against a vectorised numpy evaluation of the same Gaussian falloff.

    .venv/bin/python benchmarks/frame_cost.py data/suite/box_diffuse_slide data/suite/jug_glossy_tilt --frames 8
    .venv/bin/python benchmarks/frame_cost.py SEQ ... --variants model,frame,model-10
    .venv/bin/python benchmarks/frame_cost.py --merge reports/frame_cost.json --variants ...   # the report again
    .venv/bin/python benchmarks/frame_cost.py SEQ ... --noise-seeds 3 --variants model --tag before --out A.md
                                   # (from a checkout of an older commit: its tracker, named "before")
    .venv/bin/python benchmarks/frame_cost.py --merge A.json,B.json --variants before,model --baseline before

CPU seconds are process time (all threads); the load average before and after is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VARIANTS = {
    "model": ("against the model (fast: Levenberg–Marquardt, mapping)", {}),
    "model-adam": ("against the model, 20 Adam steps (the solver before)", {"track.solver": "adam"}),
    "model-top3": ("against the model, the best three candidates refined", {"track.refine_top": 3}),
    "model-no-refine": ("against the model, no photometric refinement", {"track.iterations": 0}),
    "model-with-prediction": ("against the model, the prediction a candidate too",
                              {"track.candidates": "model,prediction,centroid,local,global,dense"}),
    "model-10": ("against the model, 10 Adam steps on 8 views", {"track.solver": "adam", "track.iterations": 10,
                                                                  "track.views": 8}),
    "model-no-mapping": ("against the model, no model optimisation at keyframes", {"mapping.steps": 0}),
    "frame": ("frame to frame (tracking.mode=frame: the tracker before)", {"tracking.mode": "frame"}),
}


def track(seq_path: Path, overrides: dict, frames: int, noise_seed: int | None = None) -> dict:
    from lift_nb.harness.run import open_sequence
    from lift_nb.method import LiftTracker, build_config
    from lift_nb.metrics import evaluate

    seq = open_sequence(seq_path, "sensor", noise_seed)  # noise_seed: the copy a real rig would record
    n = min(frames, len(seq))
    tracker = LiftTracker(build_config("fast", overrides=overrides))
    c0 = time.process_time()
    lf0 = seq.load(0)
    infos = [tracker.init(lf0, seq.obj_to_cam[0])]
    poses = [seq.obj_to_cam[0]]
    for i in range(1, n):
        pose, info = tracker.step(seq.load(i))
        poses.append(pose)
        infos.append(info)
    metrics = evaluate(np.stack(poses), seq.obj_to_cam[:n], seq.mesh_points())
    return {"sequence": seq_path.name + (f" (noise {noise_seed})" if noise_seed else ""), "frames": n,
            "size": [lf0.W, lf0.H],
            "ADD_AUC": metrics["ADD_AUC"], "R_abs_deg": metrics["R_abs_deg"], "t_abs_mm": 1000 * metrics["t_abs_m"],
            "cpu_total": time.process_time() - c0,
            "frames_info": [{k: info.get(k) for k in ("cpu_seconds", "seconds", "counters", "keyframe", "chosen", "flags")}
                            for info in infos]}


def speed_of_light(n_pairs: int = 4_000_000) -> float:
    """Gaussian–pixel evaluations per second on one core: exp of the 2-D quadratic form and the
    alpha blend, vectorised numpy in float32 (what any rasterizer must do per pair)."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(n_pairs, 2)).astype(np.float32)
    conic = np.array([0.5, 0.1, 0.4], dtype=np.float32)
    colour = rng.random((n_pairs, 3), dtype=np.float32)
    t0 = time.perf_counter()  # numpy's elementwise ufuncs run on one core
    power = -0.5 * (conic[0] * d[:, 0] ** 2 + conic[2] * d[:, 1] ** 2) - conic[1] * d[:, 0] * d[:, 1]
    alpha = np.minimum(0.99, 0.8 * np.exp(power))
    acc = (colour * alpha[:, None]).sum(0)
    dt = time.perf_counter() - t0
    assert np.isfinite(acc).all()
    return n_pairs / dt


def summarise(run: dict) -> dict:
    """Means over the tracked frames (1 …) of a run: CPU per stage, counters."""
    tracked = run["frames_info"][1:]
    stages: dict = {}
    counters: dict = {}
    for f in tracked:
        for k, v in (f["cpu_seconds"] or {}).items():
            stages[k] = stages.get(k, 0.0) + v / len(tracked)
        for k, v in (f["counters"] or {}).items():
            counters[k] = counters.get(k, 0.0) + v / len(tracked)
    keyframes = sum(1 for f in tracked if f.get("keyframe"))
    return {"stages": stages, "counters": counters, "keyframes": keyframes, "tracked": len(tracked)}


def render_note(runs: list[dict]) -> str:
    """What the pose refinement against the model cost per frame, in pixels and Gaussian·views."""
    model_runs = [summarise(r) for r in runs if r["variant"] == "model"]
    if not model_runs:
        return "n/a"
    pairs = np.mean([s["counters"].get("render_gaussian_views@track_refine", 0.0) for s in model_runs])
    pixels = np.mean([s["counters"].get("render_pixels@track_refine", 0.0) for s in model_runs])
    cpu = np.mean([s["stages"].get("track_refine", 0.0) for s in model_runs])
    return (f"{cpu:.2f} CPU s per frame in the pose refinement for {pixels / 1e6:.2f} M pixels and "
            f"{pairs / 1e3:.0f} k Gaussian·views (forward and backward): {pixels / max(cpu, 1e-9) / 1e6:.1f} M "
            f"pixels and {pairs / max(cpu, 1e-9) / 1e6:.2f} M Gaussian·views per CPU second")


def report(runs: list[dict], meta: dict) -> str:
    lines = ["# Cost of a tracked frame", "",
             f"`benchmarks/frame_cost.py`, {meta['date']}, commit {meta['commit']}, on {meta['cores']} cores; load "
             f"average {meta['load_before']:.1f} before, {meta['load_after']:.1f} after; {meta['wall_min']:.0f} min wall. "
             "CPU s = process time, all threads, per tracked frame (frame 0, the first keyframe, left out); "
             "every variant ran in this one run, so compare them here.", "",
             "Variants: " + "; ".join(f"`{k}` — {_describe(k, meta)}" for k in meta["variants"]) + ".", "",
             "What paid and what did not, read from these tables: lift_nb/method/design.md#tracking-and-mapping.", ""]
    seqs = sorted({r["sequence"] for r in runs}, key=[r["sequence"] for r in runs].index)
    baseline = meta.get("baseline", "frame")
    lines += ["## Per sequence", "", f"| sequence | size | frames | variant | CPU s / tracked frame | ratio to `{baseline}` | "
              "keyframes | ADD AUC | ΔR_abs (°) | Δt_abs (mm) |", "|---|---|---|---|---|---|---|---|---|---|"]
    per = {}
    for r in runs:
        s = summarise(r)
        per[(r["sequence"], r["variant"])] = (r, s)
    for seq in seqs:
        base = per.get((seq, baseline))
        for v in meta["variants"]:
            if (seq, v) not in per:
                continue
            r, s = per[(seq, v)]
            cpu = s["stages"].get("total", 0.0)
            ratio = _ratio(base[1]["stages"]["total"], cpu) if base and v != baseline and cpu > 0 else ""
            lines.append(f"| {seq} | {r['size'][0]}×{r['size'][1]} | {r['frames']} | `{v}` | {cpu:.2f} | {ratio} | "
                         f"{s['keyframes']} of {s['tracked']} | {r['ADD_AUC']:.3f} | {r['R_abs_deg']:.2f} | {r['t_abs_mm']:.2f} |")
    lines += ["", "## Where a frame's time goes (mean over the sequences, CPU s per tracked frame, exclusive)", ""]
    stage_names = []
    for (_, v), (_, s) in per.items():
        stage_names += [k for k in s["stages"] if k not in stage_names and k != "total"]
    lines += ["| stage | " + " | ".join(f"`{v}`" for v in meta["variants"]) + " |",
              "|---|" + "---|" * len(meta["variants"])]
    for k in stage_names + ["total"]:
        row = []
        for v in meta["variants"]:
            vals = [s["stages"].get(k, 0.0) for (_, vv), (_, s) in per.items() if vv == v]
            row.append(f"{np.mean(vals):.3f}" if vals else "")
        lines.append(f"| {'**total**' if k == 'total' else k} | " + " | ".join(row) + " |")
    lines += ["", "## The rasterizer (mean per tracked frame)", "",
              "| variant | render calls | views | pixels | Gaussian·views | CPU s of the stages that render (track_refine, decide, map_optimise, train, refine, register) |",
              "|---|---|---|---|---|---|"]
    for v in meta["variants"]:
        rows = [s for (_, vv), (_, s) in per.items() if vv == v]
        if not rows:
            continue
        c = {k: np.mean([s["counters"].get(k, 0.0) for s in rows]) for k in
             ("render_calls", "render_views", "render_pixels", "render_gaussian_views")}
        cpu = np.mean([sum(s["stages"].get(k, 0.0) for k in ("track_refine", "decide", "map_optimise", "train", "refine",
                                                             "register")) for s in rows])
        lines.append(f"| `{v}` | {c['render_calls']:.0f} | {c['render_views']:.0f} | {c['render_pixels']:,.0f} | "
                     f"{c['render_gaussian_views']:,.0f} | {cpu:.2f} |")
    lines += ["", f"Speed of light: one core evaluates {meta['sol'] / 1e6:.0f} M Gaussian–pixel pairs per second in "
              "vectorised float32 numpy (falloff, alpha and the blend of one colour; `speed_of_light()` here). "
              f"The tracker against the model spent {render_note(runs)}. The pairs a render evaluates (the "
              "pixels each Gaussian covers) are not counted, so these rates and the line above are not a "
              "utilisation: they bound how far a faster rasterizer could take this stage.", ""]
    return "\n".join(lines) + "\n"


def _ratio(base_cpu: float, cpu: float) -> str:
    """"1.25× faster" / "2.50× slower" than the baseline's CPU seconds."""
    r = base_cpu / cpu
    return f"{r:.2f}× faster" if r >= 1 else f"{1 / r:.2f}× slower"


def _describe(variant: str, meta: dict) -> str:
    """A variant's description: VARIANTS', or that of a run tagged with --tag (another checkout's tracker)."""
    tagged = meta.get("tagged", {})
    return tagged[variant] if variant in tagged else VARIANTS[variant][0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sequences", nargs="*", type=Path)
    ap.add_argument("--merge", default=None, help="comma-separated .json of earlier runs of this script: one report of them")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--variants", default="model,frame", help="comma-separated keys of VARIANTS (with --merge: "
                    "the ones reported)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "frame_cost.md")
    ap.add_argument("--noise-seeds", type=int, default=0, help="track each sequence on noisy copies 1..M "
                    "(lift_nb.synthetic.perturb, as `lift bench --noise-seeds`); 0: as stored")
    ap.add_argument("--tag", default=None, help="report this run's (single) variant under this name, described "
                    "as that variant of the checkout the script runs from (its commit): how a tracker of another "
                    "commit goes in one report (run this script from that checkout, then --merge)")
    ap.add_argument("--baseline", default="frame", help="the variant the ratio column compares with")
    ap.add_argument("--commit", default=None, help="the commit to report (default: git's, of this checkout)")
    args = ap.parse_args(argv)
    variants = args.variants.split(",")
    if args.merge:
        parts = [json.loads(Path(p).read_text()) for p in args.merge.split(",")]
        parts = [q for p in parts for q in p.get("parts", [p])]  # reports/frame_cost.json holds its inputs
        runs = [r for p in parts for r in p["runs"] if r["variant"] in variants]
        parts = [p for p in parts if "meta" in p]  # a .partial.json (runs only) has no meta
        tagged = {k: v for p in parts for k, v in p["meta"].get("tagged", {}).items()}
        meta = {**parts[0]["meta"], "variants": [v for v in variants if any(r["variant"] == v for r in runs)],
                "tagged": tagged, "baseline": args.baseline,
                "commit": ", ".join(sorted({p["meta"]["commit"] for p in parts})),
                "load_before": max(p["meta"]["load_before"] for p in parts),
                "load_after": max(p["meta"]["load_after"] for p in parts),
                "wall_min": max(p["meta"]["wall_min"] for p in parts)}
        meta["date"] += f" ({len(parts)} processes side by side, one per core)"
        args.out.write_text(report(runs, meta))
        print(f"wrote {args.out}")
        return 0
    load_before, t0 = os.getloadavg()[0], time.time()
    runs = []
    partial = args.out.with_suffix(".partial.json")
    if args.tag and len(variants) != 1:
        ap.error("--tag names one variant: give --variants a single one")
    commit = args.commit or subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                           text=True).stdout.strip() or "unknown"
    seeds = list(range(1, args.noise_seeds + 1)) or [None]
    for seq in args.sequences:
        for v in variants:
            for seed in seeds:
                r = track(seq, VARIANTS[v][1], args.frames, seed)
                r["variant"] = args.tag or v
                runs.append(r)
                partial.write_text(json.dumps(runs, default=float))  # nothing lost if a later run fails
                print(f"{r['sequence']} {r['variant']}: ADD AUC {r['ADD_AUC']:.3f}, CPU s / tracked frame "
                      f"{summarise(r)['stages'].get('total', 0):.2f}", flush=True)
    sol = speed_of_light()
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": commit, "cores": os.cpu_count(),
            "load_before": load_before, "load_after": os.getloadavg()[0], "wall_min": (time.time() - t0) / 60,
            "variants": [args.tag] if args.tag else variants, "sol": sol, "baseline": args.baseline,
            "tagged": {args.tag: f"`{variants[0]}` of commit {commit} ({VARIANTS[variants[0]][0]})"} if args.tag else {}}
    args.out.write_text(report(runs, meta))
    args.out.with_suffix(".json").write_text(json.dumps({"meta": meta, "runs": runs}, indent=1, default=float))
    partial.unlink(missing_ok=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
