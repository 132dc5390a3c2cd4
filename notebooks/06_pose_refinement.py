# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 06 · Pose refinement by joint rasterisation
#
# **Goal.** Sharpen the coarse frame-to-frame motion of notebook 05 with the images themselves
# (paper §3.3). Registration only saw Gaussian centres; here every subview's pixels vote.
#
# Move the current frame's Gaussians `G_{t+1}` back into frame `t` with `A = rel⁻¹` and render
# them **together** with the previous frame's `G_t`. If the motion is right the two sets coincide
# and their union reproduces the subviews `L_t`; a wrong motion shows as a ghosted double image and as
# coverage outside the object's mask `M_t`. So we minimise, over the subviews `v`,
#
# $$ \mathcal{L}_t(\xi) = \operatorname{mean}_{v,\,\text{px}}
#    \big|\,\mathcal{R}_v\big(G_t \cup A(\xi)\,G_{t+1}\big) - L_{t,v}\,M_{t,v}\big|
#    + w\,\Big(1 - \frac{2\sum \alpha\,M_t}{\sum \alpha + \sum M_t}\Big), \qquad w = 0.5, $$
#
# the L1 colour error plus a soft-Dice coverage term between the rendered opacity `α` and the masks
# (sums over all views and pixels), with ambient colour only (SH degree 0) and a black background,
# and keep the pose of the **minimum-loss step**. `lift_nb.refine.refine_relative_pose` does all of
# it in one call; its module docstring lists where we differ from the reference code.

# %% tags=["parameters"]
smoke = True  # tiny procedural box (CI, well under a minute)
seed = 0  # seeds Gaussian training and the refinement view sampling
device = "cpu"  # Gaussian training of each frame: "cpu", "cuda" or "auto"
out_dir = "runs/notebooks/06_pose_refinement"  # figures go here (git-ignored; `lift reports` writes reports/06_pose_refinement/)
path = ""  # LiFT sequence folder with object poses and depth; empty: the procedural box
frame = 0  # sequence only: refine the motion from frame t to t + 1
depth_source = "gt"  # sequence only: depth maps read, gt (exact depth_gt) or sensor (the simulated sensor)
start = "perturbed"  # perturbed: the true motion plus the error below; coarse: the coarse_motion estimate
perturb_deg = 1.0  # rotation error of the start, degrees about the object centre
perturb_mm = 1.5  # translation error of the start, mm
steps = 60  # refinement steps, smoke uses at most 12
views_per_step = 12  # random subviews per step and frame, smoke uses at most 4
appearance_lr_scale = 0.1  # appearance learning rate as a fraction of the rotation rate
train_steps = 200  # Gaussian training steps per frame, smoke uses at most 20
interactive = None  # None: on in JupyterLab, off under CI/papermill

# %%
import numpy as np
import torch

import lift_nb
import lift_nb.notebook as nb
from lift_nb import metrics
from lift_nb.gaussians import Gaussians, transform
from lift_nb.geometry import invert_rigid, make_pose, rotvec_to_matrix
from lift_nb.method import build_config, build_frame_model, coarse_motion, motion_views, refine_motion
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory
from lift_nb.refine import refine_relative_pose, se3_exp
from lift_nb.refine import plots as refine_plots
from lift_nb.render import render

out = nb.setup(out_dir, interactive=interactive, seed=seed)
if smoke:
    steps, views_per_step = min(steps, 12), min(views_per_step, 4)
# The `fast` tree with this notebook's refinement settings (node `refine`; its torch_threads = 1 keeps
# the small per-step tensors on one torch thread, several times faster on a shared CPU).
config = build_config("fast", overrides={
    "seed": seed, "points.source": "sensor", "gaussians.train.device": device,
    "gaussians.train.steps": min(train_steps, 20) if smoke else train_steps,
    "refine.steps": steps, "refine.views_per_step": views_per_step,
    "refine.appearance_lr_scale": appearance_lr_scale})

