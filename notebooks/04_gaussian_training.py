# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 · Online Gaussian training
#
# **Goal.** Refine the SH-initialised Gaussians of one frame (notebook 03) against the subviews, so
# that they render the object from directions they were not trained on.
#
# Each step renders a random subset of the training views (black background) and takes one AdamW
# step on
#
# $$ \mathcal{L} = \tfrac12\,\frac{1}{3|M|}\sum_{p \in M} \lVert \hat I(p) - I(p) \rVert_1
#    \;+\; \tfrac12\Big(1 - \frac{2\sum_p \alpha(p) M(p)}{\sum_p \alpha(p) + \sum_p M(p)}\Big), $$
#
# a masked L1 over the object pixels plus a soft Dice between the rendered alpha and the subview
# mask (the authors' 0.5/0.5 weights). After **every** step the quaternions are normalised and the
# scales clamped to $[10^{-3} d, 10^{-2} d]$ ($d$ = the object's bounding-box diagonal), acting on
# the tensors the optimiser holds at that moment, so the clamp keeps working after pruning.
# Geometry trains first; the SH degrees are unfrozen one by one every 50 steps, DC first.
#
# Quality is measured on **held-out subviews** (8 views spread over the grid, used neither by the SH
# fit nor by training): PSNR over the object mask.

# %% tags=["parameters"]
smoke = True  # procedural light field, few steps (CI)
seed = 0  # random seed (view sampling)
device = "cpu"  # "cpu", "cuda" or "auto"
out_dir = "runs/notebooks/04_gaussian_training"  # figures go here (git-ignored; `lift reports` writes reports/04_gaussian_training/)
path = ""  # LiFT sequence with masks, or empty for the procedural light field
frame = 0  # frame of a LiFT sequence
depth_source = "gt"  # sequence only: depth maps read, gt (exact depth_gt) or sensor (the simulated sensor)
preset = "fast"  # "fast" (CPU) or "paper" (1000 steps, all views, full resolution)
steps = 200  # training steps (smoke mode uses 30)

# %%
import numpy as np

import lift_nb
import lift_nb.notebook as nb
from lift_nb.fitting import analysis, plots, train_gaussians
from lift_nb.gaussians import load_ply, save_ply
from lift_nb.method import FrameContext, build_config, frame_gaussians, frame_points, segment_frame
from lift_nb.synthetic.procedural import procedural_lightfield
from lift_nb.view3d import View3D

out = nb.setup(out_dir, seed=seed)
lf = procedural_lightfield() if (smoke or not path) else lift_nb.load_lightfield(path, frame=frame, depth_source=depth_source)
# The preset's tree (what `lift track --preset` runs) with 8 held-out views for the evaluation (the
# tracker trains on all views, n_heldout 0) and the points from the exact depth when there is one.
overrides = {"seed": seed, "points.source": "sensor" if lf.depth is not None else "lightfield",
             "gaussians.train.steps": 30 if smoke else steps, "gaussians.train.n_heldout": 8,
             "gaussians.train.device": device}
if smoke:
    overrides.update({"gaussians.train.views_per_step": 8, "gaussians.train.eval_every": 10})
config = build_config(preset, overrides=overrides)
cfg = config.resolved().gaussians
print(f"{lf.S}x{lf.T} views of {lf.W}x{lf.H} px; preset {preset}: {cfg.train.steps} steps, "
      f"{cfg.train.views_per_step or 'all'} views per step, max side {cfg.train.max_side}, "
      f"at most {cfg.init.max_gaussians} Gaussians")

# %% [markdown]
# ## Step 1 · initial Gaussians (notebook 03), without the held-out views
# The frame through the pipeline up to the SH initialisation: `frame_gaussians` with no training
# steps (the `no-online-training` ablation) leaves the held-out views out of the fit.

# %%
ctx = FrameContext(lf, config.with_overrides({"gaussians.train.steps": 0}).resolved())
segment_frame(ctx)  # "gt": the dataset's masks
cloud, _ = frame_points(ctx)
fit0, info0 = frame_gaussians(ctx, cloud)
gaussians0, held_views = fit0.trained, np.array(info0["heldout_views"])  # trained = initial: no steps
print(f"{len(gaussians0)} Gaussians; held-out views {held_views.tolist()}")

# %% [markdown]
# ## Step 2 · training
# The training half of `frame_gaussians` with the preset's `gaussians.train`, plus a callback that
# renders one held-out view at a few steps, so we can watch it converge.

