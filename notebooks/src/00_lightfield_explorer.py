# %% [markdown]
# # 00 · Light-field explorer
#
# **Goal.** Load a light field, look at its subviews and epipolar-plane images (EPIs), and see the
# disparity convention every later notebook relies on.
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
smoke = True  # tiny procedural light field (CI); False: the input given by `path`
seed = 0  # random seed
device = "cpu"  # unused here; every notebook takes it
out_dir = "reports/00_lightfield_explorer"  # figures go here
path = ""  # LiFT sequence, HCI scene or NAME_RR_CC.png folder, or empty for the procedural one
frame = 0  # frame of a LiFT sequence
interactive = None  # None: on in JupyterLab, off under CI/papermill

# %%
import lift_nb
import lift_nb.notebook as nb
from lift_nb import lightfield_plots
from lift_nb.synthetic.procedural import procedural_lightfield

out = nb.setup(out_dir, interactive=interactive, seed=seed)

# %% [markdown]
# ## Load
# One call gives a `LightField` whatever the format (`lift info PATH` prints the same summary).

# %%
if smoke or not path:
    lf = procedural_lightfield()
else:
    lf = lift_nb.load_lightfield(path, frame=frame)
print(f"{lf.S}x{lf.T} views of {lf.W}x{lf.H} px, f = {lf.focal:.1f} px, baseline = {lf.baseline * 1000:.2f} mm")

# %% [markdown]
# ## Subviews
# Views further right (larger `t`) see the scene from further right; near objects shift left.

# %%
fig = lightfield_plots.subview_grid(lf, mask_overlay=lf.masks is not None)
nb.savefig(fig, "subviews", caption="A grid of subviews across the 2D aperture")

# %%
fig = lightfield_plots.parallax_figure(lf)
nb.savefig(fig, "parallax", caption="Parallax: the corner subviews against the centre view")

# %% [markdown]
# ## EPIs
# The dashed lines are `x(t) = x_c − (t − t_c)·d` drawn with the ground-truth disparity (when the input
# has it). They follow the stripes only if the sign convention is right.

# %%
import numpy as np

gt_disparity = lf.meta.get("gt_disparity")
if gt_disparity is None and lf.depth is not None and np.isfinite(lf.baseline):
    gt_disparity = lf.depth_to_disparity(lf.depth)
ys, xs = (np.nonzero(lf.centre_mask()) if lf.masks is not None else ([lf.H // 2], [lf.W // 2]))
fig = lightfield_plots.epi_figure(lf, y=int(np.median(ys)), x=int(np.median(xs)), disparity=gt_disparity)
nb.savefig(fig, "epis", caption="Horizontal and vertical epipolar-plane images through the centre view")

# %% [markdown]
# ## Interactive explorer
# In JupyterLab the sliders below step through the subviews; headless runs saved the figures above.

# %%
if nb.is_interactive():
    display(lightfield_plots.subview_widget(lf))  # noqa: F821 (IPython's display)
else:
    print("headless run: figures saved to", out)

# %% [markdown]
# ## What to try
# * `path = "../shared/data/real/hci_4d_lf_benchmark/cotton"`: a real benchmark scene with GT disparity
#   (relative to its focus plane: `meta["disparity_offset"]`).
# * `path = "../shared/data/real/epinet_lytro/2067"`: a Lytro capture — tiny baseline, vignetted corners.
# * Move the EPI row onto a depth edge and watch the lines of the near surface occlude the far ones.
