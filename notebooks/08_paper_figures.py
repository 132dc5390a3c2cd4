# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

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
out_dir = "runs/notebooks/08_paper_figures"  # figures go here (git-ignored; `lift reports` writes reports/08_paper_figures/)
bench_dir = "reports/bench"  # what lift bench wrote
suite_dir = "data/synthetic"  # the sequences (for the qualitative figure)
depth_sources = ["sensor", "gt"]  # bench tables drawn; the first also gives Table 3 and the qualitative figure
qualitative_sequence = "box_shiny_slide"  # sequence of the qualitative figure
departures_csv = "reports/departures/departures.csv"  # what benchmarks/departures.py wrote

# %%
import csv
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lift_nb.notebook as nb
from lift_nb.harness import plots as harness_plots

out = nb.setup(out_dir, seed=seed)
if smoke:
    from lift_nb.harness.bench import run_bench
    from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory, write_procedural_sequence

    suite_dir, bench_dir = str(out / "_tmp" / "suite"), str(out / "_tmp" / "bench")
    scene = ProceduralScene(size=(64, 48), views=(5, 5), fov_deg=26)
    for name, step in (("slide", (0.003, 0.0, 0.0)), ("depth", (0.0, 0.0, 0.004))):
        if not Path(suite_dir, name, "metadata.json").is_file():
            write_procedural_sequence(Path(suite_dir) / name, 3, scene, procedural_trajectory(3, step_t=step))
    tiny = {"points.source": "sensor", "gaussians.train.steps": 8, "refine.steps": 3,
            "gaussians.init.max_gaussians": 500}
    run_bench(suite_dir, ["lift", "lift-icp-only", "icp", "colored-icp"], bench_dir, "sensor",
              options={"lift": tiny, "lift-icp-only": tiny}, progress=nb.run_progress("bench (sensor)"),
              noise_seeds=2)
    run_bench(suite_dir, ["lift", "icp"], bench_dir, "gt", options={"lift": tiny}, progress=nb.run_progress("bench (gt)"))
    qualitative_sequence = "slide"

# %%
def read_bench(depth_source):
    """Rows of bench_<depth_source>.csv with the numbers as floats."""
    with open(Path(bench_dir) / f"bench_{depth_source}.csv") as fh:
        return [{k: (float(v) if k not in ("sequence", "method", "depth_source", "auc_variant") and v not in ("", "None")
                     else v) for k, v in r.items()} for r in csv.DictReader(fh)]


tables = {d: read_bench(d) for d in depth_sources}
depth_source = depth_sources[0]
rows = tables[depth_source]
methods = list(dict.fromkeys(r["method"] for r in rows))
sequences = [s for s in dict.fromkeys(r["sequence"] for r in rows) if s != "mean"]
main_methods = [m for m in methods if not m.startswith("lift-")]
ablations = [m for m in methods if m == "lift" or m.startswith("lift-")]
for d, t in tables.items():
    print(f"depth {d}: {len({r['sequence'] for r in t}) - 1} sequences, methods "
          f"{', '.join(dict.fromkeys(r['method'] for r in t))}")

# %% [markdown]
# ## Table 1: LiFT against the peers
# One table per depth setting. `sensor`: the peers get the simulated depth sensor while `lift` sees
# only the light field (the paper's claim). `gt`: the peers get exact depth, and so does `lift`
# (`--depth sensor --depth-source gt`), as the paper does for its synthetic sequences.

# %%
keys = ["add_auc", "adds_auc", "r_abs_deg", "t_abs_cm", "r_rel_deg", "t_rel_mm", "s_per_frame"]
what = {"sensor": "lift on the light field only, peers on sensor depth",
        "gt": "lift and the peers on exact depth"}
for d, t in tables.items():
    main = [m for m in dict.fromkeys(r["method"] for r in t) if not m.startswith("lift-")]
    seqs = [s for s in dict.fromkeys(r["sequence"] for r in t) if s != "mean"]
    spread = [f"{k}_std" for k in keys if any(f"{k}_std" in r for r in t)]  # a noise-seed bench's spread
    t1 = [{"sequence": r["sequence"], "method": r["method"], **{k: r.get(k) for k in keys + spread},
           **({"n_seeds": r.get("n_seeds")} if spread else {})} for r in t if r["method"] in main]
    nb.save_table(t1, f"table1_{d}", caption=f"Table 1 style, depth {d} ({what.get(d, d)}): every method on every "
                  "sequence, AUC fp101 0-0.1 m")

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6))
    x = np.arange(len(seqs))
    w = 0.8 / max(len(main), 1)
    for j, m in enumerate(main):
        for ax, key in zip(axes, ("add_auc", "adds_auc")):
            vals = [next((r[key] for r in t if r["sequence"] == s and r["method"] == m), np.nan) for s in seqs]
            # a noise-seed bench: ± one standard deviation over the seeds
            err = [next((r.get(f"{key}_std") for r in t if r["sequence"] == s and r["method"] == m), None) for s in seqs]
            has_err = any(isinstance(e, float) for e in err)
            ax.bar(x + j * w, vals, w, label=m, yerr=[e if isinstance(e, float) else 0.0 for e in err] if has_err else None,
                   capsize=2, error_kw={"lw": 0.8})
    for ax, title in zip(axes, ("ADD AUC", "ADD-S AUC")):
        ax.set_xticks(x + w * (len(main) - 1) / 2, seqs, rotation=30, ha="right", fontsize=8)
        ax.set_ylim(0, 1)
        ax.set_title(f"{title}: {what.get(d, d)}", fontsize=9)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    nb.savefig(fig, f"table1_auc_{d}", caption=f"ADD and ADD-S AUC per sequence and method (depth {d})"
               + ("; error bars: ± one standard deviation over the noise seeds" if spread else ""))

