# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Spherical-harmonics initialisation from the light-field rays
#
# **Goal.** Turn the object's centre-view point cloud into one Gaussian per point whose colour already
# explains what all subviews see (paper eq. 2), before any training.
#
# Every point $X$ is seen by up to $S\cdot T$ rays, one per subview. Project $X$ into view $v$ with
# that view's true pose, sample the view bilinearly there, $\Pi_v(X)$, and weight the ray by its
# visibility $w_v \in \{0, 1\}$ (inside the image, inside the view's object mask, not occluded by the
# point cloud itself). The colour of a Gaussian in the 3DGS convention is
# $\mathrm{rgb}(d) = 0.5 + \sum_k c_k Y_k(d)$ with $d$ the unit direction from the camera centre to $X$,
# so the coefficients solve a weighted ridge least-squares problem per point:
#
# $$ \big(Y^\top W_v Y + \lambda W\big)\,c = Y^\top W_v\,\big(\Pi(X) - 0.5\big), \qquad
#    W = \mathrm{diag}(w_l),\ w_l = e^{l}\ (l \ge 1),\ w_0 = 0 . $$
#
# $Y$ holds the SH basis at the **true** viewing directions. The ridge grows with the degree $l$
# because a 9×9 rig with a 5 mm baseline sees a point at 0.5 m from directions only ±2.3° apart:
# the high-degree terms are barely constrained. We leave the DC term unpenalised ($w_0 = 0$; the
# paper's $W$ has $e^0 = 1$ there). Otherwise a colour that every ray agrees on is split between DC and
# the nearly constant low harmonics, and the DC-only colour used by registration is washed out.

# %% tags=["parameters"]
smoke = True  # tiny procedural light field (CI)
seed = 0  # random seed
device = "cpu"  # the fit runs on the CPU (numpy + one batched torch solve)
out_dir = "runs/notebooks/03_sh_initialisation"  # figures go here (git-ignored; `lift reports` writes reports/03_sh_initialisation/)
path = ""  # LiFT sequence with masks, or empty for the procedural light field
frame = 0  # frame of a LiFT sequence
depth_source = "gt"  # sequence only: depth maps read, gt (exact depth_gt) or sensor (the simulated sensor)
fit_degree = 2  # SH degree of the fit (paper: 2)
ridge_lambda = 0.01  # lambda of the ridge term
n_points_shown = 4  # points whose rays are plotted

# %%
import numpy as np
import torch

import lift_nb
import lift_nb.notebook as nb
from lift_nb.fitting import analysis, init_gaussians, plots, split_views
from lift_nb.method import FrameContext, build_config, frame_gaussians, frame_points, segment_frame
from lift_nb.synthetic.procedural import procedural_lightfield

out = nb.setup(out_dir, seed=seed)
lf = procedural_lightfield() if (smoke or not path) else lift_nb.load_lightfield(path, frame=frame, depth_source=depth_source)
print(f"{lf.S}x{lf.T} views of {lf.W}x{lf.H} px, baseline {lf.baseline * 1000:.1f} mm")
# The tracker's settings with this notebook's fit, no training (the "no-online-training" ablation),
# and 8 views held out of the fit for notebook 04's evaluation.
config = build_config("fast", "no-online-training", overrides={
    "seed": seed, "points.source": "sensor" if lf.depth is not None else "lightfield",
    "gaussians.init.fit_degree": fit_degree, "gaussians.init.ridge_lambda": ridge_lambda,
    "gaussians.train.n_heldout": 8})

# %% [markdown]
# ## Step 1 · points, rays and their visibility
# The method's per-frame pipeline: masks (`segment_frame`, the dataset's here), the object's point
# cloud (`frame_points`; from the exact depth here, `points.source="sensor"`; on captured data from
# the light field, notebook 02) and the Gaussians (`frame_gaussians`). The 8 views held out for
# notebook 04's evaluation are left out of the fit.

# %%
ctx = FrameContext(lf, config.resolved())
segment_frame(ctx)
cloud, _ = frame_points(ctx)
fit, info = frame_gaussians(ctx, cloud)
print({k: info[k] for k in ("n_points", "n_gaussians", "dc_share_median", "visible_views_median", "heldout_views")})

# %% [markdown]
# To look inside, the same SH initialisation again with every intermediate result kept
# (`init_gaussians`, the call `frame_gaussians` makes on the same cloud, mask and training views).

# %%
train_views, held_views = split_views(ctx.lf, ctx.config.gaussians.train.n_heldout)
result = init_gaussians(ctx.lf, ctx.lf.masks[lf.centre_index], cloud, ctx.config.gaussians.init, views=train_views)
assert torch.equal(result.gaussians.means, fit.initial.means) and \
    torch.allclose(result.gaussians.sh, fit.initial.sh, atol=1e-6)  # the pipeline's Gaussians
rays = result.rays
print(f"{len(result.cloud)} points, {len(result.gaussians)} Gaussians")
print(f"rays per point: median {np.median(rays.n_visible):.0f} of {lf.n_views} "
      f"({len(held_views)} held out); occluded rays {rays.occluded.mean():.2%}")
