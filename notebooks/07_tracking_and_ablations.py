# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 07 · Tracking a whole sequence, and the paper's ablations
#
# **Goal.** Run the LiFT tracker over a sequence, frame by frame, and compare it with its ablations.
#
# The tracker starts from the ground-truth pose of frame 0 and chains relative motions
#
# $$ T_{t+1} = \mathrm{rel}_t \, T_t, \qquad \mathrm{rel}_t = \text{refine}\big(\text{register}(G_t, G_{t+1})\big), $$
#
# so errors accumulate: there is no global optimisation. Each mode changes one switch of the config:
#
# | mode | what changes |
# |---|---|
# | `full` | SH-initialised Gaussians, trained online, registered, refined |
# | `no-online-training` | the Gaussians straight from the SH fit (no training) |
# | `no-sh-init` | colourless Gaussians (all SH zero), then the same training |
# | `icp-only` | colored ICP on the raw coloured point clouds: no Gaussians, no refinement |
#
# Metrics (notebook 00 and `lift_nb.metrics`): ADD / ADD-S AUC up to 0.1 m (FoundationPose's
# 101-step variant), mean absolute and frame-to-frame rotation and translation errors.

# %% tags=["parameters"]
smoke = True  # tiny procedural sequence and few steps (CI)
seed = 0  # seeds segmentation, training, RANSAC and refinement
device = "cpu"  # the rasterizer picks CUDA by itself when tensors live there
out_dir = "runs/notebooks/07_tracking_and_ablations"  # figures go here (git-ignored; `lift reports` writes reports/07_tracking_and_ablations/)
sequence = "data/synthetic/jug_glossy_tilt"  # LiFT sequence for the full run
runs_dir = "runs/notebooks/07_tracking_and_ablations/runs"  # run folders METHOD/SEQUENCE; finished runs are reused (make bench: reports/bench/runs/sensor)
modes = ["full", "no-online-training", "no-sh-init", "icp-only"]  # modes to compare
depth = "lightfield"  # lightfield (no depth sensor) or sensor
preset = "fast"  # fast (CPU) or paper
noise_seeds = 3  # each mode again on this many noisy copies (lift_nb.synthetic.perturb): the spread of one run

# %%
from pathlib import Path

import numpy as np

import lift_nb.notebook as nb
from lift_nb.harness import plots as harness_plots
from lift_nb.io import LiftSequence
from lift_nb.io.mesh import read_mesh_vertices
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence
from lift_nb.harness.run import track_sequence

out = nb.setup(out_dir, seed=seed)
options = {"preset": preset, "points.source": depth, "seed": seed}  # method options: dotted config paths
if smoke:
    sequence = str(out / "_tmp" / "procedural_seq")
    runs_dir = str(out / "_tmp" / "runs")
    if not Path(sequence, "metadata.json").is_file():
        write_procedural_sequence(sequence, 3, ProceduralScene(size=(64, 48), views=(5, 5), fov_deg=26),
                                  procedural_trajectory(3, step_t=(0.003, 0.0, 0.0), step_rotvec=(0.0, 0.03, 0.0)))
    options.update({"points.source": "sensor", "gaussians.train.steps": 10, "refine.steps": 4,
                    "gaussians.init.max_gaussians": 600})
    noise_seeds = min(noise_seeds, 2)
seq = LiftSequence(sequence)
print(f"{Path(sequence).name}: {len(seq)} frames of {seq.S}x{seq.T} views")

# %% [markdown]
# ## Track, one mode at a time
# One call per mode; each run folder gets `poses.npy`, `metrics.json`, a BOP CSV and `frames.jsonl`
# (written frame by frame, so an interrupted run resumes where it stopped).

# %%
def run_folder(mode):
    """Where lift bench keeps this mode's run (methods lift and lift-MODE), so the bench's runs are
    reused; other depth or preset settings get folders of their own."""
    method = "lift" if mode == "full" else f"lift-{mode}"
    tag = method if (depth, preset) == ("lightfield", "fast") else f"{method}@{depth}-{preset}"
    return method, Path(runs_dir) / tag / Path(sequence).name


results = {}
for mode in modes:
    method, folder = run_folder(mode)
    r = track_sequence(sequence, folder, method, options, log=print, progress=nb.run_progress(mode))
    results[mode] = r
    m = r.metrics
    print(f"{mode:>20}: ADD AUC {m['ADD_AUC']:.3f}  ADD-S AUC {m['ADDS_AUC']:.3f}  "
          f"R_abs {m['R_abs_deg']:.2f} deg  {m['seconds_per_frame']:.1f} s/frame")

