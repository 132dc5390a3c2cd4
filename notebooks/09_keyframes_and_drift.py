# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 09 · Drift: frame to frame against keyframes and an object model
#
# **Goal.** See what chaining frame-to-frame motions costs over a long sequence, and what keyframes,
# a fused object model and a pose graph give back.
#
# Frame to frame (the paper), every pose is the product of all motions so far,
#
# $$ T_t = \mathrm{rel}_{t-1} \cdots \mathrm{rel}_0 \, T_0, $$
#
# so each frame's error stays in every later pose. With keyframes (`tracking.keyframes`, the
# default) each frame is tracked against the object model fused from the keyframes
# (`tracking.mode = "model"`: its points registered to the model's, the model's Gaussians rendered
# into its views), and the
# keyframe poses are optimised in a pose graph when a new keyframe closes a loop to an older one
# (`lift_nb/method/design.md#keyframes`). On a **revisit** sequence, where the object turns away
# and comes back along the same path, the error at the return should fall back instead of staying
# accumulated; on a **long** one it should not grow without bound.

# %% tags=["parameters"]
smoke = True  # tiny procedural revisit sequence and few steps (CI)
seed = 0  # the root seed of the method
device = "cpu"  # the rasterizer picks CUDA by itself when tensors live there
out_dir = "runs/notebooks/09_keyframes_and_drift"  # figures go here (git-ignored; `lift reports` writes reports/09_keyframes_and_drift/)
sequences = ["data/synthetic/box_diffuse_revisit", "data/synthetic/teabox_diffuse_long"]  # LiFT sequences
runs_dir = "runs/notebooks/09_keyframes_and_drift/runs"  # run folders (resumable; finished runs are reused; make bench: reports/bench/drift)
depth = "lightfield"  # lightfield (no depth sensor) or sensor
preset = "fast"  # fast (CPU) or paper

# %%
import json
from pathlib import Path

import numpy as np

import lift_nb.notebook as nb
from lift_nb.geometry import rotvec_to_matrix
from lift_nb.harness import plots as harness_plots
from lift_nb.harness.run import track_sequence
from lift_nb.io import LiftSequence
from lift_nb.synthetic.procedural import ProceduralScene, default_pose, write_procedural_sequence
from lift_nb.view3d import View3D

out = nb.setup(out_dir, seed=seed)
options = {"preset": preset, "points.source": depth, "seed": seed}
if smoke:
    # turn away by 12° in three steps and come back along the same path
    angles = np.radians([0, 4, 8, 12, 8, 4, 0])
    poses = []
    for a in angles:
        P = default_pose().copy()
        P[:3, :3] = rotvec_to_matrix(np.array([0.0, a, 0.0])) @ P[:3, :3]
        poses.append(P)
    root = out / "_tmp" / "procedural_revisit"
    if not (root / "metadata.json").is_file():
        write_procedural_sequence(root, len(poses), ProceduralScene(size=(64, 48), views=(5, 5), fov_deg=26),
                                  np.stack(poses))
    sequences = [str(root)]
    runs_dir = str(out / "_tmp" / "runs")
    options.update({"points.source": "sensor", "gaussians.train.steps": 10, "refine.steps": 4,
                    "gaussians.init.max_gaussians": 600, "tracking.keyframe_deg": 5.0})
print("\n".join(f"{Path(s).name}: {len(LiftSequence(s))} frames" for s in sequences))

# %% [markdown]
# ## Track each sequence twice: frame to frame, and with keyframes
# One `track_sequence` call per setting; `tracking.keyframes=False` with `tracking.mode="frame"` is the
# paper's frame-to-frame chain.

# %%
settings = {"frame to frame": {"tracking.keyframes": False, "tracking.mode": "frame"}, "keyframes + model": {}}
results, trajectories = {}, {}
for s in sequences:
    for label, extra in settings.items():
        folder = Path(runs_dir) / ("f2f" if extra else "keyframes") / Path(s).name
        r = track_sequence(s, folder, "lift", {**options, **extra}, restart_on_change=True,
                           progress=nb.run_progress(f"{Path(s).name}: {label}"))
        frames = [json.loads(line) for line in (folder / "frames.jsonl").read_text().splitlines()]
        keyframes = [rec["frame"] for rec in frames if (rec.get("info") or {}).get("keyframe")]
        results[(Path(s).name, label)] = (r.metrics, keyframes)
        trajectories[(Path(s).name, label)] = r.poses
        print(f"{Path(s).name:>28} {label:>18}: ADD AUC {r.metrics['ADD_AUC']:.3f}, "
              f"{len(keyframes)} keyframes")

# %% [markdown]
# ## Error against frame, keyframes marked

# %%
for s in sequences:
    name = Path(s).name
    fig = harness_plots.drift_figure({label: results[(name, label)] for label in settings}, title=name)
    nb.savefig(fig, f"drift_{name}", caption=f"{name}: absolute errors per frame, frame to frame against keyframes")

# %% [markdown]
# ## The trajectories in 3D
# The object's origin in the camera frame: ground truth, frame to frame, and with keyframes, with
# the keyframes' estimated poses as triads (x red, y green, z blue; 1 cm). In Lab: drag to orbit,
# hover a point for its frame; click a legend entry to hide a trajectory.

# %%
for s in sequences:
    name = Path(s).name
    gt = LiftSequence(s).obj_to_cam
    view = View3D(f"{name}: the object's path")
    if gt is not None:
        view.add_trajectory("ground truth", gt[:, :3, 3], colour="#222222")
    for label, colour in zip(settings, ("#ff7f0e", "#1f77b4")):
        view.add_trajectory(label, trajectories[(name, label)][:, :3, 3], colour=colour)
    keyframes = results[(name, "keyframes + model")][1]
    if keyframes:
        view.add_poses("keyframes", trajectories[(name, "keyframes + model")][keyframes], length=0.01)
    nb.show3d(view, f"trajectories_{name}", caption=f"{name}: the object's path, estimated and true, and the keyframes")

# %% [markdown]
# ## The numbers the issue asks for
# At the **return** (the frame whose pose is back at the start: `return_frame` in the sequence's
# metadata, else the last frame) and, on long sequences, the error at frame 100 against frame 20.

# %%
rows = []
for s in sequences:
    name = Path(s).name
    meta = json.loads((Path(s) / "metadata.json").read_text())
    n = len(LiftSequence(s))
    back = int(meta.get("return_frame", n - 1))
    for label in settings:
        pf = results[(name, label)][0]["per_frame"]
        row = {"sequence": name, "setting": label, "ADD_AUC": results[(name, label)][0]["ADD_AUC"],
               "return_frame": back, "t_abs_mm_at_return": 1000 * pf["t_abs_m"][back],
               "R_abs_deg_at_return": pf["R_abs_deg"][back]}
        if n >= 100:  # "frame 100" of a 100-frame sequence is its last one
            row["t_abs_mm_f20"], row["t_abs_mm_f100"] = 1000 * pf["t_abs_m"][20], 1000 * pf["t_abs_m"][min(100, n - 1)]
        rows.append(row)
nb.save_table(rows, "drift", caption="Errors at the return frame (and at frames 20 / 100 of long sequences)")

# %% [markdown]
# ## What to try
# * `tracking.keyframe_deg` smaller: more keyframes, a denser model, more loop edges (and more time).
# * `tracking.pose_graph = "always"`: loop edges and the pose graph on light-field points too (by default
#   only on a depth sensor's points, where the keyframe-to-keyframe ICP is trustworthy).
# * `depth = "sensor"`: the same comparison on depth maps (the lift+depth row of the bench).
