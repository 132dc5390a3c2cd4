# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 · Coarse registration: FPFH + RANSAC + colored ICP
#
# **Goal.** Estimate the motion of the object between two frames from their Gaussians alone — no
# object model, no image — as the coarse start of the pose (paper §3.3). Each frame `t` gives a
# set of Gaussians `G_t` (notebooks 02–04); their centres with their ambient (DC) colour form a
# coloured point cloud in the centre-camera frame. We look for the rigid `T` with
#
# $$ T\,\mathbf{p}^{(t)}_i \approx \mathbf{p}^{(t+1)}_{j(i)}, \qquad
#    \mathrm{obj\_to\_cam}_{t+1} = T\,\mathrm{obj\_to\_cam}_t , $$
#
# i.e. `T` is the relative motion `rel` of docs/conventions.md (it maps frame-t points onto frame-t+1
# points, camera frame). The correspondences `j(i)` are unknown, so the pipeline has two stages:
#
# 1. **global**: voxel downsampling → normals → FPFH descriptors → RANSAC over descriptor matches
#    (mutual filter, edge-length and distance checkers) — robust, but only as precise as the voxel;
# 2. **local**: colored ICP on the full clouds, started from the global result — precise, but only
#    from a good start.
#
# `lift_nb.register.register_point_clouds` runs both; below we open it up stage by stage on two frames
# of the procedural box moved by a known motion, and score every stage against that motion.

# %% tags=["parameters"]
smoke = True  # tiny procedural box (CI, well under a minute)
seed = 0  # seeds Gaussian training and RANSAC
device = "cpu"  # Gaussian training of each frame: "cpu", "cuda" or "auto"
out_dir = "runs/notebooks/05_registration"  # figures go here (git-ignored; `lift reports` writes reports/05_registration/)
path = ""  # LiFT sequence folder with object poses and depth; empty: the procedural box
frame = 1  # sequence only: source frame t, target t + 1, and t - 1 feeds the prediction
depth_source = "gt"  # sequence only: depth maps read, gt (exact depth_gt) or sensor (the simulated sensor)
speed = 3.0  # procedural box only: motion per frame as a multiple of the tracker tests motion
train_steps = 200  # Gaussian training steps per frame, smoke uses at most 20
register_on = "initial"  # centres registered: initial (SH-initialised, the method) or trained (the paper)
voxel = 0.02  # FPFH voxel in metres at the reference object diagonal of 0.2 m
ransac_confidence = 0.999  # RANSAC stops once it is this sure to have drawn an all-inlier sample
scale_to_object = True  # scale every distance by the object diagonal over 0.2 m
interactive = None  # None: on in JupyterLab, off under CI/papermill

# %%
import numpy as np
import open3d as o3d

import lift_nb
import lift_nb.notebook as nb
from lift_nb import metrics
from lift_nb.geometry import invert_rigid
from lift_nb.method import build_config, build_frame_model, coarse_motion, motion_hypotheses
from lift_nb.synthetic.procedural import ProceduralScene, procedural_trajectory
from lift_nb.register import RegistrationConfig, register_point_clouds
from lift_nb.register.coarse import object_diagonal
from lift_nb.register import plots as register_plots

out = nb.setup(out_dir, interactive=interactive, seed=seed)
o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

# %% [markdown]
# ## Data: three frames with a known motion
# The procedural box (10 × 7 × 5 cm, exact masks and depth) turns by `speed × 2.4°` and moves by
# `speed × 4.1 mm` per frame. We register frame t → t+1 (frames 1 → 2 of the box); frame t−1 is
# there only for the constant-velocity prediction at the end. Each frame becomes Gaussians with the tracker's own call,
# `build_frame_model` (sensor depth here, `points.source = "sensor"`, so registration is judged on
# clean geometry). The `fast` tree carries this notebook's registration settings (node
# `coarse.registration`), so the stage-by-stage calls below and `coarse_motion` use the same ones.

# %%
if path and not smoke:  # smoke always runs on the procedural box (CI has no data)
    from lift_nb.io import LiftSequence
    from lift_nb.io.mesh import read_mesh_vertices

    seq = LiftSequence(path, depth_source=depth_source)
    if seq.obj_to_cam is None or seq.mesh_path is None:
        raise lift_nb.LiftDataError("this notebook scores against object_poses/ and object.ply", path)
    lfs = [seq[i] for i in (frame - 1, frame, frame + 1)]
    poses, vertices = seq.obj_to_cam[frame - 1: frame + 2], read_mesh_vertices(seq.mesh_path)