# %%
rows = [{"mode": mode, "ADD_AUC": r.metrics["ADD_AUC"], "ADDS_AUC": r.metrics["ADDS_AUC"],
         "R_abs_deg": r.metrics["R_abs_deg"], "t_abs_mm": 1000 * r.metrics["t_abs_m"],
         "R_rel_deg": r.metrics["R_rel_deg"], "t_rel_mm": 1000 * r.metrics["t_rel_m"],
         "s_per_frame": r.metrics["seconds_per_frame"]} for mode, r in results.items()]
nb.save_table(rows, "ablations", caption=f"Ablations on {Path(sequence).name} (AUC variant fp101, 0-0.1 m)")

# %% [markdown]
# ## One run is one draw: the same modes on noisy copies
# A real rig adds calibration error, gains, vignetting, defocus, shot and read noise
# (`lift_nb.synthetic.perturb`, applied on load by a seed; the ground truth stays exact). Each mode
# runs again on `noise_seeds` such copies, into `noise<k>/` beside its run (where `lift bench
# --noise-seeds` puts them, so the bench's runs are reused). Two modes differ only when the gap
# between them is larger than this spread (`benchmarks/lift_targets.py` judges on twice the
# standard error of the per-seed difference).

# %%
spread = {}
for mode in modes:
    method, folder = run_folder(mode)
    spread[mode] = [track_sequence(sequence, folder / f"noise{k}", method, options, perturb=k,
                                   progress=nb.run_progress(f"{mode}, noise {k}")).metrics["ADD_AUC"]
                    for k in range(1, noise_seeds + 1)]
rows = [{"mode": mode, "ADD_AUC_clean": results[mode].metrics["ADD_AUC"], "ADD_AUC_noisy_mean": float(np.mean(v)),
         "ADD_AUC_noisy_std": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, "seeds": len(v)}
        for mode, v in spread.items()]
nb.save_table(rows, "ablations_noise", caption=f"ADD AUC of each mode on {noise_seeds} noisy copies of "
              f"{Path(sequence).name}: mean and standard deviation (ddof 1), beside the clean run")
fig = harness_plots.spread_figure(spread, title=f"{Path(sequence).name}: ADD AUC over {noise_seeds} noise seeds")
nb.savefig(fig, "ablations_noise", caption="ADD AUC per mode: mean ± one standard deviation over the noise seeds, "
           "each seed a dot")

# %% [markdown]
# ## Errors frame by frame, and the trajectories

# %%
fig = harness_plots.per_frame_error_figure({mode: r.metrics for mode, r in results.items()})
nb.savefig(fig, "per_frame_errors", caption="Per-frame ADD and absolute rotation error of each mode")
fig = harness_plots.trajectory_figure(seq.obj_to_cam, {mode: r.poses for mode, r in results.items()})
nb.savefig(fig, "trajectories", caption="Object position per frame: ground truth against each mode")

# %% [markdown]
# ## Poses drawn on the centre view
# White: ground truth. A drifting estimate shows as a box sliding off the object.

# %%
V = read_mesh_vertices(seq.mesh_path)
frames = sorted({0, len(seq) // 2, len(seq) - 1})
images = [seq[i].centre_view() for i in frames]
images_by_frame = dict(zip(frames, images))
fig = harness_plots.pose_overlay_figure([images_by_frame[i] for i in frames], seq.K, V, seq.obj_to_cam,
                                        {mode: results[mode].poses for mode in modes[:2]}, frames)
nb.savefig(fig, "pose_overlays", caption="Ground-truth and estimated boxes on the centre view")

# %% [markdown]
# ## What to try
# * `noise_seeds = 5`: is the gap between `full` and an ablation larger than the dots' spread?
# * `depth = "sensor"` with the sequence's `depth_gt/` (the paper's protocol for synthetic data) to
#   separate tracking errors from depth errors.
# * A shiny sequence (`data/synthetic/box_shiny_slide`) against its diffuse twin.
# * A throw (`car_diffuse_throw`): large inter-frame rotations; watch the registration log switch
#   from the local to the global candidate (`frames.jsonl`, `info.registration.chosen`).
