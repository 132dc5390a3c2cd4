"""Figures of the light-field data model (notebook 00): subview grids, EPIs, parallax, a widget.

Beside `lightfield.py`, whose `LightField` they draw (matplotlib; widgets only when interactive).
"""

from __future__ import annotations

import numpy as np

from .lightfield import LightField


def subview_grid(lf: LightField, max_views: int = 5, mask_overlay: bool = False):
    """A figure of an evenly spaced max_views × max_views selection of subviews (row s, column t)."""
    import matplotlib.pyplot as plt

    ss = np.unique(np.linspace(0, lf.S - 1, min(max_views, lf.S)).round().astype(int))
    ts = np.unique(np.linspace(0, lf.T - 1, min(max_views, lf.T)).round().astype(int))
    aspect = lf.H / lf.W
    fig, axes = plt.subplots(len(ss), len(ts), figsize=(1.8 * len(ts), 1.8 * len(ss) * aspect + 0.4),
                             squeeze=False)
    for i, s in enumerate(ss):
        for j, t in enumerate(ts):
            ax = axes[i, j]
            img = lf.images[s, t]
            if mask_overlay and lf.masks is not None:
                img = img.copy()
                img[~lf.masks[s, t]] *= 0.35
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                ax.set_ylabel(f"s={s}", fontsize=8)
            if i == 0:
                ax.set_title(f"t={t}", fontsize=8)
    fig.suptitle("subviews (s: view row, t: view column)", fontsize=9)
    fig.tight_layout()
    return fig


def epi_figure(lf: LightField, y: int | None = None, x: int | None = None, disparity: np.ndarray | None = None):
    """Centre view with the chosen row/column, its horizontal EPI (T × W) and vertical EPI (S × H).

    When a centre-view disparity map is given, a few lines x(t) = x_c − (t − t_c)·d are drawn on the
    EPIs: if the convention is right they follow the EPI stripes.
    """
    import matplotlib.pyplot as plt

    y = lf.H // 2 if y is None else y
    x = lf.W // 2 if x is None else x
    sc, tc = lf.centre_index
    fig = plt.figure(figsize=(9, 6))
    gs = fig.add_gridspec(2, 2, width_ratios=[lf.W, max(lf.S * 8, 40)], height_ratios=[lf.H, max(lf.T * 8, 40)])
    ax0 = fig.add_subplot(gs[0, 0])
    ax0.imshow(lf.centre_view())
    ax0.axhline(y, color="yellow", lw=0.8)
    ax0.axvline(x, color="cyan", lw=0.8)
    ax0.set_title("centre view")
    axh = fig.add_subplot(gs[1, 0])
    axh.imshow(lf.epi_horizontal(y), aspect="auto", interpolation="nearest")
    axh.set_ylabel("t")
    axh.set_xlabel("x (pixels)")
    axh.set_title(f"horizontal EPI at y={y} (view row s={sc})", fontsize=9)
    axv = fig.add_subplot(gs[0, 1])
    axv.imshow(np.swapaxes(lf.epi_vertical(x), 0, 1), aspect="auto", interpolation="nearest")
    axv.set_xlabel("s")
    axv.set_ylabel("y (pixels)")
    axv.set_title(f"vertical EPI at x={x}", fontsize=9)
    if disparity is not None:
        t = np.arange(lf.T)
        s = np.arange(lf.S)
        for xc in np.linspace(0.1 * lf.W, 0.9 * lf.W, 7).astype(int):
            d = disparity[y, xc]
            axh.plot(xc - (t - tc) * d, t, "w--", lw=0.7)
        for yc in np.linspace(0.1 * lf.H, 0.9 * lf.H, 7).astype(int):
            d = disparity[yc, x]
            axv.plot(s, yc - (s - sc) * d, "w--", lw=0.7)
        axh.set_xlim(-0.5, lf.W - 0.5)
        axv.set_ylim(lf.H - 0.5, -0.5)
    fig.tight_layout()
    return fig


def parallax_figure(lf: LightField):
    """Absolute difference between the centre view and the four corner views: where parallax is."""
    import matplotlib.pyplot as plt

    c = lf.centre_view()
    corners = [(0, 0), (0, lf.T - 1), (lf.S - 1, 0), (lf.S - 1, lf.T - 1)]
    fig, axes = plt.subplots(1, 4, figsize=(12, 3))
    for ax, (s, t) in zip(axes, corners):
        ax.imshow(np.abs(lf.images[s, t] - c).mean(-1), cmap="magma", vmin=0, vmax=0.3)
        ax.set_title(f"|view({s},{t}) − centre|", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return fig


def subview_widget(lf: LightField):
    """An ipywidgets explorer (s, t sliders) for JupyterLab; None when ipywidgets is unavailable."""
    try:
        import ipywidgets as widgets
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    out = widgets.Output()
    s_slider = widgets.IntSlider(value=lf.S // 2, min=0, max=lf.S - 1, description="s (row)")
    t_slider = widgets.IntSlider(value=lf.T // 2, min=0, max=lf.T - 1, description="t (column)")

    def draw(*_):
        with out:
            out.clear_output(wait=True)
            fig, ax = plt.subplots(figsize=(5, 5 * lf.H / lf.W))
            ax.imshow(lf.images[s_slider.value, t_slider.value])
            ax.set_title(f"view ({s_slider.value}, {t_slider.value})")
            ax.axis("off")
            plt.show()

    s_slider.observe(draw, "value")
    t_slider.observe(draw, "value")
    draw()
    return widgets.VBox([widgets.HBox([s_slider, t_slider]), out])