else:
    scene = ProceduralScene(size=(80, 60), views=(5, 5)) if smoke else ProceduralScene(size=(128, 96), views=(9, 9))
    poses = procedural_trajectory(3, step_t=(0.004 * speed, 0.0, 0.001 * speed),
                                  step_rotvec=(0.0, 0.04 * speed, 0.01 * speed))
    lfs = [scene.render(P) for P in poses]
    vertices = scene.box_mesh()[0]
config = build_config("fast", overrides={
    "seed": seed, "points.source": "sensor", "gaussians.train.device": device,
    "gaussians.train.steps": min(train_steps, 20) if smoke else train_steps, "coarse.register_on": register_on,
    "coarse.registration.voxel": voxel, "coarse.registration.normal_radius": 2 * voxel,
    "coarse.registration.fpfh_radius": 5 * voxel, "coarse.registration.ransac_distance": 2.5 * voxel,
    "coarse.registration.icp_distance": voxel, "coarse.registration.ransac_confidence": ransac_confidence,
    "coarse.registration.scale_to_object": scale_to_object})
models = [build_frame_model(lf, config) for lf in lfs]
src, src_rgb = models[1].registration_points(register_on)  # the points coarse_motion registers
tgt, tgt_rgb = models[2].registration_points(register_on)
rel_true = poses[2] @ invert_rigid(poses[1])
K = lfs[1].K
print(f"{lfs[1].S}x{lfs[1].T} views of {lfs[1].W}x{lfs[1].H} px; Gaussians per frame:",
      [len(m.gaussians) for m in models])

# %% [markdown]
# Every stage is scored against the true motion by what it does to the object's pose
# `obj_to_cam_{t+1} ≈ T·obj_to_cam_t`: rotation error (degrees), error of the object origin (mm) and
# ADD on the object model's vertices (the box's 8 corners; mm, docs/conventions.md). Fitness is the share of source points with a
# target point within the ICP distance; RMSE is over those inliers.

# %%
def motion_errors(estimates, fits=None):
    """Table rows for {name: (4, 4) source→target estimate}; fits: {name: (fitness, rmse_m)}."""
    names = list(estimates)
    est = np.stack([estimates[n] @ poses[1] for n in names])
    gt = np.repeat(poses[2][None], len(names), 0)
    dR, dt = metrics.absolute_pose_errors(est, gt)
    add = metrics.add_errors(est, gt, vertices)
    rows = []
    for i, n in enumerate(names):
        fit, rmse = (fits or {}).get(n, (None, None))
        rows.append({"estimate": n, "rot_err_deg": float(dR[i]), "trans_err_mm": 1000 * float(dt[i]),
                     "ADD_mm": 1000 * float(add[i]), "fitness": fit,
                     "rmse_mm": None if rmse is None else 1000 * rmse})
    return rows


# %% [markdown]
# ## Distances, and scaling them to the object
# The supplementary gives every distance as a multiple of one voxel of 0.02 m: normals within
# 2·voxel, FPFH within 5·voxel, RANSAC inliers within 2.5·voxel, ICP correspondences within 1·voxel.
# Those values suit a ~20 cm object; `scale_to_object` multiplies them all by
# `object diagonal / 0.2 m` (our deviation from the reference, see `lift_nb/register/coarse.py`).

# %%
reg_config = config.resolved().coarse.registration  # the tree's node, its seed the root seed
used = reg_config.scaled(object_diagonal(src))
print(f"object diagonal {1000 * object_diagonal(src):.0f} mm")
nb.save_table([{"distance": k, "given_mm": 1000 * getattr(reg_config, k), "used_mm": 1000 * getattr(used, k)}
               for k in ("voxel", "normal_radius", "fpfh_radius", "ransac_distance", "icp_distance")],
              "distances", caption="Registration distances as configured and as used after scale_to_object (mm)")

# %% [markdown]
# ## 1 · Normals and voxel downsampling
# Normals come from a local plane fit (PCA of the neighbours within `normal_radius`); the global stage
# works on one averaged point per voxel, with its normals fitted again. These are the Open3D calls
# `register_point_clouds` makes.

# %%
normal_search = o3d.geometry.KDTreeSearchParamHybrid(radius=used.normal_radius, max_nn=used.normal_nn)
clouds = [o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P)) for P in (src, tgt)]
for pc, rgb in zip(clouds, (src_rgb, tgt_rgb)):
    pc.colors = o3d.utility.Vector3dVector(rgb)
    pc.estimate_normals(normal_search)
