"""`lift segment SEQ --frame K --backend ... --out FILE.npz`: object masks in every subview of one frame."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import LiftDataError


def _load_frame(path: str, frame: int):
    from ..io import LiftSequence, open_any

    obj = open_any(path)
    if isinstance(obj, LiftSequence):
        if not -len(obj) <= frame < len(obj):
            raise LiftDataError(f"--frame {frame} is out of range: the sequence has {len(obj)} frames", path)
        lf = obj[frame]
        if obj.prompt:
            lf.meta.setdefault("prompt", obj.prompt)
        return lf
    if frame not in (0, -1):
        raise LiftDataError(f"--frame {frame}: a single light field has only frame 0", path)
    return obj


def run(args) -> int:
    from ..config import parse_assignments
    from ..method.pipeline import FrameContext, segment_frame
    from ..method.presets import build_config
    from ..segment import iou_per_view, summarise

    out = Path(args.out)
    if out.suffix != ".npz":
        raise LiftDataError("--out must end in .npz", out)
    if args.model_dir is not None and args.backend != "foundation":
        raise LiftDataError("--model-dir is only used by --backend foundation")
    overrides = {"segment.backend": args.backend}
    prompt = (",".join(str(v) for v in args.box) if args.box is not None
              else ",".join(str(v) for v in args.point) if args.point is not None else args.prompt)
    if prompt is not None:
        overrides["segment.prompt"] = prompt
    node = "foundation" if args.backend == "foundation" else "lf_grabcut"
    if args.disparity_source is not None:
        overrides[f"segment.{node}.disparity_source"] = args.disparity_source
    if args.backend == "foundation":
        overrides.update({"segment.foundation.model_dir": args.model_dir, "segment.foundation.device": args.device})
    cfg = build_config(args.preset, "full", {**overrides, **parse_assignments(args.set)}).resolved()
    lf = _load_frame(args.seq, args.frame)
    gt_masks = lf.masks
    masks, seg = segment_frame(FrameContext(lf, cfg))
    arrays = {"masks": masks}
    info = {k: v for k, v in seg.items() if k in ("backend", "seed", "centre_box", "disparity_source",
                                                         "empty_views", "full_views", "time_s", "text",
                                                         "detector_score", "median_disparity")}
    lines = [f"backend     {seg['backend']} (seed: {seg.get('seed')}, "
             f"disparity: {seg.get('disparity_source', '-')})",
             f"masks       {masks.shape[0]} x {masks.shape[1]} views of {masks.shape[3]} x "
             f"{masks.shape[2]} px, object covers {100 * masks.mean():.2f} % of the pixels"]
    if gt_masks is not None:
        iou = iou_per_view(masks, gt_masks)
        arrays["iou"] = iou
        s = summarise(iou)
        info["iou_mean"], info["iou_min"] = s["mean"], s["min"]
        lines.append(f"IoU vs GT   mean {s['mean']:.4f}  min {s['min']:.4f} (view {s['argmin']})")
    if seg.get("empty_views"):
        lines.append(f"warning     empty masks in {len(seg['empty_views'])} views: {seg['empty_views'][:8]}")
    if seg.get("full_views"):
        lines.append(f"warning     full masks in {len(seg['full_views'])} views: {seg['full_views'][:8]}")
    arrays["info_json"] = np.array(json.dumps(info, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    lines.append(f"wrote       {out}")
    print("\n".join(lines))
    return 0


def register(sub) -> None:
    from ..method.presets import PRESETS
    from .cmd_track import add_set_argument

    p = sub.add_parser("segment", help="object masks in every subview of one frame (gt, lf-grabcut, foundation)")
    p.add_argument("seq", help="LiFT sequence folder (or an HCI scene / NAME_RR_CC.png folder)")
    p.add_argument("--frame", type=int, default=0, help="frame index (default 0)")
    p.add_argument("--backend", choices=["gt", "lf-grabcut", "foundation"], default="lf-grabcut")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--prompt", metavar="TEXT", help="object name for the foundation backend "
                   "(default: the sequence's gdino_prompt.txt)")
    g.add_argument("--box", type=float, nargs=4, metavar=("X0", "Y0", "X1", "Y1"),
                   help="box in the centre view, pixels")
    g.add_argument("--point", type=float, nargs=2, metavar=("X", "Y"), help="point on the object in the centre view")
    p.add_argument("--model-dir", metavar="DIR", help="folder with grounding-dino/ and sam2/ (foundation)")
    p.add_argument("--disparity-source", choices=["auto", "estimate", "depth", "match"], default=None,
                   help="centre-view disparity: auto (estimate if available, else the dataset's depth), "
                        "estimate (lift_nb.disparity), depth, match (foundation only)")
    p.add_argument("--device", default="auto", help="foundation: auto, cpu or cuda")
    p.add_argument("--out", required=True, metavar="FILE.npz", help="output: masks (S, T, H, W) bool (+ iou)")
    p.add_argument("--preset", choices=tuple(PRESETS), default="fast", help="the method's preset (its segment node)")
    add_set_argument(p)
    p.set_defaults(func=run)
