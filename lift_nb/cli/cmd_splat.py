"""`lift splat SEQ --frame K --out FILE.ply`: build and train one frame's Gaussians, write a 3DGS PLY."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import LiftDataError


def run(args) -> int:
    from ..gaussians import save_ply
    from ..io import LiftSequence
    from ..splat import SplatConfig, splat_frame

    seq = LiftSequence(args.seq, depth_source=args.depth)
    if not 0 <= args.frame < len(seq):
        raise LiftDataError(f"--frame {args.frame} is out of range: the sequence has {len(seq)} frames", seq.root)
    if not seq.has_masks:
        raise LiftDataError("the sequence has no masks/ folders (lift splat reads the object masks from them)",
                            seq.root)
    overrides = {}
    if args.steps is not None:
        if args.steps < 0:
            raise LiftDataError(f"--steps must be >= 0, got {args.steps}")
        overrides["steps"] = args.steps
    if args.heldout is not None:
        overrides["n_heldout"] = args.heldout
    cfg = SplatConfig.preset(args.preset, **overrides)
    cfg.init.point_source = args.points
    lf = seq[args.frame]
    gaussians, report = splat_frame(lf, cfg)
    out = save_ply(Path(args.out), gaussians)
    if args.json:
        print(json.dumps({**report.to_dict(), "ply": str(out)}, indent=2))
    else:
        print(f"frame {args.frame} of {seq.root}: {report.n_gaussians} Gaussians ({report.point_source} points, "
              f"preset {report.preset}) -> {out}")
        print(f"held-out PSNR {report.heldout_psnr:.2f} dB over {len(report.heldout_views)} views "
              f"(initial {report.heldout_psnr_init:.2f} dB); at native resolution {report.heldout_psnr_native:.2f} dB")
        print(f"seconds: {report.total_seconds:.1f} total ({report.init_seconds:.1f} init, "
              f"{report.train_seconds:.1f} training)")
    return 0


def register(sub) -> None:
    p = sub.add_parser("splat", help="build and train one frame's Gaussians and write an INRIA 3DGS PLY")
    p.add_argument("seq", help="LiFT sequence folder (with masks/ in its LF_ folders)")
    p.add_argument("--frame", type=int, default=0, help="frame index (default 0)")
    p.add_argument("--out", required=True, help="output .ply path")
    p.add_argument("--preset", choices=("fast", "paper"), default="fast",
                   help="fast: CPU default (cropped, <=128 px, 8 views/step); paper: 1000 steps, all views")
    p.add_argument("--steps", type=int, default=None, help="override the preset's number of steps")
    p.add_argument("--heldout", type=int, default=None, help="views held out for the PSNR (default 8)")
    p.add_argument("--points", choices=("auto", "depth", "disparity"), default="auto",
                   help="point cloud source: disparity stage when installed (auto), or the sequence's depth/")
    p.add_argument("--depth", choices=("sensor", "gt"), default="sensor",
                   help="which depth the 'depth' point source unprojects: depth/ (sensor) or depth_gt/ (synthetic)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)
