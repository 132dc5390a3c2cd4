"""Figures for the segmentation notebook (matplotlib, imported lazily)."""

from __future__ import annotations

import numpy as np

from .propagate import UNKNOWN


def _views(S: int, T: int, n: int = 3) -> tuple[np.ndarray, np.ndarray]:
    ss = np.unique(np.linspace(0, S - 1, min(n, S)).round().astype(int))
    ts = np.unique(np.linspace(0, T - 1, min(n, T)).round().astype(int))
    return ss, ts


def _contour(ax, mask: np.ndarray, colour: str, lw: float = 1.0):
    if mask.any() and not mask.all():
        ax.contour(mask.astype(float), levels=[0.5], colors=colour, linewidths=lw)


def mask_grid(lf, masks: np.ndarray, gt: np.ndarray | None = None, n: int = 3, title: str = "masks"):
    """An n × n selection of subviews (corners, edges, centre) with the masks shaded and outlined.

    Args:
        lf: LightField.
        masks: (S, T, H, W) bool predicted masks (shaded, cyan outline).
        gt: optional (S, T, H, W) bool ground truth (yellow outline).
    """
    import matplotlib.pyplot as plt

    ss, ts = _views(lf.S, lf.T, n)
    aspect = lf.H / lf.W
    fig, axes = plt.subplots(len(ss), len(ts), figsize=(2.4 * len(ts), 2.4 * len(ss) * aspect + 0.5), squeeze=False)
    for i, s in enumerate(ss):
        for j, t in enumerate(ts):
            ax = axes[i, j]
            img = lf.images[s, t].copy()
            img[~masks[s, t]] *= 0.4
            ax.imshow(img)
            _contour(ax, masks[s, t], "cyan")
            if gt is not None:
                _contour(ax, gt[s, t], "yellow", 0.8)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"(s, t) = ({s}, {t})", fontsize=8)
    fig.suptitle(title + ("  (cyan: mask, yellow: ground truth)" if gt is not None else ""), fontsize=9)
    fig.tight_layout()
    return fig


def score_heatmap(values: np.ndarray, title: str, vmin: float | None = None, vmax: float = 1.0):
    """An (S, T) per-view score as a heat map with the numbers written in (rows s, columns t)."""
    import matplotlib.pyplot as plt

    v = np.asarray(values, dtype=float)
    S, T = v.shape
    fig, ax = plt.subplots(figsize=(0.55 * T + 1.6, 0.5 * S + 0.9))
    im = ax.imshow(v, cmap="viridis", vmin=np.nanmin(v) if vmin is None else vmin, vmax=vmax)
    for s in range(S):
        for t in range(T):
            ax.text(t, s, f"{v[s, t]:.3f}"[1:] if v[s, t] < 1 else "1", ha="center", va="center", fontsize=6,
                    color="white" if v[s, t] < (np.nanmin(v) + vmax) / 2 else "black")
    ax.set_xlabel("t (view column)")
    ax.set_ylabel("s (view row)")
    ax.set_title(f"{title}: mean {np.nanmean(v):.4f}, min {np.nanmin(v):.4f}", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    return fig


def layer_figure(lf, disparity: np.ndarray, region: np.ndarray | None = None, box=None):
    """Centre view, its disparity, and (optionally) the automatic prompt's region and box."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, axes = plt.subplots(1, 3 if region is not None else 2, figsize=(10, 2.8))
    axes[0].imshow(lf.centre_view())
    axes[0].set_title("centre view", fontsize=9)
    im = axes[1].imshow(disparity, cmap="magma")
    axes[1].set_title("disparity d (px / view step; bright = near)", fontsize=9)
    fig.colorbar(im, ax=axes[1], fraction=0.046)
    if region is not None:
        img = lf.centre_view().copy()
        img[~region] *= 0.35
        axes[2].imshow(img)
        if box is not None:
            x0, y0, x1, y1 = box
            axes[2].add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0 + 1, y1 - y0 + 1, fill=False, color="cyan"))
        axes[2].set_title("nearest compact layer + GrabCut box", fontsize=9)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return fig


def propagation_figure(lf, centre_mask: np.ndarray, labels: np.ndarray, view: tuple[int, int], final=None):
    """The centre mask, its forward warp into `view` (object / background / unknown), and the result there.

    Args:
        labels: (S, T, H, W) int8 warped labels from `forward_warp_labels`.
        final: optional (S, T, H, W) bool masks after crack filling / refinement.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    s, t = view
    n = 3 if final is not None else 2
    fig, axes = plt.subplots(1, n, figsize=(3.4 * n, 2.8))
    img = lf.centre_view().copy()
    img[~centre_mask] *= 0.35
    axes[0].imshow(img)
    axes[0].set_title("centre view mask", fontsize=9)
    cmap = ListedColormap(["#d62728", "#222222", "#2ca02c"])  # unknown, background, object
    axes[1].imshow(labels[s, t].astype(int) - UNKNOWN, cmap=cmap, vmin=0, vmax=2, interpolation="nearest")
    axes[1].set_title(f"warped into view {view}\n(green object, red: nothing lands)", fontsize=9)
    if final is not None:
        img = lf.images[s, t].copy()
        img[~final[s, t]] *= 0.35
        axes[2].imshow(img)
        axes[2].set_title(f"view {view} after cracks + refinement", fontsize=9)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return fig


def sequence_figure(ious: list[np.ndarray]):
    """Mean and min IoU per frame of a sequence run."""
    import matplotlib.pyplot as plt

    k = np.arange(len(ious))
    fig, ax = plt.subplots(figsize=(4.5, 2.6))
    ax.plot(k, [i.mean() for i in ious], "o-", label="mean over views")
    ax.plot(k, [i.min() for i in ious], "s--", label="worst view")
    ax.set_xlabel("frame")
    ax.set_ylabel("IoU vs ground truth")
    ax.set_xticks(k)
    ax.set_ylim(min(0.8, min(i.min() for i in ious) - 0.02), 1.0)
    ax.legend(fontsize=8)
    ax.set_title("each frame seeded by the previous one", fontsize=9)
    fig.tight_layout()
    return fig
