"""Segmentation benchmark of the weight-free `lf-grabcut` backend → reports/bench_segment.md.

Part 1, the suite (320×240, 9×9 views, 15 frames, ground-truth masks; `lift generate-suite`): on every
sequence found under --data, the dense plane-sweep disparity the pipeline computes
(`FrameContext.dense_disparity`, the same map `segment_frame` hands the backend), then three ways
of seeding a frame:

* loop: the automatic prompt on frame 0, then every frame seeded by the previous frame's own masks
  (the honest loop without a tracker; the tracker hands rendered silhouettes instead);
* gt prior: frame 0 as above, every later frame seeded by the previous frame's ground-truth masks
  (a perfect previous segmentation);
* auto: the automatic prompt on every frame (no prior at all).

IoU against the ground-truth masks over all 81 views and all frames (mean; minimum over views and
frames; lowest per-frame mean), segmentation CPU seconds per frame (`time.process_time`, disparity
not included: the pipeline computes it once for segmentation and points) and the plausibility
flags (`quality.plausibility`) the loop raises.

Part 2, the procedural light field (96×72, 9×9, exact masks): IoU per refinement mode, disparity
source and prompt, with times, as before.

    .venv/bin/python benchmarks/bench_segment.py [--data /work/benchcmp/data] [--only a,b]
        [--disparity-cache DIR [--reuse-results]] [--skip-procedural] [--frames N]

About 15–25 CPU minutes for the eight suite sequences on 2 cores (the disparity is most of it; with
--disparity-cache a second run reuses it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from lift_nb.errors import LiftDataError
from lift_nb.segment import (
    LFGrabCutConfig,
    cross_view_consistency,
    harmonise_disparity,
    iou_per_view,
    propagate_mask,
    resolve_disparity,
    segment_lightfield,
)
from lift_nb.segment.quality import AREA_RATIO_MAX, CONSISTENCY_MIN, PRIOR_IOU_MIN, plausibility
from lift_nb.synthetic.procedural import procedural_lightfield

ROOT = Path(__file__).resolve().parents[1]
PROMPTS = {"auto": None, "box": (25, 15, 70, 55), "point": (48, 36)}
SUITE8 = ("box_diffuse_slide", "box_shiny_slide", "jug_glossy_tilt", "jug_glossy_zmotion", "teabox_diffuse_tilt",
          "teabox_diffuse_rotate", "car_diffuse_throw", "car_shiny_throw")
SEEDINGS = ("loop", "gt prior", "auto")


# --- part 1: the suite ----------------------------------------------------------------------------
def suite_disparity(seq, i: int, cache: Path | None, name: str):
    """(DisparityResult of frame i as `segment_frame` gets it, CPU seconds of computing it)."""
    from lift_nb.disparity.result import DisparityResult

    if cache is not None:
        f = cache / name / f"{i:02d}.npz"
        if f.exists():
            z = np.load(f)
            return DisparityResult(z["d"], z["c"], {"disparity_range": tuple(z["range"])}), float(z["t"])
    from lift_nb.method.config import LiftConfig
    from lift_nb.method.pipeline import FrameContext

    t = time.process_time()
    dd = FrameContext(seq[i], LiftConfig().resolved()).dense_disparity()
    sec = time.process_time() - t
    if cache is not None:
        (cache / name).mkdir(parents=True, exist_ok=True)
        np.savez(cache / name / f"{i:02d}.npz", d=np.asarray(dd.disparity, np.float32),
                 c=np.asarray(dd.confidence, np.float32), range=np.asarray(dd.info["disparity_range"]), t=sec)
    return dd, sec


def run_sequence(root: Path, name: str, cache: Path | None, log, frames: int | None = None) -> dict:
    from lift_nb.io import LiftSequence

    seq = LiftSequence(root / name)
    cfg = LFGrabCutConfig()
    out = {s: {"iou_mean": [], "iou_min": [], "cpu": [], "fail": [], "flags": []} for s in SEEDINGS}
    out["disparity_cpu"] = []
    prev = {s: None for s in SEEDINGS}
    for i in range(len(seq) if frames is None else min(frames, len(seq))):
        lf = seq[i]
        gt = lf.masks
        dd, sec = suite_disparity(seq, i, cache, name)
        d = resolve_disparity(lf, dd)[0]
        out["disparity_cpu"].append(sec)
        for s in SEEDINGS:
            p = None
            if i > 0 and s == "loop":
                p = prev[s]
            elif i > 0 and s == "gt prior":
                p = seq.read_masks(i - 1)
            t = time.process_time()
            try:
                res = segment_lightfield(lf, "lf-grabcut", config=cfg, previous=p, disparity=dd)
            except LiftDataError as exc:
                out[s]["fail"].append((i, str(exc)))
                out[s]["iou_mean"].append(0.0)
                out[s]["iou_min"].append(0.0)
                prev[s] = None
                log(f"{name} {i:2d} {s:8s} failed: {exc}")
                continue
            cpu = time.process_time() - t
            iou = iou_per_view(res.masks, gt)
            out[s]["iou_mean"].append(float(iou.mean()))
            out[s]["iou_min"].append(float(iou.min()))
            out[s]["cpu"].append(cpu)
            if s == "loop" and p is not None:
                q = plausibility(res.masks, p, d)
                out[s]["flags"].append((i, q))
            prev[s] = res.masks
            log(f"{name} {i:2d} {s:8s} mean {iou.mean():.4f} min {iou.min():.4f} cpu {cpu:.2f} s")
    return out


def suite_lines(results: dict, loads: list[float]) -> list[str]:
    lines = ["## Suite sequences (320×240, 9×9 views, 15 frames)", "",
             "`lf-grabcut` with its defaults on the pipeline's dense plane-sweep disparity. IoU against the",
             "ground-truth masks over all 81 views of every frame: mean; min over views and frames; the lowest",
             "per-frame mean. CPU: `time.process_time` of one `segment_lightfield` call per frame (the",
             "disparity, computed once per frame for segmentation and points, is listed apart). Seeding: *loop*",
             "= automatic prompt on frame 0, then the previous frame's own masks; *gt prior* = the previous",
             "frame's ground-truth masks from frame 1 on; *auto* = the automatic prompt on every frame.", "",
             ("| sequence | seeding | mean IoU | min IoU | lowest frame mean | failed frames | CPU s / frame | "
              "disparity CPU s / frame |"),
             "|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for s in SEEDINGS:
            m = np.array(r[s]["iou_mean"])
            mn = np.array(r[s]["iou_min"])
            cpu = np.array(r[s]["cpu"]) if r[s]["cpu"] else np.array([np.nan])
            lines.append(f"| {name} | {s} | {m.mean():.4f} | {mn.min():.4f} | {m.min():.4f} | {len(r[s]['fail'])} | "
                         f"{cpu.mean():.2f} (max {cpu.max():.2f}) | {np.mean(r['disparity_cpu']):.2f} |")
    lines += ["", (f"Load average (1 min) while it ran: {min(loads):.1f}–{max(loads):.1f} on "
                   f"{os.cpu_count()} cores (times are noisy; CPU seconds, not wall)."), ""]
    fails = [(n, s, f) for n, r in results.items() for s in SEEDINGS for f in r[s]["fail"]]
    if fails:
        lines += ["Failures:", ""] + [f"* {n}, {s}, frame {i}: {msg}" for n, s, (i, msg) in fails] + [""]
    lines += ["Plausibility flags of the loop (`lift_nb.segment.quality.plausibility`, new masks against the",
              (f"previous frame's: area ratio outside [1/{AREA_RATIO_MAX:g}, {AREA_RATIO_MAX:g}], centre IoU with "
               f"the prior below {PRIOR_IOU_MIN:g}, cross-view"), f"consistency below {CONSISTENCY_MIN:g}; frames 1–14):", "",
              "| sequence | area ratio min–max | prior IoU min | consistency mean min | flagged frames |",
              "|---|---|---|---|---|"]
    for name, r in results.items():
        fl = r["loop"]["flags"]
        if not fl:
            lines.append(f"| {name} | - | - | - | - |")
            continue
        ar = [q["area_ratio"] for _, q in fl]
        pi = [q["prior_iou"] for _, q in fl]
        cm = [q["consistency_mean"] for _, q in fl]
        flagged = [f"{i} ({', '.join(q['flags'])})" for i, q in fl if q["flags"]]
        lines.append(f"| {name} | {min(ar):.3f}–{max(ar):.3f} | {min(pi):.3f} | {min(cm):.3f} | "
                     f"{'; '.join(flagged) or 'none'} |")
    return lines + [""]


# --- part 2: the procedural light field -----------------------------------------------------------
def estimated_disparity(lf):
    try:
        from lift_nb.disparity import dense_disparity
    except ImportError:
        try:
            from lift_nb.disparity.plane_sweep import dense_disparity
        except ImportError:
            return None
    return np.asarray(dense_disparity(lf).disparity, dtype=np.float64)


def procedural_lines() -> list[str]:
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

    lines = ["## Procedural light field (96×72, 9×9 views)", "",
             "Exact masks. IoU against the exact masks over all 81 views (mean / min), centre-view IoU, cross-view",
             "consistency (each view's mask pulled back into the centre with the exact disparity; mean IoU) and",
             "wall time of one `segment_lightfield` call.", ""]
    oracle = propagate_mask(gt[sc], harmonise_disparity(exact, gt[sc]), (lf.S, lf.T))
    i = iou_per_view(oracle, gt)
    lines += [f"Oracle (exact centre mask, exact disparity, propagation only): mean {i.mean():.4f}, min {i.min():.4f}.",
              "This is the ceiling of any propagation: the rest is anti-aliased edges and box sides that the",
              "centre view does not see.", ""]
    if est is not None:
        err = np.abs(est - exact)
        lines += [(f"`dense_disparity` took {t_est:.2f} s; its absolute error against the exact disparity: median "
                   f"{np.median(err):.3f}, mean {err.mean():.3f} px/step."), ""]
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
    return lines


def _plain(o):
    """JSON for numpy scalars and arrays in the saved results."""
    return o.tolist() if hasattr(o, "tolist") else str(o)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="/work/benchcmp/data", help="folder holding the suite's sequences")
    ap.add_argument("--only", default=None, help="comma-separated sequence names (default: the eight of the suite)")
    ap.add_argument("--disparity-cache", default=None, help="folder to keep / reuse the dense disparities in")
    ap.add_argument("--skip-procedural", action="store_true")
    ap.add_argument("--frames", type=int, default=None, help="only the first N frames of each sequence (smoke runs)")
    ap.add_argument("--reuse-results", action="store_true",
                    help="take a sequence's numbers from --disparity-cache/NAME/results.json when there (written by an "
                         "earlier full run with the same cache; delete them after changing the backend)")
    ap.add_argument("--out", default=str(ROOT / "reports" / "bench_segment.md"))
    args = ap.parse_args(argv)
    data = Path(args.data)
    cache = Path(args.disparity_cache) if args.disparity_cache else None
    names = args.only.split(",") if args.only else list(SUITE8)
    present = [n for n in names if (data / n / "metadata.json").exists()]
    missing = [n for n in names if n not in present]
    loads = [os.getloadavg()[0]]

    def log(msg):
        loads.append(os.getloadavg()[0])
        print(msg, flush=True)

    results = {}
    for n in present:
        saved = cache / n / "results.json" if cache is not None else None
        if args.reuse_results and saved is not None and saved.exists():
            results[n] = json.loads(saved.read_text())
            log(f"{n}: results reused from {saved}")
            continue
        results[n] = run_sequence(data, n, cache, log, args.frames)
        if saved is not None and args.frames is None:
            saved.write_text(json.dumps(results[n], default=_plain))
        loads.append(os.getloadavg()[0])
    lines = ["# Segmentation benchmark (lf-grabcut)", "",
             "Reproduce: `.venv/bin/python benchmarks/bench_segment.py` (see its docstring). Design notes and",
             "the reasons behind the defaults: `lift_nb/segment/design.md`.", ""]
    if results:
        lines += suite_lines(results, loads)
    if missing:
        lines += [f"Not run (no sequence under {data}): {', '.join(missing)}.", ""]
    if not args.skip_procedural:
        lines += procedural_lines()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