# %% [markdown]
# ## Data: two frames, their Gaussians and their subviews
# The procedural box turns by 2.4° and moves by 4.1 mm between the frames (the tracker tests'
# motion). `build_frame_model` gives each frame's Gaussians (sensor depth here, `points.source =
# "sensor"`); `motion_views` gives the supervision views, object crops valid in both frames at
# `refine.max_side`, as `coarse_motion` and `refine_motion` use them.

# %%
if path and not smoke:  # smoke always runs on the procedural box (CI has no data)
    from lift_nb.io import LiftSequence
    from lift_nb.io.mesh import read_mesh_vertices

    seq = LiftSequence(path, depth_source=depth_source)
    if seq.obj_to_cam is None or seq.mesh_path is None:
        raise lift_nb.LiftDataError("this notebook scores against object_poses/ and object.ply", path)
    lfs = [seq[frame], seq[frame + 1]]
    poses, vertices = seq.obj_to_cam[frame: frame + 2], read_mesh_vertices(seq.mesh_path)
else:
    scene = ProceduralScene(size=(80, 60), views=(5, 5)) if smoke else ProceduralScene(size=(128, 96), views=(9, 9))
    poses = procedural_trajectory(2, step_t=(0.004, 0.0, 0.001), step_rotvec=(0.0, 0.04, 0.01))
    lfs = [scene.render(P) for P in poses]
    vertices = scene.box_mesh()[0]
prev, curr = [build_frame_model(lf, config) for lf in lfs]
v_prev, v_curr = motion_views(prev, curr, config)
rel_true = poses[1] @ invert_rigid(poses[0])
print(f"{len(prev.gaussians)} + {len(curr.gaussians)} Gaussians; {len(v_prev)} views of "
      f"{v_prev.width}x{v_prev.height} px per frame")

# %% [markdown]
# ## The start: a perturbed coarse motion
# Registration leaves errors of about a degree and a millimetre (notebook 05). To score refinement on
# a known error we start from the true motion with a rotation of `perturb_deg` about the object's
# centre and a shift of `perturb_mm` added (`start = "coarse"` uses the real `coarse_motion`
# instead). Pose errors are ADD on the box's 8 vertices (mm) and the signed depth error of the
# object's origin (mm, + is too far from the camera).

# %%
rel_coarse, coarse_info = coarse_motion(prev, curr, np.eye(4), config, views=(v_prev, v_curr))
if start == "coarse":
    rel_init = rel_coarse
else:
    rng = np.random.default_rng(seed)
    axis, direction = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    centre = make_pose(t=poses[1][:3, 3])
    error = centre @ make_pose(rotvec_to_matrix(np.radians(perturb_deg) * axis), perturb_mm / 1000 * direction)
    rel_init = error @ invert_rigid(centre) @ rel_true


def pose_errors(rels):
    """ADD (mm) and signed depth error (mm) of the frame-t+1 pose for (K, 4, 4) motions."""
    est = np.asarray(rels) @ poses[0]
    gt = np.repeat(poses[1][None], len(est), 0)
    return 1000 * metrics.add_errors(est, gt, vertices), 1000 * (est[:, 2, 3] - poses[1][2, 3])


add0, depth0 = pose_errors([rel_init])
print(f"start: ADD {add0[0]:.2f} mm, depth error {depth0[0]:+.2f} mm")

# %% [markdown]
# ## The se(3) parametrisation about the object centre
# The unknown is a twist `ξ = (ρ, ω)` (translation part first, docs/conventions.md) applied as
#
# $$ A(\xi) = C\,\exp(\hat\xi)\,C^{-1}A_0, \qquad C = \begin{pmatrix} I & \bar{\mathbf{x}}_t \\ 0 & 1\end{pmatrix}, $$
#
# where `A₀ = rel_init⁻¹` is the start (ξ = 0) and `x̄_t` the centroid of `G_t`. Conjugating by `C`
# makes `ω` turn the object about its own centre. Without it, `ω` would turn the object about the
# *camera*, half a metre away, swinging it sideways as well: rotation and translation would be
# strongly coupled in the optimiser. One 3° turn, both ways:

