"""`lift info PATH`: summarise any supported input."""

from __future__ import annotations

import json

import numpy as np


def describe(path) -> dict:
    """A JSON-friendly summary of a LiFT sequence, HCI scene or grid folder."""
    from ..io import LiftSequence, open_any

    obj = open_any(path)
    if isinstance(obj, LiftSequence):
        W, H = obj.image_size()
        gt = []
        if obj.obj_to_cam is not None:
            gt.append("object poses")
        if obj.has_masks:
            gt.append("masks")
        if obj.depth_path(0, "sensor").is_file():
            gt.append("sensor depth")
        if obj.depth_path(0, "gt").is_file():
            gt.append("exact depth")
        if obj.mesh_path is not None:
            gt.append("mesh")
        return {"format": "lift", "path": str(obj.root), "views": [obj.S, obj.T], "size": [W, H],
                "frames": len(obj), "K": obj.K.tolist(), "baseline_m": obj.baseline, "prompt": obj.prompt,
                "y_spacing_m": obj.spacing[0], "centre_view": [obj.S // 2, obj.T // 2], "ground_truth": gt}
    lf = obj
    gt = []
    if "gt_disparity" in lf.meta:
        gt.append("disparity")
    if lf.depth is not None:
        gt.append("depth")
    return {"format": lf.meta.get("format"), "path": lf.meta.get("path"), "views": [lf.S, lf.T],
            "size": [lf.W, lf.H], "frames": 1,
            "K": None if not np.isfinite(lf.K).all() else lf.K.tolist(),
            "baseline_m": lf.baseline if np.isfinite(lf.baseline) else None, "ground_truth": gt}


def format_info(info: dict) -> str:
    K = info["K"]
    lines = [
        f"format      {info['format']}",
        f"path        {info['path']}",
        f"views       {info['views'][0]} x {info['views'][1]}"
        + (f" (centre view {tuple(info['centre_view'])})" if info.get("centre_view") else ""),
        f"size        {info['size'][0]} x {info['size'][1]} px",
        f"frames      {info['frames']}",
        "K           unknown (uncalibrated)" if K is None else
        f"K           fx {K[0][0]:.2f}  fy {K[1][1]:.2f}  cx {K[0][2]:.2f}  cy {K[1][2]:.2f}",
        "baseline    unknown" if info["baseline_m"] is None else f"baseline    {info['baseline_m'] * 1000:.3f} mm"
        + (f" (columns), {info['y_spacing_m'] * 1000:.3f} mm (rows)"
           if info.get("y_spacing_m") and abs(info["y_spacing_m"] - info["baseline_m"]) > 1e-9 else ""),
        f"ground truth {', '.join(info['ground_truth']) or 'none'}",
    ]
    if info.get("prompt"):
        lines.append(f"prompt      {info['prompt']!r}")
    return "\n".join(lines)


def check(path, log=None) -> dict:
    """Decode and validate everything of an input: for a LiFT sequence every view, mask and depth map
    of every frame and the mesh (poses and headers are checked on open); an HCI scene or grid folder
    is decoded whole when it is opened. Returns {"problems": [(path, problem)], "decoded": {what: n}}."""
    from ..io import LiftSequence, open_any

    obj = open_any(path)
    if isinstance(obj, LiftSequence):
        return obj.check(log)
    return {"problems": [], "decoded": {"views": obj.S * obj.T}}


def run(args) -> int:
    import sys

    info = describe(args.path)
    print(json.dumps(info, indent=2) if args.json else format_info(info))
    if not args.check:
        return 0
    res = check(args.path, log=lambda s: print(s, file=sys.stderr, flush=True))
    decoded = ", ".join(f"{n} {what}" for what, n in res["decoded"].items())
    for where, problem in res["problems"]:
        print(f"lift info: error: {where}: {problem}", file=sys.stderr)
    if res["problems"]:
        print(f"check: {len(res['problems'])} problem(s); valid: {decoded}")
        return 2
    print(f"check: everything decoded and valid ({decoded})")
    if res.get("hidden_frames"):
        print(f"note: the object is out of sight (masks empty) in frames {res['hidden_frames']}: "
              "trackers mark them lost")
    return 0


def register(sub) -> None:
    p = sub.add_parser("info", help="summarise a LiFT sequence, HCI scene or NAME_RR_CC.png folder")
    p.add_argument("path")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--check", action="store_true",
                   help="decode and validate everything (every view, mask, depth map, pose and the mesh); exit 2 "
                        "with one line per problem")
    p.set_defaults(func=run)