# %%
snap_steps = sorted({1, cfg.train.steps // 3, 2 * cfg.train.steps // 3, cfg.train.steps} - {0})
recorder = analysis.SnapshotRecorder.for_lightfield(ctx.lf, held_views[0], snap_steps)
recorder.record(0, gaussians0)
result = train_gaussians(ctx.lf, gaussians0, cfg.train, callback=recorder)
print(f"held-out PSNR {result.heldout_psnr_init:.2f} dB -> {result.heldout_psnr:.2f} dB "
      f"in {result.seconds:.1f} s ({len(result.gaussians)} Gaussians, {result.n_pruned} pruned)")

# %%
frames = recorder.frames
truth = recorder.views.images[0].numpy()
fig = plots.image_row_figure([frames[s][0] for s in sorted(frames)] + [truth],
                             [f"step {s}" for s in sorted(frames)] + [f"held-out view {held_views[0]}"],
                             mask=recorder.views.masks[0].numpy())
nb.savefig(fig, "heldout_renders", caption="A held-out subview rendered during training, and the view itself")

# %%
fig = plots.training_curves_figure(result.history, title=f"preset {preset}")
nb.savefig(fig, "training_curves", caption="Training loss and masked PSNR on the training and held-out views")

# %% [markdown]
# ## Step 3 · export
# The INRIA 3DGS PLY layout (opacity logits, log-scales, wxyz quaternions, channel-major `f_rest`) opens
# in standard splat viewers; reading it back gives the same Gaussians.

# %%
ply = save_ply(out / "frame.ply", result.gaussians)
back = load_ply(ply)
print(ply.name, f"{ply.stat().st_size / 1e3:.0f} kB,", len(back), "Gaussians, SH degree", back.sh_degree,
      "| max |means diff|", float((back.means - result.gaussians.means).abs().max()))

# %% [markdown]
# ## Step 4 · a 3D look
# The Gaussian means coloured by their DC colour, in the centre camera's frame. In Lab: drag to
# orbit, scroll to zoom, hover for a Gaussian's position; headless, a still of the same view.

# %%
view = View3D("the frame's Gaussians").add_gaussians("Gaussians", result.gaussians)
nb.show3d(view, "gaussians_3d", caption="Gaussian means coloured by their DC colour")

# %% [markdown]
# ## Step 5 · the reference model against the object's mesh
# The paper's reference-model figure: the frame's Gaussians rendered from cameras swung about the
# object (0° is the rig's centre view) next to the ground-truth mesh ray-cast into the same cameras.
# The rig spans 4 cm, so from ±40° we look at surfaces it saw only at grazing angles or not at all:
# the coverage (share of mesh pixels under the splats' alpha > 0.5) says how much of the object one
# frame's model holds.

# %%
from lift_nb.io import LiftSequence
from lift_nb.io.mesh import read_mesh, read_mesh_vertex_colors
from lift_nb.synthetic.procedural import ProceduralScene, default_pose

if smoke or not path:
    (V, F), colors, obj_pose = ProceduralScene().box_mesh(), None, default_pose()
else:
    seq = LiftSequence(path, depth_source=depth_source)
    (V, F), colors, obj_pose = read_mesh(seq.mesh_path), read_mesh_vertex_colors(seq.mesh_path), seq.obj_to_cam[frame]
views = analysis.reference_model_renders(result.gaussians, V, F, obj_pose, lf.K, lf.W, lf.H, vertex_colors=colors)
print("coverage per angle:", dict(zip(views["angles_deg"].tolist(), np.round(views["coverage"], 3).tolist())))
fig = plots.reference_model_figure(views)
nb.savefig(fig, "reference_model", caption="Frame-0 Gaussians (top) and the object mesh (bottom) from cameras "
           "orbiting the object by -40 to +40 degrees, with the share of the mesh the splats cover")

# %% [markdown]
# ## What to try
# * `preset = "paper"` on a GPU (`device = "cuda"`, gsplat backend): 1000 steps on every training view.
# * `steps = 800` on the CPU: `benchmarks/training.py` compares the preset's step count with 4× as many.
# * `"gaussians.train.mask_loss": "bce"` in the overrides, or `"gaussians.train.lr_schedule": "cosine"`.
# * `"gaussians.train.n_heldout": 0` to train on all 81 views, as the tracker does.
# * `path = "data/synthetic/jug_glossy_tilt"`: how much of the handle does one frame's model hold at ±40°?
