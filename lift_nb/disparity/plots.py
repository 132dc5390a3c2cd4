"""Matplotlib figures of the disparity stage (used by notebooks/02_disparity_fusion.py)."""

from __future__ import annotations

import numpy as np

from ..lightfield import LightField
from .fusion import AffineFit
from .pointcloud import PointCloudResult
from .result import DisparityResult


def epi_with_slopes(lf: LightField, result: DisparityResult, y: int, n_lines: int = 12, min_confidence: float = 0.9,
                    stretch: int = 6):
    """The horizontal EPI of image row y (centre view row) with the estimated lines drawn on it.

    A centre pixel x_c of disparity d traces x(t) = x_c − (t − t_c)·d across the view columns; the
    lines are drawn for `n_lines` confident pixels spread along the row.

    Returns:
        The matplotlib Figure.
    """
    import matplotlib.pyplot as plt

    epi = lf.epi_horizontal(y)                  # (T, W, 3)
    T, W = epi.shape[:2]
    tc = lf.centre_index[1]
    fig, ax = plt.subplots(figsize=(10, 2.8))
    ax.imshow(np.repeat(epi, stretch, axis=0), extent=(-0.5, W - 0.5, T - 0.5, -0.5), aspect="auto",
              interpolation="nearest")
    conf = result.confidence[y]
    cand = np.flatnonzero(conf >= min_confidence)
    if cand.size:
        pick = cand[np.linspace(0, cand.size - 1, min(n_lines, cand.size)).astype(int)]
        t = np.array([-0.5, T - 0.5])
        for x in pick:
            d = result.disparity[y, x]
            ax.plot(x - (t - tc) * d, t, color="yellow", lw=1.2)
            ax.plot([x], [tc], "o", color="red", ms=3)
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(T - 0.5, -0.5)
    ax.set_xlabel("x (px)")
    ax.set_ylabel("view column t")
    ax.set_title(f"horizontal EPI of row y = {y}: lines x(t) = x_c − (t − t_c)·d at confident pixels")
    return fig


def disparity_panels(panels: list[tuple], cmap: str = "viridis", vmin=None, vmax=None, ncols: int = 4):
    """A grid of maps with colour bars.

    Args:
        panels: (title, array) or (title, array, kind) with kind "image" ((H, W, 3) RGB),
            "disparity" (default; `cmap`, vmin/vmax), "confidence" ([0, 1]) or "error" (symmetric).
    """
    import matplotlib.pyplot as plt

    n = len(panels)
    ncols = min(ncols, n)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), squeeze=False)
    for ax, panel in zip(axes.ravel(), panels):
        title, img = panel[:2]
        kind = panel[2] if len(panel) > 2 else ("image" if np.ndim(img) == 3 else "disparity")
        if kind == "image":
            ax.imshow(np.clip(img, 0, 1))
        else:
            if kind == "confidence":
                cm, lim = "magma", (0, 1)
            elif kind == "error":
                e = float(np.nanpercentile(np.abs(img), 98)) if np.isfinite(img).any() else 1.0
                cm, lim = "coolwarm", (-e, e)
            else:
                cm, lim = cmap, (vmin, vmax)
            im = ax.imshow(img, cmap=cm, vmin=lim[0], vmax=lim[1])
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    fig.tight_layout()
    return fig


def fit_scatter(sparse: DisparityResult, dense: DisparityResult, fit: AffineFit, region: np.ndarray,
                min_confidence: float, max_points: int = 4000, seed: int = 0):
    """D_s against D_d on the fit pixels, inliers and outliers, with the fitted line α·D_d + β."""
    import matplotlib.pyplot as plt

    use = region & sparse.valid(min_confidence) & np.isfinite(dense.disparity)
    x, y = dense.disparity[use], sparse.disparity[use]
    if x.size > max_points:
        idx = np.random.default_rng(seed).choice(x.size, max_points, replace=False)
        x, y = x[idx], y[idx]
    fig, ax = plt.subplots(figsize=(5, 4.2))
    if x.size and fit.ok:
        r = np.abs(y - fit.alpha * x - fit.beta)
        inl = r < 0.1
        ax.scatter(x[~inl], y[~inl], s=3, c="tab:red", alpha=0.5, label="outliers")
        ax.scatter(x[inl], y[inl], s=3, c="tab:blue", alpha=0.4, label="inliers")
        xs = np.linspace(x.min(), x.max(), 2)
        ax.plot(xs, fit.alpha * xs + fit.beta, "k-", lw=1.5, label=f"α = {fit.alpha:.3f}, β = {fit.beta:+.3f}")
        ax.legend(fontsize=8, loc="upper left")
    else:
        ax.scatter(x, y, s=3)
    ax.set_xlabel("dense prior D_d")
    ax.set_ylabel("structure tensor D_s (px / view)")
    ax.set_title(f"fit on {fit.n_points} band pixels: {100 * fit.inlier_share:.1f} % inliers", fontsize=9)
    return fig


def point_cloud_figure(cloud: PointCloudResult, max_points: int = 6000, seed: int = 0,
                       error_mm: np.ndarray | None = None, error_label: str = "distance to mesh (mm)"):
    """3D scatter of the cloud in the camera frame (OpenCV axes: y down, z forward), coloured by RGB,
    and, when `error_mm` (N,) is given, a second panel coloured by it."""
    import matplotlib.pyplot as plt

    P, C = cloud.points, cloud.colors
    idx = np.arange(len(P))
    if len(P) > max_points:
        idx = np.sort(np.random.default_rng(seed).choice(len(P), max_points, replace=False))
    fig = plt.figure(figsize=(10, 4.5) if error_mm is not None else (5.5, 4.5))
    panels = [("colour", C[idx])] + ([(error_label, error_mm[idx])] if error_mm is not None else [])
    for k, (title, col) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1, projection="3d")
        if col.ndim == 2:
            ax.scatter(P[idx, 0], P[idx, 2], -P[idx, 1], c=np.clip(col, 0, 1), s=2)
        else:
            sc = ax.scatter(P[idx, 0], P[idx, 2], -P[idx, 1], c=col, s=2, cmap="viridis",
                            vmin=0, vmax=np.percentile(col, 95))
            fig.colorbar(sc, ax=ax, fraction=0.03, pad=0.1)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_zlabel("−y (m)")
        ax.set_title(title, fontsize=9)
        ax.view_init(elev=20, azim=-60)
    fig.tight_layout()
    return fig
