# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Segmentation in every subview
#
# **Goal.** Get a mask of the tracked object in all `S × T` subviews of every frame (paper §3.1), with
# no object model and — by default — no network weights.
#
# The light field does most of the work. Segment the object once, in the centre view; every other
# view then follows from the geometry. A centre pixel `(x, y)` of disparity `d` (pixels per view step,
# docs/conventions.md) appears in view `(s, t)` at
#
# $$ (x',\,y') = \big(x - (t - t_c)\,d,\;\; y - (s - s_c)\,d\big). $$
#
# Forward-warping the centre mask pixel by pixel along this rule gives a mask in every view. Where two
# centre pixels land on the same target the **nearer one wins** (larger `d`), so an occluder in front
# of the object hides it correctly; small cracks left by rounding are closed, and a short graph cut
# in a band around each warped edge fixes what the disparity got wrong.
#
# Steps: (1) disparity, (2) a prompt — or none: the nearest compact disparity layer, (3) GrabCut in
# the centre view, (4) propagation + per-view refinement, (5) quality, (6) a sequence, each frame
# seeded by the one before — through `lift_nb.method.segment_frame`, the first stage of the
# per-frame pipeline that `lift track`, `lift segment` and the other notebooks run.

# %% tags=["parameters"]
smoke = True  # tiny procedural light field (CI, well under a minute)
seed = 0  # random seed
device = "cpu"  # foundation backend only: "cpu", "cuda" or "auto"
out_dir = "runs/notebooks/01_segmentation"  # figures go here (git-ignored; `lift reports` writes reports/01_segmentation/)
path = ""  # LiFT sequence (or HCI scene); empty: data/synthetic/* if present, else procedural
frame = 0  # frame to segment
box = None  # [x0, y0, x1, y1] in the centre view, or None for the automatic prompt
disparity_source = "auto"  # "auto" (lift_nb.disparity if installed, else the dataset's depth), "estimate", "depth"
refine = "frozen"  # per-view refinement: "none", "frozen" or "grabcut"
n_frames = 3  # frames of the sequence run (smoke: 2)
model_dir = ""  # folder with grounding-dino/ and sam2/ for the foundation backend (optional)
text_prompt = ""  # object name for the foundation backend (default: the sequence's gdino_prompt.txt)
interactive = None  # None: on in JupyterLab, off under CI/papermill

# %%
from pathlib import Path

import lift_nb
import lift_nb.io
import lift_nb.notebook as nb
from lift_nb import segment
from lift_nb.method import FrameContext, build_config, segment_frame
from lift_nb.segment import plots
from lift_nb.synthetic.procedural import ProceduralScene, procedural_lightfield, write_procedural_sequence

out = nb.setup(out_dir, interactive=interactive, seed=seed)
# The method's settings for this stage (node `segment` of the config tree, `lift config --show`).
config = build_config("fast", overrides={"seed": seed, "segment.backend": "lf-grabcut",
                                         "segment.lf_grabcut.refine": refine,
                                         "segment.lf_grabcut.disparity_source": disparity_source})

# %% [markdown]
# ## Data
# Smoke mode uses the procedural light field (a textured box in front of a textured wall, 96×72 px,
# 9×9 views) whose masks are exact, so every number below is checked against ground truth. Otherwise a
# LiFT sequence: `path`, the first `data/synthetic/*` sequence, or a procedural sequence written here.

# %%
seq = None
if smoke:
    lf = procedural_lightfield()
else:
    if not path:
        synthetic = sorted(p for p in Path("data/synthetic").glob("*") if (p / "metadata.json").is_file())
        scratch = out / "_tmp" / "procedural_seq"
        path = str(synthetic[0]) if synthetic else str(write_procedural_sequence(scratch, n_frames))
    seq = lift_nb.io.open_any(path)
    lf = seq[frame] if isinstance(seq, lift_nb.io.LiftSequence) else seq
print(f"{lf.S}x{lf.T} views of {lf.W}x{lf.H} px; ground-truth masks: {lf.masks is not None}")

# %% [markdown]
# ## 1 · Disparity
# The pipeline keeps one frame's shared products in a `FrameContext`: its centre-view plane-sweep
# disparity (`ctx.dense_disparity()`) is computed once, segmented on here and reused as the dense
# prior of the point cloud (notebook 02). With `disparity_source = "depth"` the dataset's depth is
# used instead (`d = f·b / Z`). Bright is near.

# %%
ctx = FrameContext(lf, config.resolved())
estimate = ctx.dense_disparity() if disparity_source in ("auto", "estimate") else None
disparity, source = segment.resolve_disparity(lf, estimate, source=disparity_source)
print("disparity from:", "the frame's plane sweep (FrameContext.dense_disparity)" if estimate is not None else source)

# %% [markdown]
# ## 2 · Prompt: the nearest compact disparity layer
# Without a box, the object is the largest compact region among the nearest disparities that keeps away
# from the image border (a table or floor in front of the object touches the border and is skipped).

# %%
region, layer = segment.nearest_compact_layer(disparity)
print({k: round(v, 3) if isinstance(v, float) else v for k, v in layer.items()})