down = [pc.voxel_down_sample(used.voxel) for pc in clouds]
for pc in down:
    pc.estimate_normals(normal_search)
fig = register_plots.downsample_figure([src, tgt], [np.asarray(d.points) for d in down],
                                       [np.asarray(d.normals) for d in down], K=K, names=["frame t", "frame t+1"],
                                       normal_length=used.voxel / 2)
nb.savefig(fig, "downsampling", caption="Gaussian centres of both frames, voxel-downsampled points and their normals")

# %% [markdown]
# ## 2 · FPFH descriptors and their matches
# The Fast Point Feature Histogram of a point bins, over its neighbours within `fpfh_radius`, the
# three angles between the pair's normals and the line joining them (11 bins each → 33 values), and
# adds the neighbours' histograms weighted by 1/distance. It is rotation invariant, so the same
# surface patch has a similar descriptor in both frames. Matching each point to its nearest
# descriptor in the other frame — and keeping only **mutual** nearest neighbours — gives candidate
# correspondences; green ones are right under the true motion (they land within one voxel of
# their match), red ones are what RANSAC must see through.

# %%
fpfh_search = o3d.geometry.KDTreeSearchParamHybrid(radius=used.fpfh_radius, max_nn=used.fpfh_nn)
features = [o3d.pipelines.registration.compute_fpfh_feature(pc, fpfh_search) for pc in down]
fig = register_plots.fpfh_matches_figure(np.asarray(down[0].points), np.asarray(down[1].points),
                                         np.asarray(features[0].data).T, np.asarray(features[1].data).T, K=K,
                                         true_transform=rel_true, inlier_distance=used.voxel, seed=seed)
nb.savefig(fig, "fpfh_matches",
           caption="Mutual nearest-neighbour FPFH matches, green when within one voxel under the true motion")

# %% [markdown]
# ## 3 · RANSAC, then 4 · colored ICP — one call
# **RANSAC** draws `ransac_n = 4` matches, fits the rigid transform by least squares (Kabsch), and
# rejects the draw early unless the four points' pairwise distances agree within 10 %
# (edge-length ratio 0.9) and every pair lands within `ransac_distance`; a surviving hypothesis is
# scored by its inliers. With an inlier share `w`, it has drawn an all-inlier sample with probability
# `p = ransac_confidence` after
#
# $$ N = \frac{\log(1 - p)}{\log(1 - w^{4})} $$
#
# draws, and stops there (the reference passes 1000, clamped to 1, so it always runs 100 000).
#
# **Colored ICP** (Park et al. 2017) then alternates nearest-neighbour correspondences
# `(p, q)` within `icp_distance` with one Gauss-Newton step on
#
# $$ E(T) = (1-\delta)\sum_{(p,q)}\big(C_{q}(f(T p)) - C(p)\big)^2
#         + \delta\sum_{(p,q)}\big((T p - q)\cdot \mathbf{n}_q\big)^2 , \qquad \delta = 0.968 , $$
#
# a point-to-plane term plus a colour term, where `C_q(·)` is the target's colour continued linearly
# along its tangent plane at `q` and `f` projects onto that plane. The colour term pins the sliding
# directions that geometry alone leaves free (flat faces).

# %%
result = register_point_clouds(src, tgt, src_rgb, tgt_rgb, reg_config)
start = o3d.pipelines.registration.evaluate_registration(clouds[0], clouds[1], used.icp_distance, np.eye(4))
stages = {"no motion": np.eye(4), "RANSAC": result.ransac_transform, "colored ICP": result.transform}
fits = {"no motion": (start.fitness, start.inlier_rmse),
        "RANSAC": (result.ransac_fitness, result.ransac_inlier_rmse),
        "colored ICP": (result.fitness, result.inlier_rmse)}
rows = motion_errors(stages, fits)
nb.save_table(rows, "stage_errors", caption="Error of each registration stage against the true motion")
for r in rows:
    print({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()})
print("seconds:", {k: round(v, 3) for k, v in result.seconds.items()})

# %%
fig = register_plots.registration_overlay_figure(src, tgt, stages, K=K, seed=seed)
nb.savefig(fig, "overlay_stages",
           caption="Frame t moved onto frame t+1 before registration, after RANSAC, after colored ICP")

