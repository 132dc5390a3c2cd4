"""`lift disparity PATH --out FILE.npz`: centre-view disparity of an HCI scene, grid folder or LiFT frame.

The .npz holds `disparity` and `confidence` (H, W) float32 in the convention of docs/conventions.md
(image-space px per view step; for HCI scenes directly comparable with gt_disp_lowres.pfm), plus
`method` and, for the fused method, `alpha`, `beta`, `inlier_share`, `residual`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

METHODS = ("structure-tensor", "plane-sweep", "fused", "sensor", "depth-anything")


def load_lightfield(path, frame: int = 0, depth_source: str = "sensor"):
    from ..errors import LiftDataError
    from ..io import LiftSequence, open_any

    obj = open_any(path, depth_source=depth_source)
    if isinstance(obj, LiftSequence):
        if not -len(obj) <= frame < len(obj):
            raise LiftDataError(f"--frame {frame} is out of range: the sequence has {len(obj)} frames", path)
        return obj[frame]
    if frame != 0:
        raise LiftDataError(f"--frame {frame} given, but this is a single light field (only frame 0)", path)
    return obj


def compute(lf, method: str, model_path: str | None = None, views: str = "all", prior: str = "plane-sweep",
            disparity_range: tuple[float, float] | None = None, config=None):
    """Run one method with the settings of the config tree's ``points.lightfield`` node (`config`: a
    LiftConfig, default the fast preset); `views`, `disparity_range` and `model_path` override it.
    Returns (DisparityResult, extra arrays for the npz)."""
    from dataclasses import replace

    from ..disparity import (DepthAnythingConfig, dense_prior, fuse_disparity, fusion_region, plane_sweep_disparity,
                             structure_tensor_disparity)
    from ..errors import LiftDataError
    from ..method import LiftConfig

    node = (config or LiftConfig()).points.lightfield
    st_cfg = replace(node.sparse, views=views, disparity_range=disparity_range or node.sparse.disparity_range)
    ps_cfg = replace(node.plane_sweep, disparity_range=disparity_range or node.plane_sweep.disparity_range)
    da_cfg = DepthAnythingConfig(model_path=model_path) if model_path else node.depth_anything
    if method == "structure-tensor":
        return structure_tensor_disparity(lf, st_cfg), {}
    if method == "plane-sweep":
        return plane_sweep_disparity(lf, ps_cfg), {}
    if method == "sensor":
        return dense_prior(lf, "sensor"), {}
    if method == "depth-anything":
        if da_cfg is None:
            raise LiftDataError("--method depth-anything needs --model-path DIR (weights are never downloaded)")
        return dense_prior(lf, "depth-anything", depth_anything=da_cfg), {}
    if method == "fused":
        if prior == "depth-anything" and da_cfg is None:
            raise LiftDataError("--prior depth-anything needs --model-path DIR")
        sparse = structure_tensor_disparity(lf, st_cfg)
        dense = dense_prior(lf, prior, plane_sweep=ps_cfg, depth_anything=da_cfg)
        cfg = node.fusion
        mask = lf.centre_mask()
        region = fusion_region(mask, cfg.band_px) if mask is not None and mask.any() and not mask.all() else None
        fused, fit = fuse_disparity(sparse, dense, region, cfg)
        if not fit.ok:
            raise LiftDataError(f"fusion failed ({fit.describe()})")
        extra = {"alpha": fit.alpha, "beta": fit.beta, "inlier_share": fit.inlier_share, "residual": fit.residual,
                 "fit_region": "object band" if region is not None else "whole image"}
        return fused, extra
    raise LiftDataError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def run(args) -> int:
    from ..disparity import badpix, mse_x100
    from ..errors import LiftDataError

    lf = load_lightfield(args.path, args.frame)
    rng = None
    if args.range is not None:
        lo, hi = args.range
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise LiftDataError(f"--range must be MIN MAX with MIN <= MAX, got {lo} {hi}")
        rng = (lo, hi)
    from ..config import parse_assignments
    from ..method import build_config

    cfg = build_config(args.preset, "full", parse_assignments(args.set))
    result, extra = compute(lf, args.method, args.model_path, args.views, args.prior, rng, cfg)
    out = Path(args.out)
    if out.suffix != ".npz":
        raise LiftDataError("--out must end in .npz", out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, disparity=result.disparity.astype(np.float32),
                        confidence=result.confidence.astype(np.float32), method=np.array(args.method), **extra)
    line = f"{args.method}: {lf.W}x{lf.H} disparity [{np.nanmin(result.disparity):.3f}, " \
           f"{np.nanmax(result.disparity):.3f}] px/view -> {out}"
    if "alpha" in extra:
        line += (f"  (alpha {extra['alpha']:.4f}, beta {extra['beta']:+.4f}, "
                 f"inliers {100 * extra['inlier_share']:.1f} %)")
    gt = lf.meta.get("gt_disparity")
    if gt is not None and not result.info.get("relative", False):
        line += (f"  [vs gt: BadPix(0.07) {100 * badpix(result.disparity, gt):.2f} %, "
                 f"MSEx100 {mse_x100(result.disparity, gt):.3f}]")
    print(line)
    return 0


def register(sub) -> None:
    from .cmd_track import add_set_argument

    p = sub.add_parser("disparity", help="centre-view disparity map (structure tensor, plane sweep, fused, sensor, "
                                         "Depth Anything) of an HCI scene, grid folder or LiFT frame")
    p.add_argument("path", help="HCI scene folder, NAME_RR_CC.png folder, or LiFT sequence folder")
    p.add_argument("--out", required=True, help="output .npz with arrays disparity, confidence (H, W)")
    p.add_argument("--method", choices=METHODS, default="structure-tensor")
    p.add_argument("--frame", type=int, default=0, help="frame of a LiFT sequence (default 0)")
    p.add_argument("--model-path", default=None, help="local Depth Anything folder (save_pretrained) or .onnx file")
    p.add_argument("--prior", choices=("plane-sweep", "sensor", "depth-anything"), default="plane-sweep",
                   help="dense prior for --method fused")
    p.add_argument("--views", choices=("all", "cross"), default="all",
                   help="views for the structure tensor (overrides points.lightfield.sparse.views; all by default "
                        "here, for accuracy on a single scene)")
    p.add_argument("--preset", choices=("fast", "paper"), default="fast",
                   help="the method's preset whose points.lightfield settings are used")
    add_set_argument(p)
    p.add_argument("--range", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="disparity range in px per view step (default: estimated)")
    p.set_defaults(func=run)