print(f"ray cone half-angle: median {np.median(analysis.ray_cone_half_angle_deg(rays)):.2f} degrees")

# %% [markdown]
# ## Step 2 · the fit along the rays
# Each row is one point; in the four small panels each cell is one subview (view row `s` down, column
# `t` across). The procedural box is Lambertian, so the observed colours differ only by how each view's
# pixels sample the texture; shown are the points whose rays disagree most (texture edges) and one
# random point. The DC colour should equal the rays' mean.

# %%
spread = np.nanmax(np.where(rays.weights[..., None] > 0, rays.colors, np.nan), axis=1) - \
    np.nanmin(np.where(rays.weights[..., None] > 0, rays.colors, np.nan), axis=1)
order = np.argsort(-np.nan_to_num(spread).max(axis=1))
rng = np.random.default_rng(seed)
shown = list(order[: max(n_points_shown - 1, 1)]) + [int(rng.integers(len(result.gaussians)))]
fig = plots.ray_fit_figure(result, shown, lf.S, lf.T)
nb.savefig(fig, "ray_fits", caption="Colours along the rays that see a point, with the fitted SH")

# %% [markdown]
# ## Step 3 · how much of a constant colour lands in DC
# For a colour that is the same along every ray, `dc_share` is the fraction of (rgb − 0.5) the fit puts
# into the DC term. With the paper's $w_0 = 1$ it is about a third (the authors' code, which also uses
# wrong directions, measured 33 %); with $w_0 = 0$ it is exactly 1. Below, the DC-only render
# (`sh_degree=0`, what registration and pose refinement look at) of the centre view for both.

# %%
from lift_nb.fitting import prepare_views

paper_init = config.with_overrides({"gaussians.init.fit_degree": 3, "gaussians.init.ridge_lambda": 1e-4,
                                    "gaussians.init.dc_ridge_weight": 1.0}).resolved().gaussians.init
paper = init_gaussians(ctx.lf, ctx.lf.masks[lf.centre_index], cloud, paper_init, views=train_views)
print("median DC share, ours:", f"{np.median(result.diagnostics()['dc_share']):.3f}",
      " paper's W (degree 3, lambda 1e-4):", f"{np.median(paper.diagnostics()['dc_share']):.3f}")
centre = prepare_views(lf, [lf.flat_index(*lf.centre_index)], True, 6, None)
ours_dc, _ = analysis.render_views(result.gaussians, centre, sh_degree=0)
paper_dc, _ = analysis.render_views(paper.gaussians, centre, sh_degree=0)
ours_full, _ = analysis.render_views(result.gaussians, centre)
fig = plots.image_row_figure([centre.images[0].numpy(), ours_full[0], ours_dc[0], paper_dc[0]],
                             ["centre view", "init, full SH", "init, DC only (w0 = 0)", "init, DC only (w0 = 1)"],
                             mask=centre.masks[0].numpy())
nb.savefig(fig, "dc_only_renders", caption="Renders of the SH-initialised Gaussians, DC only and full SH, against the view")

# %% [markdown]
# ## Step 4 · the effect of λ and the degree
# The same rays refitted for several λ, degrees and both DC weights. Without the ridge the normal
# equations are hopeless: condition numbers of about $10^{7}$ for degree 1 and $10^{14}$ for degree 2,
# and degree 3 is numerically singular; a tiny λ lets the
# nearly constant harmonics soak up ray-to-ray noise with large cancelling coefficients, which drags
# the DC colour away from the rays' mean. λ = 1e-2 keeps the DC within a few thousandths of it for a
# fit residual only slightly above the best one.

# %%
rows = analysis.ridge_sweep(rays, degrees=(1, 2, 3), lambdas=(1e-6, 1e-4, 1e-2, 1.0))
for r in rows:
    if r["dc_weight"] == 0.0 or r["lam"] == 1e-4:
        print(f"L={r['degree']} w0={r['dc_weight']:g} lambda={r['lam']:g}: fit RMS {r['fit_rms']:.4f}, "
              f"|DC - mean| {r['dc_error']:.4f}, DC share {r['dc_share']:.2f}, cond {r['cond']:.1e}, "
              f"cond without ridge {r['cond_gram']:.1e}")
fig = plots.ridge_sweep_figure(rows)
nb.savefig(fig, "ridge_sweep", caption="Fit error, DC share and conditioning against the ridge weight and SH degree")

# %% [markdown]
# ## What to try
# * `fit_degree = 3` (the authors' code) or `1`: the fit residual hardly changes — the ±2.3° cone cannot
#   tell the degrees apart.
# * `"gaussians.init.soft_visibility": True` in the overrides: weights from the bilinear mask value
#   instead of 0/1.
# * `"gaussians.init.occlusion_rel_tol": 0.005` or `"gaussians.init.zbuffer_radius": 1.5`: watch points at grazing faces
#   occlude themselves (test `test_occlusion_test_agrees_with_exact_ray_casting_on_the_procedural_box`
#   measures this against exact ray casting).
# * A wide rig (`tests/fitting/test_splat_sh_init.py`, cameras ±60° around the point) makes the
#   coefficients themselves identifiable.
