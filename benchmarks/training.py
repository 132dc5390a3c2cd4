"""Benchmark of the splat stage: held-out PSNR against steps and seconds for the `fast` preset, a 4×
longer `fast` run as the reference (the `paper` preset does not fit on 2 CPU cores: its per-step cost is
measured on a few steps and extrapolated), plus the SH-initialisation numbers (conditioning, DC
share). Writes reports/training.md.

Settings are the method's config tree (`lift_nb.method.build_config(preset)`, node `gaussians`), with
8 held-out views for the evaluation (the tracker trains on all views) and the CPU renderer.

    .venv/bin/python benchmarks/training.py            # procedural scenes (+ data/synthetic/* frame 0)
    .venv/bin/python benchmarks/training.py --quick    # a smoke run of the script itself

All variants run in this one process, one after another, after the renderer's JIT warm-up; the
machine's load average is recorded because its 2 cores are shared.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lift_nb.synthetic.procedural import ProceduralScene, default_pose  # noqa: E402
from lift_nb.render.raster_cpu import warmup  # noqa: E402
from lift_nb.fitting import init_gaussians, split_views, train_gaussians  # noqa: E402
from lift_nb.fitting.analysis import ray_cone_half_angle_deg, ridge_sweep  # noqa: E402
from lift_nb.method import build_config  # noqa: E402

N_HELDOUT = 8  # evaluation views, left out of the SH fit and of training


DIFFERENCES = [
    "## Where lift_nb differs from the paper and the authors' code", "",
    "* **Rays**: every point is projected into all S·T views with the true poses and sampled bilinearly; "
    "visibility = in the image, inside the view's mask, not occluded by the cloud's own z-buffer. The code "
    "rounds integer disparity shifts, has no occlusion test and, through an array-pairing quirk, gives a point "
    "all 81 views only when gcd(N, 81) = 1.",
    "* **Directions**: the SH basis is evaluated at d = normalize(X − c_v), the directions the renderer uses "
    "(the code builds non-physical directions from two angles).",
    "* **DC term**: W = diag(e^l) for l ≥ 1 but 0 for the DC coefficient (the paper's e^0 = 1 sends ~1/3 of a "
    "Lambertian colour to DC); λ = 1e-2 instead of 1e-4 (table above); fit degree 2 as in the paper (code: 3), "
    "render degree 3.",
    f"* **Initial Gaussians**: at most {build_config('fast').gaussians.init.max_gaussians} (`fast`; `paper`: "
    f"{build_config('paper').gaussians.init.max_gaussians}), stratified subsample (one point per image cell), scales × √(N/kept); "
    "robust depth-outlier filter (4 robust σ around the median) instead of the code's one-sided mean + 2σ; "
    "opacity 0.7 (code 0.1); identity rotations (code: random unnormalised quaternions).",
    "* **Training**: AdamW as a small function (identical arithmetic to torch.optim.AdamW, tested) so that pruning "
    "can subset the moments; log-scale lr 5e-3, SH lr 1e-2 / 5e-4 (code 1e-4 on everything, linear scales); "
    "no warm-up or cosine by default; scale clamp [1e-3·d, 1e-2·d] as in the paper (code: lower bound 0, and the "
    "clamp stops acting after densification); opacity pruning only, no densification (the code's is broken).",
    "* **Evaluation**: 8 held-out views, excluded from the SH fit and from training (the code trains on all 81 "
    "and reports no photometric quality).", "",
]


def scenes(quick: bool, max_synthetic: int):
    out = [("procedural 96×72", ProceduralScene(size=(96, 72)).render(default_pose()))]
    synth = ROOT / "data" / "synthetic"
    if not quick and synth.is_dir():
        from lift_nb.io import LiftSequence

        for seq in sorted(p for p in synth.iterdir() if (p / "metadata.json").is_file()):
            if len(out) > max_synthetic:
                break
            try:
                s = LiftSequence(seq, depth_source="gt" if (seq / "depth_gt").is_dir() else "sensor")
                if s.has_masks:
                    out.append((f"data/synthetic/{seq.name} frame 0", s[0]))
            except Exception as exc:  # noqa: BLE001 - a half-written generated folder must not stop the benchmark
                print(f"skipping {seq}: {exc}")
    return out


def gaussians_config(preset: str, point_source: str, **train_overrides):
    """The preset's `gaussians` node on the CPU renderer, with N_HELDOUT evaluation views and
    `train_overrides` (TrainConfig fields)."""
    overrides = {"gaussians.init.point_source": point_source, "gaussians.train.device": "cpu",
                 "gaussians.train.backend": "cpu", "gaussians.train.n_heldout": N_HELDOUT,
                 **{f"gaussians.train.{k}": v for k, v in train_overrides.items()}}
    return build_config(preset, overrides=overrides).resolved().gaussians


def run_variant(lf, preset: str, point_source: str, **overrides):
    cfg = gaussians_config(preset, point_source, **overrides)
    train, _ = split_views(lf, cfg.train.n_heldout)
    t0 = time.perf_counter()
    init = init_gaussians(lf, config=cfg, views=train)
    init_s = time.perf_counter() - t0
    res = train_gaussians(lf, init.gaussians, cfg)
    return cfg, init, init_s, res


def sh_init_section(lf, point_source: str) -> list[str]:
    cfg = gaussians_config("fast", point_source).init
    train, _ = split_views(lf, N_HELDOUT)
    init = init_gaussians(lf, config=cfg, views=train)
    rows = ridge_sweep(init.rays, degrees=(1, 2, 3), lambdas=(1e-6, 1e-4, 1e-2, 1.0))
    cone = np.median(ray_cone_half_angle_deg(init.rays))
    lines = [f"{len(init.gaussians)} points, median {np.median(init.rays.n_visible):.0f} rays each "
             f"(the 8 held-out views excluded), occluded rays {init.rays.occluded.mean():.2%}, "
             f"median ray-cone half-angle {cone:.2f}°.", "",
             "| degree | W's DC weight | λ | fit RMS along rays | \\|DC − ray mean\\| | DC share of a constant | "
             "cond(YᵀWY+λW) | cond(YᵀWY) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['degree']} | {r['dc_weight']:g} | {r['lam']:g} | {r['fit_rms']:.4f} | {r['dc_error']:.4f} | "
                     f"{r['dc_share']:.3f} | {r['cond']:.2e} | {r['cond_gram']:.2e} |")
    pick = {(r["degree"], r["dc_weight"], r["lam"]): r for r in rows}
    paper, ours = pick[(3, 1.0, 1e-4)], pick[(2, 0.0, 1e-2)]
    lines += ["", f"cond(YᵀWY) = inf: the smallest eigenvalue is ≤ 0 in float64, i.e. numerically singular. "
                  f"With the paper's DC weight (e^0 = 1), degree 3 and λ = 1e-4 (the authors' settings, with true "
                  f"directions) only {paper['dc_share']:.0%} of a constant colour lands in DC and the DC-only colour "
                  f"misses the rays' mean by {paper['dc_error']:.3f}; our default (DC unpenalised, degree 2, "
                  f"λ = 1e-2) puts {ours['dc_share']:.0%} there, misses by {ours['dc_error']:.4f}, for a fit RMS of "
                  f"{ours['fit_rms']:.4f} against {paper['fit_rms']:.4f}."]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="tiny steps counts, one scene (checks the script)")
    ap.add_argument("--out", default=str(ROOT / "reports" / "training.md"))
    ap.add_argument("--max-synthetic", type=int, default=1, help="data/synthetic sequences to include (frame 0)")
    args = ap.parse_args()
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    t0 = time.perf_counter()
    jit = warmup()
    load_before = os.getloadavg()
    fast_steps = 20 if args.quick else build_config("fast").gaussians.train.steps
    eval_every = 10 if args.quick else 25
    lines = ["# Splat stage: SH initialisation and online training", "",
             f"`benchmarks/training.py`{' --quick' if args.quick else ''}, {os.cpu_count()} CPU cores, torch "
             f"{torch.__version__}, renderer backend `cpu` (numba). Renderer JIT warm-up (compile or cache load): "
             f"{jit:.1f} s, not counted below. Load average when starting: "
             f"{load_before[0]:.1f} (the cores are shared with other jobs, so seconds are upper bounds).", "",
             "Held-out PSNR: masked PSNR (dB) pooled over the object pixels of the 8 held-out subviews "
             "(rows/columns 1, 4, 7 of the 9×9 grid), which are used neither by the SH fit nor by training; "
             "rendered like the training views (cropped, longest side ≤ max_side) and, in the *native* columns, "
             "at the input's resolution (cropped only: the pixels every preset is judged on). *Seconds* are the training steps only (SH "
             "initialisation listed separately); *CPU s* is the process's CPU time over the same steps (all "
             "threads), which the other jobs on the machine do not inflate. Points: exact depth "
             "(`point_source=\"depth\"`; `depth_gt/` for data/synthetic).", ""]
    for name, lf in scenes(args.quick, args.max_synthetic):
        print(f"== {name}", flush=True)
        variants = [("fast", "fast", {"steps": fast_steps, "eval_every": eval_every}),
                    ("fast, 16 views / step", "fast", {"steps": fast_steps, "eval_every": eval_every,
                                                       "views_per_step": 16}),
                    ("fast ×4 (reference)", "fast", {"steps": 4 * fast_steps, "eval_every": eval_every})]
        results = []
        for label, preset, kw in variants:
            cfg, init, init_s, res = run_variant(lf, preset, "depth", **kw)
            print(f"  {label}: {res.heldout_psnr_init:.2f} -> {res.heldout_psnr:.2f} dB, {res.seconds:.1f} s", flush=True)
            results.append((label, cfg, init, init_s, res))
        # The paper preset: a few steps, extrapolated to its 1000.
        probe = 3 if args.quick else 5
        cfg_p, init_p, init_s_p, res_p = run_variant(lf, "paper", "depth", steps=probe, eval_every=0)
        per_step_paper = res_p.seconds / probe
        ref = results[-1][4]
        lines += [f"## {name}", "",
                  f"{lf.S}×{lf.T} views of {lf.W}×{lf.H} px, f = {lf.focal:.1f} px, baseline "
                  f"{lf.baseline * 1000:.1f} mm.", "",
                  "| run | steps | views / step | training size | Gaussians | init s | train s (wall) | train CPU s | "
                  "s / step | held-out PSNR init → final | Δ to reference | native-res PSNR init → final | Δ native |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for label, cfg, init, init_s, res in results:
            size = f"≤{cfg.train.max_side} px crop" if cfg.train.max_side else "full"
            lines.append(f"| {label} | {cfg.train.steps} | {cfg.train.views_per_step} | {size} | {len(res.gaussians)} | "
                         f"{init_s:.2f} | {res.seconds:.1f} | {res.cpu_seconds:.1f} | "
                         f"{res.seconds / max(cfg.train.steps, 1):.3f} | "
                         f"{res.heldout_psnr_init:.2f} → {res.heldout_psnr:.2f} | "
                         f"{res.heldout_psnr - ref.heldout_psnr:+.2f} dB | "
                         f"{res.heldout_psnr_native_init:.2f} → {res.heldout_psnr_native:.2f} | "
                         f"{res.heldout_psnr_native - ref.heldout_psnr_native:+.2f} dB |")
        lines.append(f"| paper (measured {probe} steps, extrapolated) | 1000 | all {len(res_p.train_views)} | full | "
                     f"{len(init_p.gaussians)} | {init_s_p:.2f} | ≈{per_step_paper * 1000:.0f} (est.) | "
                     f"≈{res_p.cpu_seconds / probe * 1000:.0f} (est.) | {per_step_paper:.3f} | not run | – | not run | – |")
        fast = results[0][4]
        lines += ["", f"`fast` takes {fast.seconds / ref.seconds:.2f}× the reference's training time "
                      f"({fast.cpu_seconds / ref.cpu_seconds:.2f}× its CPU time) for "
                      f"{fast.heldout_psnr - ref.heldout_psnr:+.2f} dB held-out PSNR "
                      f"({fast.heldout_psnr_native - ref.heldout_psnr_native:+.2f} dB at native resolution); one "
                      f"`paper` step costs {per_step_paper / (fast.seconds / max(results[0][1].train.steps, 1)):.1f}× "
                      f"a `fast` step.", ""]
        for key, what in (("eval_psnr", "at the training resolution"), ("eval_psnr_native", "at native resolution")):
            lines += [f"Held-out PSNR (dB) {what} against steps:", "",
                      "| step | " + " | ".join(str(s) for s in ref.history["eval_step"]) + " |",
                      "|---|" + "---|" * len(ref.history["eval_step"])]
            for label, cfg, init, init_s, res in results:
                by_step = dict(zip(res.history["eval_step"], res.history[key]))
                lines.append(f"| {label} | " + " | ".join(f"{by_step[s]:.2f}" if s in by_step else ""
                                                          for s in ref.history["eval_step"]) + " |")
            lines.append("")
        lines += ["SH initialisation (the same rays refitted; `fast` preset's cloud):", ""]
        lines += sh_init_section(lf, "depth")
        lines.append("")
    lines += DIFFERENCES
    load_after = os.getloadavg()
    lines += [f"Load average at the end: {load_after[0]:.1f}. Total benchmark time {time.perf_counter() - t0:.0f} s.",
              ""]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
