"""What the training speed-ups buy (per-frame Gaussians, the frame-to-frame tracker). Writes
reports/training_variants.md.

This was benchmarks/frame_cost.py until the tracker learnt to track against the object model;
benchmarks/frame_cost.py now measures the tracker stage by stage with lift_nb.timing. Its trackers
here are the frame-to-frame route, so they are built with ``tracking.mode = "frame"``.

Part 1, profile: the tracker (`LiftTracker(build_config("fast", overrides={"tracking.mode": "frame"}))`) over the first frames of suite
sequences (320×240, 9×9 views), with counters patched in from here (nothing in lift_nb is modified):
process CPU seconds per stage (exclusive: a nested stage's time is not also its parent's), and every
rasterizer call (`lift_nb.render.render`, wherever it was imported) with its views, pixels and
Gaussians, its forward CPU time and, through the cpu backend's autograd Functions, its backward CPU.

Part 2, training speed-ups on frame pairs (t, t+1): frame t's model is built from scratch; frame
t+1's Gaussians are then made by each variant (from scratch, with early stopping, shorter, or warm
started from frame t's trained Gaussians moved by a motion, then a short update). Each variant is
scored by its training loss on every training view, its masked PSNR on 8 held-out views (excluded
from the SH fit and training of both frames), and the motion the tracker's coarse + refinement
stages then find between frame t and it, against the ground truth.

Part 3, tracking: the first frames tracked by `LiftTracker` with and without
`gaussians.warm_start.enabled` (frames ≥ 2 warm started), ADD AUC and CPU s per frame.

Part 4, chain: warm starts chained over a whole sequence (each frame from the previous frame's
warm-started Gaussians), with exact and perturbed motions, against training every frame from scratch.

    .venv/bin/python benchmarks/training_variants.py                 # all parts, ~1.5 h on 2 loaded cores
    .venv/bin/python benchmarks/training_variants.py --parts profile --frames 3
    .venv/bin/python benchmarks/training_variants.py --report-only a.json,b.json   # the report from saved runs
    .venv/bin/python benchmarks/training_variants.py --quick         # a smoke run of the script itself

CPU seconds are process time (all threads): on the shared 2-core machines wall time depends on the
load, CPU time much less; every comparison is made inside one run, and the load average is recorded.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import lift_nb.fitting.sh_init as sh_init_mod
import lift_nb.fitting.train as train_mod
import lift_nb.render as render_pkg
from lift_nb.fitting.train import training_loss
from lift_nb.fitting.views import prepare_views, split_views
from lift_nb.fitting.warm_start import WarmStartConfig, warm_start_gaussians, warm_train_config
from lift_nb.geometry import rotation_angle_deg
from lift_nb.io.lift_sequence import LiftSequence
from lift_nb.method import (
    build_config,
    pipeline,
)
from lift_nb.method.tracker import LiftTracker
from lift_nb.metrics import evaluate
from lift_nb.render import raster_cpu

DATA = Path("/work/benchcmp/data")
SEQUENCES = ("box_diffuse_slide", "jug_glossy_tilt")
N_HELDOUT = 8


# ---- counters ----------------------------------------------------------------------------------
class Counters:
    """Exclusive CPU seconds per stage (a stack of open stages) and one record per rasterizer call."""

    def __init__(self):
        self.stack: list[str] = []
        self.mark = time.process_time()
        self.cpu: dict[str, float] = defaultdict(float)
        self.calls: list[dict] = []
        self.backward: dict[str, float] = defaultdict(float)

    @property
    def stage(self) -> str:
        return self.stack[-1] if self.stack else "other"

    def _charge(self):
        now = time.process_time()
        self.cpu[self.stage] += now - self.mark
        self.mark = now

    def enter(self, name):
        self._charge()
        self.stack.append(name)

    def leave(self):
        self._charge()
        self.stack.pop()

    def reset(self):
        self._charge()
        self.cpu.clear()
        self.calls.clear()
        self.backward.clear()


COUNTERS = Counters()
_PATCHES: list[tuple[object, str, object]] = []


def _patch_everywhere(original, replacement):
    """Replace `original` by `replacement` in every loaded lift_nb module that holds it by name."""
    for mod in list(sys.modules.values()):
        if mod is None or not getattr(mod, "__name__", "").startswith("lift_nb"):
            continue
        for name, value in list(vars(mod).items()):
            if value is original:
                _PATCHES.append((mod, name, value))
                setattr(mod, name, replacement)


def _staged(name, fn):
    def wrapper(*args, **kwargs):
        COUNTERS.enter(name)
        try:
            return fn(*args, **kwargs)
        finally:
            COUNTERS.leave()

    wrapper.__wrapped__ = fn
    return wrapper


def install_counters():
    """Patch the stage functions and the rasterizer (idempotent)."""
    if _PATCHES:
        return
    stages = {
        pipeline.segment_frame: "segment",
        pipeline.frame_points: "points",
        sh_init_mod.init_gaussians: "sh_init",
        train_mod.train_gaussians: "train",
        pipeline.motion_views: "motion_views",
        pipeline.coarse_motion: "coarse",
        pipeline.register_point_clouds: "register_icp",
        pipeline.joint_loss: "joint_loss",
        pipeline.refine_motion: "refine",
        warm_start_gaussians: "warm_start",
    }
    for fn, name in stages.items():
        _patch_everywhere(fn, _staged(name, fn))
    # the tracker's newer pieces, where they exist (the tracker is being rewritten: look them up)
    optional = (("lift_nb.register.dense", None, "multiscale_icp", "dense_icp"),
                ("lift_nb.method.objective", "MotionObjective", "rank", "objective"),
                ("lift_nb.method.silhouette", None, "project_silhouette", "silhouette"),
                ("lift_nb.method.keyframes", "ObjectModel", "from_keyframes", "object_model"),
                ("lift_nb.fitting.train", None, "evaluate_views", "heldout_eval"))
    for module, cls_name, attr, name in optional:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        owner = getattr(mod, cls_name, None) if cls_name else mod
        raw_attr = None if owner is None else vars(owner).get(attr)
        if raw_attr is None:
            continue
        if isinstance(raw_attr, staticmethod):
            _PATCHES.append((owner, attr, raw_attr))
            setattr(owner, attr, staticmethod(_staged(name, raw_attr.__func__)))
        elif cls_name:
            _PATCHES.append((owner, attr, raw_attr))
            setattr(owner, attr, _staged(name, raw_attr))
        else:
            _patch_everywhere(raw_attr, _staged(name, raw_attr))
    original_render = render_pkg.render

    def counted_render(gaussians, cam_to_world, K, width, height, *args, **kwargs):
        c0 = time.process_time()
        out = original_render(gaussians, cam_to_world, K, width, height, *args, **kwargs)
        C = int(cam_to_world.shape[0])
        COUNTERS.calls.append({"stage": COUNTERS.stage, "views": C, "pixels": C * width * height,
                               "width": width, "height": height, "gaussians": len(gaussians),
                               "visible": float(out.visible.sum()) / C, "grad": bool(out.rgb.requires_grad),
                               "forward_cpu": time.process_time() - c0})
        return out

    _patch_everywhere(original_render, counted_render)
    for cls in (raster_cpu._CompositeCPU, raster_cpu._ProjectCPU):
        bwd = cls.backward

        def timed_backward(ctx, *grads, _bwd=bwd):
            c0 = time.process_time()
            try:
                return _bwd(ctx, *grads)
            finally:
                COUNTERS.backward[COUNTERS.stage] += time.process_time() - c0

        _PATCHES.append((cls, "backward", cls.__dict__["backward"]))
        cls.backward = staticmethod(timed_backward)


def load(seq: LiftSequence, i: int):
    COUNTERS.enter("load")
    try:
        return seq.load(i, depth=False)
    finally:
        COUNTERS.leave()


def gt_rel(seq: LiftSequence, t: int) -> np.ndarray:
    """Ground-truth motion frame t → t+1 in the centre camera frame."""
    P = seq.obj_to_cam
    return P[t + 1] @ np.linalg.inv(P[t])


def motion_error(rel: np.ndarray, gt: np.ndarray, points: np.ndarray) -> dict:
    """Rotation (deg) and translation (mm) error of a motion, and the mean ADD (mm) it adds on `points`
    (frame-t object points, centre camera frame)."""
    d = rel @ np.linalg.inv(gt)
    moved = points @ rel[:3, :3].T + rel[:3, 3]
    moved_gt = points @ gt[:3, :3].T + gt[:3, 3]
    return {"R_deg": rotation_angle_deg(d[:3, :3]), "t_mm": 1000 * float(np.linalg.norm(d[:3, 3])),
            "add_mm": 1000 * float(np.linalg.norm(moved - moved_gt, axis=1).mean())}


def object_points(seq: LiftSequence, t: int, n: int = 2000) -> np.ndarray:
    pts = seq.mesh_points()
    pts = pts[np.linspace(0, len(pts) - 1, min(n, len(pts))).astype(int)]
    P = seq.obj_to_cam[t]
    return pts @ P[:3, :3].T + P[:3, 3]


# ---- part 1: profile ---------------------------------------------------------------------------
STAGE_ORDER = ("load", "silhouette", "segment", "points", "sh_init", "train", "heldout_eval", "warm_start",
               "motion_views", "coarse", "register_icp", "dense_icp", "objective", "joint_loss", "refine",
               "object_model", "other")


def profile_sequence(name: str, n_frames: int, config=None) -> dict:
    """Run the tracker over the first `n_frames` frames; per frame the exclusive CPU per stage and the
    rasterizer calls."""
    seq = LiftSequence(DATA / name)
    tracker = LiftTracker(config or build_config("fast", overrides={"tracking.mode": "frame"}))
    frames = []
    est = [seq.obj_to_cam[0]]
    for i in range(n_frames):
        COUNTERS.reset()
        c0 = time.process_time()
        lf = load(seq, i)
        if i == 0:
            tracker.init(lf, seq.obj_to_cam[0])
        else:
            pose, _info = tracker.step(lf)
            est.append(pose)
        COUNTERS._charge()
        frames.append({"frame": i, "cpu": time.process_time() - c0, "stages": dict(COUNTERS.cpu),
                       "backward": dict(COUNTERS.backward), "calls": list(COUNTERS.calls)})
    m = evaluate(np.stack(est), seq.obj_to_cam[: len(est)], seq.mesh_points())
    return {"sequence": name, "frames": frames, "ADD_AUC": m["ADD_AUC"], "ADD_mean_mm": 1000 * m["ADD_mean_m"]}


def profile_table(results: list[dict]) -> list[str]:
    """Mean over the tracked frames (frame ≥ 1) of every sequence."""
    tracked = [f for r in results for f in r["frames"] if f["frame"] > 0]
    n = max(1, len(tracked))
    total = sum(f["cpu"] for f in tracked) / n
    lines = [("| stage | CPU s / frame | share | rasterizer calls | views / call | pixels / call | Gaussians / call "
              "| visible / view | forward CPU s | backward CPU s |"), "|---|---|---|---|---|---|---|---|---|---|"]
    stages = [s for s in STAGE_ORDER if any(s in f["stages"] for f in tracked)]
    for s in stages:
        cpu = sum(f["stages"].get(s, 0.0) for f in tracked) / n
        calls = [c for f in tracked for c in f["calls"] if c["stage"] == s]
        bwd = sum(f["backward"].get(s, 0.0) for f in tracked) / n
        if calls:
            w = np.array([c.get("count", 1) for c in calls], dtype=np.float64)
            k = w.sum() / n
            v, px, g, vis = (float(np.average([c[key] for c in calls], weights=w))
                             for key in ("views", "pixels", "gaussians", "visible"))
            fwd = sum(c["forward_cpu"] for c in calls) / n
            sizes = sorted({f"{c['width']}×{c['height']}" for c in calls})
            sz = sizes[0] if len(sizes) == 1 else f"{sizes[0]}…{sizes[-1]}"
            row = f"{k:.1f} | {v:.1f} | {px:,.0f} ({sz}) | {g:,.0f} | {vis:,.0f} | {fwd:.2f} | {bwd:.2f}"
        else:
            row = "0 | | | | | | "
        lines.append(f"| {s} | {cpu:.2f} | {100 * cpu / total:.0f} % | {row} |")
    lines.append(f"| **total** | **{total:.2f}** | 100 % | | | | | | | |")
    return lines


def compact_calls(calls: list[dict]) -> list[dict]:
    """Rasterizer calls grouped by (stage, views, size, Gaussians): "count", the mean "visible" and the
    summed "forward_cpu" of each group (what the report needs, for a small JSON)."""
    groups: dict = {}
    for c in calls:
        if "count" in c:
            return calls
        key = (c["stage"], c["views"], c["width"], c["height"], c["gaussians"])
        grp = groups.setdefault(key, {"stage": c["stage"], "views": c["views"], "width": c["width"],
                                      "height": c["height"], "pixels": c["pixels"], "gaussians": c["gaussians"],
                                      "visible": 0.0, "forward_cpu": 0.0, "count": 0})
        grp["visible"] += c["visible"]
        grp["forward_cpu"] += c["forward_cpu"]
        grp["count"] += 1
    for grp in groups.values():
        grp["visible"] /= grp["count"]
    return list(groups.values())


def compact(raw: dict) -> dict:
    profiles = [raw.get("profile", [])] + [rows for _label, rows in raw.get("profile_runs", [])]
    for prof in profiles:
        for r in prof:
            for f in r["frames"]:
                f["calls"] = compact_calls(f["calls"])
    return raw


# ---- part 2: training variants on frame pairs ------------------------------------------------------
def eval_config(seed: int = 0, **overrides):
    """The fast tree with held-out views for scoring (the tracker itself trains on all 81)."""
    return build_config("fast", overrides={"gaussians.train.n_heldout": N_HELDOUT, "seed": seed,
                                           **overrides}).resolved()


def fixed_view_loss(lf, g, cfg) -> float:
    """Training loss (no sampling) on every training view, rendered like training renders them."""
    train_idx, _ = split_views(lf, cfg.n_heldout)
    views = prepare_views(lf, train_idx, cfg.crop_to_object, cfg.crop_margin, cfg.max_side)
    total = 0.0
    with torch.no_grad():
        for i in range(0, len(views), 16):
            j = min(i + 16, len(views))
            out = render_pkg.render(g, views.cam_to_centre[i:j], views.K, views.width, views.height)
            total += float(training_loss(out.rgb, out.alpha, views.images[i:j], views.masks[i:j], cfg)) * (j - i)
    return total / len(views)


def heldout_psnr(lf, g, cfg) -> float:
    _, held_idx = split_views(lf, cfg.n_heldout)
    views = prepare_views(lf, held_idx, cfg.crop_to_object, cfg.crop_margin, cfg.max_side)
    return train_mod.evaluate_views(g, views, cfg.backend)[0]


def pair_variants(quick: bool) -> list[dict]:
    """The frame-(t+1) Gaussian variants of part 2 (the first is the reference)."""
    v = [{"name": "scratch: SH init + 100 steps (fast)", "kind": "scratch", "seeds": (0, 1) if quick else (0, 1, 2)},
         {"name": "scratch, early stop (W 10, 1 %)", "kind": "scratch",
          "train": {"early_stop_window": 10, "early_stop_rel_tol": 0.01}},
         {"name": "scratch, early stop (W 10, 3 %)", "kind": "scratch",
          "train": {"early_stop_window": 10, "early_stop_rel_tol": 0.03}},
         {"name": "scratch, 50 steps (SH from 25)", "kind": "scratch", "train": {"steps": 50, "sh_unfreeze_every": 25}},
         {"name": "scratch, 4 views / step", "kind": "scratch", "train": {"views_per_step": 4}},
         {"name": "scratch, max_side 64", "kind": "scratch", "train": {"max_side": 64}},
         {"name": "SH init only (0 steps)", "kind": "scratch", "train": {"steps": 0}}]
    grid = {"gt": (0, 20), "prediction": (0, 20) if quick else (0, 10, 20, 40), "identity": (20,)}
    for motion, steps_list in grid.items():
        for steps in steps_list:
            v.append({"name": f"warm ({motion}) + {steps} steps", "kind": "warm", "motion": motion,
                      "warm": {"steps": steps}})
    v.append({"name": "warm (prediction) + 20 steps, no prune / add", "kind": "warm", "motion": "prediction",
              "warm": {"steps": 20, "prune_outside_mask": False, "add_new_points": False}})
    v.append({"name": "warm (prediction) + ≤ 40 steps, early stop (W 5, 1 %)", "kind": "warm",
              "motion": "prediction", "warm": {"steps": 40},
              "train": {"early_stop_window": 5, "early_stop_rel_tol": 0.01}})
    return v


def _cpu_of(stage_names, fn):
    """(result, exclusive CPU seconds of `fn` minus the time spent in the given counter stages)."""
    COUNTERS._charge()
    before = {k: COUNTERS.cpu.get(k, 0.0) for k in stage_names}
    c0 = time.process_time()
    out = fn()
    COUNTERS._charge()
    excluded = sum(COUNTERS.cpu.get(k, 0.0) - before[k] for k in stage_names)
    return out, time.process_time() - c0 - excluded


def run_pair(seq, t: int, quick: bool, log, variants=()) -> list[dict]:
    """Every variant of frame t+1's Gaussians against frame t's model (from scratch)."""
    cfg = eval_config()
    ungated = eval_config(**{"objective.gate_refinement": False}) if hasattr(cfg, "objective") else cfg
    tcfg = cfg.gaussians.train
    points_t = object_points(seq, t)
    gt = gt_rel(seq, t)
    prediction = gt_rel(seq, t - 1) if t >= 1 else np.eye(4)  # what constant velocity predicts (GT stand-in)
    prev = pipeline.build_frame_model(load(seq, t), cfg, previous_masks=None)
    ctx = pipeline.FrameContext(load(seq, t + 1), cfg)
    pipeline.segment_frame(ctx)
    cloud, _ = pipeline.frame_points(ctx)
    lf = ctx.lf
    train_views, held = split_views(lf, tcfg.n_heldout)

    def sh_init():
        return sh_init_mod.init_gaussians(lf, lf.masks[lf.centre_index], cloud, cfg.gaussians.init, views=train_views)

    init, init_cpu = _cpu_of((), sh_init)
    rows = []
    for i, var in enumerate(pair_variants(quick)):
        if i > 0 and variants and not any(v in var["name"] for v in variants):  # the reference always runs
            continue
        for seed in var.get("seeds", (0,)):
            train_cfg = replace(tcfg, seed=seed, **var.get("train", {}))
            wcfg = None
            if var["kind"] == "warm":
                wcfg = replace(WarmStartConfig(enabled=True), **var.get("warm", {}))
                train_cfg = warm_train_config(train_cfg, wcfg)
            motion = {"gt": gt, "prediction": prediction, "identity": np.eye(4)}.get(var.get("motion"))

            def fit(var=var, train_cfg=train_cfg, wcfg=wcfg, motion=motion):
                g0 = init.gaussians if wcfg is None else warm_start_gaussians(
                    prev.gaussians, motion, lf, lf.masks[lf.centre_index], cloud, wcfg, cfg.gaussians.init)
                if train_cfg.steps == 0:
                    return g0, 0
                res = train_mod.train_gaussians(lf, g0, train_cfg)
                return res.gaussians, res.steps_run

            (g, steps), cpu = _cpu_of(("heldout_eval",), fit)
            curr = pipeline.FrameModel(lf, cloud, g, {}, initial=init.gaussians)
            views = pipeline.motion_views(prev, curr, cfg)
            rel, reg = pipeline.coarse_motion(prev, curr, prediction, cfg, views)
            rel_tracker, _ = pipeline.refine_motion(prev, curr, rel, cfg, views)
            rel_refined, _ = pipeline.refine_motion(prev, curr, rel, ungated, views) if ungated is not cfg \
                else (rel_tracker, None)
            row = {"sequence": seq.root.name, "t": t, "variant": var["name"], "seed": seed, "cpu": cpu,
                   "cpu_with_init": cpu + (0.0 if wcfg is not None else init_cpu), "steps": steps, "n": len(g),
                   "loss": fixed_view_loss(lf, g, tcfg), "heldout_psnr": heldout_psnr(lf, g, tcfg),
                   "chosen": reg["chosen"],
                   **{f"coarse_{k}": v for k, v in motion_error(rel, gt, points_t).items()},
                   **{f"tracker_{k}": v for k, v in motion_error(rel_tracker, gt, points_t).items()},
                   **{f"refined_{k}": v for k, v in motion_error(rel_refined, gt, points_t).items()}}
            rows.append(row)
            log(json.dumps(row))
    del held
    return rows


def pair_table(rows: list[dict]) -> list[str]:
    """Means over the pairs, a verdict against the reference's seed spread, and the per-pair numbers."""
    names = list(dict.fromkeys(r["variant"] for r in rows))

    def mean(rs, k):
        return float(np.mean([r[k] for r in rs]))

    ref = [r for r in rows if r["variant"] == names[0]]
    keys = sorted({(r["sequence"], r["t"]) for r in ref})
    n_seeds = len({r["seed"] for r in ref})
    sp = {k: float(np.mean([np.ptp([r[k] for r in ref if (r["sequence"], r["t"]) == key]) for key in keys]))
          for k in ("loss", "heldout_psnr", "tracker_add_mm", "refined_add_mm", "cpu")}
    ref_psnr, ref_add, ref_cpu = mean(ref, "heldout_psnr"), mean(ref, "refined_add_mm"), mean(ref, "cpu_with_init")
    lines = [("| variant | CPU s (fit) | CPU s (+ SH init) | steps | Gaussians | loss, all train views | held-out PSNR (dB) "
              "| tracker ADD (mm) | refinement alone: ADD (mm) | ΔR (°) | Δt (mm) | verdict |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        rs = [r for r in rows if r["variant"] == name]
        if name == names[0]:
            verdict = "reference"
        else:
            kept = mean(rs, "heldout_psnr") >= ref_psnr - sp["heldout_psnr"] and \
                mean(rs, "refined_add_mm") <= ref_add + sp["refined_add_mm"]
            verdict = (f"{'kept' if kept else 'lost'}, {mean(rs, 'cpu_with_init') - ref_cpu:+.2f} CPU s, "
                       f"{mean(rs, 'heldout_psnr') - ref_psnr:+.2f} dB")
        lines.append(f"| {name} | {mean(rs, 'cpu'):.2f} | {mean(rs, 'cpu_with_init'):.2f} | {mean(rs, 'steps'):.0f} | "
                     f"{mean(rs, 'n'):.0f} | {mean(rs, 'loss'):.4f} | {mean(rs, 'heldout_psnr'):.2f} | "
                     f"{mean(rs, 'tracker_add_mm'):.2f} | {mean(rs, 'refined_add_mm'):.2f} | "
                     f"{mean(rs, 'refined_R_deg'):.3f} | {mean(rs, 'refined_t_mm'):.2f} | {verdict} |")
    unchanged = all(abs(r["tracker_add_mm"] - r["coarse_add_mm"]) < 1e-9 for r in rows)
    lines += ["", (f"Seed spread of the reference (mean over the pairs of max − min over {n_seeds} training seeds): "
                   f"loss {sp['loss']:.4f}, held-out PSNR {sp['heldout_psnr']:.2f} dB, tracker ADD "
                   f"{sp['tracker_add_mm']:.2f} mm, refinement-alone ADD {sp['refined_add_mm']:.2f} mm, CPU "
                   f"{sp['cpu']:.2f} s. Verdict \"kept\": held-out PSNR no more than one spread below the "
                   "reference and refinement-alone ADD no more than one spread above it. \"tracker ADD\" is the "
                   "motion the tracker's stages return (coarse ranking, then the gated refinement); "
                   "\"refinement alone\" is the same refinement with `objective.gate_refinement` off, the "
                   "stage that depends most on the Gaussians."),
              "", ("In every run above the gated refinement returned the coarse motion unchanged: the tracker's "
                   "pose did not depend on frame t+1's Gaussians." if unchanged else
                   "The gated refinement changed the coarse motion in some runs.")]
    lines += ["", "Per pair, held-out PSNR (dB) / refinement-alone ADD (mm):", "",
              "| variant | " + " | ".join(f"{s} {t}→{t + 1}" for s, t in keys) + " |",
              "|---|" + "---|" * len(keys)]
    for name in names:
        cells = []
        for key in keys:
            rs = [r for r in rows if r["variant"] == name and (r["sequence"], r["t"]) == key]
            cells.append(f"{mean(rs, 'heldout_psnr'):.2f} / {mean(rs, 'refined_add_mm'):.2f}" if rs else "")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


# ---- part 3: tracking with warm start --------------------------------------------------------------
def track(name: str, n_frames: int, warm: WarmStartConfig | None) -> dict:
    seq = LiftSequence(DATA / name)
    cfg = build_config("fast", overrides={"tracking.mode": "frame"})
    if warm is not None:  # the tracker's own wiring: frames >= 2 warm started (not after a lost frame)
        cfg = replace(cfg, gaussians=replace(cfg.gaussians, warm_start=replace(warm, enabled=True)))
    tracker = LiftTracker(cfg)
    tracker.init(load(seq, 0), seq.obj_to_cam[0])
    est, cpu = [seq.obj_to_cam[0].copy()], []
    for i in range(1, n_frames):
        c0 = time.process_time()
        pose, _ = tracker.step(load(seq, i))
        est.append(pose)
        cpu.append(time.process_time() - c0)
    m = evaluate(np.stack(est), seq.obj_to_cam[: len(est)], seq.mesh_points())
    return {"sequence": name, "mode": "scratch" if warm is None else f"warm ({warm.steps} steps)",
            "ADD_AUC": m["ADD_AUC"], "ADD_mean_mm": 1000 * m["ADD_mean_m"], "cpu_per_frame": float(np.mean(cpu)),
            "cpu_frames": cpu, "add_per_frame_mm": [1000 * a for a in m["per_frame"]["ADD_m"]]}


# ---- part 4: chained warm starts ---------------------------------------------------------------------
def _perturbed(T: np.ndarray, deg: float, mm: float, rng) -> np.ndarray:
    """T composed with a rotation of `deg` degrees about a random axis and a shift of `mm` millimetres
    in a random direction (a stand-in for the tracker's own motion error)."""
    from lift_nb.geometry import rotvec_to_matrix

    axis = rng.normal(size=3)
    E = np.eye(4)
    E[:3, :3] = rotvec_to_matrix(axis / np.linalg.norm(axis) * np.radians(deg))
    shift = rng.normal(size=3)
    E[:3, 3] = shift / np.linalg.norm(shift) * mm / 1000
    return E @ T


CHAIN_MODES = {  # label: (prediction error: degrees, millimetres per frame; short-update steps)
    "exact": (0.0, 0.0, 20),
    "noisy": (0.5, 2.0, 20),
    "noisy-40": (0.5, 2.0, 40),
    "small": (0.2, 0.5, 20),
}


def chain(name: str, n_frames: int, log, modes=("exact", "noisy")) -> list[dict]:
    """Frames 1 … n−1 of a sequence: from scratch every frame, and warm started frame after frame from
    frame 1's scratch model (prediction: the previous frame pair's true motion, exact or with a random
    error of CHAIN_MODES' size per frame; every mode draws the same errors). Held-out PSNR and loss on
    every frame: does the warm-started model degrade as the starts chain?"""
    seq = LiftSequence(DATA / name)
    cfg = eval_config()
    tcfg = cfg.gaussians.train
    rngs = {m: np.random.default_rng(0) for m in modes}
    rows = []
    prev = dict.fromkeys(modes)
    for t in range(1, n_frames):
        ctx = pipeline.FrameContext(load(seq, t), cfg)
        pipeline.segment_frame(ctx)
        cloud, _ = pipeline.frame_points(ctx)
        lf = ctx.lf
        train_views, _ = split_views(lf, tcfg.n_heldout)

        def scratch(lf=lf, cloud=cloud, train_views=train_views):
            init = sh_init_mod.init_gaussians(lf, lf.masks[lf.centre_index], cloud, cfg.gaussians.init,
                                              views=train_views)
            return train_mod.train_gaussians(lf, init.gaussians, tcfg).gaussians

        g_scratch, cpu_scratch = _cpu_of(("heldout_eval",), scratch)
        row = {"sequence": name, "t": t, "scratch_psnr": heldout_psnr(lf, g_scratch, tcfg),
               "scratch_loss": fixed_view_loss(lf, g_scratch, tcfg), "scratch_cpu": cpu_scratch}
        for mode in modes:
            deg, mm, steps = CHAIN_MODES[mode]
            if prev[mode] is None:
                g, cpu = g_scratch, cpu_scratch
            else:
                motion = gt_rel(seq, t - 2)  # constant velocity: the motion into frame t − 1, from the truth
                if deg or mm:
                    motion = _perturbed(motion, deg, mm, rngs[mode])
                wcfg = WarmStartConfig(enabled=True, steps=steps)

                def warm(motion=motion, g_prev=prev[mode], lf=lf, cloud=cloud, wcfg=wcfg):
                    g0 = warm_start_gaussians(g_prev, motion, lf, lf.masks[lf.centre_index], cloud, wcfg,
                                              cfg.gaussians.init)
                    return train_mod.train_gaussians(lf, g0, warm_train_config(tcfg, wcfg)).gaussians

                g, cpu = _cpu_of(("heldout_eval",), warm)
            prev[mode] = g
            row.update({f"{mode}_psnr": heldout_psnr(lf, g, tcfg), f"{mode}_loss": fixed_view_loss(lf, g, tcfg),
                        f"{mode}_cpu": cpu, f"{mode}_n": len(g)})
        rows.append(row)
        log(json.dumps(row))
    return rows


def chain_table(rows: list[dict]) -> list[str]:
    modes = [m for m in CHAIN_MODES if any(f"{m}_psnr" in r for r in rows)]

    def label(m):
        deg, mm, steps = CHAIN_MODES[m]
        return f"warm, {steps} steps, " + ("exact prediction" if not (deg or mm) else f"{deg}° + {mm} mm error")

    lines = ["| sequence | frame | scratch: PSNR / loss / CPU s | "
             + " | ".join(f"{label(m)}: PSNR / loss / CPU s / N" for m in modes) + " |",
             "|---|---|---|" + "---|" * len(modes)]
    for r in rows:
        cells = [f"{r[f'{m}_psnr']:.2f} / {r[f'{m}_loss']:.4f} / {r[f'{m}_cpu']:.2f} / {r[f'{m}_n']}"
                 if f"{m}_psnr" in r else "" for m in modes]
        lines.append(f"| {r['sequence']} | {r['t']} | {r['scratch_psnr']:.2f} / {r['scratch_loss']:.4f} / "
                     f"{r['scratch_cpu']:.2f} | " + " | ".join(cells) + " |")
    later = [r for r in rows if r["t"] > 1]
    if later:
        lines += ["", "Warm-started frames (2 …) against scratch, mean over them:", ""]
        lines += [("| mode | held-out PSNR − scratch (dB) | on each sequence's last frame | worst frame | loss − scratch "
                   "| CPU s per frame |"), "|---|---|---|---|---|---|",
                  f"| scratch | 0 | 0 | 0 | 0 | {np.mean([r['scratch_cpu'] for r in later]):.2f} |"]
        for m in modes:
            rs = [r for r in later if f"{m}_psnr" in r]
            lasts = [r for r in rs if r["t"] == max(x["t"] for x in rs if x["sequence"] == r["sequence"])]
            lines.append(f"| {label(m)} | {np.mean([r[f'{m}_psnr'] - r['scratch_psnr'] for r in rs]):+.2f} | "
                         f"{np.mean([r[f'{m}_psnr'] - r['scratch_psnr'] for r in lasts]):+.2f} | "
                         f"{min(r[f'{m}_psnr'] - r['scratch_psnr'] for r in rs):+.2f} | "
                         f"{np.mean([r[f'{m}_loss'] - r['scratch_loss'] for r in rs]):+.4f} | "
                         f"{np.mean([r[f'{m}_cpu'] for r in rs]):.2f} |")
    return lines


# ---- main --------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", default="profile,pairs,track,chain",
                    help="comma-separated: profile, pairs, track, chain")
    ap.add_argument("--sequences", default=",".join(SEQUENCES))
    ap.add_argument("--frames", type=int, default=4, help="frames profiled per sequence (frame 0 + tracked ones)")
    ap.add_argument("--pairs", default="1,3", help="frame t of each (t, t+1) pair of part 2")
    ap.add_argument("--track-frames", type=int, default=8, help="frames tracked per sequence in part 3")
    ap.add_argument("--chain-frames", type=int, default=15, help="frames of each sequence in part 4")
    ap.add_argument("--chain-modes", default=",".join(CHAIN_MODES), help=f"part 4's modes, of {', '.join(CHAIN_MODES)}")
    ap.add_argument("--variants", default="", help="part 2: only the variants whose names contain one of these "
                    "';'-separated strings (the reference always runs)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 2 frames, 1 pair, fewer variants")
    ap.add_argument("--out", default=str(ROOT / "reports" / "training_variants.md"))
    ap.add_argument("--json", default=None, help="also dump the raw numbers here (default: next to --out; "
                    "with --report-only: the merged numbers, only when given)")
    ap.add_argument("--report-only", default=None, metavar="JSON",
                    help="rewrite --out from the raw numbers of earlier runs (comma-separated), measuring nothing")
    args = ap.parse_args(argv)
    if args.report_only:
        raw = {}
        runs = []
        for i, path in enumerate(args.report_only.split(",")):  # every run's parts get their own tables
            part = json.loads(Path(path).read_text())
            if "runs" in part:  # an already merged file
                runs += part.pop("runs")
            else:
                label = part.get("label") or f"run {len(runs) + 1}"
                runs.append({"label": label, **{k: part[k] for k in ("load_before", "load_after", "wall_s", "parts",
                                                                      "started") if k in part}})
                for key in SECTIONS:
                    if key in part:
                        part[f"{key}_runs"] = [[label, part.pop(key)]]
            for key in SECTIONS:
                raw.setdefault(f"{key}_runs", []).extend(part.pop(f"{key}_runs", []))
            raw.update(part)
        raw["runs"] = runs
        args.quick = raw.get("quick", False)
        if args.json:
            Path(args.json).write_text(json.dumps(compact(raw), indent=1, default=float))
        write_report(raw, Path(args.out), args)
        return 0
    parts = set(args.parts.split(","))
    names = args.sequences.split(",")
    if args.quick:
        args.frames, args.pairs, args.track_frames, args.chain_frames, names = 2, "1", 3, 3, names[:1]
    pairs = [int(x) for x in args.pairs.split(",") if x]
    load0 = os.getloadavg()
    started = time.strftime("%Y-%m-%d %H:%M")
    raster_cpu.warmup()
    install_counters()
    log_path = Path(args.json or Path(args.out).with_suffix(".json"))

    def log(msg):
        print(msg, flush=True)

    raw: dict = {"quick": args.quick, "load_before": load0, "threads": {"torch": torch.get_num_threads(),
                                                   "render": raster_cpu.num_threads()}}
    t_start = time.perf_counter()
    if "profile" in parts:
        raw["profile"] = [profile_sequence(n, args.frames) for n in names]
        for r in raw["profile"]:
            log(f"profile {r['sequence']}: " + ", ".join(f"{f['cpu']:.1f}" for f in r["frames"]))
    if "pairs" in parts:
        chosen = tuple(v for v in args.variants.split(";") if v)
        raw["pairs"] = [row for n in names for t in pairs
                        for row in run_pair(LiftSequence(DATA / n), t, args.quick, log, chosen)]
    if "track" in parts:
        raw["track"] = []
        for n in names:
            for warm in (None, WarmStartConfig(enabled=True)):
                raw["track"].append(track(n, args.track_frames, warm))
                log(json.dumps(raw["track"][-1]))
    if "chain" in parts:
        modes = tuple(args.chain_modes.split(","))
        raw["chain"] = [row for n in names for row in chain(n, args.chain_frames, log, modes)]
    raw["parts"] = sorted(parts)
    raw["started"] = started
    raw["load_after"] = os.getloadavg()
    raw["wall_s"] = time.perf_counter() - t_start
    log_path.write_text(json.dumps(compact(raw), indent=1, default=float))
    write_report(raw, Path(args.out), args)
    return 0


SECTIONS = ("profile", "pairs", "track", "chain")


def _section_runs(raw: dict, key: str) -> list[tuple[str, object]]:
    """[(run label, that run's numbers)] of one part: merged files hold "<key>_runs", a fresh run "<key>"."""
    if f"{key}_runs" in raw:
        return [(label, rows) for label, rows in raw[f"{key}_runs"]]
    return [("", raw[key])] if key in raw else []


def write_report(raw: dict, out: Path, args) -> None:
    runs = raw.get("runs") or [raw]
    when = "; ".join(f"{r.get('label', 'this run')} ({', '.join(r.get('parts', ['all']))}{', ' + r['started'] if r.get('started') else ''}): "
                     f"load average {r['load_before'][0]:.1f} before, {r['load_after'][0]:.1f} after, "
                     f"{r['wall_s'] / 60:.0f} min wall" for r in runs)
    lines = ["# Cost of a tracked frame", "",
             (f"`benchmarks/training_variants.py` ({'--quick' if args.quick else 'full run'}), {time.strftime('%Y-%m-%d')}, "
              f"on 2 shared cores ({when}); torch threads {raw['threads']['torch']}, render threads "
              f"{raw['threads']['render']}. CPU s = process time, all threads."), "",
             ("What paid, what did not and why, read from these tables: lift_nb/fitting/design.md, sections "
              "\"Early stopping\" and \"Warm start\"."), ""]
    if raw.get("note"):
        lines += [raw["note"], ""]
    for label, prof in _section_runs(raw, "profile"):
        lines += [f"## Where a frame's time goes (`fast`, 320×240, 9×9 views){' — ' + label if label else ''}", "",
                  "Mean over the tracked frames (1 …) of " + ", ".join(
                      f"{r['sequence']} ({len(r['frames']) - 1} frames, ADD AUC {r['ADD_AUC']:.3f})"
                      for r in prof) + ". Exclusive CPU per stage; forward/backward CPU are the "
                  "rasterizer's share of the stage.", ""]
        lines += profile_table(prof) + [""]
        for r in prof:
            lines.append(f"* {r['sequence']}: CPU s per frame " + ", ".join(f"{f['cpu']:.1f}" for f in r["frames"])
                         + " (frame 0 includes numba compile / cache loads)")
        lines.append("")
    for label, pair_rows in _section_runs(raw, "pairs"):
        lines += [f"## Training variants on frame pairs{' — ' + label if label else ''}", "",
                  "Mean over the pairs (t, t+1) = " + ", ".join(sorted({f"{r['sequence']} {r['t']}→{r['t'] + 1}"
                                                                     for r in pair_rows})) + ".", ""]
        lines += pair_table(pair_rows) + [""]
    for label, track_rows in _section_runs(raw, "track"):
        raw["track"] = track_rows
        lines += [f"## Tracking with warm start{' — ' + label if label else ''}", "",
                  ("`LiftTracker(build_config(\"fast\"))` against the same tracker with frames ≥ 2 warm started "
                  "(`gaussians.warm_start.enabled`: previous Gaussians moved by the tracker's prediction, "
                  "pruned / completed, short update; frame 1 from scratch, there is no velocity yet)."), "",
                  "| sequence | mode | frames | ADD AUC | mean ADD (mm) | CPU s / tracked frame | ADD per frame (mm) |",
                  "|---|---|---|---|---|---|---|"]
        for r in raw["track"]:
            lines.append(f"| {r['sequence']} | {r['mode']} | {len(r['add_per_frame_mm'])} | {r['ADD_AUC']:.4f} | "
                         f"{r['ADD_mean_mm']:.2f} | {r['cpu_per_frame']:.2f} | "
                         + ", ".join(f"{a:.1f}" for a in r["add_per_frame_mm"]) + " |")
        base = {r["sequence"]: r for r in raw["track"] if r["mode"] == "scratch"}
        warm = [r for r in raw["track"] if r["mode"] != "scratch" and r["sequence"] in base]
        if warm:
            d_auc = np.mean([r["ADD_AUC"] - base[r["sequence"]]["ADD_AUC"] for r in warm])
            d_cpu = np.mean([r["cpu_per_frame"] - base[r["sequence"]]["cpu_per_frame"] for r in warm])
            d_cpu2 = np.mean([np.mean(r["cpu_frames"][1:]) - np.mean(base[r["sequence"]]["cpu_frames"][1:]) for r in warm])
            lines += ["", (f"Warm start against scratch, mean over the sequences: ADD AUC {d_auc:+.4f}, CPU s per tracked "
                          f"frame {d_cpu:+.2f} (frames ≥ 2, the warm-started ones: {d_cpu2:+.2f}).")]
        lines.append("")
    for label, chain_rows in _section_runs(raw, "chain"):
        lines += [f"## Warm starts chained over a sequence{' — ' + label if label else ''}", "",
                  ("Frame 1 from scratch, then every frame warm started from the previous frame's warm-started "
                   "Gaussians, against training every frame from scratch (in the same run); 8 held-out views per "
                   "frame. The motion is the constant-velocity prediction made from the true motions, exact or "
                   "with a random error per frame (jug_glossy_tilt reverses its tilt at 7 → 8: a 6° / 39 mm miss "
                   "of the prediction there)."), ""]
        lines += chain_table(chain_rows) + [""]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
