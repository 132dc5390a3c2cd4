"""`lift splat SEQ --frame K --out FILE.ply`: one frame's Gaussians, built by the tracker's own pipeline
(segment → points → Gaussians, lift_nb.method.pipeline) with the same config tree, written as a 3DGS PLY."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import LiftDataError


def run(args) -> int:
    from ..config import parse_assignments
    from ..gaussians import save_ply
    from ..harness import Frame
    from ..io import LiftSequence
    from ..method.method import SHORTCUTS
    from ..method.pipeline import build_frame_model
    from ..method.presets import build_config

    seq = LiftSequence(args.seq, depth_source=args.depth_source)
    if not 0 <= args.frame < len(seq):
        raise LiftDataError(f"--frame {args.frame} is out of range: the sequence has {len(seq)} frames", seq.root)
    overrides = {path: getattr(args, path) for _flag, (path, _kw) in SHORTCUTS.items()
                 if getattr(args, path, None) is not None}
    cfg = build_config(args.preset, "full", {**overrides, **parse_assignments(args.set)}).resolved()
    if not cfg.gaussians.enabled:
        raise LiftDataError("gaussians.enabled is false: there are no Gaussians to write")
    lf = Frame.from_sequence(seq, args.frame, args.depth_source, with_depth=cfg.points.source == "sensor").lightfield()
    model = build_frame_model(lf, cfg)
    out = save_ply(Path(args.out), model.gaussians)
    info = model.info
    if args.json:
        print(json.dumps({**info, "ply": str(out)}, indent=2, default=str))
        return 0
    sec = info["seconds"]
    print(f"frame {args.frame} of {seq.root}: {info['n_gaussians']} Gaussians from {info['points']['n']} points "
          f"({info['points']['source']}), preset {args.preset} -> {out}")
    train = info.get("train") or {}
    if "heldout_psnr" in train:
        print(f"held-out PSNR {train['heldout_psnr']:.2f} dB over {len(info['heldout_views'])} views "
              f"(initial {train['heldout_psnr_init']:.2f} dB); at native resolution {train['heldout_psnr_native']:.2f} dB")
    print("seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in sec.items()))
    return 0


def register(sub) -> None:
    from ..method.method import SHORTCUTS
    from ..method.presets import PRESETS
    from .cmd_track import add_set_argument

    p = sub.add_parser("splat", help="build one frame's Gaussians exactly as the tracker does; write an INRIA 3DGS PLY")
    p.add_argument("seq", help="LiFT sequence folder")
    p.add_argument("--frame", type=int, default=0, help="frame index (default 0)")
    p.add_argument("--out", required=True, help="output .ply path")
    p.add_argument("--preset", choices=tuple(PRESETS), default="fast", help="fast (CPU default) or paper")
    p.add_argument("--depth-source", default="sensor", choices=("sensor", "gt"),
                   help="which depth maps --depth sensor unprojects: depth/ (default) or depth_gt/")
    for flag, (path, kw) in SHORTCUTS.items():
        p.add_argument(flag, dest=path, default=None, **kw)
    add_set_argument(p)
    p.add_argument("--json", action="store_true", help="print the frame's report as JSON")
    p.set_defaults(func=run)