# %%
xi = torch.tensor([0.0, 0.0, 0.0, 0.0, np.radians(3.0), 0.0], dtype=torch.float64)
centroid = prev.gaussians.means.double().mean(0).numpy()
C = make_pose(t=centroid)
about_camera = se3_exp(xi).numpy()
about_centre = C @ about_camera @ invert_rigid(C)
for name, M in (("about the camera", about_camera), ("about the object centre", about_centre)):
    moved = M[:3, :3] @ centroid + M[:3, 3]
    print(f"{name:24s} moves the object centre by {1000 * np.linalg.norm(moved - centroid):.2f} mm")

# %% [markdown]
# ## Refine — one call
# Rotation at lr 1e-3, translation at `refine.translation_lr_scale` of it (`fast`: 0.3, i.e. 3e-4;
# the paper's 0.1), both decayed ×0.1 every 20 steps; with
# `optimise_appearance` (the paper's setting) `G_{t+1}`'s ambient colour, scales, rotations and
# opacities move too: colour, scales and rotations at `appearance_lr_scale` (0.1) of the rotation
# rate, opacities at half of it. `refine_motion` (the tracker's call) is this one call on the
# `motion_views`; here we call `refine_relative_pose` itself with the tree's `refine` node, because
# its `rel_history` holds the pose of every step, so we can score each one against the truth.

# %%
base = config.resolved().refine
result = refine_relative_pose(prev.gaussians, curr.gaussians, v_prev, v_curr, rel_init, base)
add, depth = pose_errors(result.rel_history)
print(f"kept step {result.best_step} of {steps}: loss {result.initial_loss:.4f} → {result.best_loss:.4f}, "
      f"ADD {add[0]:.2f} → {add[result.best_step]:.2f} mm in {result.seconds:.1f} s")

# %% [markdown]
# ## Why both frames supervise: the degenerate direction of `L_t` alone
# The paper's equation compares the union with `L_t` only (`supervision = "t"`). But `G_t` alone
# already reproduces `L_t`: push `G_{t+1}` slightly *behind* `G_t` and it is hidden, the render
# does not change, and nothing stops the drift. `"both"` adds the same alignment seen from frame
# `t+1` — `rel·G_t ∪ G_{t+1}` against `L_{t+1}` — where that same error puts `G_t` *in front*, so it
# costs. Run both: with `"t"` the pose error stalls while the depth error keeps sliding past zero
# towards *behind*; the longer the run (`steps`), the clearer the drift.

# %%
result_t = refine_relative_pose(prev.gaussians, curr.gaussians, v_prev, None, rel_init,
                                config.with_overrides({"refine.supervision": "t"}).resolved().refine)
runs = {}
for name, r in (('supervision "both"', result), ('supervision "t"', result_t)):
    e, d = pose_errors(r.rel_history)
    runs[name] = {"losses": r.losses, "errors": e, "depth": d, "best_step": r.best_step}
fig = refine_plots.refinement_curves_figure(runs)
nb.savefig(fig, "supervision", caption="Loss, ADD and depth error per refinement step, supervision both vs t")

# %% [markdown]
# (The two losses are not on one scale: `"both"` sums two terms.)
#
# ## The joint render, before and after
# The union rendered into the centre subview of frame `t` with the start and with the refined motion,
# next to the masked subview it is compared with. The refined render uses `G_{t+1}`'s original
# appearance (`refine_relative_pose` returns the motion only).

# %%
centre_view = len(v_prev) // 2
target = (v_prev.images[centre_view] * v_prev.masks[centre_view, ..., None]).numpy()


def joint_render(rel):
    union = Gaussians.cat([prev.gaussians, transform(curr.gaussians, torch.as_tensor(invert_rigid(rel)))])
    out = render(union, v_prev.cam_to_centre[centre_view: centre_view + 1], v_prev.K, v_prev.width,
                 v_prev.height, sh_degree=0)
    return out.rgb[0].detach().numpy()


fig = refine_plots.joint_render_figure(target, {"start": joint_render(rel_init),
                                                "refined": joint_render(result.rel)},
                                       mask=v_prev.masks[centre_view].numpy())
