# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 · Disparity from the light field, fusion with a dense prior, the object's point cloud
#
# **Goal.** Turn one light-field frame and a centre-view object mask into a coloured 3D point cloud
# of the object in the centre camera frame (paper §3.1) — without a depth sensor and, by default,
# without network weights.
#
# Three maps get there:
#
# 1. **D_s**, a sparse but metric-consistent disparity from the *structure tensor* of the
#    epipolar-plane images (EPIs), with a confidence per pixel;
# 2. **D_d**, a dense prior: a plane sweep over the subviews (default), the dataset's depth, or
#    Depth Anything's relative inverse depth;
# 3. the fused map α·D_d + β, with α, β fitted robustly on confident D_s pixels around the object.
#
# Disparity `d` is in pixels per view step (docs/conventions.md): a centre pixel `(x, y)` appears at
# `(x − (t − t_c)·d, y − (s − s_c)·d)` in view `(s, t)`.
#
# Steps 1–3 open the stage up with the settings of the method's config tree (node
# `points.lightfield`); step 4 gets the cloud the way the tracker does, `lift_nb.method.frame_points`.

# %% tags=["parameters"]
smoke = True  # tiny procedural light field (96×72, 9×9 views); False: HCI cotton (512×512)
seed = 0  # random seed (RANSAC, plot subsampling)
device = "cpu"  # Depth Anything prior only: "cpu", "cuda" or "auto"; everything else runs on the CPU
out_dir = "runs/notebooks/02_disparity_fusion"  # figures go here (git-ignored; `lift reports` writes reports/02_disparity_fusion/)
views = "all"  # structure tensor: "all" view rows/columns, or the reference's centre "cross"
inner_sigma = 0.75  # pre-smoothing σ of the EPIs (px, views)
outer_sigma = 2.0  # structure-tensor window σ (px, views)
min_confidence = 0.9  # D_s threshold
prior = "plane-sweep"  # dense prior: "plane-sweep", "sensor" (dataset depth), "depth-anything"
model_path = ""  # local Depth Anything folder or .onnx file (prior "depth-anything" only)
band_px = 0  # fit band around the mask in px; 0 means automatic: 6 percent of the shorter side
interactive = None  # None: on in JupyterLab, off under CI/papermill

# %%
import os
from pathlib import Path

import numpy as np

import lift_nb.notebook as nb
from lift_nb import disparity as disp
from lift_nb.disparity import plots
from lift_nb.lightfield import LightField
from lift_nb.method import FrameContext, build_config, frame_points
from lift_nb.view3d import View3D

out = nb.setup(out_dir, interactive=interactive, seed=seed)
overrides = {"seed": seed, "points.source": "lightfield", "points.lightfield.prior": prior,
             "points.lightfield.sparse.views": views, "points.lightfield.sparse.inner_sigma": inner_sigma,
             "points.lightfield.sparse.outer_sigma": outer_sigma,
             "points.lightfield.sparse.min_confidence": min_confidence,
             "points.lightfield.fusion.min_confidence": min_confidence,
             "points.lightfield.fusion.band_px": band_px or None}
if prior == "depth-anything":
    overrides.update({"points.lightfield.depth_anything.model_path": model_path,
                      "points.lightfield.depth_anything.device": device})
config = build_config("fast", overrides=overrides).resolved()
pc_cfg = config.points.lightfield  # the PointCloudConfig every step below uses

# %% [markdown]
# ## Data
# Smoke mode renders the procedural light field: a textured box in front of a textured wall, ray cast
# exactly into 9×9 views, with exact mask, depth and mesh — so every number below can be checked.
# Otherwise HCI's *cotton* scene (a rendered statue, ground-truth disparity, a sheared rig with
# `meta["disparity_offset"]`), masked by its object-id map.

# %%
if smoke:
    from lift_nb.synthetic.procedural import ProceduralScene, default_pose, procedural_lightfield

    scene = ProceduralScene()
    lf = procedural_lightfield(scene)
    mask = lf.centre_mask()
    gt_disparity = lf.depth_to_disparity(lf.depth)
