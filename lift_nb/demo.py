"""`make demo`: the main job on an embedded default (nothing downloaded, nothing outside the repo).

1. Generate a small shiny synthetic sequence with ground truth (`lift generate`, reduced size).
2. Track it with the LiFT method (`fast` preset, light field only: no depth sensor) and with the
   peers on the simulated sensor depth (the paper's setting), all through `lift track`.
3. Track a copy of the sequence without its masks, as a real capture comes: automatic weight-free
   segmentation in the loop (`--segmentation auto`), next to the run with the ground-truth masks.
4. Print the metrics side by side, best peer marked, and write everything under reports/demo/.

A rerun reuses the sequence and every finished run (results persist per frame).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO_SCENE = "box_shiny_slide"
PEERS = ("icp", "colored-icp", "rgbd-odometry", "cv-odometry")


def _row(name: str, m: dict) -> str:
    return (f"{name:<30} {m['ADD_AUC']:>7.3f} {m['ADDS_AUC']:>8.3f} {m['R_abs_deg']:>8.2f} "
            f"{1000 * m['t_abs_m']:>8.2f} {m['R_rel_deg']:>8.2f} {1000 * m['t_rel_m']:>8.2f} "
            f"{m['seconds_per_frame']:>7.1f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lift_nb.demo")
    ap.add_argument("--data", default=str(ROOT / "data" / "demo"))
    ap.add_argument("--out", default=str(ROOT / "reports" / "demo"))
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120), metavar=("W", "H"))
    args = ap.parse_args(argv)

    from .cli.cmd_info import describe, format_info
    from .synthetic.generate import SequenceSpec, generate_sequence
    from .harness.run import track_sequence

    t0 = time.time()
    seq_dir = Path(args.data) / DEMO_SCENE
    spec = SequenceSpec.preset(DEMO_SCENE, "default", frames=args.frames, size=tuple(args.size))
    print(f"[demo] generating {DEMO_SCENE} ({args.size[0]}x{args.size[1]}, 9x9 views, {args.frames} frames) "
          f"in {seq_dir} (reused when up to date) ...")
    generate_sequence(spec, seq_dir, progress=lambda e: print(f"[demo]   {e.detail}") if e.stage == "render" else None,
                      replace_stale=True)  # a scratch folder: other settings are replaced
    print(format_info(describe(seq_dir)))

    out = Path(args.out)
    results = {}
    print("\n[demo] lift (fast preset, light field only) ...")
    results["lift (light field)"] = track_sequence(seq_dir, out / "runs" / "lift", "lift", {"preset": "fast"},
                                                   restart_on_change=True, log=lambda s: print("[demo]  ", s)).metrics
    from .io.copies import strip_ground_truth

    bare = strip_ground_truth(seq_dir, Path(args.data) / f"{DEMO_SCENE}_no_masks")
    print(f"\n[demo] lift on a copy without masks ({bare}): automatic segmentation in the loop ...")
    results["lift, no masks (auto seg.)"] = track_sequence(bare, out / "runs" / "lift_no_masks", "lift",
                                                          {"preset": "fast"}, restart_on_change=True,
                                                          log=lambda s: print("[demo]  ", s)).metrics
    for peer in PEERS:
        print(f"[demo] {peer} (sensor depth) ...")
        results[f"{peer} (sensor)"] = track_sequence(seq_dir, out / "runs" / peer, peer, {},
                                                     restart_on_change=True).metrics

    peers = {k: v for k, v in results.items() if not k.startswith("lift")}
    best_peer = max(peers, key=lambda k: (peers[k]["ADDS_AUC"], peers[k]["ADD_AUC"]))
    print(f"\n{DEMO_SCENE}, {args.frames} frames; AUC = FoundationPose 101-step (fp101), 0-0.1 m; errors mean "
          "over frames")
    print(f"{'method':<30} {'ADD AUC':>7} {'ADD-S AUC':>8} {'R_abs°':>8} {'t_abs mm':>8} {'R_rel°':>8} "
          f"{'t_rel mm':>8} {'s/frame':>7}")
    print(_row("lift (light field)", results["lift (light field)"]))
    print(_row("lift, no masks (auto seg.)", results["lift, no masks (auto seg.)"]))
    print(_row(best_peer + " (best peer)", peers[best_peer]))
    for k in peers:
        if k != best_peer:
            print(_row(k, peers[k]))
    print(f"\n[demo] runs (poses.npy, metrics.json, BOP CSV, frames.jsonl): {out / 'runs'}")
    print(f"[demo] done in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