nb.savefig(fig, "joint_render", caption="Joint render of G_t and the moved G_t+1 in the centre view, start vs refined")

# %% [markdown]
# ## Pose only, or pose and appearance?
# The paper also optimises `G_{t+1}`'s appearance (the reference code, through a bug, does not).
# Colours that may move can absorb part of a misalignment instead of correcting it, which is why
# they get a tenth of the rate; at that rate and over a short run the two curves nearly coincide.
# Compare with the pose-only run, then raise `appearance_lr_scale`.

# %%
result_pose = refine_relative_pose(prev.gaussians, curr.gaussians, v_prev, v_curr, rel_init,
                                   config.with_overrides({"refine.optimise_appearance": False}).resolved().refine)
e, d = pose_errors(result_pose.rel_history)
appearance_runs = {"pose + appearance": runs['supervision "both"'],
                   "pose only": {"losses": result_pose.losses, "errors": e, "depth": d,
                                 "best_step": result_pose.best_step}}
fig = refine_plots.refinement_curves_figure(appearance_runs)
nb.savefig(fig, "appearance", caption="Refinement with and without optimising the ambient colour, scales and opacities")

# %%
rows = []
for name, r, sup, app in (("both, pose + appearance", result, "both", True),
                          ("t, pose + appearance", result_t, "t", True),
                          ("both, pose only", result_pose, "both", False)):
    e, d = pose_errors(r.rel_history)
    rows.append({"run": name, "supervision": sup, "appearance": app, "start_ADD_mm": float(e[0]),
                 "kept_step": r.best_step, "kept_ADD_mm": float(e[r.best_step]),
                 "kept_depth_err_mm": float(d[r.best_step]), "best_ADD_any_step_mm": float(e.min()),
                 "seconds": r.seconds})
nb.save_table(rows, "runs", caption="Refinement runs: start and kept ADD, depth error at the kept step, seconds")
for r in rows:
    print({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()})

# %% [markdown]
# `best_ADD_any_step_mm` is what an oracle picking the step by ground truth would get; the gap to
# `kept_ADD_mm` is the price of choosing by loss. (The first run's seconds include loading the
# rasterizer's compiled kernels.)
#
# ## The tracker's step: coarse, then refine
# What `lift track` does for this pair of frames (with no motion predicted): `coarse_motion`, then
# `refine_motion` from its answer, on the same views and settings.

# %%
rel_refined, refine_info = refine_motion(prev, curr, rel_coarse, config, views=(v_prev, v_curr))
e, d = pose_errors([np.eye(4), rel_coarse, rel_refined])
rows = [{"estimate": name, "ADD_mm": float(e[i]), "depth_err_mm": float(d[i])}
        for i, name in enumerate(["no motion", f"coarse_motion (chose {coarse_info['chosen']})", "refine_motion"])]
nb.save_table(rows, "tracker_step", caption="The tracker's step on these frames: ADD and depth error after "
              "coarse_motion and after refine_motion")
for r in rows:
    print({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()})
print(f"refine_motion kept step {refine_info['best_step']} of {refine_info['steps']} "
      f"(loss {refine_info['initial_loss']:.4f} → {refine_info['best_loss']:.4f}, {refine_info['seconds']:.1f} s)")

# %% [markdown]
# ## What to try
# * `steps = 200` and `views_per_step = 25` (all 5×5 views): does the minimum-loss step keep moving
#   late, and does `"t"` keep drifting?
# * `perturb_deg = 3` or `perturb_mm = 5`: how far from the truth does the photometric loss still
#   pull back, and when does the minimum-loss choice just keep step 0?
# * `appearance_lr_scale = 1`: appearance at the full base rate — do the colours start to hide the
#   misalignment (pose error above the pose-only run)?
# * `start = "coarse"`: refine the real registration result of notebook 05.
# * `smoke = False`: 9×9 views of 128×96 px with fully trained Gaussians, or `path` set to a LiFT
#   sequence.
# * The paper preset, `build_config("paper")` (its `refine` node: 400 steps on all full-size views), in a
#   GPU session.