# %% [markdown]
# **Reading the table.** Fitness is measured at the ICP distance (one voxel, about a sixth of this
# object), so it is near 1 for any roughly right pose — even for no motion at all; the RMSE and the
# errors against the truth tell the stages apart. RANSAC has the same blind spot at its 2.5-voxel
# inlier distance: many hypotheses within a few degrees score every point as an inlier, so its
# answer is rough — often degrees off — and colored ICP does the fine work.
#
# Registration is only as good as the points. Gaussian training optimises the *images*, and it
# lets the centres drift off the surface: with `register_on = "trained"` (the paper's choice) the
# box faces in the top view become bands several millimetres thick, and the two frames' bands
# differ. That is why the method registers the SH-initialised centres, which still lie on the
# surface (`coarse.register_on = "initial"`, the default); set `register_on = "trained"` and
# compare the ICP row.

# %% [markdown]
# ## The voxel size and `scale_to_object`
# The supplementary's metric values (voxel 0.02 m, FPFH radius 0.1 m) leave an object of 10–20 cm
# with a few dozen points for FPFH, each descriptor covering most of the object. `scale_to_object`
# scales by the *point set's* axis-aligned diagonal (printed above): for the turned procedural box
# that is well above its 13 cm body diagonal, so the scaled and the paper values are close here; the
# smaller the object, the more scaling matters. A fine unscaled 5 mm voxel keeps several times more
# points. Colored ICP can diverge from a RANSAC start and lose every correspondence (Open3D then
# raises); `register_point_clouds` does not fail on that: it falls back to point-to-plane ICP from the
# same start, and failing that keeps the global (RANSAC) estimate, which it also keeps when ICP ends
# with less than half of RANSAC's fitness. The `icp` column says which answer a row got
# (`RegistrationResult.icp_kind`): "colored", "point-to-plane" or "none (...)".

# %%
variants = {"unscaled 0.02 m (paper)": RegistrationConfig(scale_to_object=False, seed=seed),
            "scaled to the object": RegistrationConfig(scale_to_object=True, seed=seed),
            "unscaled 0.005 m": RegistrationConfig(voxel=0.005, normal_radius=0.01, fpfh_radius=0.025,
                                                   ransac_distance=0.0125, icp_distance=0.005, seed=seed)}
rows = []
for name, c in variants.items():
    voxel_mm = 1000 * c.scaled(object_diagonal(src)).voxel
    r = register_point_clouds(src, tgt, src_rgb, tgt_rgb, c)
    ransac, icp = motion_errors({"RANSAC": r.ransac_transform, "ICP": r.transform})
    rows.append({"variant": name, "voxel_mm": voxel_mm,
                 "points_for_fpfh": len(clouds[0].voxel_down_sample(voxel_mm / 1000).points), "icp": r.icp_kind,
                 "ransac_rot_deg": ransac["rot_err_deg"], "ransac_ADD_mm": ransac["ADD_mm"],
                 "icp_rot_deg": icp["rot_err_deg"], "icp_ADD_mm": icp["ADD_mm"]})
nb.save_table(rows, "voxel_variants", caption="RANSAC and ICP errors with the paper's, the scaled and a fine voxel")
for r in rows:
    print({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()})
fig = register_plots.downsample_figure(
    [src] * len(rows), [np.asarray(clouds[0].voxel_down_sample(r["voxel_mm"] / 1000).points) for r in rows],
    K=K, names=[r["variant"] for r in rows])
nb.savefig(fig, "voxel_variants", caption="Frame t's points left for FPFH at each voxel size")

# %% [markdown]
# ## The constant-velocity prediction
# Objects move smoothly, so the tracker starts frame `t → t+1` from the previous frame's motion
# (`tracking.constant_velocity`): `register_point_clouds(..., init=prediction)` moves the source by
# the prediction first. `coarse_motion` — the tracker's call — then runs two registrations from it,
# colored ICP alone (local) and RANSAC + ICP (global), and adds two hypotheses that need no
# registration: the prediction itself, and the prediction's rotation with the shift that maps one
# frame's point centroid onto the other's. It ranks them by the **joint objective**: the point
# residual guards, and the image decides — each frame's Gaussians moved by the candidate motion and
# rendered alone into the other frame's fixed selection subviews (`objective.render = "apart"`; the
# refinement's joint render of both sets, notebook 06, let one set hide behind the other on fast
# turns). `coarse.photometric_max_deg` (180°, i.e. off) can switch the image off above a predicted
# rotation, as the tracker once did; then the registration with the higher fitness is kept. The
# prediction here is frame 0 → 1 registered with the same pipeline. (A motion that is constant about
# the object's own centre is not quite constant in the camera frame, so even a perfect previous
# motion leaves a small prediction error.)

