"""What one frame of `lift track --preset paper` costs on this machine, from a few timed steps.

    python benchmarks/paper_cost.py --sequence data/synthetic/box_shiny_slide [--out reports/paper_cost.md]

The paper preset trains 1000 steps on all 81 full-size subviews and refines 400 steps on all of them;
at 320×240 a full frame takes hours on a CPU, so this script runs every stage of one tracked frame
(frame 0 → 1) with the paper's settings but only `--steps` training and refinement steps, measures
the CPU seconds per step (single thread) and extrapolates to the paper's step counts. The fast
preset's cost is measured the same way, in the same run, for the ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("LIFT_RENDER_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def stage_costs(seq_path: str, preset: str, steps: int) -> dict:
    """CPU seconds of each stage of one tracked frame. Training and refinement run twice, with 1 and
    1 + `steps` steps: the difference over `steps` is the cost of a step, the rest the fixed cost."""
    import numpy as np

    from lift_nb.harness import Frame
    from lift_nb.io import LiftSequence
    from lift_nb.method import (FrameContext, build_config, coarse_motion, frame_gaussians, frame_points,
                                motion_views, refine_motion, segment_frame)
    from lift_nb.method.pipeline import FrameModel

    full = build_config(preset).resolved()
    seq = LiftSequence(seq_path)

    def cfg_with(n: int):
        return build_config(preset, overrides={"gaussians.train.steps": n, "refine.steps": n}).resolved()

    out: dict = {"train_steps": full.gaussians.train.steps, "refine_steps": full.refine.steps}
    models = []
    for k in (0, 1):
        c = time.process_time()
        ctx = FrameContext(Frame.from_sequence(seq, k).lightfield(), cfg_with(1))
        segment_frame(ctx)
        cloud, _ = frame_points(ctx)
        out.setdefault("points", []).append(time.process_time() - c)
        costs = []
        ctx.config = cfg_with(1)
        frame_gaussians(ctx, cloud)  # warm-up: compiles the rasterizer kernels, not counted
        for n in (1, 1 + steps):
            ctx.config = cfg_with(n)
            c = time.process_time()
            fit, info = frame_gaussians(ctx, cloud)
            costs.append(time.process_time() - c)
        per_step = (costs[1] - costs[0]) / steps
        out.setdefault("train_per_step", []).append(per_step)
        out.setdefault("init", []).append(costs[0] - per_step)
        models.append(FrameModel(ctx.lf, cloud, fit.trained, info, initial=fit.initial))
    cfg = cfg_with(1)
    c = time.process_time()
    views = motion_views(models[0], models[1], cfg)
    rel, _ = coarse_motion(models[0], models[1], np.eye(4), cfg, views)
    out["coarse"] = time.process_time() - c
    costs = []
    refine_motion(models[0], models[1], rel, cfg_with(1), views)  # warm-up
    for n in (1, 1 + steps):
        c = time.process_time()
        refine_motion(models[0], models[1], rel, cfg_with(n), views)
        costs.append(time.process_time() - c)
    out["refine_per_step"] = (costs[1] - costs[0]) / steps
    mean = {k: (sum(v) / len(v) if isinstance(v, list) else v) for k, v in out.items()}
    from lift_nb.refine.pose import _settled

    # steps the refinement really runs: the paper's fixed views stop once the schedule cannot move the pose
    run = next((s for s in range(full.refine.steps + 1) if s == full.refine.steps or _settled(s, full.refine, 10**9)))
    mean["refine_steps_run"] = run
    mean["frame"] = (mean["points"] + mean["init"] + mean["train_per_step"] * out["train_steps"]
                     + mean["coarse"] + mean["refine_per_step"] * run)
    return mean


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sequence", default="data/synthetic/box_shiny_slide")
    p.add_argument("--steps", type=int, default=3, help="timed steps of the paper preset (fast: 10x as many)")
    p.add_argument("--out", default="reports/paper_cost.md")
    args = p.parse_args(argv)
    if not Path(args.sequence, "metadata.json").is_file():
        print(f"{args.sequence}: no LiFT sequence; run `make data` first")
        return 2
    from lift_nb.io import LiftSequence

    seq = LiftSequence(args.sequence)
    load = os.getloadavg()[0]
    rows = {preset: stage_costs(args.sequence, preset, args.steps * (10 if preset == "fast" else 1))
            for preset in ("fast", "paper")}
    lines = ["# Cost of one tracked frame: fast and paper presets", "",
             f"`python benchmarks/paper_cost.py --sequence {args.sequence} --steps {args.steps}` "
             f"({seq.image_size()[0]}×{seq.image_size()[1]}, "
             f"{seq.S}×{seq.T} views): one tracked frame "
             f"(0 → 1) with each preset's settings; training and refinement timed at 1 and 1 + {args.steps} steps "
             f"(fast: 1 + {10 * args.steps}) after a warm-up and scaled to the preset's step counts; CPU seconds of one thread (load average {load:.1f} on "
             f"{os.cpu_count()} cores while it ran). GPU (gsplat) costs are not measured here.", "",
             "| preset | points | SH init | training s/step × steps | coarse | refinement s/step × steps | "
             "per frame |", "|---|---|---|---|---|---|---|"]
    for preset, r in rows.items():
        lines.append(f"| {preset} | {r['points']:.1f} | {r['init']:.1f} | {r['train_per_step']:.3f} × "
                     f"{r['train_steps']} | {r['coarse']:.1f} | {r['refine_per_step']:.3f} × {r['refine_steps_run']} "
                     f"(of {r['refine_steps']}) | {r['frame']:.0f} s ({r['frame'] / 60:.1f} min) |")
    ratio = rows["paper"]["frame"] / rows["fast"]["frame"]
    lines += ["", f"The paper preset costs {ratio:.0f}× the fast preset per frame on this CPU. Its refinement on "
              "fixed views stops once the decayed learning rates cannot move the pose by 1e-6 "
              "(`refine.stop_below`), so it runs the steps shown of the 400."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
