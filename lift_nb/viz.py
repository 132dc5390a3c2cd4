"""Figures shared by the notebooks and reports (matplotlib; widgets only when interactive)."""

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


# --- tracking results -------------------------------------------------------------------------------
def _project(K: np.ndarray, P: np.ndarray, X: np.ndarray) -> np.ndarray:
    Xc = X @ P[:3, :3].T + P[:3, 3]
    uv = Xc @ np.asarray(K).T
    return uv[:, :2] / uv[:, 2:3]


def box_corners(vertices: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the axis-aligned bounding box of model vertices (object frame)."""
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


_BOX_EDGES = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6), (5, 7), (6, 7)]


def draw_pose(ax, K: np.ndarray, pose: np.ndarray, vertices: np.ndarray, color: str, label: str | None = None,
              axes_length: float | None = None) -> None:
    """Draw the model's bounding box and its object axes (x red, y green, z blue) at `pose` on `ax`."""
    corners = _project(K, pose, box_corners(vertices))
    for i, (a, b) in enumerate(_BOX_EDGES):
        ax.plot(*corners[[a, b]].T, color=color, lw=1.2, label=label if i == 0 else None)
    L = axes_length or 0.5 * float(np.max(np.ptp(vertices, 0)))
    origin_axes = _project(K, pose, np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, L]]))
    for j, c in zip(range(1, 4), ("r", "g", "b")):
        ax.plot(*origin_axes[[0, j]].T, color=c, lw=1.5)


def pose_overlay_figure(images: list[np.ndarray], K: np.ndarray, vertices: np.ndarray, gt: np.ndarray,
                        estimates: dict[str, np.ndarray], frames: list[int], colors: dict | None = None):
    """Centre views of several frames with the GT box (white) and each method's estimate drawn on top."""
    import matplotlib.pyplot as plt

    colors = colors or {}
    palette = ["#ffb000", "#00c0ff", "#ff4080", "#80ff40"]
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 3.2 * images[0].shape[0] / images[0].shape[1] + 0.6),
                             squeeze=False)
    for ax, i, img in zip(axes[0], frames, images):
        ax.imshow(img)
        draw_pose(ax, K, gt[i], vertices, "white", "ground truth")
        for j, (name, est) in enumerate(estimates.items()):
            draw_pose(ax, K, est[i], vertices, colors.get(name, palette[j % len(palette)]), name)
        ax.set_xlim(0, img.shape[1] - 1)
        ax.set_ylim(img.shape[0] - 1, 0)
        ax.set_title(f"frame {i}", fontsize=9)
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def trajectory_figure(gt: np.ndarray, estimates: dict[str, np.ndarray]):
    """Object position (x, y, z in the camera frame) against frame: ground truth and estimates."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    n = np.arange(len(gt))
    for k, (ax, name) in enumerate(zip(axes, "xyz")):
        ax.plot(n, gt[:, k, 3] * 1000, "k-", lw=2, label="ground truth")
        for m, est in estimates.items():
            ax.plot(np.arange(len(est)), est[:, k, 3] * 1000, ".-", label=m)
        ax.set_xlabel("frame")
        ax.set_ylabel(f"{name} (mm)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def per_frame_error_figure(metrics: dict[str, dict]):
    """Per-frame ADD (mm) and absolute rotation error (deg) of each method (metrics.json dicts)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    for name, m in metrics.items():
        pf = m.get("per_frame", {})
        if "ADD_m" in pf:
            axes[0].plot(np.array(pf["ADD_m"]) * 1000, ".-", label=name)
        axes[1].plot(pf.get("R_abs_deg", []), ".-", label=name)
    axes[0].set_ylabel("ADD (mm)")
    axes[1].set_ylabel("ΔR_abs (deg)")
    for ax in axes:
        ax.set_xlabel("frame")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig
