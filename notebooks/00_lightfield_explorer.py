# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 00 · Light-field explorer
#
# **Goal.** Load a light field, look at its subviews and epipolar-plane images (EPIs), refocus it
# after the fact, read a point's disparity off its EPI slope, see it in 3D, and scrub through a
# tracking run. In JupyterLab (`make lab`) every section has sliders; headless runs (`lift reports`,
# CI) save the same views as figures.
#
# A light field here is an array `L[s, t, y, x, c]` of shape `(S, T, H, W, 3)`: `s` is the view row
# (vertical offset), `t` the view column (horizontal offset), the centre view is `(S//2, T//2)`.
# A scene point at `(x, y)` in the centre view appears in view `(s, t)` at
#
# $$ (x - (t - t_c)\,d,\; y - (s - s_c)\,d), \qquad d = \frac{f\,b}{Z}, $$
#
# so in an EPI (one image row seen across one row of views) every point draws a straight line whose
# slope is its disparity `d` — nearer points, steeper lines. (docs/conventions.md has every convention.)

# %% tags=["parameters"]
smoke = True  # True: the tiny procedural light field (seconds); False: the input given by path
seed = 0  # random seed
device = "cpu"  # unused here; every notebook takes it
out_dir = "runs/notebooks/00_lightfield_explorer"  # figures go here (git-ignored; `lift reports` writes reports/00_lightfield_explorer/)
path = "data/real/hci/cotton"  # LiFT sequence, HCI scene or NAME_RR_CC.png folder (`lift data fetch hci/cotton`)
frame = 0  # frame of a LiFT sequence
run = ""  # a lift track run folder for the tracking viewer; empty makes a tiny one here
interactive = None  # None: widgets in JupyterLab, saved figures under papermill and CI

# %%
from pathlib import Path

import numpy as np

import lift_nb
import lift_nb.notebook as nb
from lift_nb import lightfield_plots
from lift_nb.synthetic.procedural import procedural_lightfield
from lift_nb.view3d import View3D

out = nb.setup(out_dir, interactive=interactive, seed=seed)  # also moves to the repository root

# %% [markdown]
# ## Load
# One call gives a `LightField` whatever the format (`lift info PATH` prints the same summary).
# Relative paths are from the repository root, wherever the kernel started.

# %%
if not smoke and path and Path(path).exists():
    lf = lift_nb.load_lightfield(path, frame=frame)
else:
    lf = procedural_lightfield()
    print("smoke run: the tiny procedural light field; set smoke = False for the input at `path`" if smoke else
          f"{path} is not here, so this is the procedural light field; `lift data fetch hci/cotton` fetches the real scene")
print(f"{lf.S}x{lf.T} views of {lf.W}x{lf.H} px, f = {lf.focal:.1f} px, baseline = {lf.baseline * 1000:.2f} mm"
      f" ({lf.meta.get('format')}: {lf.meta.get('scene', lf.meta.get('path', 'procedural'))})")
gt_disparity = lightfield_plots.ground_truth_disparity(lf)
d_lo, d_hi = lightfield_plots.disparity_range(lf)
print(f"disparity range {d_lo:+.2f} … {d_hi:+.2f} px per view step")

# %% [markdown]
# ## Subviews
# Views further right (larger `t`) see the scene from further right; near objects shift left.
# The slider widget steps through every view.

# %%
fig = lightfield_plots.subview_grid(lf, mask_overlay=lf.masks is not None)
nb.savefig(fig, "subviews", caption="A grid of subviews across the 2D aperture")

# %%
fig = lightfield_plots.parallax_figure(lf)
nb.savefig(fig, "parallax", caption="Parallax: the corner subviews against the centre view")

# %%
nb.show(lightfield_plots.subview_widget(lf))

# %% [markdown]
# ## EPIs and the disparity of a point
# Pick a point by its row and column (or click it in the small centre view): the horizontal EPI of its
# row and the vertical EPI of its column are drawn with the centre view's row dashed. The red line
# `x(t) = x − (t − t_c)·d` uses the disparity read off the EPI slope at the point
# (`lightfield_plots.epi_slope_disparity`, lift_nb.disparity's structure tensor); the white one, the
# ground truth when the input has it. They follow the stripes only if the sign convention is right.

# %%
ys, xs = (np.nonzero(lf.centre_mask()) if lf.masks is not None else ([lf.H // 2], [lf.W // 2]))
px, py = int(np.median(xs)), int(np.median(ys))
est = lightfield_plots.epi_slope_disparity(lf, px, py)
g = None if gt_disparity is None else float(gt_disparity[py, px])
print(f"point ({px}, {py}): EPI-slope disparity {est['disparity']:+.3f} px/view (confidence "
      f"{est['confidence']:.2f})" + ("" if g is None else f", true {g:+.3f}"))
fig = lightfield_plots.epi_pick_figure(lf, px, py, est["disparity"], g)
nb.savefig(fig, "epis", caption="Horizontal and vertical EPIs through a point, with the line of its EPI-slope "
           "disparity (red) and the true one (white)")

# %%
fig = lightfield_plots.epi_figure(lf, y=py, x=px, disparity=gt_disparity)
nb.savefig(fig, "epi_lines", caption="EPIs with lines x(t) = x_c − (t − t_c)·d of the true disparity at "
           "several pixels (they follow the stripes: the sign convention holds)")

# %%
nb.show(lightfield_plots.epi_widget(lf, x=px, y=py))

# %% [markdown]
# ## Synthetic refocus
# Shift every view by `(t − t_c)·d, (s − s_c)·d` and average (`lightfield_plots.refocus`): what has
# disparity `d` comes out sharp, the rest blurs in proportion to the aperture radius (view steps).
# A focal sweep over the disparity range shows where the scene is.

# %%
sweep = np.linspace(d_lo, d_hi, 7)
stack = [lightfield_plots.refocus(lf, d) for d in nb.progress(sweep, desc="focal sweep")]
sharp = [float(np.abs(np.diff(img.mean(-1), axis=1)).mean()) for img in stack]
print("sharpness (mean |∂x|) over the sweep:", " ".join(f"{d:+.2f}:{v:.4f}" for d, v in zip(sweep, sharp)))
fig = lightfield_plots.refocus_figure(lf)
nb.savefig(fig, "refocus", caption="Synthetic refocus (shift-and-add) at the near, middle and far disparity; "
           "full aperture (top) and a radius-1 aperture (bottom)")

# %%
nb.show(lightfield_plots.refocus_widget(lf))

# %% [markdown]
# ## 3D
# The centre view lifted into 3D with its depth (the object only, when there are masks). In Lab
# this is a WebGL view: drag to orbit, scroll to zoom, hover for a point's coordinates. Headless
# (papermill, `lift reports`) the same framing is saved as a still. A few stray points do not set
# the framing; the title counts those left outside it.

# %%
points, colours = lightfield_plots.scene_points(lf)
view = View3D(f"{len(points)} points of the centre view").add_points("centre view", points, colours)
nb.show3d(view, "point_cloud", caption="The centre view's points in 3D (depth of the input; the object only "
          "when masked)")

# %% [markdown]
# ## Tracking viewer
# Scrub the frames of a `lift track` run: the predicted (orange) and ground-truth (white) boxes over
# the centre view, per-frame errors and the method's flags beside it. `run` names a run folder (for
# example one of `reports/bench/runs/sensor/lift/...`); left empty, a tiny procedural sequence is
# written and tracked with `icp` here.

# %%
from lift_nb.harness import track_sequence
from lift_nb.harness.plots import RunView, tracking_viewer, tracking_viewer_figure
from lift_nb.synthetic.procedural import ProceduralScene, write_procedural_sequence

if run:
    run_dir = Path(run)
else:
    scratch = out / "_tmp"
    write_procedural_sequence(scratch / "sequence", n_frames=4, scene=ProceduralScene(size=(96, 72), views=(5, 5)))
    track_sequence(scratch / "sequence", scratch / "run", "icp", {}, overwrite=True,
                   progress=nb.run_progress("tracking (icp)"))
    run_dir = scratch / "run"
view = RunView(run_dir)
fig = tracking_viewer_figure(view)
nb.savefig(fig, "tracking_viewer", caption="Tracking viewer: predicted and true pose boxes over the centre "
           "view, with the run's per-frame errors and flags")

# %%
nb.show(tracking_viewer(view))

# %% [markdown]
# ## What to try
# * `path = "../shared/data/real/hci_4d_lf_benchmark/backgammon"`: a scene with strong depth steps.
# * `path = "../shared/data/real/epinet_lytro/2067"`: a Lytro capture — tiny baseline, vignetted corners.
# * Move the EPI row onto a depth edge and watch the lines of the near surface occlude the far ones;
#   refocus there with a small, then a large aperture.
