"""Segmentation variants side by side on the procedural light field (96×72, 9×9, exact masks).

For each disparity (exact f·b/Z; `lift_nb.disparity.dense_disparity` when installed; the exact map
blurred 5×5 plus noise as a stand-in for a poor estimate), each prompt and each per-view refinement,
mean / min IoU against the exact masks over all 81 views, the centre view's IoU, cross-view
consistency and time. Also: the oracle (exact centre mask propagated), and plain-RGB GrabCut.
Writes reports/bench_segment.md. Runs in about a minute on 2 cores.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

from lift_nb.errors import LiftDataError
from lift_nb.synthetic.procedural import procedural_lightfield
from lift_nb.segment import (LFGrabCutConfig, cross_view_consistency, harmonise_disparity, iou_per_view,
                             propagate_mask, segment_lightfield)

ROOT = Path(__file__).resolve().parents[1]
PROMPTS = {"auto": None, "box": (25, 15, 70, 55), "point": (48, 36)}


def estimated_disparity(lf):
    try:
        from lift_nb.disparity import dense_disparity
    except ImportError:
        try:
            from lift_nb.disparity.plane_sweep import dense_disparity
        except ImportError:
            return None
    return np.asarray(dense_disparity(lf).disparity, dtype=np.float64)


def main() -> int:
    lf = procedural_lightfield()
    exact = lf.depth_to_disparity(lf.depth)
    rng = np.random.default_rng(0)
    disparities = {"exact": exact}
    t = time.perf_counter()
    est = estimated_disparity(lf)
    t_est = time.perf_counter() - t
    if est is not None:
        disparities["dense_disparity"] = est
    disparities["exact, blurred 5x5 + noise 0.03"] = cv2.blur(exact, (5, 5)) + rng.normal(0, 0.03, exact.shape)
    gt = lf.masks
    sc = lf.centre_index

    lines = ["# Segmentation benchmark (lf-grabcut)", "",
             "Procedural light field: 96×72 px, 9×9 views, exact masks. IoU against the exact masks over all 81",
             "views (mean / min), centre-view IoU, cross-view consistency (each view's mask pulled back into the",
             "centre with the exact disparity; mean IoU) and wall time of one `segment_lightfield` call on 2 cores.",
             ""]
    oracle = propagate_mask(gt[sc], harmonise_disparity(exact, gt[sc]), (lf.S, lf.T))
    i = iou_per_view(oracle, gt)
    lines += [f"Oracle (exact centre mask, exact disparity, propagation only): mean {i.mean():.4f}, min {i.min():.4f}.",
              "This is the ceiling of any propagation: the rest is anti-aliased edges and box sides that the",
              "centre view does not see.", ""]
    if est is not None:
        err = np.abs(est - exact)
        lines += [f"`dense_disparity` took {t_est:.2f} s; its absolute error against the exact disparity: median "
                  f"{np.median(err):.3f}, mean {err.mean():.3f} px/step.", ""]
    lines += ["| disparity | prompt | refine | mean IoU | min IoU | centre IoU | consistency | time s | time / none |",
              "|---|---|---|---|---|---|---|---|---|"]
    for dname, d in disparities.items():
        for pname, prompt in PROMPTS.items():
            base_time = None
            for refine in ("none", "frozen", "grabcut"):
                cfg = LFGrabCutConfig(refine=refine)
                t = time.perf_counter()
                try:
                    res = segment_lightfield(lf, "lf-grabcut", prompt=prompt, config=cfg, disparity=d)
                except LiftDataError as exc:
                    lines.append(f"| {dname} | {pname} | {refine} | failed: {exc} | | | | | |")
                    continue
                dt = time.perf_counter() - t
                base_time = dt if refine == "none" else base_time
                i = iou_per_view(res.masks, gt)
                c = cross_view_consistency(res.masks, exact)
                ratio = f"{dt / base_time:.1f}×" if base_time else "-"
                lines.append(f"| {dname} | {pname} | {refine} | {i.mean():.4f} | {i.min():.4f} | {i[sc]:.4f} | "
                             f"{c.mean:.4f} | {dt:.2f} | {ratio} |")
    lines += ["", "GrabCut features: colour only (RGB) against the default (two colour axes + disparity), box prompt,",
              "exact disparity, refine='frozen':", "",
              "| features | mean IoU | min IoU | centre IoU |", "|---|---|---|---|"]
    for name, feat in (("colour + disparity", True), ("RGB only", False)):
        try:
            res = segment_lightfield(lf, "lf-grabcut", prompt=PROMPTS["box"],
                                     config=LFGrabCutConfig(disparity_feature=feat), disparity=exact)
            i = iou_per_view(res.masks, gt)
            lines.append(f"| {name} | {i.mean():.4f} | {i.min():.4f} | {i[sc]:.4f} |")
        except LiftDataError as exc:
            lines.append(f"| {name} | failed: {exc} | | |")
    c = cross_view_consistency(gt, exact)
    lines += ["", f"Consistency of the exact masks themselves: mean {c.mean:.4f}, min {c.min:.4f}.", ""]
    out = ROOT / "reports" / "bench_segment.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