# %% [markdown]
# ## 3–4 · GrabCut in the centre view, propagation, refinement — one call
# GrabCut sees two colour axes plus disparity (colour alone cannot separate this box from its wall).
# The result holds `(S, T, H, W)` masks and an `info` dict (seed, box, timings).

# %%
res = segment.segment_lightfield(lf, "lf-grabcut", prompt=box if box is not None else config.segment.prompt,
                                 config=ctx.config.segment.lf_grabcut, disparity=disparity)
print("seed:", res.info["seed"], " centre box:", [round(v, 1) for v in res.info["centre_box"]],
      f" time: {res.info['time_s']:.2f} s")
nb.savefig(plots.layer_figure(lf, disparity, region, res.info["centre_box"]), "prompt", caption="Automatic prompt: disparity layers, the chosen region and the centre-view box")

# %% [markdown]
# The propagation on its own: the centre mask forward-warped into the top-left view. Red pixels are
# those no centre pixel reaches — background uncovered beside the near object (it moved further than
# the wall behind it).

# %%
labels = segment.forward_warp_labels(res.centre_mask, disparity, segment.grid_offsets(lf.S, lf.T))
nb.savefig(plots.propagation_figure(lf, res.centre_mask, labels, (0, 0), res.masks), "propagation", caption="The centre mask propagated to a corner subview along the disparity")

# %%
nb.savefig(plots.mask_grid(lf, res.masks, lf.masks, title="lf-grabcut masks"), "masks", caption="lf-grabcut masks in every subview against the ground truth")

# %% [markdown]
# ## 5 · Quality
# **IoU per subview** against the ground truth, and **cross-view consistency**: each view's mask is
# pulled back into the centre view with the disparity and compared with the centre mask on the pixels
# visible in both (needs no ground truth, so it also works on real captures).

# %%
if lf.masks is not None:
    iou = segment.iou_per_view(res.masks, lf.masks)
    print("IoU:", {k: v for k, v in segment.summarise(iou).items()})
    nb.savefig(plots.score_heatmap(iou, "IoU vs ground truth"), "iou", caption="Per-subview IoU of the lf-grabcut masks against the ground truth")
consistency = segment.cross_view_consistency(res.masks, disparity)
nb.savefig(plots.score_heatmap(consistency.iou, "cross-view consistency"), "consistency", caption="Cross-view consistency: IoU of each mask with the centre mask warped by disparity")

# %% [markdown]
# ## 6 · A sequence, each frame seeded by the previous one
# This is how the tracker segments: `segment_frame(ctx, previous_masks)` per frame, one
# `FrameContext` each. The first frame uses the tree's `segment.prompt` (None: the automatic
# layer of step 2; a box prompt is this notebook's own, step 3 only); every later frame takes the
# box of the previous centre mask grown by a margin. Frames are loaded one at a time.

# %%
if seq is None:
    scratch = out / "_tmp" / "procedural_seq"
    seq = lift_nb.io.LiftSequence(write_procedural_sequence(scratch, 2 if smoke else n_frames))
frames = range(min(len(seq), 2 if smoke else n_frames))
ious, previous = [], None
for i in frames:
    frame_lf = seq[i]  # its masks/ (if any) are only the reference: lf-grabcut segments the images
    previous, info = segment_frame(FrameContext(frame_lf, config.resolved()), previous)
    gt = frame_lf.masks
    if gt is not None:
        ious.append(segment.iou_per_view(previous, gt))
        print(f"frame {i}: seeded by {'the prompt' if i == frames[0] else 'frame ' + str(i - 1):8s} "
              f"mean IoU {ious[-1].mean():.4f}  min {ious[-1].min():.4f}  ({info['seconds']:.1f} s)")
if ious:
    nb.savefig(plots.sequence_figure(ious), "sequence", caption="Mask IoU over the frames of a sequence, each frame seeded by the last")

# %% [markdown]
# ## The foundation backend (optional)
# With local weights — a folder holding `grounding-dino/` and `sam2/` saved with `save_pretrained` —
# a text prompt gives a Grounding DINO box in the centre view, and SAM2 segments every subview from
# that box moved by the object's median disparity. Nothing is downloaded.

# %%
if model_dir:
    fconfig = config.with_overrides({"segment.backend": "foundation", "segment.prompt": text_prompt or None,
                                     "segment.foundation.model_dir": model_dir, "segment.foundation.device": device})
    fmasks, _ = segment_frame(FrameContext(lf, fconfig.resolved()))
    nb.savefig(plots.mask_grid(lf, fmasks, lf.masks, title="foundation masks"), "foundation_masks", caption="Grounding DINO + SAM2 masks in every subview")
else:
    print("no model_dir: foundation backend skipped")

# %% [markdown]
# ## What to try
# * `box = [25, 15, 70, 55]` (or a box of your own) instead of the automatic prompt.
# * `refine = "none"`: the raw propagation — with exact disparity it is already at the ceiling set by
#   anti-aliased edges; with an estimated disparity the per-view cut earns its time
#   (`reports/bench_segment.md`).
# * Feed a worse disparity (`disparity = cv2.blur(disparity, (7, 7))`) and watch the outer views
#   degrade first: their error grows with `|t − t_c|·δd`.
# * `smoke = False` with `path` set to a LiFT sequence, `n_frames = 10`: does the seeding keep up?
