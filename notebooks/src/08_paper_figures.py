# %% [markdown]
# # 08 · Paper-style tables and figures from `lift bench`
#
# **Goal.** Draw the paper's result kinds from what `lift bench` wrote — nothing is tracked here
# (in smoke mode a tiny bench is run first, so there is something to read):
#
# * **Table 1**: per sequence, LiFT against every peer, six metrics, averages;
# * **Table 3**: the ablations (`lift-no-online-training`, `lift-no-sh-init`, `lift-icp-only`);
# * **the qualitative figure**: estimated poses drawn on the centre view, LiFT against the best peer.
#
# `lift bench SUITE --methods lift,icp,colored-icp,... --out reports/bench` writes
# `bench_<depth>.csv` and `runs/<depth>/<method>/<sequence>/` (poses, metrics.json, frames.jsonl).

# %% tags=["parameters"]
smoke = True  # run a tiny bench on procedural sequences first (CI)
seed = 0  # unused: this notebook only reads results
device = "cpu"  # unused here
out_dir = "reports/08_paper_figures"  # figures and tables
bench_dir = "reports/bench"  # what lift bench wrote
suite_dir = "data/synthetic"  # the sequences (for the qualitative figure)
depth_source = "sensor"  # which bench table, sensor or gt
qualitative_sequence = "box_shiny_slide"  # sequence of the qualitative figure

# %%
import csv
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lift_nb.notebook as nb
from lift_nb import viz

out = nb.setup(out_dir, seed=seed)
if smoke:
    from lift_nb.bench import run_bench
    from lift_nb.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    suite_dir, bench_dir = str(out / "_tmp" / "suite"), str(out / "_tmp" / "bench")
    scene = ProceduralScene(size=(64, 48), views=(5, 5), fov_deg=26)
    for name, step in (("slide", (0.003, 0.0, 0.0)), ("depth", (0.0, 0.0, 0.004))):
        if not Path(suite_dir, name, "metadata.json").is_file():
            write_procedural_sequence(Path(suite_dir) / name, 3, scene, procedural_trajectory(3, step_t=step))
    tiny = {"depth": "sensor", "train_steps": 8, "refine_steps": 3, "max_gaussians": 500}
    run_bench(suite_dir, ["lift", "lift-icp-only", "icp", "colored-icp"], bench_dir, depth_source,
              options={"lift": tiny, "lift-icp-only": tiny})
    qualitative_sequence = "slide"

# %%
table = Path(bench_dir) / f"bench_{depth_source}.csv"
with open(table) as fh:
    rows = [{k: (float(v) if k not in ("sequence", "method", "depth_source", "auc_variant") and v not in ("", "None")
                 else v) for k, v in r.items()}
            for r in csv.DictReader(fh)]
methods = list(dict.fromkeys(r["method"] for r in rows))
sequences = [s for s in dict.fromkeys(r["sequence"] for r in rows) if s != "mean"]
main_methods = [m for m in methods if not m.startswith("lift-")]
ablations = [m for m in methods if m == "lift" or m.startswith("lift-")]
print(f"{len(sequences)} sequences, methods: {', '.join(methods)}")

# %% [markdown]
# ## Table 1: LiFT against the peers

# %%
keys = ["add_auc", "adds_auc", "r_abs_deg", "t_abs_cm", "r_rel_deg", "t_rel_mm", "s_per_frame"]
t1 = [{"sequence": r["sequence"], "method": r["method"], **{k: r.get(k) for k in keys}}
      for r in rows if r["method"] in main_methods]
nb.save_table(t1, "table1", caption=f"Table 1 style: every method on every sequence, depth {depth_source}, "
              "AUC fp101 0-0.1 m")

fig, axes = plt.subplots(1, 2, figsize=(12, 3.6))
x = np.arange(len(sequences))
w = 0.8 / max(len(main_methods), 1)
for j, m in enumerate(main_methods):
    for ax, key in zip(axes, ("add_auc", "adds_auc")):
        vals = [next((r[key] for r in rows if r["sequence"] == s and r["method"] == m), np.nan) for s in sequences]
        ax.bar(x + j * w, vals, w, label=m)
for ax, title in zip(axes, ("ADD AUC", "ADD-S AUC")):
    ax.set_xticks(x + w * (len(main_methods) - 1) / 2, sequences, rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_title(title)
axes[0].legend(fontsize=7)
fig.tight_layout()
nb.savefig(fig, "table1_auc", caption=f"ADD and ADD-S AUC per sequence and method (depth {depth_source})")

# %% [markdown]
# ## Table 3: ablations

# %%
if len(ablations) > 1:
    t3 = [{"sequence": r["sequence"], "mode": r["method"], **{k: r.get(k) for k in keys}}
          for r in rows if r["method"] in ablations]
    nb.save_table(t3, "table3", caption="Table 3 style: the ablations per sequence and averaged")
else:
    print("no ablation runs in this bench (add lift-no-online-training,lift-no-sh-init,lift-icp-only)")

# %% [markdown]
# ## Qualitative figure: poses on the centre view

# %%
from lift_nb.io import LiftSequence
from lift_nb.io.mesh import read_mesh_vertices

runs = Path(bench_dir) / "runs" / depth_source
peers = [m for m in main_methods if m != "lift"]
mean = {r["method"]: r for r in rows if r["sequence"] == "mean"}
best_peer = max(peers, key=lambda m: mean[m]["adds_auc"]) if peers else None
seq_path = Path(suite_dir) / qualitative_sequence
if seq_path.is_dir() and best_peer is not None:
    seq = LiftSequence(seq_path)
    est = {m: np.load(runs / m / qualitative_sequence / "poses.npy") for m in ("lift", best_peer)}
    frames = sorted({0, len(seq) // 2, len(seq) - 1})
    fig = viz.pose_overlay_figure([seq[i].centre_view() for i in frames], seq.K, read_mesh_vertices(seq.mesh_path),
                                  seq.obj_to_cam, est, frames)
    nb.savefig(fig, "qualitative", caption=f"{qualitative_sequence}: LiFT and the best peer ({best_peer}) "
               "against the ground truth (white)")
else:
    print(f"sequence {seq_path} not found: run make data, then lift bench")

# %% [markdown]
# ## What to try
# * `depth_source = "gt"`: the peers on exact depth (the paper's protocol for synthetic data).
# * Compare shiny and diffuse twins (`box_shiny_slide` / `box_diffuse_slide`) in Table 1.