else:
    import cv2

    from lift_nb.io import read_hci_scene

    real = Path(os.environ.get("LIFT_REAL_DATA", "../shared/data/real"))
    scene_dir = real / "hci_4d_lf_benchmark" / "cotton"
    lf = read_hci_scene(scene_dir)
    ids = cv2.imread(str(scene_dir / "objectids_lowres.png"), cv2.IMREAD_UNCHANGED)
    mask = ids == ids[lf.H // 2, lf.W // 2]  # the statue
    gt_disparity = lf.meta["gt_disparity"]
    # HCI has an object-id map of the centre view only; the point cloud needs no other view's mask.
    masks = np.zeros(lf.images.shape[:4], bool)
    masks[lf.centre_index] = mask
    lf = LightField(lf.images, lf.K, lf.baseline, lf.poses, masks=masks, depth=lf.depth, meta=lf.meta)
ctx = FrameContext(lf, config)  # one frame's shared products (the dense prior below is computed once)
print(f"{lf.S}x{lf.T} views of {lf.W}x{lf.H} px, f = {lf.focal:.1f} px, b = {1000 * lf.baseline:.1f} mm, "
      f"shear offset {disp.disparity_offset(lf):.3f} px; mask covers {100 * mask.mean():.1f} %")

# %% [markdown]
# ## 1 · The structure tensor of an EPI
#
# Fix an image row `y` and the centre view row: the slice `E(t, x)` through all view columns is an
# EPI. A scene point traces the straight line `x(t) = x_c − (t − t_c)·d`, so `E(t, x) = f(x + (t − t_c)·d)`
# and its gradient obeys `g_t = d·g_x`. The structure tensor collects gradient products in a window
# (Bigün; Wanner & Goldluecke),
#
# $$ J = G_{\sigma_o} * \begin{pmatrix} g_x^2 & g_x g_t \\ g_x g_t & g_t^2 \end{pmatrix}, \qquad
#    g = \nabla (G_{\sigma_i} * E), $$
#
# and the line direction is its eigenvector of the smallest eigenvalue:
#
# $$ d = \frac{2 J_{xt}}{J_{xx} - J_{tt} + \sqrt{(J_{xx} - J_{tt})^2 + 4 J_{xt}^2}}, \qquad
#    \text{coherence} = \frac{\sqrt{(J_{xx} - J_{tt})^2 + 4 J_{xt}^2}}{J_{xx} + J_{tt}} \in [0, 1]. $$
#
# Differences across 9 views only measure slopes up to about 1 px per view before they alias, so the
# light field is *sheared* by several offsets `d₀` (view `(s, t)` resampled at
# `(x − (t − t_c)·d₀, y − (s − s_c)·d₀)`), each shear measures the residual `d − d₀`, and each pixel keeps
# the estimate of the shear nearest to it. Vertical EPIs (view column `t_c`, image column `x`) give a
# second estimate; with `views="all"` every view row and column contributes. Colour channels and the
# two directions are fused by confidence, and the confidence drops where they disagree (occlusion
# edges). One call:

# %%
st_cfg = pc_cfg.sparse
sparse = disp.structure_tensor_disparity(lf, st_cfg)
print(f"range {np.round(sparse.info['disparity_range'], 2)} px/view, {len(sparse.info['shear_offsets'])} shears, "
      f"{sparse.info['seconds']:.1f} s; {100 * sparse.coverage(min_confidence):.1f} % of pixels have "
      f"confidence >= {min_confidence}")

# %%
ys, xs = np.nonzero(mask)
row = int(np.median(ys))
fig = plots.epi_with_slopes(lf, sparse, row, min_confidence=min_confidence)
nb.savefig(fig, "epi_slopes", caption="Horizontal EPI with the structure-tensor lines x(t) = x_c − (t − t_c)·d")

# %% [markdown]
# Each yellow line is `x(t) = x_c − (t − t_c)·d` for the estimated `d` at a confident pixel (red dot, centre
# view): it follows the EPI's stripes. Steeper stripes are nearer.

# %%
D_s = sparse.thresholded(min_confidence)
err = sparse.disparity - gt_disparity
fig = plots.disparity_panels([("centre view", lf.centre_view(), "image"), ("D_s (all pixels)", sparse.disparity),
                              ("confidence", sparse.confidence, "confidence"),
                              (f"D_s, confidence >= {min_confidence}", D_s.disparity),
                              ("D_s error vs ground truth (px)", np.where(D_s.valid(), err, np.nan), "error")],
                             vmin=np.nanpercentile(gt_disparity, 1), vmax=np.nanpercentile(gt_disparity, 99), ncols=5)
nb.savefig(fig, "sparse_disparity", caption="Structure-tensor disparity, confidence, thresholded D_s and its error")
for m in disp.coverage_metrics(sparse, gt_disparity, (0.25, 0.5, 1.0)):
    print(f"coverage {100 * m['coverage']:5.1f} %: BadPix(0.07) {100 * m['badpix']:5.2f} %, MSE×100 {m['mse_x100']:.3f}")

# %% [markdown]
# ## 2 · A dense prior D_d
#
# The default is weight-free: a plane sweep warps every (second) view by each candidate disparity,
# scores a truncated colour + gradient difference against the centre view (taking the best half of
# the grid, which sees past occluders), smooths each cost slice with a guided filter steered by the
# centre view, and takes the cheapest candidate with an equiangular sub-step fit. It is the frame's
# shared `ctx.dense_disparity()`: weight-free segmentation (notebook 01) works on the same map, and
# `frame_points` reuses it. `prior="sensor"` uses the dataset's depth (`d = f·b/Z − offset`);
# `prior="depth-anything"` a local Depth Anything model, whose output is a relative inverse depth
# with unknown scale and shift.

# %%
if prior == "plane-sweep":
    dense = ctx.dense_disparity()
else:
    dense = disp.dense_prior(lf, prior, depth_anything=pc_cfg.depth_anything)
panels = [("D_d " + prior, dense.disparity)]
if not dense.info.get("relative"):
    panels.append(("D_d error vs ground truth (px)", dense.disparity - gt_disparity, "error"))
    print(f"D_d: BadPix(0.07) {100 * disp.badpix(dense.disparity, gt_disparity):.2f} %, "
          f"MSE×100 {disp.mse_x100(dense.disparity, gt_disparity):.3f}")
fig = plots.disparity_panels(panels, vmin=np.nanpercentile(gt_disparity, 1), vmax=np.nanpercentile(gt_disparity, 99))
nb.savefig(fig, "dense_prior", caption=f"Dense prior D_d ({prior}) and its error")

# %% [markdown]
# ## 3 · Affine fusion: D_s ≈ α·D_d + β
#
# D_d is dense, D_s is trustworthy where confident. The fit
#
# $$ (\alpha, \beta) = \arg\min_{\alpha,\beta} \sum_{i \in \text{band}} c_i^2\,
#    \rho\big(D_{s,i} - \alpha D_{d,i} - \beta\big) $$
#
# runs on confident pixels of the object **and a band around it** (the mask dilated by `band_px`),
# with RANSAC for the inliers and Huber IRLS (`ρ`) to refine them. The reference code fits plain
# least squares over the whole image; restricting to the band keeps the background from dominating.

# %%
fusion_cfg = pc_cfg.fusion
region = disp.fusion_region(mask, fusion_cfg.band_px)
fused, fit = disp.fuse_disparity(sparse, dense, region, fusion_cfg)
print(fit.describe())
fig = plots.fit_scatter(sparse, dense, fit, region, min_confidence)
nb.savefig(fig, "fit_scatter", caption=f"D_s against D_d on the object band with the robust fit ({fit.describe()})")

# %% [markdown]
# ## 4 · Unprojection to the object's point cloud
#
# Each mask pixel `(u, v)` becomes
#
# $$ Z = \frac{f\,b}{\alpha D_d + \beta + \text{offset}}, \qquad X = Z\,K^{-1}\,[u, v, 1]^\top, $$
#
# with `offset = meta["disparity_offset"]` for a sheared rig (HCI's), then two outlier filters (depth far
# from the median, sparse neighbourhoods) that each keep at least 90 % of their input.
#
# `frame_points(ctx)` runs steps 1–4 as the tracker does: D_s on a crop around the fit region (same
# values inside, much faster), the shared D_d, the fit, the unprojection. Its α, β can differ from
# step 3's in the last digits (D_s near the crop border).

# %%
cloud, info = frame_points(ctx)
print(f"{info['n']} points, alpha {info['alpha']:.4f}, beta {info['beta']:+.4f}, inliers "
      f"{100 * info['fit_inlier_share']:.1f} %, flags {info['flags'] or 'none'}, {info['seconds']:.1f} s")
if smoke:
    error_mm = 1000 * disp.box_surface_distance(cloud.points, default_pose(), scene.box_size)
    error_label = "distance to the box mesh (mm)"
    print(f"distance to the box mesh: median {np.median(error_mm):.2f} mm, 90th percentile "
          f"{np.percentile(error_mm, 90):.2f} mm")
else:
    px, Z = cloud.pixels, cloud.points[:, 2]
    error_mm = 1000 * np.abs(Z - lf.depth[px[:, 1], px[:, 0]])
    error_label = "|Z − Z_gt| (mm)"
    print(f"|Z − Z_gt|: median {np.median(error_mm):.1f} mm, 90th percentile {np.percentile(error_mm, 90):.1f} mm "
          f"at {np.median(Z):.2f} m")
fig = plots.point_cloud_figure(cloud, seed=seed, error_mm=error_mm, error_label=error_label)
nb.savefig(fig, "point_cloud", caption="Object point cloud in the centre camera frame, coloured and by error")

# %% [markdown]
# The same cloud in 3D (in Lab: drag to orbit). The second layer colours it by its error; click
# its legend entry to show it.

# %%
view = View3D(f"object point cloud, {len(cloud.points)} points").add_points("centre-view colour", cloud.points,
                                                                            cloud.colors)
view.add_values(error_label, cloud.points, error_mm, visible=False)
nb.show3d(view, "point_cloud_3d", caption="The object point cloud in 3D")

# %% [markdown]
# ## What to try
#
# * `views="cross"` — the reference's centre cross only, and the `fast` preset's choice (what the
#   tracker runs): about 4× faster, slightly less accurate (reports/disparity.md compares them on HCI
#   cotton and backgammon).
# * `outer_sigma` 1.0 … 3.0 — a smaller window fattens occlusion edges less but is noisier.
# * `min_confidence` 0.5 … 0.98 — the coverage/accuracy trade of D_s (watch the error panel and the
#   number of fit pixels).
# * `prior="sensor"` — the dataset's depth as D_d: α ≈ 1, β ≈ 0 is then a consistency check of the
#   light-field disparity against the sensor.
# * `prior="depth-anything"`, `model_path=...` — a local Depth Anything checkpoint (never downloaded).
# * `band_px` 4 … 60 — a narrow band fits almost on the object alone, a wide one brings in more background.
# * `smoke=False` — the same steps on HCI cotton (512×512, about a minute).