# %% [markdown]
# ## Table 3: ablations

# %%
if len(ablations) > 1:
    spread = [f"{k}_std" for k in keys if any(f"{k}_std" in r for r in rows)]
    t3 = [{"sequence": r["sequence"], "mode": r["method"], **{k: r.get(k) for k in keys + spread}}
          for r in rows if r["method"] in ablations]
    nb.save_table(t3, "table3", caption="Table 3 style: the ablations per sequence and averaged")
    runs_csv = Path(bench_dir) / f"bench_{depth_source}_runs.csv"
    if runs_csv.is_file():  # a noise-seed bench: each seed's suite mean, per variant
        with open(runs_csv) as fh:
            per_run = [r for r in csv.DictReader(fh) if r["method"] in ablations and r["add_auc"]]
        by_seed = {}
        for r in per_run:
            by_seed.setdefault(r["method"], {}).setdefault(r["noise_seed"], []).append(float(r["add_auc"]))
        n_seq = {m: max(len(v) for v in seeds.values()) for m, seeds in by_seed.items()}
        suite_means = {m: [float(np.mean(v)) for v in seeds.values() if len(v) == n_seq[m]]
                       for m, seeds in by_seed.items()}
        fig = harness_plots.spread_figure(suite_means, title=f"Table 3: suite-mean ADD AUC over the noise seeds "
                                          f"(depth {depth_source})")
        nb.savefig(fig, "table3_spread", caption="The ablations' suite-mean ADD AUC: mean ± one standard deviation "
                   "over the noise seeds, each seed a dot (lift_targets.md judges the ordering on the paired differences)")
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
    # a noise-seed bench keeps each seed's run in noise<k>/: the first seed's is drawn
    folders = {m: runs / m / qualitative_sequence for m in ("lift", best_peer)}
    folders = {m: f if (f / "poses.npy").is_file() else f / "noise1" for m, f in folders.items()}
    est = {m: np.load(f / "poses.npy") for m, f in folders.items()}
    frames = sorted({0, len(seq) // 2, len(seq) - 1})
    fig = harness_plots.pose_overlay_figure([seq[i].centre_view() for i in frames], seq.K,
                                            read_mesh_vertices(seq.mesh_path), seq.obj_to_cam, est, frames)
    nb.savefig(fig, "qualitative", caption=f"{qualitative_sequence}: LiFT and the best peer ({best_peer}) "
               "against the ground truth (white)" + (" (noise seed 1's runs)" if folders["lift"].name == "noise1" else ""))
else:
    print(f"sequence {seq_path} not found: run make data, then lift bench")

# %% [markdown]
# ## Departures from the paper, one at a time
#
# `benchmarks/departures.py` runs the `paper` preset (every departure switched back, at a reduced CPU
# budget), then one departure at a time switched to what `fast` does (docs/departures.md lists them).
# The bars are the mean ADD AUC of each row; the line is the `paper` row. In smoke mode three rows run
# on the tiny procedural sequence.

# %%
from lift_nb.harness import departures

if smoke:
    tiny_budget = {**departures.BUDGET, "gaussians.train.steps": 8, "refine.steps": 3, "gaussians.init.max_gaussians": 500,
                   "points.source": "sensor"}
    table, _same = departures.rows(tiny_budget)
    table = {k: table[k] for k in ("paper", "paper + motion-prior", "paper + both-frame-supervision")}
    dep_out = out / "_tmp" / "departures"
    results, failures, seconds = departures.run_departures([Path(suite_dir) / "slide"], dep_out, table, 3)
    departures.write_report(results, list(table), ["slide"], dep_out, 3, failures, seconds, 1, [])
    departures_csv = str(dep_out / "departures.csv")
if Path(departures_csv).is_file():
    dep = [r for r in departures.read_csv(departures_csv) if r["sequence"] == "mean" and r["ADD_AUC"] is not None]
    fig, ax = plt.subplots(figsize=(7, 0.35 * len(dep) + 1))
    ax.barh([r["row"] for r in dep][::-1], [r["ADD_AUC"] for r in dep][::-1], color="tab:blue")
    base = next((r["ADD_AUC"] for r in dep if r["row"] == "paper"), None)
    if base is not None:
        ax.axvline(base, color="k", lw=1, ls="--", label="paper")
        ax.legend(loc="lower right")
    ax.set_xlabel("mean ADD AUC")
    ax.set_xlim(min(r["ADD_AUC"] for r in dep) - 0.05, 1.0)
    fig.tight_layout()
    nb.savefig(fig, "departures", caption="Mean ADD AUC of the paper preset with one departure at a time "
               "(benchmarks/departures.py); dashed: the paper row")
else:
    print(f"{departures_csv} not found: run python benchmarks/departures.py")

# %% [markdown]
# ## What to try
# * `depth_sources = ["gt"]`: Table 3 and the qualitative figure on exact depth.
# * One departure by hand: `lift track SEQ --preset paper --set coarse.register_on=initial`.
# * Compare shiny and diffuse twins (`box_shiny_slide` / `box_diffuse_slide`) in Table 1.