# %%
prev, prev_rgb = models[0].registration_points(register_on)
prediction = register_point_clouds(prev, src, prev_rgb, src_rgb, reg_config).transform
runs = {}
for start_name, init in (("no motion", np.eye(4)), ("prediction", prediction)):
    for stage_name, global_stage in (("ICP only", False), ("RANSAC + ICP", True)):
        runs[f"{start_name} → {stage_name}"] = register_point_clouds(src, tgt, src_rgb, tgt_rgb, reg_config,
                                                                     init=init, global_stage=global_stage)
chosen, info = coarse_motion(models[1], models[2], prediction, config)
estimates = {"prediction alone": prediction, **{k: r.transform for k, r in runs.items()},
             f"coarse_motion (chose {info['chosen']})": chosen}
fits = {k: (r.fitness, r.inlier_rmse) for k, r in runs.items()}
from_prediction = runs["prediction → ICP only"]  # its ransac_* fields score the start, i.e. the prediction
fits["prediction alone"] = (from_prediction.ransac_fitness, from_prediction.ransac_inlier_rmse)
rows = motion_errors(estimates, fits)
nb.save_table(rows, "prediction", caption="Registration from no motion and from the constant-velocity prediction")
for r in rows:
    print({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()})

# %% [markdown]
# The ranking `coarse_motion` made: each hypothesis, its point residual, its photometric loss (each
# frame's Gaussians rendered apart into the other frame's selection views), whether the residual
# admitted it, and its error. On noisy light-field clouds (a glossy object, say) fitness is ≈ 1 for
# all of them, while the loss follows the error.

# %%
# "candidates": the objective's terms (coarse.selection "objective"); "candidate_losses": the
# photometric ranking alone (coarse.selection "photometric")
terms = info.get("candidates") or {n: {"photometric": loss} for n, loss in info.get("candidate_losses", {}).items()}
if terms:
    hyps, _, _ = motion_hypotheses(models[1], models[2], prediction, config)  # exactly what coarse_motion ranked
    ranked = motion_errors({n: hyps[n] for n in terms if n in hyps})
    for r in ranked:
        t = terms[r["estimate"]]
        r["residual_mm"] = None if t.get("geometric") is None else 1000 * t["geometric"]
        r["loss"], r["admissible"] = t.get("photometric"), t.get("admissible", True)
    nb.save_table(ranked, "hypotheses", caption="Coarse hypotheses: the objective's terms and their errors")
    for r in sorted(ranked, key=lambda r: (not r["admissible"], r["loss"] if r["loss"] is not None else 0.0)):
        loss = "-" if r["loss"] is None else f"{r['loss']:.4f}"
        print(f"{r['estimate']:>10}: loss {loss}  admissible {r['admissible']}  ADD {r['ADD_mm']:.2f} mm  "
              f"rot {r['rot_err_deg']:.2f} deg")
else:
    print("no ranking of the hypotheses (coarse.selection 'fitness' or 'global'): chosen by fitness")

# %%
fig = register_plots.registration_overlay_figure(
    src, tgt, {"prediction alone": prediction, "prediction → ICP only": from_prediction.transform}, K=K)
nb.savefig(fig, "overlay_prediction",
           caption="Frame t moved by the constant-velocity prediction, and after ICP from it")

# %% [markdown]
# ## What to try
# * `voxel = 0.01` or `0.04` (with `scale_to_object = True`): more points make FPFH more distinctive
#   and RANSAC slower; fewer make RANSAC's answer coarser for ICP to repair.
# * `scale_to_object = False`: the supplementary's metric values on this 10 cm box — compare the
#   `voxel_variants` table; then `voxel = 0.005` unscaled.
# * `ransac_confidence = 0.9` stops RANSAC far earlier; `0.99999` makes it draw longer. Which stage's
#   error changes?
# * `speed = 1` (the tracker tests' slow motion) and `speed = 6`: when does ICP from no motion stop
#   being enough, and does the prediction rescue it?
# * `register_on = "trained"` against `"initial"` (with `smoke = False`): how much does training
#   cost the registration, and does the prediction still help?
# * `smoke = False`: 9×9 views of 128×96 px and full Gaussian training, or `path` set to a LiFT
#   sequence (with `object_poses/`, `depth/`, masks and `object.ply`).
